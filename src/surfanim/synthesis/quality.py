"""Quality figures of a synthesized motion: the numbers users compare tools by.

- Transition smoothness: the velocity jump, the RMS over vertices of the change of vertex
  velocity between consecutive frames (m/s per frame), at its largest inside each blend window
  and, for comparison, its 95th percentile over the frames outside every window (the motion's
  own). A pop at a transition shows as a window figure far above the baseline: each transition
  whose jump exceeds ``JUMP_FLAG_FACTOR`` times the baseline is ``flagged``, and
  :func:`hard_change_warnings` gives one line for it and for every cut.
- The shape distance across the blend: the transition's distortion D (histogram units) and the
  RMS distance between the two placed poses at the window centre (millimetres, from synthesis).
- Foot sliding: the horizontal speed of vertices touching the ground (within ``contact`` of
  the lowest point of the whole motion in two consecutive frames); mean and 95th percentile,
  overall and inside the blend windows.
- Constraint errors: achieved minus target distance and frames per interval, and the distance
  measured on the synthesized surface itself against the plan's frame accounting.
"""

from __future__ import annotations

import numpy as np

from surfanim.data.geometry import ground_path_length, root_steps
from surfanim.tolerances import JUMP_FLAG_FACTOR


def _velocity_changes(vertices: np.ndarray, fps: float) -> np.ndarray:
    """(F,) RMS over vertices of |v(f) - v(f - 1)| in m/s, 0 at the ends."""
    n = vertices.shape[0]
    out = np.zeros(n)
    for start in range(1, n - 1, 64):  # blocks bound the temporaries (and read frames held on disk)
        stop = min(start + 64, n - 1)
        p = vertices[start - 1 : stop + 1].astype(np.float64)
        acc = p[2:] - 2 * p[1:-1] + p[:-2]
        out[start:stop] = np.sqrt((acc**2).sum(-1).mean(-1)) * fps
    return out


def foot_sliding(vertices: np.ndarray, fps: float, *, contact: float = 0.02, frames: np.ndarray | None = None) -> dict:
    """Horizontal speed of the vertices touching the ground.

    A vertex touches the ground in frames f and f + 1 when it is within ``contact`` of the
    lowest point of the whole motion in both.

    Parameters
    ----------
    vertices : (F, V, 3) float
        The motion, metres, y up (one connectivity).
    fps : float
        Frames per second.
    contact : float
        Contact height above the lowest point, metres.
    frames : (M,) int, optional
        Restricts the frame pairs (f, f + 1) considered to those with f in it (others are
        ignored when out of range); default all.

    Returns
    -------
    dict
        ``mean`` and ``p95`` (95th percentile) in m/s, None when no vertex touches, and
        ``samples``, the number of (vertex, frame pair) speeds.
    """
    n = vertices.shape[0]
    # Slabs of frames throughout: the frames may be held on disk (a zarr array).
    floor = min(float(np.asarray(vertices[i : i + 64])[..., 1].min()) for i in range(0, n, 64))
    speeds = []
    pairs = np.arange(n - 1) if frames is None else np.asarray(frames)
    pairs = pairs[(pairs >= 0) & (pairs < n - 1)]
    for start in range(0, len(pairs), 64):
        f = pairs[start : start + 64]
        lo, hi = int(f.min()), int(f.max()) + 2
        if hi - lo <= 2 * len(f) + 2:  # nearly consecutive: one slab
            slab = np.asarray(vertices[lo:hi])
            a, b = slab[f - lo], slab[f + 1 - lo]
        else:
            a = np.stack([np.asarray(vertices[int(i)]) for i in f])
            b = np.stack([np.asarray(vertices[int(i) + 1]) for i in f])
        touching = (a[..., 1] < floor + contact) & (b[..., 1] < floor + contact)
        step = np.linalg.norm((b[..., [0, 2]] - a[..., [0, 2]]).astype(np.float64), axis=-1) * fps
        speeds.append(step[touching])
    s = np.concatenate(speeds) if speeds else np.zeros(0)
    if s.size == 0:
        return {"mean": None, "p95": None, "samples": 0}
    return {"mean": float(s.mean()), "p95": float(np.percentile(s, 95)), "samples": int(s.size)}


def output_root_steps(centroids: np.ndarray, fps: float, segments, still=frozenset()) -> np.ndarray:
    """The output's root steps, by the plan's rule: per played segment, the root trajectory
    (:func:`~surfanim.data.geometry.root_steps`) of the synthesized surface over that segment
    and the step into it (the window kept inside the segment, as the plan keeps it inside each
    source clip), and 0 over a segment of an in-place clip (``surfanim.synthesis.plan.
    ground_steps``: 0 in the plan too). A root taken over the whole output instead averages
    across segments: RobotExpressive's Death (falling, 1.19 m) cut between in-place Running
    measured 2.06 m of the plan's 3.68 m that way.

    Parameters
    ----------
    centroids : (F, 3) float
        The output's surface centroids, metres, F = the segments' frames in all.
    fps : float
    segments : list of Segment
        The plan's, in play order.
    still : set of str
        The sequences whose root is held (in place).

    Returns
    -------
    (F,) float64
        Metres from output frame f to f + 1; the step into a segment counts as that segment's
        (as the plan counts a transition's step n -> n + 1 of its target).
    """
    n = len(centroids)
    steps = np.zeros(n)
    ends = np.cumsum([s.n_frames for s in segments])
    assert not len(ends) or ends[-1] == n, (ends, n)
    a = 0
    for seg, b in zip(segments, ends, strict=True):  # one vectorised root per segment
        lo = max(a - 1, 0)  # the step into the segment is its own
        if seg.sequence not in still and b - lo > 1:
            steps[lo : b - 1] = root_steps(centroids[lo:b], fps)[:-1]
        a = b
    return steps


def quality_report(seq, details: list, plan, centroids: np.ndarray, *, still=frozenset()) -> tuple[dict, np.ndarray]:
    """Figures for a synthesized ``seq`` (see the module docstring) and the per-frame velocity
    change they summarise (for the picture).

    Parameters
    ----------
    seq : MeshSequence
        The synthesized motion, F frames.
    details : list of TransitionBlend
        As :func:`surfanim.synthesis.concat.concatenate` returns them.
    plan : Plan
        Its ``intervals`` and ``distance`` (metres) are read.
    centroids : (F, 3) float
        The output's surface centroids, metres.
    still : set of str
        The in-place sequences, whose root the plan holds still (``output_root_steps``).

    Returns
    -------
    report : dict
        The JSON figures (each transition as ``TransitionBlend.to_dict`` plus ``velocity_jump``,
        the output frame ``jump_frame`` where it peaks and ``flagged``).
    velocity_changes : (F,) float
        m/s per frame.
    """
    fps = float(seq.fps)
    n = seq.n_frames
    in_window = np.zeros(n, bool)
    for d in details:
        L = max(d.L_blend, 1)
        in_window[max(0, d.output_frame - L - 1) : d.output_frame + L + 2] = True
    if seq.consistent_topology:
        dv = _velocity_changes(seq.vertices, fps)
        what = "vertices"
    else:  # no correspondence between frames: the surface centroid is what can be tracked
        dv = _velocity_changes(centroids[:, None, :], fps)
        what = "centroid"
    outside = dv[1:-1][~in_window[1:-1]]
    baseline = float(np.percentile(outside, 95)) if outside.size else None
    # Where no frame lies outside a window, the whole motion's 95th percentile stands in.
    reference = baseline if baseline is not None else (float(np.percentile(dv[1:-1], 95)) if n > 2 else None)
    transitions = _transition_jumps(details, dv, n, reference)
    report = {
        "velocity_jump": {
            "measured_on": what,
            "units": "m/s per frame",
            "baseline_p95": baseline,
            "flag_factor": JUMP_FLAG_FACTOR,
            "transitions": transitions,
        },
        "constraints": _constraint_errors(plan),
        # The raw centroid path counts every sway; the root (averaged over about a cycle, held
        # on in-place clips) is what the plan sums, and the net displacement what an in-place
        # path gives away.
        "distance_on_surface": ground_path_length(centroids),
        "distance_root": float(output_root_steps(centroids, fps, plan.segments, still).sum()),
        "net_displacement": float(np.linalg.norm(centroids[-1, [0, 2]] - centroids[0, [0, 2]])) if n else 0.0,
        "distance_planned": plan.distance,
    }
    if seq.consistent_topology:
        report["foot_sliding"] = {
            "units": "m/s",
            "contact_height": 0.02,
            "all": foot_sliding(seq.vertices, fps),
            "transitions": foot_sliding(seq.vertices, fps, frames=np.flatnonzero(in_window)),
        }
    return report, dv


def _transition_jumps(details: list, dv: np.ndarray, n: int, reference: float | None) -> list[dict]:
    """Per transition its figures and the velocity change around its window (``dv`` (F,) per
    frame of the ``n``): the peak, where it is, and whether it is a hard change beside
    ``reference``."""
    transitions = []
    for d in details:
        L = max(d.L_blend, 1)
        lo, hi = max(1, d.output_frame - L - 1), min(n - 1, d.output_frame + L + 2)
        row = d.to_dict()
        entry = {k: row[k] for k in ("from", "m", "to", "n", "L", "L_blend", "method", "output_frame", "cost")}
        entry["velocity_jump"] = float(dv[lo:hi].max()) if hi > lo else 0.0
        # The frame of the largest jump, and whether it is a hard change (``JUMP_FLAG_FACTOR``).
        entry["jump_frame"] = int(lo + np.argmax(dv[lo:hi])) if hi > lo else d.output_frame
        entry["flagged"] = bool(reference is not None and entry["velocity_jump"] > JUMP_FLAG_FACTOR * reference)
        if d.pose_gap_mm is not None:
            entry["pose_gap_mm"] = d.pose_gap_mm
        transitions.append(entry)
    return transitions


def _constraint_errors(plan) -> list[dict]:
    """Per interval of ``plan`` how far its distance and frames fell from their targets."""
    return [
        {
            "interval": f"{i['from_key']} -> {i['to_key']}",
            "distance_error": None
            if i["target"]["distance"] is None
            else i["achieved"]["distance"] - i["target"]["distance"],
            "frames_error": None if i["target"]["frames"] is None else i["achieved"]["frames"] - i["target"]["frames"],
        }
        for i in plan.intervals
    ]


#: Hard changes named one line each; beyond this many, one line counts the rest.
MAX_NAMED = 8


def hard_change_warnings(report: dict, *, blendable: bool = True) -> list[str]:
    """One line per hard change of a synthesized motion: every cut and every ``flagged``
    transition (velocity jump over ``JUMP_FLAG_FACTOR`` times the baseline), naming its output
    frame and its jump against the baseline; past ``MAX_NAMED`` of them, one line for the rest.

    Parameters
    ----------
    report : dict
        As :func:`quality_report` returns it.
    blendable : bool
        Whether the motion is 4D video (one connectivity), where a cut means a window that did
        not fit; in 3D video every transition is a cut.

    Returns
    -------
    list of str
        ``"warning: ..."`` lines, empty when every transition is a blend within the flag.
    """
    vj = report["velocity_jump"]
    base = vj["baseline_p95"]
    hard = [t for t in vj["transitions"] if t["method"] == "cut" or t["flagged"]]
    out = []
    for t in hard[:MAX_NAMED]:
        what = "cut" if t["method"] == "cut" else f"blend over {2 * t['L_blend'] + 1} frames"
        why = ""
        if t["method"] == "cut":
            why = f" (its {2 * t['L'] + 1}-frame window did not fit)" if blendable else " (3D video: nothing to blend)"
        against = f", {t['velocity_jump'] / base:.1f}x the motion's own 95th percentile {base:.3g}" if base else ""
        out.append(
            f"warning: output frame {t['jump_frame']}: {t['from']}:{t['m']} -> {t['to']}:{t['n']} is a {what}{why} "
            f"with a velocity jump of {t['velocity_jump']:.3g} {vj['units']} ({vj['measured_on']}){against}"
        )
    if len(hard) > MAX_NAMED:
        worst = max(hard[MAX_NAMED:], key=lambda t: t["velocity_jump"])
        out.append(
            f"warning: and {len(hard) - MAX_NAMED} more hard changes (cuts or jumps over "
            f"{vj['flag_factor']:g}x the baseline), the largest {worst['velocity_jump']:.3g} at output frame "
            f"{worst['jump_frame']}"
        )
    return out
