"""``surfanim register``: 3D video (a mesh per frame) of one character onto one template, as
4D video in a new store.

Frames are registered along a minimum spanning tree of the Surface Motion Graph's own shape
similarity over every frame of the character (:func:`~surfanim.registration.order.registration_order`):
each frame starts from its most similar frame already registered, turned by the histograms'
rotation between the two and moved onto the frame's centroid, so drift grows with the tree's
depth, not with a sequence's length, and every sequence shares the template (correspondence
across sequences comes with it). Each frame's fit residual (the two-way surface distance) goes
into the output's manifest; frames over the bound are listed and warned about.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from surfanim.errors import InputError, ParameterError
from surfanim.files import check_output

__all__ = ["RegisterRequest", "RegisterResult", "RegisteredSequence", "run_register"]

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
        Time the fits took.
    """

    request: RegisterRequest
    character: str
    template_vertices: int
    sequences: tuple[RegisteredSequence, ...]
    seconds: float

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
            "frames_per_s": self.frames / self.seconds if self.seconds > 0 else None,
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
    from surfanim.registration import make_template

    if bar is None:
        from surfanim.progress import bar
    warn = log if warn is None else warn
    rq = request
    if rq.output.resolve() == Path(store.path).resolve():
        raise InputError(f"{rq.output}: the output is the source store; register writes a new one")
    check_output(rq.output, rq.replace, remedy="use --replace to overwrite it")
    character, names = _character_sequences(store, rq.character)
    seqs = {n: store.load_sequence(n) for n in names}
    frames = [(n, f) for n in names for f in range(seqs[n].n_frames)]
    root, mesh = _template(rq, seqs, frames)
    template = make_template(mesh.vertices, mesh.faces)
    dist, angle = _similarity(store, names, bar)
    t = time.perf_counter()
    start0 = _root_start(template, from_file=rq.template is not None)
    fitted = _fit_all(template, seqs, frames, dist, angle, root, start0, bar)
    seconds = time.perf_counter() - t
    results = _registered(template, seqs, frames, fitted)
    for r in results:
        if r.flagged:
            shown = ", ".join(str(f) for f in r.flagged[:8]) + (" ..." if len(r.flagged) > 8 else "")
            warn(
                f"warning: {r.name}: {len(r.flagged)} of {r.frames} frames fit worse than the bound "
                f"(residual mean > {FLAG_MEAN:.1%} or p95 > {FLAG_P95:.1%} of the template's height): {shown}"
            )
    result = RegisterResult(rq, character, len(template.vertices), tuple(results), seconds)
    with staged_folder(rq.output) as staging:
        out = Store.create(staging)
        out.write_sequences([_sequence(mesh, seqs[r.name], fitted.vertices[r.name]) for r in results])
        out.update_metadata({"registration": result.manifest_entry()})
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


def _root_start(template, *, from_file: bool):
    """How the first frame starts: where the template is (a frame of the character's), or a
    template file turned by the difference of the two canonical headings and moved onto the
    frame's centre."""
    from surfanim.data.geometry import rotation_y
    from surfanim.registration import rigid_state
    from surfanim.shape.histogram import frame_heading

    def start(verts, faces):
        if not from_file:
            return rigid_state(template, np.eye(3), np.zeros(3))
        turn = rotation_y(frame_heading(verts, faces) - frame_heading(template.vertices, template.faces))
        return rigid_state(template, turn, verts.mean(axis=0) - template.vertices.mean(axis=0) @ turn.T)

    return start


def _similarity(store, names: list[str], bar) -> tuple[np.ndarray, np.ndarray]:
    """The shape distance and the rotation about y between every two frames of ``names``
    (the Surface Motion Graph's cached histograms and similarity: ``graph`` reuses them)."""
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
    return dist, pair_angle(shift, int(sim.attrs["fine_bins"]), h[:, None], h[None, :])


@dataclass
class _Fitted:
    """Per sequence the registered frames, and per frame (global index) its residuals."""

    vertices: dict[str, np.ndarray]
    residual: np.ndarray  # (frames, 2): mean, p95


def _fit_all(template, seqs: dict, frames: list[tuple[str, int]], dist, angle, root: int, start0, bar) -> _Fitted:
    """Fit every frame along the tree, each from its parent's fit turned and moved onto it."""
    from surfanim.registration import fit_frame, registration_order

    order = registration_order(dist, root)
    if len(order) < len(frames):
        raise InputError("some frames are not comparable with the template's (their shape distance is not finite)")
    out = {n: np.empty((s.n_frames, len(template.vertices), 3), np.float32) for n, s in seqs.items()}
    residual = np.zeros((len(frames), 2))
    states: dict[int, object] = {}
    centre = {}
    with bar(len(order), "register", unit="frame") as step:
        for k, (i, p) in enumerate(order):
            name, f = frames[i]
            verts, faces = seqs[name].frame_vertices(f), seqs[name].frame_faces(f)
            centre[i] = verts.mean(axis=0)
            start = start0(verts, faces) if p < 0 else _start(states, frames, i, p, angle, centre)
            r = fit_frame(template, verts, faces, start)
            states[i], out[name][f], residual[i] = r.state, r.vertices, (r.residual_mean, r.residual_p95)
            step(k + 1)
    return _Fitted(out, residual)


def _start(states, frames, i: int, p: int, angle, centre):
    """Where frame ``i`` starts: its parent's fit turned by the histograms' rotation between
    the two frames about the parent's centre and moved onto its own. (Carrying the motion of
    the two frames before it on, constant velocity, was tried: on a still body the step is the
    fits' own noise, and a standing performer's residual crept from 0.5 to 2.4 mm over 30
    frames with it; 0.7 mm, flat, without.)"""
    from surfanim.data.geometry import rotation_y
    from surfanim.registration import NodeState

    s = states[p]
    rot = rotation_y(angle[i, p])
    return NodeState(rot @ s.rotation, (s.position - centre[p]) @ rot.T + centre[i])


def _registered(template, seqs: dict, frames, fitted: _Fitted) -> list[RegisteredSequence]:
    """Per sequence its residuals and the frames over the bound."""
    height = template.height
    out = []
    for name, s in seqs.items():
        idx = [i for i, (n, _) in enumerate(frames) if n == name]
        mean, p95 = fitted.residual[idx, 0], fitted.residual[idx, 1]
        bad = np.flatnonzero((mean > FLAG_MEAN * height) | (p95 > FLAG_P95 * height))
        out.append(
            RegisteredSequence(name, s.n_frames, tuple(map(float, mean)), tuple(map(float, p95)), tuple(map(int, bad)))
        )
    return out


def _sequence(mesh: _TemplateMesh, source, vertices: np.ndarray):
    """The registered frames as a 4D video sequence, in the template's look."""
    from surfanim.data.sequence import MeshSequence

    meta = {k: v for k, v in source.metadata.items() if k != "remeshed"}
    meta["registered"] = True
    return MeshSequence(
        source.name, vertices, mesh.faces, fps=source.fps, uv=mesh.uv, uv_faces=mesh.uv_faces, texture=mesh.texture,
        metadata=meta,
    )  # fmt: skip
