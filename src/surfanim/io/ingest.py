"""Turn capture files into :class:`~surfanim.data.sequence.MeshSequence` objects.

Sources:

* a folder of per-frame OBJ/PLY files (natural order of names: ``f2`` before ``f10``);
* a glTF/GLB file: one sequence per animation clip, baked by linear blend skinning;
* a USD file with time-sampled mesh points;
* a single OBJ/PLY file: a one-frame sequence.

Every function here reads and validates everything before it returns, so a caller can
write nothing at all when any input is bad.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from surfanim.data.geometry import up_axis_matrix
from surfanim.data.sequence import MeshSequence
from surfanim.errors import InputError, InvalidMeshError, ParameterError, TopologyMismatchError
from surfanim.io.meshfile import MESH_SUFFIXES, read_mesh
from surfanim.io.usd import USD_SUFFIXES
from surfanim.tolerances import DEFAULT_FPS, MAX_ABS_COORDINATE, SLAB_BYTES

if TYPE_CHECKING:  # the glTF reader is imported when a glTF is read
    from surfanim.io.gltf import BakedClip, GltfCharacter

GLTF_SUFFIXES = (".glb", ".gltf")

#: Skeletal motion capture: joint angles without a surface. surfanim animates surfaces, so
#: these are refused with the route to a mesh (:func:`skeletal_hint`); docs/formats.md.
SKELETAL_SUFFIXES = (".bvh", ".asf", ".amc")


def skeletal_hint(path: Path) -> str:
    """The one-line refusal of skeletal motion capture, naming the route to a surface.

    Parameters
    ----------
    path : Path
        The BVH (or ASF/AMC) file or a folder of them.

    Returns
    -------
    str
        The message: skeletal motion needs a mesh bound to it, and how to bind one.
    """
    return (
        f"{path}: skeletal motion capture (joint angles, no surface): surfanim animates meshes, so the motion needs "
        "a mesh bound to it first. In Blender: File > Import > Motion Capture (.bvh), parent a character mesh to "
        "the armature (Ctrl+P > With Automatic Weights, or retarget the motion onto a rigged character), then "
        "File > Export > glTF 2.0 (.glb) with its animation, and ingest that GLB (each action becomes a sequence; "
        "see docs/formats.md, 'Skeletal motion capture')"
    )


def natural_key(name: str):
    """Sort key that orders embedded numbers numerically (``mesh_2`` < ``mesh_10``).

    Parameters
    ----------
    name : str
        A file name; letters compare case-insensitively.

    Returns
    -------
    list of str and int
        Alternating text and number tokens.
    """
    return [int(tok) if tok.isdigit() else tok.lower() for tok in re.split(r"(\d+)", name)]


def mesh_files(folder: Path) -> list[Path]:
    """The OBJ and PLY files of a folder in frame order: natural order of their names
    (``frame_2`` before ``frame_10``).

    Parameters
    ----------
    folder : Path
        The folder (not searched recursively).

    Returns
    -------
    list of Path

    Raises
    ------
    InputError
        When two files give the same frame (``frame_1.obj`` beside ``frame_01.obj`` or
        ``frame_1.ply``): which one is meant would be a guess.
    """
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in MESH_SUFFIXES]
    # Ordered by the stem: frame_1.obj beside frame_1.ply is one frame twice, not two frames.
    files.sort(key=lambda p: (natural_key(p.stem), p.name))
    for a, b in zip(files, files[1:], strict=False):
        if natural_key(a.stem) == natural_key(b.stem):
            raise InputError(f"{folder}: {a.name} and {b.name} give the same frame number; rename or remove one")
    return files


def _transform(vertices, up: str, scale: float, where):
    m = up_axis_matrix(up) * scale

    def one(v: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):  # a signalling NaN warns on any arithmetic, isfinite too
            finite = np.isfinite(v).all(axis=-1)
        if not finite.all():  # a damaged file, not a unit problem: no --scale helps
            bad = int(np.count_nonzero(~finite))
            raise InvalidMeshError(
                f"{where}: the file's coordinates are not finite (NaN or infinity at {bad} vertices)"
            )
        # The axes are only permuted and negated, so the reach is the file's times the scale,
        # known before the product: as a Python float it becomes inf without a warning where
        # a huge --scale overflows (the product would warn, and so would the cast to float32).
        reach = float(np.abs(v).max(initial=0.0)) * scale
        if not reach <= MAX_ABS_COORDINATE:
            raise InputError(
                f"{where}: coordinates reach {reach:.3g} m after --scale {scale:g} (beyond {MAX_ABS_COORDINATE:g} m): "
                "give a --scale that makes them metres"
            )
        # A slab of rows at a time: a whole clip's float64 copy and product were 4x its frames.
        out = np.empty(v.shape, np.float32)
        step = max(1, SLAB_BYTES // (8 * max(1, v[0].size))) if len(v) else 1
        for a in range(0, len(v), step):
            out[a : a + step] = v[a : a + step].astype(np.float64) @ m.T
        return out

    if isinstance(vertices, list):
        return [one(v) for v in vertices]
    return one(vertices)


TOPOLOGY_MODES = ("consistent", "per-frame", "auto")


def _topology_error(where: str, first: str, other: str, same_count: bool) -> TopologyMismatchError:
    what = "the same vertex count but a different connectivity" if same_count else "a different vertex count"
    return TopologyMismatchError(
        f"{where}: {other} has {what} than {first}, so this is not 4D video (one mesh tracked over time); "
        "if every frame was reconstructed on its own (3D video), ingest with --topology per-frame"
    )


PARALLEL_MIN_FRAMES = 16


def _read_with_texture(path: Path):
    return read_mesh(path, load_texture=True)


def _read_without_texture(path: Path):
    return read_mesh(path, load_texture=False)


def _call(fn, arg):
    return fn(arg)


def _read_frames(files: list[Path], workers: int | None, progress) -> list:
    """Parse mesh files in order, on several processes when there are many (parsing is
    CPU-bound and each file is independent)."""
    workers = (os.cpu_count() or 1) if workers is None else workers
    import multiprocessing as mp

    # Only the first frame's texture image is decoded: 4D video shares one texture (and a
    # per-frame texture atlas would not fit in memory as images anyway).
    readers = [_read_with_texture] + [_read_without_texture] * (len(files) - 1)

    # fork: workers inherit the parsers without re-importing the caller's main module (which
    # spawn/forkserver must do, and cannot from a REPL or stdin). Elsewhere: one process.
    if workers <= 1 or len(files) < PARALLEL_MIN_FRAMES or "fork" not in mp.get_all_start_methods():
        frames = []
        for i, (read, f) in enumerate(zip(readers, files, strict=False)):
            frames.append(read(f))
            if progress is not None:
                progress(i + 1, len(files))
        return frames
    from concurrent.futures import ProcessPoolExecutor

    frames = []
    from surfanim.processes import die_with_parent

    with ProcessPoolExecutor(
        max_workers=min(workers, len(files)),
        mp_context=mp.get_context("fork"),
        initializer=die_with_parent,  # a kill -9 of this process takes its workers along
        initargs=(os.getpid(),),
    ) as pool:
        for i, m in enumerate(pool.map(_call, readers, files, chunksize=4)):
            frames.append(m)
            if progress is not None:
                progress(i + 1, len(files))
    return frames


def read_folder(
    folder: Path,
    *,
    name: str | None,
    fps: float,
    up: str,
    scale: float,
    topology: str = "consistent",
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> MeshSequence:
    """One sequence from a folder of per-frame OBJ/PLY files (natural order of names).

    Frames with identical faces give 4D video (vertex colours kept only where they are the
    same in every frame, the first frame's uv and texture); otherwise 3D video with per-frame
    colours. Notes on what was dropped go into the metadata.

    Parameters
    ----------
    folder : Path
        The folder of frames.
    name : str or None
        Sequence name; default the folder's name.
    fps : float
        Frames per second.
    up : {"x", "y", "z"}
        The files' up axis, rotated to y.
    scale : float
        Factor to metres (0.01 for centimetres), applied with the rotation.
    topology : {"consistent", "per-frame", "auto"}
        ``"consistent"`` requires one connectivity, ``"per-frame"`` always gives 3D video,
        ``"auto"`` whichever the data is.
    workers : int, optional
        Parser processes; default the CPU count (one process for fewer than 16 files).
    progress : callable, optional
        ``progress(done, total)`` after each file.

    Returns
    -------
    MeshSequence

    Raises
    ------
    InputError
        The folder has no OBJ or PLY files.
    InvalidMeshError
        A file is malformed (naming it).
    TopologyMismatchError
        With ``"consistent"``, a frame's faces differ from the first's (naming both).
    ParameterError
        ``up`` is not x, y or z.
    """
    files = mesh_files(folder)
    if not files:
        if any(p.suffix.lower() in SKELETAL_SUFFIXES for p in folder.iterdir()):
            raise InputError(skeletal_hint(folder))
        raise InputError(f"{folder}: no OBJ or PLY files in this folder")
    frames = _read_frames(files, workers, progress)
    first = frames[0]
    same_faces = all(np.array_equal(m.faces, first.faces) for m in frames[1:])
    meta = {"source": str(folder), "files": [f.name for f in files[:1]] + ([files[-1].name] if len(files) > 1 else [])}
    if not same_faces and topology == "consistent":
        differ = next(i for i, m in enumerate(frames) if not np.array_equal(m.faces, first.faces))
        raise _topology_error(
            str(folder), files[0].name, files[differ].name, len(frames[differ].vertices) == len(first.vertices)
        )
    if same_faces and topology != "per-frame":
        return _frames_as_4d(frames, name or folder.name, folder, meta, fps=fps, up=up, scale=scale)
    return _frames_as_3d(frames, files, same_faces, name or folder.name, folder, meta, fps=fps, up=up, scale=scale)


def read_gltf(
    path: Path, *, name: str | None, fps: float, up: str, scale: float, progress: Callable[[str], None] | None = None
) -> list[MeshSequence]:
    """One 4D-video sequence per animation clip of a glTF/GLB file.

    Parameters
    ----------
    path : Path
        A ``.gltf`` or ``.glb`` file.
    name : str or None
        Prefix of the sequence names (``NAME_CLIP``); default the clip names. A file without
        clips gives one rest-pose frame named ``name`` or the file's stem.
    fps : float
        Baking rate, frames per second.
    up : {"x", "y", "z"}
        The file's up axis (glTF's is y).
    scale : float
        Factor to metres.
    progress : callable, optional
        ``progress(clip_name)`` after each clip.

    Returns
    -------
    list of MeshSequence

    Raises
    ------
    InvalidMeshError
        The file is malformed (see :func:`~surfanim.io.gltf.load_gltf`).
    ParameterError
        ``up`` is not x, y or z.
    """
    from surfanim.io.gltf import load_gltf

    char = load_gltf(path, fps=fps, progress=progress)
    base = name or path.stem
    if not char.clips:
        assert char.rest is not None  # load_gltf always poses the rest frame
        return [
            MeshSequence(
                base,
                _transform(char.rest[None], up, scale, path),
                char.faces,
                fps=fps,
                uv=char.uv,
                uv_faces=char.uv_faces,
                texture=char.texture,
                colors=char.colors,
                metadata={"source": str(path), "clip": None},
            )
        ]
    out = []
    for clip in char.clips:
        seq_name = f"{name}_{clip.name}" if name else clip.name
        seq_name = seq_name if clip.frames is None or clip.name != "rest" or len(char.clips) > 1 else base
        out.append(_clip_sequence(char, clip, seq_name, path, fps=fps, up=up, scale=scale))
    return out


def _frames_as_3d(
    frames: list,
    files: list[Path],
    same_faces: bool,
    name: str,
    folder: Path,
    meta: dict,
    *,
    fps: float,
    up: str,
    scale: float,
) -> MeshSequence:
    """3D video of per-frame meshes (read from ``files``), their colours where every frame has
    them (a note in ``meta`` where the vertex counts agree but the connectivity does not)."""
    first = frames[0]
    same_count = all(len(m.vertices) == len(first.vertices) for m in frames[1:])
    if same_count and not same_faces:
        # Same vertex count but different connectivity: independent reconstructions, not 4D video.
        differ = next(i for i, m in enumerate(frames) if not np.array_equal(m.faces, first.faces))
        meta["topology_note"] = (
            f"frames share {len(first.vertices)} vertices but not connectivity "
            f"(first difference at {files[differ].name}): treated as 3D video"
        )
    colors = [m.colors for m in frames] if all(m.colors is not None for m in frames) else None
    return MeshSequence.from_frames(
        name,
        _transform([m.vertices for m in frames], up, scale, folder),
        [m.faces for m in frames],
        fps=fps,
        colors=colors,
        metadata=meta,
    )


def _frames_as_4d(
    frames: list, name: str, folder: Path, meta: dict, *, fps: float, up: str, scale: float
) -> MeshSequence:
    """4D video of frames with identical faces: the vertex colours where every frame has the
    same, the first frame's uv and texture (notes in ``meta`` on what was dropped)."""
    first = frames[0]
    vertices = np.stack([m.vertices for m in frames])
    uv, uv_faces, texture = first.uv, first.uv_faces, first.texture
    if uv is not None and not all(m.uv is not None and np.array_equal(m.uv, uv) for m in frames[1:]):
        meta["texture_note"] = (
            "texture coordinates differ between frames (per-frame atlases); the first frame's are kept"
        )
    colors = (
        first.colors if all(m.colors is not None and np.array_equal(m.colors, first.colors) for m in frames) else None
    )
    if colors is None and first.colors is not None:
        meta["note"] = "per-frame vertex colours differ; the 4D sequence keeps none"
    return MeshSequence(
        name,
        _transform(vertices, up, scale, folder),
        first.faces,
        fps=fps,
        uv=uv,
        uv_faces=uv_faces,
        texture=texture,
        colors=colors,
        metadata=meta,
    )


def _clip_sequence(
    char: GltfCharacter, clip: BakedClip, seq_name: str, path: Path, *, fps: float, up: str, scale: float
) -> MeshSequence:
    """One baked glTF clip as a sequence: 4D video of the merged mesh, or 3D video where the
    clip shows its nodes in turn."""
    meta = {"source": str(path), "clip": clip.name, "clip_duration": clip.duration}
    if clip.frames is not None:  # nodes shown in turn: 3D video
        shown = clip.frames
        colors = None if any(c is None for _, _, c in shown) else [c for _, _, c in shown]
        return MeshSequence.from_frames(
            seq_name,
            _transform([v for v, _, _ in shown], up, scale, path),
            [f for _, f, _ in shown],
            colors=colors,  # type: ignore[arg-type]
            fps=fps,
            metadata=meta,
        )
    assert clip.vertices is not None
    return MeshSequence(
        seq_name,
        _transform(clip.vertices, up, scale, path),
        char.faces,
        fps=fps,
        uv=char.uv,
        uv_faces=char.uv_faces,
        texture=char.texture,
        colors=char.colors,
        metadata=meta,
    )


def read_usd_source(
    path: Path, *, name: str | None, fps: float | None, up: str | None, scale: float, topology: str = "consistent"
) -> MeshSequence:
    """One sequence from a USD file's time-sampled meshes (see :func:`~surfanim.io.usd.read_usd`).

    Parameters
    ----------
    path : Path
        A USD file.
    name : str or None
        Sequence name; default the file's stem.
    fps : float or None
        Sampling rate; default the stage's time codes per second.
    up : {"x", "y", "z"} or None
        Up axis; default the stage's.
    scale : float
        Factor to metres, times the stage's metres per unit.
    topology : {"consistent", "per-frame", "auto"}
        With ``"consistent"`` a topology that changes over time is an error; otherwise such
        a file gives 3D video (a constant topology always gives 4D video).

    Returns
    -------
    MeshSequence
        4D video (or 3D video, see ``topology``), metres with y up; ``metadata["source"]`` is
        ``str(path)``.

    Raises
    ------
    InputError
        usd-core (the ``usd`` extra) is not installed.
    InvalidMeshError
        The file is not readable USD or holds no usable mesh.
    TopologyMismatchError
        With ``"consistent"``, the topology changes over time.
    """
    from surfanim.io.usd import read_usd

    vertices, faces, out_fps, stage_up, mpu = read_usd(path, fps=fps)
    if isinstance(vertices, list) and topology == "consistent":
        raise TopologyMismatchError(
            f"{path}: the mesh topology changes over time, so this is not 4D video; "
            "if every frame was reconstructed on its own (3D video), ingest with --topology per-frame"
        )
    return MeshSequence(
        name or path.stem,
        _transform(vertices, up or stage_up, scale * mpu, path),
        faces,
        fps=out_fps,
        metadata={"source": str(path)},
    )


def check_read_options(*, topology: str, scale: float, fps: float | None, up: str | None) -> None:
    """Refuse reading options out of range (:func:`read_source`'s, and ingest's request's).

    Raises
    ------
    ParameterError
        Naming the option: an unknown ``topology`` or ``up``, ``scale`` or ``fps`` not a
        positive number.
    """
    if topology not in TOPOLOGY_MODES:
        raise ParameterError(f"topology must be one of {', '.join(TOPOLOGY_MODES)}, not {topology!r}", "topology")
    if not (np.isfinite(scale) and scale > 0):
        raise ParameterError(f"scale must be positive, got {scale}", "scale")
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps must be positive, got {fps}", "fps")
    if up is not None and up not in ("x", "y", "z"):
        raise ParameterError(f"up must be x, y or z, got {up!r}", "up")


def read_source(
    src: str | Path,
    *,
    name: str | None = None,
    fps: float | None = None,
    up: str | None = None,
    scale: float = 1.0,
    topology: str = "consistent",
    progress=None,
) -> list[MeshSequence]:
    """Read one capture source into sequences (see the module docstring for the kinds).

    Parameters
    ----------
    src : str or Path
        A folder of OBJ/PLY frames, a glTF/GLB, a USD or a single OBJ/PLY file.
    name : str, optional
        Sequence name (for glTF the prefix of the clip names); default from the file or
        folder.
    fps : float, optional
        Frames per second (glTF: the baking rate); default ``DEFAULT_FPS`` (25), or a USD
        stage's own rate.
    up : {"x", "y", "z"}, optional
        The source's up axis, rotated to y; default y, or a USD stage's own.
    scale : float
        Factor to metres (0.01 for centimetres).
    topology : {"consistent", "per-frame", "auto"}
        ``"consistent"`` (4D video: every frame must share one connectivity, else a
        :class:`TopologyMismatchError` naming the first frame that differs), ``"per-frame"``
        (3D video: keep each frame's own mesh) or ``"auto"`` (whichever the data is).
    progress : callable, optional
        ``progress(done, total)`` after each file of a folder.

    Returns
    -------
    list of MeshSequence
        One per glTF clip; one otherwise.

    Raises
    ------
    InputError
        A bad option, a missing path, or a file that is not a capture source.
    InvalidMeshError
        The source is malformed (naming the file and frame).
    TopologyMismatchError
        With ``"consistent"``, frames that do not share one connectivity.

    Examples
    --------
    >>> import tempfile, surfanim
    >>> from surfanim.io.export import export_sequence
    >>> walk = surfanim.build_studio(n_vertices=2000, motions=["walk"])["walk"]
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     _ = export_sequence(walk, tmp + "/frames")  # a folder of OBJ frames
    ...     back = surfanim.read_source(tmp + "/frames")[0]
    >>> (back.n_frames, back.n_vertices) == (walk.n_frames, walk.n_vertices), back.consistent_topology
    (True, True)
    """
    path = Path(src)
    check_read_options(topology=topology, scale=scale, fps=fps, up=up)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    try:
        return _read_kind(path, name=name, fps=fps, up=up, scale=scale, topology=topology, progress=progress)
    except InvalidMeshError as exc:
        if type(exc) is not InvalidMeshError or str(path) in str(exc):
            raise
        # A sequence's own checks name the sequence and frame; say which source it came from.
        raise InvalidMeshError(f"{path}: {exc}") from None


def _gltf_clips(path: Path, *, name, fps, up, scale, topology, progress) -> list[MeshSequence]:
    """One sequence per animation clip of a glTF/GLB, baked by skinning."""
    return read_gltf(path, name=name, fps=fps or DEFAULT_FPS, up=up or "y", scale=scale)


def _usd_sequence(path: Path, *, name, fps, up, scale, topology, progress) -> list[MeshSequence]:
    """The time-sampled mesh of a USD file."""
    return [read_usd_source(path, name=name, fps=fps, up=up, scale=scale, topology=topology)]


def _one_mesh(path: Path, *, name, fps, up, scale, topology, progress) -> list[MeshSequence]:
    """A single OBJ/PLY file as a one-frame sequence."""
    m = read_mesh(path)
    return [
        MeshSequence(
            name or path.stem,
            _transform(m.vertices[None], up or "y", scale, path),
            m.faces,
            fps=fps or DEFAULT_FPS,
            uv=m.uv,
            uv_faces=m.uv_faces,
            texture=m.texture,
            colors=m.colors,
            metadata={"source": str(path)},
        )
    ]


#: Ingest's one table of file formats: suffix -> the reader of such a capture file (a folder
#: is a sequence of per-frame mesh files, :func:`read_folder`), as trimesh's loader table.
SOURCE_READERS: dict[str, Callable[..., list[MeshSequence]]] = {
    **dict.fromkeys(GLTF_SUFFIXES, _gltf_clips),
    **dict.fromkeys(USD_SUFFIXES, _usd_sequence),
    **dict.fromkeys(MESH_SUFFIXES, _one_mesh),
}


def _read_kind(path: Path, *, name, fps, up, scale, topology, progress) -> list[MeshSequence]:
    if path.is_dir():
        return [
            read_folder(
                path, name=name, fps=fps or DEFAULT_FPS, up=up or "y", scale=scale, topology=topology, progress=progress
            )
        ]
    suffix = path.suffix.lower()
    reader = SOURCE_READERS.get(suffix)
    if reader is not None:
        return reader(path, name=name, fps=fps, up=up, scale=scale, topology=topology, progress=progress)
    if suffix in SKELETAL_SUFFIXES:
        raise InputError(skeletal_hint(path))
    raise InputError(
        f"{path}: not a capture source (expected a folder of OBJ/PLY frames, "
        f"{'/'.join(GLTF_SUFFIXES + USD_SUFFIXES)}, or one {'/'.join(MESH_SUFFIXES)} file)"
    )
