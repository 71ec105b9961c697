"""``surfanim ingest``: capture files (and their multi-view video) into a database.

Everything is read and validated before anything is written, and the store is written in one
atomic step, so a bad source leaves the store as it was.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from surfanim.data.sequence import MeshSequence
from surfanim.errors import FrameRateMismatchError, InputError, ParameterError
from surfanim.files import check_name
from surfanim.io.ingest import GLTF_SUFFIXES, check_read_options, read_source
from surfanim.tolerances import MIN_EXTENT

__all__ = ["IngestRequest", "IngestResult", "IngestedSequence", "run_ingest"]

#: Heights (metres) outside which a character probably is not in metres.
PLAUSIBLE_HEIGHT = (0.3, 3.0)


@dataclass(frozen=True)
class IngestRequest:
    """What to read and where to store it; checked when made.

    Attributes
    ----------
    sources : tuple of Path
        Folders of OBJ/PLY frames, glTF/GLB, USD or single mesh files
        (:func:`~surfanim.io.ingest.read_source`).
    output : Path
        The database store, created if needed.
    name, fps, up, scale, topology
        As :func:`~surfanim.io.ingest.read_source`; ``name`` only with a single source.
    replace : bool
        Replace stored sequences of the same names.
    views, calibration : Path, optional
        Multi-view images and their cameras (JSON, OpenCV conventions, in the source's units
        and axes: converted with ``up`` and ``scale`` like the meshes), stored as each
        sequence's capture for free-viewpoint rendering and 4D Video Textures. ``views`` holds
        per camera a folder of images or a video; with several sequences, one such folder per
        sequence, named as the sequence. Images are streamed into the store one at a time.
    cyclic, acyclic : bool or tuple of str, optional
        Declare sequences cyclic (each loops from its last frame back to its first, whatever
        the seam) or not cyclic (no such loop even when the last frame leads back to the
        first): True for every sequence read, or names. Undeclared sequences are detected when
        the graph is built (:func:`surfanim.graph.transitions.wrap_loop`). The declaration is
        stored in the sequence's metadata (``"cyclic"``).

    Raises
    ------
    ParameterError
        No source, ``name`` with several sources, ``views`` without ``calibration`` (or the
        reverse), an unknown ``topology`` or ``up``, ``scale`` or ``fps`` not positive.
    InputError
        ``name`` is not a plain file name.

    Examples
    --------
    >>> from surfanim.app import IngestRequest
    >>> IngestRequest(("walk/", "jog/"), "db", name="walk")
    Traceback (most recent call last):
    ...
    surfanim.errors.ParameterError: name applies to a single source; ingest several sources without it
    """

    sources: tuple[Path, ...]
    output: Path
    name: str | None = None
    fps: float | None = None
    up: str | None = None
    scale: float = 1.0
    topology: str = "consistent"
    replace: bool = False
    views: Path | None = None
    calibration: Path | None = None
    cyclic: bool | tuple[str, ...] | None = None
    acyclic: bool | tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        def path(p):
            return None if p is None else Path(p)

        def names(v):
            return v if v is None or isinstance(v, bool) else tuple(v)

        for attr, value in (
            ("sources", tuple(Path(s) for s in self.sources)),
            ("output", Path(self.output)),
            ("views", path(self.views)),
            ("calibration", path(self.calibration)),
            ("cyclic", names(self.cyclic)),
            ("acyclic", names(self.acyclic)),
        ):
            object.__setattr__(self, attr, value)
        if not self.sources:
            raise ParameterError("sources: give at least one capture file or folder", "sources")
        if self.name is not None:
            check_name(self.name)
        if self.name and len(self.sources) > 1:
            raise ParameterError("name applies to a single source; ingest several sources without it", "name")
        if (self.views is None) != (self.calibration is None):
            raise ParameterError(
                "views and calibration go together (multi-view images and their cameras)", "views", "calibration"
            )
        check_read_options(topology=self.topology, scale=self.scale, fps=self.fps, up=self.up)


@dataclass(frozen=True)
class IngestedSequence:
    """One sequence as stored.

    Attributes
    ----------
    name : str
    frames, vertices, faces : int
        Its size (the largest frame's for 3D video).
    consistent_topology : bool
        4D video (one connectivity) or 3D video (a mesh per frame).
    fps : float
        Its frame rate (the database's).
    notes : tuple of str
        What was done to it (topology, texture, resampling).
    """

    name: str
    frames: int
    vertices: int
    faces: int
    consistent_topology: bool
    fps: float
    notes: tuple[str, ...]

    @classmethod
    def of(cls, s: MeshSequence) -> IngestedSequence:
        """The record of a sequence read."""
        keys = ("topology_note", "texture_note", "note", "rate_note")
        notes = tuple(s.metadata[k] for k in keys if k in s.metadata)
        return cls(s.name, s.n_frames, s.n_vertices, s.n_faces, s.consistent_topology, s.fps, notes)

    def to_json(self) -> dict:
        """The JSON form (the keys of ``ingest --json``'s ``sequences``)."""
        return {**dataclasses.asdict(self), "notes": list(self.notes)}


@dataclass(frozen=True)
class IngestResult:
    """What an ingest stored.

    Attributes
    ----------
    request : IngestRequest
        What was asked.
    sequences : tuple of IngestedSequence
        The sequences stored, in the order read.
    views : tuple of dict
        Per sequence with multi-view images: ``sequence``, ``cameras``, ``frames``.
    warnings : tuple of str
        A scale that does not look like metres, frames that jump like unrelated poses.
    stored : int
        The store's sequence count afterwards.
    """

    request: IngestRequest
    sequences: tuple[IngestedSequence, ...]
    views: tuple[dict, ...]
    warnings: tuple[str, ...]
    stored: int

    def to_json(self) -> dict:
        """``sequences``, ``views`` (when given), ``warnings`` and ``stored``."""
        report: dict = {"views": list(self.views)} if self.request.views is not None else {}
        report["sequences"] = [s.to_json() for s in self.sequences]
        report["warnings"] = list(self.warnings)
        report["stored"] = self.stored
        return report


def run_ingest(request: IngestRequest, *, bar=None) -> IngestResult:
    """Read, validate and store capture sources: ``surfanim ingest``.

    Parameters
    ----------
    request : IngestRequest
        What to read and where to store it.
    bar : callable, optional
        A progress-bar factory like ``surfanim.progress.bar`` (the default).

    Returns
    -------
    IngestResult
        What was stored; its ``to_json()`` is what ``ingest --json`` prints after ``store``.

    Raises
    ------
    InputError, InvalidMeshError
        A source cannot be read or is malformed (naming the file and frame), two sources give
        one name, a mesh collapsed to a point, a views folder missing for a sequence, a
        sequence both ``cyclic`` and ``acyclic``, or one of their names is not read.
    FrameRateMismatchError
        3D video of another rate than the database's.
    MemoryLimitError
        The views would not fit on disk or in memory.
    """
    from surfanim.data.store import Store

    if bar is None:
        from surfanim.progress import bar
    rq = request
    cameras = None
    if rq.calibration is not None:
        from surfanim.appearance.cameras import convert_cameras, read_calibration

        # Calibrated in the source's world: converted like the meshes (--up, --scale).
        cameras = convert_cameras(read_calibration(rq.calibration), rq.up or "y", rq.scale)
    # The database's rate, which every sequence joins (docs/formats.md, "Frame rates"): that of
    # the stored sequences this ingest keeps, else of the first one read.
    kept = {e.name: e.fps for e in Store.open(rq.output).entries} if Store.exists(rq.output) else {}
    sequences = _declare_cycles(_read_sources(rq, kept, bar), rq.cyclic, rq.acyclic)
    heights = _heights(sequences, rq.scale)
    if rq.replace:
        kept = {n: r for n, r in kept.items() if n not in {s.name for s in sequences}}
    sequences = _one_rate(sequences, kept)
    found_views = []
    if cameras is not None:
        assert rq.views is not None  # checked by the request: views and calibration go together
        found_views = _views_of(rq.views, sequences, cameras)  # checked before anything is written
        _check_views_fit(cameras, sequences, rq.output)
    views, stored = _store(rq, sequences, cameras, found_views, bar)
    warnings = _scale_warnings(sequences, heights) + continuity_warnings(sequences)
    return IngestResult(rq, tuple(IngestedSequence.of(s) for s in sequences), tuple(views), tuple(warnings), stored)


def _read_sources(rq: IngestRequest, kept: dict[str, float], bar) -> list[MeshSequence]:
    """Every source's sequences, refused when two give one name."""
    sequences: list[MeshSequence] = []
    for src in rq.sources:
        # glTF is baked at any rate: at the database's own when --fps does not say, not resampled.
        gltf = src.suffix.lower() in GLTF_SUFFIXES
        bake = rq.fps if rq.fps is not None or not gltf else next(iter(kept.values()), None)
        with bar(None, f"reading {src.name}") as step:
            sequences += read_source(
                src, name=rq.name, fps=bake, up=rq.up, scale=rq.scale, topology=rq.topology, progress=step
            )
    names = [s.name for s in sequences]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise InputError(f"two sources give the sequence name {dupes[0]!r}; ingest them separately with --name")
    return sequences


def _heights(sequences: list[MeshSequence], scale: float) -> list[float]:
    """Each sequence's height (metres, along +y), refused where the mesh collapsed to a point."""
    spans = [np.ptp(s.bounds(), axis=0) for s in sequences]
    for s, span in zip(sequences, spans, strict=True):
        if not span.max() >= MIN_EXTENT:
            raise InputError(
                f"{s.name}: the mesh spans {span.max():.3g} m (after --scale {scale:g}): collapsed to a point; "
                "give a --scale that makes it metres"
            )
    return [float(span[1]) for span in spans]


def _check_views_fit(cameras, sequences: list[MeshSequence], output: Path) -> None:
    """Refuse cameras that see no sequence, and views that would not fit on disk or in memory."""
    from surfanim.appearance.cameras import check_cameras_see
    from surfanim.memory import check_disk, check_memory

    for seq in sequences:
        check_cameras_see(cameras, seq)
    cam = cameras[0]
    # The images as stored (compression aside: photographs barely compress), and the views
    # one frame's depth test and decoding hold (colour, depth and the decoded image).
    check_disk(
        3.0 * cam.width * cam.height * len(cameras) * sum(s.n_frames for s in sequences),
        output,
        f"storing {len(cameras)} cameras of {cam.width}x{cam.height} images",
        "free disk space or give fewer cameras",
    )
    check_memory(
        16.0 * cam.width * cam.height * len(cameras),
        f"the depth test of {len(cameras)} cameras of {cam.width}x{cam.height}",
        "give smaller images or fewer cameras",
    )


def _store(rq: IngestRequest, sequences, cameras, found_views, bar) -> tuple[list[dict], int]:
    """Write the sequences and their captures in one commit; a store this ingest created goes
    again on any failure. Returns the views attached and the store's sequence count."""
    from surfanim.data.store import Store

    created = not Store.exists(rq.output)
    store = Store.open_or_create(rq.output)
    views = []
    try:
        captures = []
        if found_views:
            from surfanim.appearance.capture import views_write

            assert cameras is not None  # views are only found with cameras
            for seq, files in found_views:
                with bar(seq.n_frames, f"visibility of {seq.name}") as step:
                    captures.append(views_write(seq, cameras, files, source=str(files.folder), progress=step))
                views.append({"sequence": seq.name, "cameras": len(cameras), "frames": seq.n_frames})
        # The sequences and their captures in one commit: images that cannot be decoded (read
        # while the capture is filled) leave the store as it was, and the corrected rerun works.
        n_images = sum(len(cameras or []) * seq.n_frames for seq, _ in found_views)
        with bar(n_images or None, "images", unit="image") as step:
            for _, files in found_views:
                files.progress = step
            store.write_sequences(sequences, replace=rq.replace, derived=captures)
    except BaseException:
        if created:  # nothing of this ingest stays, not even an empty store
            import shutil

            shutil.rmtree(store.path, ignore_errors=True)
        raise
    return views, len(store.sequence_names)


def _scale_warnings(sequences: list[MeshSequence], heights: list[float]) -> list[str]:
    """One warning when characters are not of a human's height in metres."""
    low, high = PLAUSIBLE_HEIGHT
    odd = [(s.name, h) for s, h in zip(sequences, heights, strict=True) if not low < h < high]
    if not odd:
        return []
    return [
        f"{odd[0][0]} is {odd[0][1]:.3g} units tall (and {len(odd) - 1} more look off); surfanim works in metres: "
        "re-ingest with --scale (e.g. 0.01 for centimetres) if this is not a giant"
    ]


def _declare_cycles(sequences: list[MeshSequence], cyclic, acyclic) -> list[MeshSequence]:
    """``sequences`` with ``metadata["cyclic"]`` set as ``--cyclic`` / ``--acyclic`` declare."""
    import dataclasses

    names = [s.name for s in sequences]
    chosen = {}
    for flag, value in (("--cyclic", cyclic), ("--acyclic", acyclic)):
        if value is None or value is False:
            continue
        picked = names if value is True else list(value)
        unknown = [n for n in picked if n not in names]
        if unknown:
            raise InputError(f"{flag}: no sequence {unknown[0]!r} among those read ({', '.join(names)})")
        for n in picked:
            if n in chosen:
                raise InputError(f"{n}: declared both --cyclic and --acyclic")
            chosen[n] = flag == "--cyclic"
    return [
        dataclasses.replace(s, metadata={**s.metadata, "cyclic": chosen[s.name]}) if s.name in chosen else s
        for s in sequences
    ]


def _views_of(views: Path, sequences: list[MeshSequence], cameras) -> list:
    """Per sequence its view files (``surfanim.appearance.capture.find_views``): ``views``
    itself for a single sequence (or its subfolder of that name), else one subfolder per
    sequence, named as the sequence."""
    from surfanim.appearance.capture import find_views

    if not views.is_dir():
        raise InputError(f"--views {views}: not a folder")
    if len(sequences) == 1:
        own = views / sequences[0].name
        folders = [own if own.is_dir() and not (views / cameras[0].name).exists() else views]
    else:
        missing = [s.name for s in sequences if not (views / s.name).is_dir()]
        if missing:
            raise InputError(
                f"--views {views}: no folder {missing[0]!r}; with several sequences, give one folder of camera "
                "images or videos per sequence, named as the sequence"
            )
        folders = [views / s.name for s in sequences]
    return [
        (s, find_views(f, cameras, s.n_frames, where=f" of {s.name}")) for s, f in zip(sequences, folders, strict=True)
    ]


def _one_rate(sequences: list[MeshSequence], kept: dict[str, float]) -> list[MeshSequence]:
    """``sequences`` at the database's frame rate: the rate of the stored sequences ``kept``
    (which must agree), else the first sequence's. 4D video of another rate is resampled
    (:func:`surfanim.data.timing.resample`, noted in ``metadata["rate_note"]``); a single frame
    simply takes the rate; 3D video of another rate is refused."""
    import dataclasses

    from surfanim.data.timing import common_rate, resample, same_rate

    rate = common_rate(kept, "the store") if kept else sequences[0].fps
    assert rate is not None  # kept is not empty
    out = []
    for s in sequences:
        if same_rate(s.fps, rate):
            out.append(s)
        elif s.n_frames == 1:  # a pose has no timing to change
            out.append(dataclasses.replace(s, fps=rate))
        elif not s.consistent_topology:
            raise FrameRateMismatchError(
                f"{s.name}: 3D video at {s.fps:g} fps cannot join the database's {rate:g} fps (its frames share no "
                f"vertices to interpolate in time): ingest it into a store of its own, or give --fps {rate:g} if it "
                "was captured at that rate"
            )
        else:
            r = resample(s, rate)
            note = f"resampled from {s.fps:g} fps ({s.n_frames} frames) to the database's {rate:g} fps ({r.n_frames})"
            out.append(dataclasses.replace(r, metadata={**r.metadata, "rate_note": note}))
    return out


def continuity_warnings(sequences: list[MeshSequence]) -> list[str]:
    """A warning per sequence whose frames jump like unrelated poses
    (:mod:`surfanim.data.continuity`)."""
    from surfanim.data.continuity import frame_continuity

    out = []
    for s in sequences:
        c = frame_continuity(s)
        if c is not None and c.unrelated:
            out.append(
                f"{s.name}: its frames jump like unrelated poses, not a motion: median {c.jump:.3g} m a frame "
                f"({c.jump / c.size:.0%} of the body's radius of gyration), as far apart as frames in a random order "
                f"(p = {c.p:.2f} of {c.frames} frames; a motion gives p < 0.05): check the frame order and --fps "
                "(docs/formats.md, 'Frames that are not a motion')"
            )
    return out
