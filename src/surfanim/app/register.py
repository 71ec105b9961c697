"""``surfanim register``: 3D video (a mesh per frame) of one character onto one template, as
4D video in a new store.

Frames are registered along a minimum spanning tree of the Surface Motion Graph's own shape
similarity over every frame of the character (:func:`~surfanim.registration.order.registration_order`):
each frame starts from its most similar frame already registered, turned by the histograms'
rotation between the two and moved onto the frame's centroid, so drift grows with the tree's
depth, not with a sequence's length, and every sequence shares the template (correspondence
across sequences comes with it). Each frame's fit residual (the two-way surface distance) goes
into the output's manifest; frames over the bound are listed and warned about.

Each fitted frame goes to a work folder beside the output (``.OUT.registering``: its
vertices, its node pose and its residuals, the frame marked done last), not to memory, so
memory stays flat in the number of frames and a run that is stopped (Ctrl-C, kill -9, a
full disk) resumes from the frames already registered when it is run again with the same
source, template and output. The output store itself appears whole at the end or not at all
(:func:`~surfanim.files.staged_folder`); the work folder goes with success.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from surfanim.errors import InputError, ParameterError
from surfanim.files import check_output

__all__ = ["RegisterRequest", "RegisterResult", "RegisteredSequence", "run_register"]

#: Sequences whose bodies' surface areas differ by more than this factor from the template's
#: are refused: another performer (the reconstruction's smoothing and holes take a few
#: per cent; a person 20 % broader has about 20 % more skin).
BODY_AREA_RATIO = 1.3

#: A frame is flagged when its residual's mean or 95th percentile is above these fractions of
#: the template's height (9 mm and 3.5 cm for a 1.75 m performer): a fit that missed a limb,
#: another body, a failed reconstruction.
FLAG_MEAN, FLAG_P95 = 0.005, 0.02


@dataclass(frozen=True)
class RegisterRequest:
    """What to register and where; checked when made.

    Attributes
    ----------
    output : Path
        The new store (never the source store).
    character : str, optional
        Whose sequences (``info`` names them); may be left out when the store holds one.
    template : Path, optional
        A mesh file (OBJ/PLY) of the performer to deform (its uv and texture are kept).
    template_frame : (str, int), optional
        Else a frame of the character's to deform (default: the first frame of its first
        sequence).
    replace : bool
        Overwrite ``output`` if it is not empty.

    Raises
    ------
    ParameterError
        Both ``template`` and ``template_frame``.
    """

    output: Path
    character: str | None = None
    template: Path | None = None
    template_frame: tuple[str, int] | None = None
    replace: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "output", Path(self.output))
        if self.template is not None:
            object.__setattr__(self, "template", Path(self.template))
        if self.template is not None and self.template_frame is not None:
            raise ParameterError("template and template_frame: give one of them", "template", "template_frame")


@dataclass(frozen=True)
class RegisteredSequence:
    """One sequence as registered.

    Attributes
    ----------
    name : str
    frames : int
    residual_mean, residual_p95 : tuple of float
        Per frame, the two-way surface distance between the fit and the reconstruction, m.
    flagged : tuple of int
        Frames over the bound (``FLAG_MEAN``, ``FLAG_P95`` of the template's height).
    """

    name: str
    frames: int
    residual_mean: tuple[float, ...]
    residual_p95: tuple[float, ...]
    flagged: tuple[int, ...]

    def to_json(self) -> dict:
        """Name, frames, residuals (mean of the frames' means, largest 95th percentile), flags."""
        return {
            "name": self.name,
            "frames": self.frames,
            "residual_mean": float(np.mean(self.residual_mean)),
            "residual_p95_max": float(np.max(self.residual_p95)),
            "flagged": list(self.flagged),
        }


@dataclass(frozen=True)
class RegisterResult:
    """What a registration made.

    Attributes
    ----------
    request : RegisterRequest
    character : str
    template_vertices : int
        Vertices of every registered frame.
    sequences : tuple of RegisteredSequence
    seconds : float
        Time the fits of this run took.
    fitted : int
        Frames fitted by this run (the rest were registered by an earlier, stopped run).
    """

    request: RegisterRequest
    character: str
    template_vertices: int
    sequences: tuple[RegisteredSequence, ...]
    seconds: float
    fitted: int = -1

    def __post_init__(self) -> None:
        if self.fitted < 0:
            object.__setattr__(self, "fitted", self.frames)

    @property
    def frames(self) -> int:
        """Frames registered."""
        return sum(s.frames for s in self.sequences)

    def manifest_entry(self) -> dict:
        """What the output store's manifest keeps (its metadata's ``registration``): the
        character, the template's size, the bound and per sequence every frame's residuals
        and the frames flagged (``surfanim info`` shows them)."""
        return {
            "character": self.character,
            "template_vertices": self.template_vertices,
            "bound": {"mean": FLAG_MEAN, "p95": FLAG_P95, "of": "template height"},
            "sequences": {
                s.name: {
                    "residual_mean": list(s.residual_mean),
                    "residual_p95": list(s.residual_p95),
                    "flagged": list(s.flagged),
                }
                for s in self.sequences
            },
        }

    def to_json(self) -> dict:
        """The store written, the character, the template's size, per sequence its residuals
        and flagged frames, and the speed."""
        return {
            "store": str(self.request.output),
            "character": self.character,
            "template_vertices": self.template_vertices,
            "sequences": [s.to_json() for s in self.sequences],
            "seconds": self.seconds,
            "fitted": self.fitted,
            "resumed": self.frames - self.fitted,
            "frames_per_s": self.fitted / self.seconds if self.seconds > 0 and self.fitted else None,
        }


def run_register(store, request: RegisterRequest, *, bar=None, log=print, warn=None) -> RegisterResult:
    """Register every sequence of a character onto one template; write them as a new store.

    Parameters
    ----------
    store : Store
        The source database (3D or 4D video); read, and its shape histograms and similarity
        cached in it as ``graph`` caches them.
    request : RegisterRequest
    bar : callable, optional
        A progress-bar factory like :func:`surfanim.progress.bar` (the default).
    log : callable
        ``log(message)`` for notes.
    warn : callable, optional
        ``warn(line)`` for each sequence with flagged frames; default ``log``.

    Returns
    -------
    RegisterResult

    Raises
    ------
    InputError
        ``output`` not empty without ``replace`` or the source store itself; a character
        not in the store, or none named where it holds several; a template frame outside its
        sequence; a template file that cannot be read.
    """
    from surfanim.data.store import Store
    from surfanim.files import staged_folder
    from surfanim.registration import make_template, registration_order

    if bar is None:
        from surfanim.progress import bar
    warn = log if warn is None else warn
    rq = request
    if rq.output.resolve() == Path(store.path).resolve():
        raise InputError(f"{rq.output}: the output is the source store; register writes a new one")
    check_output(rq.output, rq.replace, remedy="use --replace to overwrite it")
    character, names = _character_sequences(store, rq.character)
    seqs = {n: store.frames(n) for n in names}  # read a frame at a time: memory flat in the frames
    frames = [(n, f) for n in names for f in range(seqs[n].n_frames)]
    root, mesh = _template(rq, seqs, frames)
    _check_one_body(mesh, seqs)
    template = make_template(mesh.vertices, mesh.faces)
    dist, angle, hist, idx = _similarity(store, names, bar)
    if rq.template is None:
        start0 = _frame_start(template)
    else:  # a scan in its own pose: start where the character looks most like it
        root, turn = _template_root(hist, idx, mesh)
        start0 = _file_start(template, turn)
    order = registration_order(dist, root)
    if len(order) < len(frames):  # before the work folder: a refusal leaves nothing behind
        raise InputError("some frames are not comparable with the template's (their shape distance is not finite)")
    key = _job_key(store, names, mesh, root)
    work_at = _work_folder(rq.output)
    with _Checkpoint.open(work_at, key, seqs, frames, len(template.vertices), len(template.nodes)) as work:
        if work.done:
            log(f"resuming: {len(work.done)} of {len(frames)} frames registered by an earlier run")
        t = time.perf_counter()
        fitted = _fit_all(template, seqs, frames, order, angle, start0, bar, work)
        seconds = time.perf_counter() - t
        results = _registered(template, seqs, frames, work.residuals(len(frames)))
        for r in results:
            if r.flagged:
                shown = ", ".join(str(f) for f in r.flagged[:8]) + (" ..." if len(r.flagged) > 8 else "")
                warn(
                    f"warning: {r.name}: {len(r.flagged)} of {r.frames} frames fit worse than the bound "
                    f"(residual mean > {FLAG_MEAN:.1%} or p95 > {FLAG_P95:.1%} of the template's height): {shown}"
                )
        result = RegisterResult(rq, character, len(template.vertices), tuple(results), seconds, fitted)
        with staged_folder(rq.output) as staging:
            out = Store.create(staging)
            out.write_sequences([_sequence(mesh, seqs[r.name], work.vertices[r.name]) for r in results])
            out.update_metadata({"registration": result.manifest_entry()})
    work.remove()
    return result


def _character_sequences(store, character: str | None) -> tuple[str, list[str]]:
    """The character to register and its sequences, in the store's order."""
    from surfanim.data.store import characters

    who = characters(store.entries)
    found = sorted(set(who.values()))
    if character is None:
        if len(found) > 1:
            listed = "; ".join(f"{c}: {', '.join(n for n in store.sequence_names if who[n] == c)}" for c in found)
            raise ParameterError(
                f"character: the store holds {len(found)} characters, name one ({listed})", "character"
            )
        character = found[0]
    if character not in found:
        raise ParameterError(f"character {character!r}: not in the store (it has {', '.join(found)})", "character")
    return character, [n for n in store.sequence_names if who[n] == character]


@dataclass(frozen=True)
class _TemplateMesh:
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    uv_faces: np.ndarray | None = None
    texture: np.ndarray | None = None


def _template(rq: RegisterRequest, seqs: dict, frames: list[tuple[str, int]]):
    """The template frame's index among ``frames`` (where the tree starts) and the mesh."""
    if rq.template is not None:
        from surfanim.io.meshfile import read_mesh

        m = read_mesh(rq.template)
        mesh = _TemplateMesh(m.vertices, m.faces, m.uv, m.uv_faces, m.texture)
        root = 0
    else:
        name, frame = rq.template_frame or frames[0]
        if name not in seqs:
            raise ParameterError(
                f"template_frame {name}:{frame}: {name} is not a sequence of the character", "template_frame"
            )
        if not 0 <= frame < seqs[name].n_frames:
            raise ParameterError(
                f"template_frame {name}:{frame}: outside the sequence's {seqs[name].n_frames} frames", "template_frame"
            )
        s = seqs[name]
        mesh = _TemplateMesh(s.frame_vertices(frame), s.frame_faces(frame))
        root = frames.index((name, frame))
    return root, mesh


def _check_one_body(mesh: _TemplateMesh, seqs: dict) -> None:
    """Refuse a character whose sequences are clearly not the template's body: the median
    surface area of a sequence's frames (pose changes it little, unlike the height or the
    extent) more than ``BODY_AREA_RATIO`` from the template's."""
    own = _area(mesh.vertices, mesh.faces)
    for name, s in seqs.items():
        frames = np.unique(np.linspace(0, s.n_frames - 1, min(s.n_frames, 15)).astype(np.int64))
        area = float(np.median([_area(s.frame_vertices(f), s.frame_faces(f)) for f in frames]))
        ratio = area / max(own, 1e-12)
        if not 1 / BODY_AREA_RATIO <= ratio <= BODY_AREA_RATIO:
            raise InputError(
                f"{name}: its body's surface is {ratio:.2f}x the template's ({area:.2f} m2 for {own:.2f} m2): "
                "another performer? register each performer as its own character"
            )


def _area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """A mesh's surface area, m2."""
    t = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)]
    return 0.5 * float(np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())


def _frame_start(template):
    """How the root frame starts when the template is that frame: where it is."""
    from surfanim.registration import rigid_state

    return lambda verts, faces: rigid_state(template, np.eye(3), np.zeros(3))


def _file_start(template, turn: float):
    """How the root frame starts from a template file: turned about y by ``turn`` (the
    histograms' rotation from the template to the frame) and moved onto the frame's centre."""
    from surfanim.data.geometry import rotation_y
    from surfanim.registration import rigid_state

    rot = rotation_y(turn)

    def start(verts, faces):
        return rigid_state(template, rot, verts.mean(axis=0) - template.vertices.mean(axis=0) @ rot.T)

    return start


def _template_root(hist, idx: np.ndarray, mesh: _TemplateMesh) -> tuple[int, float]:
    """For a template file: the character's frame most like it in shape (its index among the
    character's frames, where the tree starts) and the rotation about y from the template to
    it, by the Surface Motion Graph's own histograms and similarity (the template histogrammed
    as the store's frames were)."""
    from surfanim.shape.histogram import frame_histogram
    from surfanim.shape.similarity import pair_angle, rotation_invariant_mean, similarity_block, spectra

    p = hist.attrs["resolved"]
    fine = int(p["phi"]) * int(p["sub"])
    own, _, heading = frame_histogram(
        mesh.vertices, mesh.faces, radius=float(p["radius"]), voxel=float(p["voxel"]),
        shells=int(p["shells"]), theta=int(p["theta"]), phi_fine=fine,
    )  # fmt: skip
    mean_volume = float(np.mean(hist["volumes"][...])) or 1.0
    both = np.concatenate([(own / mean_volume)[None].astype(np.float32), np.asarray(hist["hist"][...])[idx]])
    sub, mean = int(p["sub"]), rotation_invariant_mean(both)
    # One column (the template) against every frame: N products, not the (N + 1)^2 matrix.
    dist, shift = similarity_block(spectra(both[1:], sub, mean), spectra(both[:1], sub, mean))
    k = int(np.argmin(dist[:, 0]))
    headings = np.asarray(hist["headings"][...], np.float64)[idx]
    return k, float(pair_angle(shift[k, 0], fine, headings[k], heading))


def _similarity(store, names: list[str], bar):
    """The shape distance and the rotation about y between every two frames of ``names``
    (the Surface Motion Graph's cached histograms and similarity: ``graph`` reuses them),
    the histograms' group and the frames' indices in it."""
    from surfanim.graph.build import histograms_stage, similarity_stage
    from surfanim.shape.histogram import HistogramParams
    from surfanim.shape.similarity import pair_angle

    params = HistogramParams()
    hist = histograms_stage(store, params, bar)
    sim = similarity_stage(store, hist, sub=params.sub, scheduler=None, block=1024, bar=bar).group
    counts = {e.name: e.frames for e in store.entries}
    starts = np.cumsum([0] + [counts[n] for n in store.sequence_names])
    where = dict(zip(store.sequence_names, starts[:-1], strict=True))
    idx = np.concatenate([np.arange(where[n], where[n] + counts[n]) for n in names])
    dist = np.asarray(sim["dist"][...])[np.ix_(idx, idx)].astype(np.float64)
    h = np.asarray(sim["headings"][...], np.float64)[idx]
    shift = np.asarray(sim["shift"][...])[np.ix_(idx, idx)]
    return dist, pair_angle(shift, int(sim.attrs["fine_bins"]), h[:, None], h[None, :]), hist.group, idx


def _fit_all(template, seqs: dict, frames: list[tuple[str, int]], order, angle, start0, bar, work) -> int:
    """Fit every frame not yet in ``work`` along the tree ``order`` (frame, parent), each from its parent's fit turned
    and moved onto it; returns how many were fitted. A node pose (and a frame's centre) is
    kept in memory only while a child of its frame is still to be fitted (else read back);
    the next frame is read from disk while this one is fitted."""
    from concurrent.futures import ThreadPoolExecutor

    from surfanim.registration import fit_frame

    todo = [(k, i, p) for k, (i, p) in enumerate(order) if i not in work.done]
    waiting = np.zeros(len(frames), np.int64)  # children still to fit, per frame
    for _, _i, p in todo:
        if p >= 0:
            waiting[p] += 1
    states: dict[int, tuple] = {}  # frame -> (node pose, centre), while a child waits

    def read(i: int):
        name, f = frames[i]
        return seqs[name].frame_vertices(f), seqs[name].frame_faces(f)

    with bar(len(order), "register", unit="frame") as step, ThreadPoolExecutor(1) as reader:
        ahead = reader.submit(read, todo[0][1]) if todo else None
        for n, (k, i, p) in enumerate(todo):
            verts, faces = ahead.result()  # type: ignore[union-attr]
            ahead = reader.submit(read, todo[n + 1][1]) if n + 1 < len(todo) else None
            centre = verts.mean(axis=0)
            if p < 0:
                start = start0(verts, faces)
            else:
                parent, parent_centre = states[p] if p in states else (work.state(p), read(p)[0].mean(axis=0))
                start = _start(parent, parent_centre, centre, angle[i, p])
                waiting[p] -= 1
                if waiting[p] == 0:
                    states.pop(p, None)
            r = fit_frame(template, verts, faces, start)
            work.put(i, r)
            if waiting[i]:
                states[i] = (r.state, centre)
            step(k + 1)
    return len(todo)


def _start(parent, parent_centre: np.ndarray, centre: np.ndarray, turn: float):
    """Where a frame starts: its parent's fit turned by the histograms' rotation between the
    two frames about the parent's centre and moved onto its own. (Carrying the motion of the
    two frames before it on, constant velocity, was tried: on a still body the step is the
    fits' own noise, and a standing performer's residual crept from 0.5 to 2.4 mm over 30
    frames with it; 0.7 mm, flat, without.)"""
    from surfanim.data.geometry import rotation_y
    from surfanim.registration import NodeState

    rot = rotation_y(turn)
    return NodeState(rot @ parent.rotation, (parent.position - parent_centre) @ rot.T + centre)


def _registered(template, seqs: dict, frames, residual: np.ndarray) -> list[RegisteredSequence]:
    """Per sequence its residuals (``residual (frames, 2)``: mean, p95) and the frames over
    the bound."""
    height = template.height
    out = []
    for name, s in seqs.items():
        idx = [i for i, (n, _) in enumerate(frames) if n == name]
        mean, p95 = residual[idx, 0], residual[idx, 1]
        bad = np.flatnonzero((mean > FLAG_MEAN * height) | (p95 > FLAG_P95 * height))
        out.append(
            RegisteredSequence(name, s.n_frames, tuple(map(float, mean)), tuple(map(float, p95)), tuple(map(int, bad)))
        )
    return out


def _sequence(mesh: _TemplateMesh, source, vertices):
    """The registered frames (an array, or one on disk) as a 4D video sequence, in the
    template's look."""
    from surfanim.data.sequence import MeshSequence

    meta = {k: v for k, v in source.metadata.items() if k != "remeshed"}
    meta["registered"] = True
    return MeshSequence(
        source.name, vertices, mesh.faces, fps=source.fps, uv=mesh.uv, uv_faces=mesh.uv_faces, texture=mesh.texture,
        metadata=meta,
    )  # fmt: skip


#: Changes when what a work folder holds (or how its frames are fitted) changes: an older
#: run's folder is then started over, not resumed.
WORK_VERSION = 1


def _work_folder(output: Path) -> Path:
    """Where a run keeps its fitted frames until the output is written (hidden, beside it)."""
    return output.parent / f".{output.name}.registering"


def _job_key(store, names: list[str], mesh: _TemplateMesh, root: int) -> str:
    """What a work folder's frames were fitted from: the source sequences' content hashes,
    the template, the fit's parameters and the tree's root."""
    from surfanim.data.hashing import hash_arrays
    from surfanim.registration import FitParams
    from surfanim.registration.deform import RESIDUAL_SAMPLE

    sources = [store.hash_of(n) for n in names]
    return hash_arrays([WORK_VERSION, sources, repr(FitParams()), RESIDUAL_SAMPLE, root, mesh.vertices, mesh.faces])


class _Checkpoint:
    """The work folder of a run: per sequence a zarr array of its registered frames, every
    frame's node pose (float64: a resumed run starts its frames exactly where the stopped one
    would have), and ``done.log``, a line per frame (index, residual mean and p95) appended
    and synced after its arrays are written: a frame counts as registered when its line is
    whole. ``job.json`` holds the key of what the frames were fitted from."""

    def __init__(self, path: Path, frames: list[tuple[str, int]], group, done: dict[int, tuple[float, float]]):
        self.path, self.frames, self.done = path, frames, done
        names = list(dict.fromkeys(n for n, _ in frames))
        self.vertices = {n: group[f"v{k}"] for k, n in enumerate(names)}
        self._rotation, self._position = group["rotation"], group["position"]
        self._log = open(path / "done.log", "a", encoding="ascii")  # noqa: SIM115 - closed in close()

    @classmethod
    @contextlib.contextmanager
    def open(cls, path: Path, key: str, seqs: dict, frames: list[tuple[str, int]], n_vertices: int, n_nodes: int):
        """The work folder at ``path`` for the job ``key``: resumed when it holds that job,
        else made afresh (an older job's is removed). One run at a time: a second run for
        the same output is refused while the first holds the folder's lock."""
        from filelock import FileLock, Timeout

        path.parent.mkdir(parents=True, exist_ok=True)
        lock = FileLock(str(path.parent / f"{path.name}.lock"))
        try:
            lock.acquire(timeout=0)
        except Timeout:
            out = path.parent / path.name[1 : -len(".registering")]
            raise InputError(f"{out}: another register run is writing it (wait for it, or stop it)") from None
        work = None
        try:
            work = cls._resumed(path, key, frames) or cls._made(path, key, seqs, frames, n_vertices, n_nodes)
            yield work
        finally:
            if work is not None:
                work._log.close()
            lock.release()

    @classmethod
    def _resumed(cls, path: Path, key: str, frames) -> _Checkpoint | None:
        import zarr

        try:
            if json.loads((path / "job.json").read_text())["key"] != key:
                return None
            group = zarr.open_group(str(path / "frames.zarr"), mode="r+")
            lines = (path / "done.log").read_text(encoding="ascii").split("\n")[:-1]  # the last may be cut
        except (OSError, ValueError, KeyError, TypeError):
            return None
        done = {}
        for line in lines:
            fields = line.split()
            if len(fields) == 3 and fields[0].isdigit() and int(fields[0]) < len(frames):
                done[int(fields[0])] = (float(fields[1]), float(fields[2]))
        return cls(path, frames, group, done)

    @classmethod
    def _made(cls, path: Path, key: str, seqs: dict, frames, n_vertices: int, n_nodes: int) -> _Checkpoint:
        import shutil

        import zarr

        if path.exists():
            shutil.rmtree(path)
        path.mkdir()
        group = zarr.open_group(str(path / "frames.zarr"), mode="w")
        for k, name in enumerate(dict.fromkeys(n for n, _ in frames)):
            shape = (seqs[name].n_frames, n_vertices, 3)
            group.create_array(f"v{k}", shape=shape, dtype="float32", chunks=(1, n_vertices, 3), compressors=None)
        n = len(frames)
        group.create_array("rotation", shape=(n, n_nodes, 3, 3), dtype="float64", chunks=(1, n_nodes, 3, 3))
        group.create_array("position", shape=(n, n_nodes, 3), dtype="float64", chunks=(1, n_nodes, 3))
        (path / "done.log").touch()
        (path / "job.json.tmp").write_text(json.dumps({"key": key}))
        (path / "job.json.tmp").rename(path / "job.json")  # last: a folder without it is made again
        return cls(path, frames, group, {})

    def put(self, i: int, fit) -> None:
        """Keep frame ``i``'s fit, then mark it done."""
        name, f = self.frames[i]
        self.vertices[name][f] = fit.vertices.astype(np.float32)
        self._rotation[i] = fit.state.rotation
        self._position[i] = fit.state.position
        self._log.write(f"{i} {fit.residual_mean!r} {fit.residual_p95!r}\n")
        self._log.flush()
        os.fsync(self._log.fileno())
        self.done[i] = (fit.residual_mean, fit.residual_p95)

    def state(self, i: int):
        """Frame ``i``'s node pose, read back."""
        from surfanim.registration import NodeState

        return NodeState(np.asarray(self._rotation[i]), np.asarray(self._position[i]))

    def residuals(self, n: int) -> np.ndarray:
        """``(n, 2)``: every frame's residual mean and 95th percentile (all done)."""
        out = np.zeros((n, 2))
        for i, r in self.done.items():
            out[i] = r
        return out

    def remove(self) -> None:
        """The work folder and its lock file, once the output is written."""
        import shutil

        shutil.rmtree(self.path, ignore_errors=True)
        Path(self.path.parent / f"{self.path.name}.lock").unlink(missing_ok=True)
