"""Concatenative synthesis (chapter Sec. 16.2.3): play the plan's segments one after another,
each placed rigidly so that position and heading continue, and blend the 2L + 1 frames around
every transition non-linearly.

Placement. Segment 0 stays where it was captured. At a transition (i, m) -> (j, n) the next
sequence is turned about the vertical axis and moved on the ground so that its frame n lies
on frame m as already placed: by a least-squares fit over all vertices when the two share one
connectivity (4D video: exact correspondence), else by the histogram's rotation angle about the
surface centroid. Transforms chain, so the global trajectory accumulates across segments. The
end-to-start loop of a one-cycle clip whose last frame is one step before its first (n = -1)
moves on by the cycle's own motion (:func:`~surfanim.parametric.motion.cycle_motion`: the
trunk's turn, smoothest across the seam), so looping an in-place clip stays on its heading.
With one connectivity a landing is the roots': the fit is on the trunk
(:func:`~surfanim.parametric.motion.trunk_weights` of the path's sequences), its weighted
centroid carried onto the other's, and each frame's gait twist
(:func:`~surfanim.parametric.motion.gait_twist`) is taken out of the angle, so a transition
between two phases of a cycle does not turn by the torso's twist between them.

Blending. Output frame m + k (k = -L .. L) shows b(M_i(m + k), M_j(n + k); alpha(k)) with
alpha(k) = (k + L) / (2L), both inputs placed as above, using the non-linear blend of the
blending engine. L is the transition's: the path search takes a transition only where its
segments hold its window (``surfanim.graph.problem``, the window rule), so it is shortened, or
cut to L = 0, only on a path found without that rule (keys that force it); the report and the
synthesis's warnings say where. Without one connectivity (3D video) there is no correspondence
to blend: the sequence cuts at m.

Windows that run off a clip. A window near the end of S_i (m + k beyond its last frame) or the
start of S_j (n + k before frame 0) lacks frames on one side; the other side's frame stands in,
carried by the residual r = M_i(m) - M_j(n) at the centre (both placed): M_i(m + k) :=
M_j(n + k) + r and M_j(n + k) := M_i(m + k) - r. The blend then fades r out linearly across the
window instead of shortening it. This is how an end-to-start loop of a one-cycle clip
(:func:`~surfanim.graph.transitions.wrap_loop`) wraps around: its window spans the seam, and a
seam that does not quite close is spread over the window. For the loop that enters at n = -1
(the last frame is one step before the first) the target is placed by its frame 0 on the
source's frame m extrapolated one step, and r is extrapolated the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from surfanim.blend.align import align_rigid_y, apply_rigid_y
from surfanim.data.geometry import rotation_y, surface_centroids
from surfanim.graph.records import Transition

__all__ = ["TransitionBlend", "blend_windows", "concatenate", "is_blendable"]


@dataclass(frozen=True, slots=True)
class TransitionBlend:
    """How one transition of a plan was played in the synthesized motion.

    Attributes
    ----------
    transition : Transition
        The graph's transition.
    L_blend : int
        Half-length of the window actually blended, in frames (at most the transition's ``L``;
        0 for a cut).
    output_frame : int
        Output frame showing the transition's frame m (the window's centre).
    method : {"nonlinear blend", "cut"}
    pose_gap_mm : float or None
        RMS distance between the two placed poses at the window's centre, in millimetres;
        None for a cut.
    """

    transition: Transition
    L_blend: int
    output_frame: int
    method: Literal["nonlinear blend", "cut"]
    pose_gap_mm: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: ``{"from", "m", "to", "n", "L", "L_blend", "cost", "output_frame",
        "method"}`` and ``"pose_gap_mm"`` for a blend."""
        e = self.transition
        out = {
            "from": e.source,
            "m": e.m,
            "to": e.target,
            "n": e.n,
            "L": e.L,
            "L_blend": self.L_blend,
            "cost": e.cost,
            "output_frame": self.output_frame,
            "method": self.method,
        }
        if self.pose_gap_mm is not None:
            out["pose_gap_mm"] = self.pose_gap_mm
        return out


def _placements(plan, seqs, blendable: bool):
    """Per segment ``(angle, translation)`` about y taking its sequence into the output frame.

    Frame n of the target lands on frame m of the source as placed; for n = -1 (an
    end-to-start loop entering at frame 0) frame 0 lands on frame m extrapolated one step.
    With one connectivity the landing is the roots': the trunks are fitted and the gait's
    twist of each frame is taken out (module docstring).
    """
    out = [(0.0, np.zeros(3))]
    if blendable:
        from surfanim.parametric.motion import gait_twist, trunk_weights

        names = list(dict.fromkeys(s.sequence for s in plan.segments))
        w = trunk_weights([_few_frames(seqs[n]) for n in names])
        # The trunk's and a subsample's vertices only, a slab at a time: the frames may live on disk.
        keep = np.union1d(np.flatnonzero(w), np.arange(0, len(w), max(1, len(w) // 500)))
        twist = {n: gait_twist(_columns(seqs[n], keep), float(seqs[n].fps), w[keep]) for n in names}
    for e in plan.transitions:
        a, b = seqs[e.source], seqs[e.target]
        angle, trans = out[-1]
        ahead = 1 if e.n < 0 else 0  # frames past m the landing frame stands for
        lands = e.n + ahead
        if blendable and e.n < 0 and e.source == e.target and e.m == a.n_frames - 1:
            # The end-to-start loop of a one-cycle clip whose last frame is one step before its
            # first: moved on by the cycle's own motion (its trunk's turn), not by a fit onto a
            # step extrapolated on the whole body, which turns with the swinging limbs.
            from surfanim.parametric.motion import cycle_motion

            c_angle, c_trans = cycle_motion(np.asarray(a.vertices), a.n_frames)
            out.append((angle + c_angle, rotation_y(angle) @ c_trans + trans))
        elif blendable:
            target = apply_rigid_y(_ahead(a.vertices, e.m, ahead), angle, trans)
            # Fitted on the trunk, the angle is the trunks' difference; the roots' differs by
            # the twist each frame's gait has at that moment (a run's torso, several degrees),
            # which a loop inside a cycle would otherwise add up.
            turn = align_rigid_y(b.frame_vertices(lands), target, w)[0]
            turn -= twist[e.source][min(e.m + ahead, a.n_frames - 1)] - twist[e.target][lands]
            out.append(_land(b.frame_vertices(lands), target, turn, w))
        else:
            src, src_faces = b.frame(lands)
            c_src = surface_centroids(src[None], src_faces)[0]

            here = _centroid(a, e.m)
            landing = 2 * here - _centroid(a, e.m - 1) if ahead else here  # one step on for n = -1
            c_dst = apply_rigid_y(landing[None], angle, trans)[0]
            new_angle = angle + float(e.angle)
            t = c_dst - rotation_y(new_angle) @ c_src
            t[1] = 0.0
            out.append((new_angle, t))
    return out


def _few_frames(seq, most: int = 64) -> np.ndarray:
    """At most ``most`` of ``seq``'s frames, evenly spaced (enough to tell its trunk)."""
    idx = np.unique(np.linspace(0, seq.n_frames - 1, min(most, seq.n_frames)).round().astype(int))
    return np.asarray(seq.vertices[idx], np.float64)


def _columns(seq, keep: np.ndarray) -> np.ndarray:
    """Every frame of ``seq`` at the vertices ``keep``, ``(F, len(keep), 3) float64``."""
    return np.concatenate(
        [np.asarray(seq.vertices[a : a + SLAB], np.float64)[:, keep] for a in range(0, seq.n_frames, SLAB)]
    )


def _land(source, target, angle: float, weights) -> tuple[float, np.ndarray]:
    """``(angle, translation)`` turning ``source`` by ``angle`` and moving its weighted centroid
    onto ``target``'s on the ground."""
    w = np.asarray(weights, np.float64) / np.sum(weights)
    t = (w[:, None] * np.asarray(target, np.float64)).sum(0) - rotation_y(angle) @ (
        w[:, None] * np.asarray(source, np.float64)
    ).sum(0)
    t[1] = 0.0
    return angle, t


def _centroid(seq, f: int) -> np.ndarray:
    """The surface centroid of frame ``f`` of ``seq``."""
    return surface_centroids(seq.frame_vertices(f)[None], seq.frame_faces(f))[0]


def _ahead(vertices, m: int, k: int) -> np.ndarray:
    """Frame ``m`` of ``vertices`` extrapolated ``k`` steps along its last step (k = 0: the frame)."""
    here = np.asarray(vertices[m], np.float64)
    if k == 0 or m == 0:
        return here
    return here + k * (here - np.asarray(vertices[m - 1], np.float64))


def _windows(e, L: int, a, b, pa, pb) -> tuple[np.ndarray, np.ndarray]:
    """Frames m - L .. m + L of ``a`` and n - L .. n + L of ``b``, placed by ``pa`` and ``pb``;
    frames beyond either clip are the other side's carried by the centre residual (module
    docstring)."""
    k = np.arange(-L, L + 1)
    fa, fb = e.m + k, e.n + k
    have_a = (fa >= 0) & (fa < a.n_frames)
    have_b = (fb >= 0) & (fb < b.n_frames)
    win_a = np.empty((len(k),) + a.vertices.shape[1:], np.float64)
    win_b = np.empty_like(win_a)
    for win, have, f, seq, p in ((win_a, have_a, fa, a, pa), (win_b, have_b, fb, b, pb)):
        lo, hi = f[have][[0, -1]]  # a contiguous run: read as one slice (the frames may live on disk)
        win[have] = apply_rigid_y(seq.vertices[lo : hi + 1], *p)
    if have_a.all() and have_b.all():
        return win_a, win_b
    if e.n >= 0:
        r = win_a[L] - win_b[L]
    else:  # b's centre is one step before its frame 0: extrapolate it from b, and a's next frame from a
        a_m = win_a[L]
        a_prev = apply_rigid_y(a.vertices[max(e.m - 1, 0)], *pa)
        b0, b1 = (apply_rigid_y(b.vertices[f], *pb) for f in (0, min(1, b.n_frames - 1)))
        r = 0.5 * ((a_m - (2 * b0 - b1)) + ((2 * a_m - a_prev) - b0))
    # Where a lacks a frame b has it and vice versa: m < F_a and n >= -1 leave no gap.
    win_a[~have_a] = win_b[~have_a] + r
    win_b[~have_b] = win_a[~have_b] - r
    return win_a, win_b


def blend_windows(plan, seqs) -> list[int]:
    """The half-length each transition is blended over (see the module docstring).

    Parameters
    ----------
    plan : Plan
        Its ``segments`` (Segment) and ``transitions`` (Transition) are read.
    seqs : dict
        Name -> sequence (anything with ``n_frames``) for every sequence on the path.

    Returns
    -------
    list of int
        Per transition, the blended half-length in frames (0: none).
    """
    lengths = [s.n_frames for s in plan.segments]
    # Frames at the start of the current segment the incoming window takes, its unblended last
    # one included; the start key-frame counts as one (it stays unblended).
    used_in = 1
    out = []
    for k, e in enumerate(plan.transitions):
        nxt = plan.transitions[k + 1] if k + 1 < len(plan.transitions) else None
        # The next segment: all of it for the last window; else what the next window leaves
        # (at most half, so two long windows share a short segment).
        after = lengths[k + 1] - (0 if nxt is None else min(int(nxt.L), lengths[k + 1] // 2))
        # Frames beyond either clip are stood in for (module docstring): only the segments limit
        # L. Windows share at most their unblended end frame (``surfanim.graph.problem``: a
        # path found with the window rule gets every L in full).
        L = max(min(int(e.L), lengths[k] - used_in, after), 0)
        out.append(L)
        used_in = max(L, 1)
    return out


def is_blendable(plan, seqs: dict) -> bool:
    """Whether every sequence on ``plan``'s path is 4D video of one connectivity, so its
    transitions are blended (and its frames make one ``(F, V, 3)`` array).

    Parameters
    ----------
    plan : Plan
        Its ``segments`` are read.
    seqs : dict
        Name -> MeshSequence for every sequence on the path.

    Returns
    -------
    bool
    """
    first = seqs[plan.segments[0].sequence]
    on_path = [seqs[s.sequence] for s in plan.segments]
    return all(s.consistent_topology for s in on_path) and all(
        s.vertices.shape[1] == first.vertices.shape[1] and np.array_equal(s.faces, first.faces) for s in on_path
    )


#: Frames placed per step when a segment is copied into the output.
SLAB = 64


def concatenate(plan, seqs: dict, *, name: str = "synthesis", blender=None, progress=None, out=None):
    """The synthesized :class:`MeshSequence` of ``plan`` and how each transition was played.

    Parameters
    ----------
    plan : Plan
        Its ``segments`` (Segment) and ``transitions`` (Transition) are read.
    seqs : dict
        Name -> MeshSequence for every sequence on the path.
    name : str
        The new sequence's name.
    blender : NonlinearBlender, optional
        For the shared connectivity (built from the first segment's first frame when omitted).
    progress : callable, optional
        ``progress(done, total)`` per blended frame.
    out : array-like, optional
        Where the frames of a blendable (one-connectivity) path go: a writable
        ``(sum(segment.n_frames), V, 3) float32`` array, e.g. a zarr array on disk. They are
        written a slab at a time, so memory does not grow with the length of the path; the
        returned sequence holds ``out`` as its vertices. Default: a new array in memory.

    Returns
    -------
    seq : MeshSequence
        ``sum(segment.n_frames)`` frames; its metadata's ``"synthesis"`` holds the segments and
        the ``TransitionBlend.to_dict`` of each transition.
    details : list of TransitionBlend
        One per transition of the plan, in order.
    """
    first = seqs[plan.segments[0].sequence]
    blendable = is_blendable(plan, seqs)
    placements = _placements(plan, seqs, blendable)
    offsets = np.concatenate([[0], np.cumsum([s.n_frames for s in plan.segments])])
    # Blendable: one (F, V, 3) array; otherwise per-frame lists for MeshSequence.from_frames.
    shape = (int(offsets[-1]),) + first.vertices.shape[1:]
    if blendable and out is not None:
        if tuple(out.shape) != shape:
            raise ValueError(f"out has shape {tuple(out.shape)}, the path needs {shape}")
        frames = out
    else:
        frames = np.empty(shape if blendable else (0,), np.float32)
    lists = _place_segments(plan, seqs, placements, offsets, frames if blendable else None)
    details = []
    windows = blend_windows(plan, seqs) if blendable else [0] * len(plan.transitions)
    # The window's end frames (alpha 0 and 1) are the placed sources, already in place.
    n_blend = sum(2 * L - 1 for L in windows if L > 0)
    done = 0
    if blendable and n_blend:
        if blender is None:
            from surfanim.blend.nonlinear import NonlinearBlender

            blender = NonlinearBlender(first.vertices[plan.segments[0].start], first.faces)
    for k, (e, L) in enumerate(zip(plan.transitions, windows, strict=False)):
        centre = int(offsets[k] + e.m - plan.segments[k].start)  # output index of frame m
        gap = None
        if blendable and L > 0:
            win_a, win_b = _windows(e, L, seqs[e.source], seqs[e.target], placements[k], placements[k + 1])
            gap = float(1000 * np.sqrt(((win_a[L] - win_b[L]) ** 2).sum(-1).mean()))
            for kk, blended in _blended_window(blender, win_a, win_b, L):
                frames[centre + kk] = blended
                done += 1
                if progress is not None:
                    progress(done, n_blend)
        details.append(TransitionBlend(e, int(L), centre, "nonlinear blend" if blendable and L > 0 else "cut", gap))
    meta = {
        "synthesis": {"segments": [s.to_dict() for s in plan.segments], "transitions": [d.to_dict() for d in details]}
    }
    return _synthesized(name, first, meta, frames if blendable else None, lists), details


def _place_segments(plan, seqs: dict, placements: list, offsets: np.ndarray, frames: np.ndarray | None):
    """Every segment's frames placed on the path: written into ``frames`` (a blendable path),
    else returned as per-frame lists of vertices, faces and colours."""
    frame_list: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    colors: list[np.ndarray | None] = []
    for k, seg in enumerate(plan.segments):
        src = seqs[seg.sequence]
        angle, trans = placements[k]
        if frames is not None:
            for a in range(seg.start, seg.end + 1, SLAB):  # a slab at a time: bounded temporaries
                b = min(a + SLAB, seg.end + 1)
                at = int(offsets[k] + a - seg.start)
                frames[at : at + b - a] = apply_rigid_y(src.vertices[a:b], angle, trans)
        else:
            for f in range(seg.start, seg.end + 1):
                frame_list.append(apply_rigid_y(src.frame_vertices(f), angle, trans))
                faces.append(src.frame_faces(f))
                colors.append(src.frame_colors(f))
    return frame_list, faces, colors


def _blended_window(blender, win_a: np.ndarray, win_b: np.ndarray, L: int):
    """The inner frames of a transition's blend window, ``(kk, (V, 3) vertices)`` for kk in
    -L + 1 .. L - 1, the weight of the incoming motion rising linearly."""
    for kk in range(-L + 1, L):
        alpha = (kk + L) / (2 * L)
        pair = np.stack([win_a[kk + L], win_b[kk + L]])
        # Every pair is new: decomposed here, not through blend()'s cache, which
        # would only fill with meshes never blended again.
        quats, stretch = blender.decompose(pair)
        w = np.array([1 - alpha, alpha])
        yield (
            kk,
            blender.blend_decomposed(
                quats, stretch, w, (w[:, None, None] * pair).sum(0), volumes=blender.volumes(pair)
            ),
        )


def _synthesized(name: str, first, meta: dict, frames: np.ndarray | None, lists: tuple):
    """The path's MeshSequence: 4D video of ``frames`` (F, V, 3) on the first sequence's
    connectivity and appearance, or (``frames`` None) 3D video of the per-frame ``lists``
    of vertices, faces and colours."""
    from surfanim.data.sequence import MeshSequence

    fps = first.fps
    if frames is None:
        frame_list, faces, colors = lists
        present = [c for c in colors if c is not None]
        cols = present if len(present) == len(colors) else None
        return MeshSequence.from_frames(name, frame_list, faces, fps=fps, colors=cols, metadata=meta)
    return MeshSequence(
        name,
        frames,
        first.faces,
        fps=fps,
        uv=first.uv,
        uv_faces=first.uv_faces,
        texture=first.texture,
        colors=first.colors,
        metadata=meta,
    )
