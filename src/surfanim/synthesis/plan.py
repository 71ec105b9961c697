"""A path through key-frames: one exact solve per interval, joined into one plan.

Key-frame accounting. ``--frames T`` of an interval counts the frames played from its start
key-frame through its end key-frame, both included, so the chapter's "stand frame 1 to hit
frame 45 in 250 frames" is one interval of T = 250. Consecutive intervals share their
key-frame, which is shown once: K key-frames make sum(T_k) - (K - 2) frames in all.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from surfanim.errors import InputError
from surfanim.graph.path import optimal_path
from surfanim.graph.problem import check_key
from surfanim.graph.records import Segment, Transition
from surfanim.solvers import Solver


@dataclass
class Interval:
    """The soft targets of one interval between consecutive key-frames.

    Attributes
    ----------
    distance : float or None
        d_V, metres; None: no distance target.
    frames : int or None
        t_V, frames played, both key-frames included; None: no time target.
    """

    distance: float | None = None  # metres, d_V
    frames: int | None = None  # frames, t_V, both key-frames included


@dataclass
class Plan:
    """The path through every key-frame, joined from one optimal path per interval.

    Attributes
    ----------
    segments : list of Segment
        In play order; a key-frame shared by two intervals is played once.
    transitions : list of Transition
        The graph's transitions between consecutive segments, in order.
    intervals : list of dict
        Per interval: ``from_key``, ``to_key``, ``target`` and ``achieved`` (``distance``
        metres, ``frames``), ``cost`` and ``solver`` (as in ``PathResult``).
    frames : int
        Frames played in all.
    distance : float
        Metres covered in all.
    cost : dict
        ``total``, ``transition``, ``distance`` and ``time``, summed over the intervals.
    """

    segments: list[Segment]  # in play order
    transitions: list[Transition]  # graph transitions between consecutive segments
    intervals: list[dict]  # per interval: keys, target, achieved, cost, solver
    frames: int
    distance: float
    cost: dict = field(default_factory=dict)


def parse_key(text: str) -> tuple[str, int]:
    """A key-frame ``"SEQ:FRAME"`` as ``(SEQ, FRAME)``; the name may itself contain colons.

    Parameters
    ----------
    text : str
        As given to ``--key``.

    Returns
    -------
    (str, int)
        The sequence name and frame (not checked against any database).

    Raises
    ------
    InputError
        No ``:`` or no name before it, or the frame is not an integer.
    """
    name, sep, frame = text.rpartition(":")
    if not sep or not name:
        raise InputError(f"--key {text!r}: expected SEQUENCE:FRAME, e.g. walk:10")
    try:
        f = int(frame)
    except ValueError:
        raise InputError(f"--key {text!r}: the frame {frame!r} is not an integer") from None
    return name, f


def ground_steps(centroids: np.ndarray, fps: float) -> np.ndarray:
    """Ground-plane distance from each frame to the next: the d of Eq. 16.3 frame by frame,
    measured on the root trajectory (:func:`~surfanim.data.geometry.root_steps`), so the
    sway of an in-place clip does not count as travel.

    Parameters
    ----------
    centroids : (F, 3) float
        The surface centroids, y up, metres.
    fps : float
        Frames per second.

    Returns
    -------
    (F,) float64
        Metres from frame f to f + 1 (x, z only); the last entry is 0.
    """
    from surfanim.data.geometry import root_steps

    return root_steps(centroids, fps)


def plan_path(
    graph,
    steps: dict[str, np.ndarray],
    keys: list[tuple[str, int]],
    intervals: list[Interval],
    *,
    w_dist: float = 1 / 0.3,
    w_time: float = 1 / 10,
    solver: Solver = "label",
) -> Plan:
    """The optimal path through ``keys`` (at least two), interval k joining keys k and k + 1
    under the soft targets ``intervals[k]`` (Eq. 16.7 for each; they are independent).

    Parameters
    ----------
    graph : SurfaceMotionGraph
        Its sequences (frame counts) and transitions.
    steps : dict of str to (F,) float
        Per sequence, the ground distance in metres from frame f to f + 1 (``database_steps``).
    keys : list of (str, int)
        The key-frames (sequence, frame), in play order.
    intervals : list of Interval
        One per consecutive pair of ``keys``: the soft targets (metres, frames).
    w_dist, w_time : float
        Cost per metre off a distance target, per frame off a time target.
    solver : {"label", "milp"}
        A key of ``surfanim.solvers.SOLVERS``.

    Returns
    -------
    Plan
        The joined segments (a shared key-frame is played once) and transitions, the summed
        cost terms and, per interval, its targets, achieved figures, cost and solver stats.

    Raises
    ------
    InputError
        Fewer than two key-frames, a target count that does not match them, a graph without
        transitions for a path between sequences, or anything ``optimal_path`` refuses.
    NoPathError
        When a key-frame is not a frame of a known sequence, or no path joins two of them.
    """
    frames = {s["name"]: int(s["frames"]) for s in graph.sequences}
    if len(keys) < 2:
        raise InputError("give at least two --key SEQUENCE:FRAME key-frames (start and end)")
    if len(intervals) != len(keys) - 1:
        raise InputError(f"{len(keys)} key-frames make {len(keys) - 1} intervals, got targets for {len(intervals)}")
    if not graph.transitions and len({k[0] for k in keys}) > 1:
        raise InputError("the motion graph has no transitions: only a path within one sequence is possible")
    for key in keys:
        check_key(frames, key)
    segments: list[Segment] = []
    transitions: list[Transition] = []
    info: list[dict[str, Any]] = []
    total = {"total": 0.0, "transition": 0.0, "distance": 0.0, "time": 0.0}
    for a, b, iv in zip(keys[:-1], keys[1:], intervals, strict=False):
        r = optimal_path(
            frames,
            steps,
            graph.transitions,
            a,
            b,
            distance=iv.distance,
            time=iv.frames,
            w_dist=w_dist,
            w_time=w_time,
            solver=solver,
        )
        segs = list(r.segments)
        if segments:
            # The shared key-frame ends the previous interval and starts this one.
            prev = segments[-1]
            assert prev.sequence == segs[0].sequence and prev.end == segs[0].start
            segments[-1] = replace(prev, end=segs[0].end)
            segs = segs[1:]
        segments.extend(segs)
        transitions.extend(r.transitions)
        for k in total:
            total[k] += r.cost[k]
        info.append(
            {
                "from_key": f"{a[0]}:{a[1]}",
                "to_key": f"{b[0]}:{b[1]}",
                "target": {"distance": iv.distance, "frames": iv.frames},
                "achieved": {"distance": r.distance, "frames": r.frames},
                "cost": r.cost,
                "solver": r.solver,
            }
        )
    n_frames = sum(s.n_frames for s in segments)
    return Plan(segments, transitions, info, n_frames, float(sum(i["achieved"]["distance"] for i in info)), total)


def reach_warnings(
    steps: dict[str, np.ndarray],
    fps: dict[str, float],
    keys: list[tuple[str, int]],
    intervals: list[Interval],
) -> list[str]:
    """One line per distance target that no path of the database can meet, saying why.

    A sequence whose root moves slower than ``IN_PLACE_SPEED`` is in place: a path of only
    those covers ~0 m whatever its length. With a time target the moving sequences bound the
    reach: the fastest one's speed times the interval's frames.

    Parameters
    ----------
    steps : dict of str to (F,) float
        The sequences the path may use, their root steps in metres (:func:`ground_steps`).
    fps : dict of str to float
        Their frame rates.
    keys : list of (str, int)
        The key-frames, in play order.
    intervals : list of Interval
        One per consecutive pair of ``keys``.

    Returns
    -------
    list of str
        ``"warning: ..."`` lines, empty when every target is within reach.
    """
    from surfanim.tolerances import IN_PLACE_SPEED

    speed = {n: float(st.sum()) * fps[n] / max(len(st), 1) for n, st in steps.items()}
    moving = {n: v for n, v in speed.items() if v >= IN_PLACE_SPEED}
    out = []
    for a, b, iv in zip(keys[:-1], keys[1:], intervals, strict=False):
        if iv.distance is None or iv.distance <= 0:
            continue
        where = f"--distance {iv.distance:g} m ({a[0]}:{a[1]} -> {b[0]}:{b[1]})"
        if not moving:
            out.append(
                f"warning: {where} cannot be met: all {len(speed)} sequences are in place "
                f"(root under {IN_PLACE_SPEED:g} m/s), so any path covers ~0 m"
            )
            continue
        if iv.frames is None:
            continue
        best = max(moving, key=moving.__getitem__)
        reach = moving[best] * (iv.frames - 1) / fps[best]
        if reach < iv.distance:
            in_place = len(speed) - len(moving)
            out.append(
                f"warning: {where} cannot be met in {iv.frames} frames: the fastest sequence, {best}, "
                f"covers {moving[best]:.2f} m/s (about {reach:.2f} m)"
                + (f"; {in_place} of {len(speed)} sequences are in place" if in_place else "")
            )
    return out


def miss_warnings(plan: Plan, tolerance: float = 0.1) -> list[str]:
    """One line per interval whose achieved distance or frames miss its targets by more than
    ``tolerance`` (a fraction of the target; distances within 5 cm always pass).

    Parameters
    ----------
    plan : Plan
        The solved path, its per-interval targets and achieved figures.
    tolerance : float
        Allowed relative miss.

    Returns
    -------
    list of str
        ``"warning: ..."`` lines, empty when every target is met.
    """
    out = []
    for iv in plan.intervals:
        target, got = iv["target"], iv["achieved"]
        misses = []
        if target["distance"] is not None and abs(got["distance"] - target["distance"]) > max(
            tolerance * target["distance"], 0.05
        ):
            misses.append(f"{got['distance']:.2f} m for {target['distance']:g} m")
        if target["frames"] is not None and abs(got["frames"] - target["frames"]) > tolerance * target["frames"]:
            misses.append(f"{got['frames']} frames for {target['frames']}")
        if misses:
            out.append(
                f"warning: {iv['from_key']} -> {iv['to_key']} misses its targets by more than "
                f"{tolerance:.0%}: {' and '.join(misses)}"
            )
    return out


def intervals_from_options(ordered: list[tuple[str, object]] | None) -> tuple[list[tuple[str, int]], list[Interval]]:
    """Key-frames and interval targets from ``--key``/``--distance``/``--frames`` in the
    order given: a target applies to the interval that ends at the next key-frame.

    Parameters
    ----------
    ordered : list of (str, value)
        ``("key", "SEQ:FRAME")``, ``("distance", metres)`` or ``("frames", count)`` items.

    Returns
    -------
    keys : list of (str, int)
    intervals : list of Interval
        One per pair of consecutive key-frames.

    Raises
    ------
    InputError
        Fewer than two key-frames, a target outside any interval, or one given twice.
    """
    keys: list[tuple[str, int]] = []
    intervals: list[Interval] = []
    pending = Interval()
    for what, value in ordered or []:
        if what == "key":
            if keys:
                intervals.append(pending)
            elif pending.distance is not None or pending.frames is not None:
                raise InputError(
                    "--distance/--frames before the first --key apply to no interval: "
                    "put them between the two key-frames they join"
                )
            keys.append(parse_key(str(value)))
            pending = Interval()
        elif getattr(pending, what) is not None:
            raise InputError(f"--{what} given twice for the interval ending at key-frame {len(keys) + 1}")
        else:
            setattr(pending, what, value)
    if pending.distance is not None or pending.frames is not None:
        raise InputError(
            "--distance/--frames after the last --key apply to no interval: add the key-frame they lead to"
        )
    if len(keys) < 2:
        raise InputError("give at least two key-frames: --key SEQUENCE:FRAME --key SEQUENCE:FRAME")
    return keys, intervals
