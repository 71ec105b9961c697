"""A path through key-frames: one exact solve per interval, joined into one plan.

Key-frame accounting. ``--frames T`` of an interval counts the frames played from its start
key-frame through its end key-frame, both included, so the chapter's "stand frame 1 to hit
frame 45 in 250 frames" is one interval of T = 250. Consecutive intervals share their
key-frame, which is shown once: K key-frames make sum(T_k) - (K - 2) frames in all.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np

from surfanim.errors import InputError, NoPathError
from surfanim.graph.path import optimal_path
from surfanim.graph.problem import check_key
from surfanim.graph.records import Segment, Transition
from surfanim.solvers import Solver

#: A target is missed when the plan is off it by more than this fraction (5 cm at least for
#: distances): then it is warned, and a distance out of reach stops lengthening the path.
MISS_TOLERANCE = 0.1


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
        metres, ``frames``), ``cost`` and ``solver`` (as in ``PathResult``; its ``windows`` is
        False where no path holding every blend window joins the two key-frames); and
        ``unreachable`` (``frames``, ``capped_by``) where the distance target cannot be met
        and the path was kept within that many frames (``reach_warnings``).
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
    sway of an in-place clip does not count as travel; a clip whose root moves slower than
    ``IN_PLACE_SPEED`` on the whole is in place and travels 0 m (what remains of its root is
    sway slower than the window: Fox's ``Survey`` 0.03 m/s, which a 10 m target looped 8,159
    frames to "cover" with a net displacement of 6 mm).

    Parameters
    ----------
    centroids : (F, 3) float
        The surface centroids, y up, metres.
    fps : float
        Frames per second.

    Returns
    -------
    (F,) float64
        Metres from frame f to f + 1 (x, z only); the last entry is 0, and every entry of an
        in-place clip.
    """
    from surfanim.data.geometry import root_steps
    from surfanim.tolerances import IN_PLACE_SPEED

    steps = root_steps(centroids, fps)
    # The manifest's in_place (``surfanim.data.store``): root distance over duration.
    if len(steps) and steps.sum() * fps / len(steps) < IN_PLACE_SPEED:
        steps[:] = 0.0
    return steps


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
        When a key-frame is not a frame of a known sequence, or no path joins two of them
        (even with a window shortened: an interval with no path that holds every window takes
        the best without that rule, ``window_warnings``).
    """
    frames = {s["name"]: int(s["frames"]) for s in graph.sequences}
    _check_request(graph, frames, keys, intervals)
    segments: list[Segment] = []
    transitions: list[Transition] = []
    info: list[dict[str, Any]] = []
    total = {"total": 0.0, "transition": 0.0, "distance": 0.0, "time": 0.0}
    # No path covers more than this many metres a frame (for _solve_interval).
    fastest = max((float(np.max(steps[n], initial=0.0)) for n in frames), default=0.0)
    for a, b, iv in zip(keys[:-1], keys[1:], intervals, strict=False):
        solve = partial(
            optimal_path,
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
        try:
            r, reach = _solve_interval(solve, iv, fastest)  # every blend window fits in its segments
        except NoPathError:
            # Only a path with a segment too short for a window joins these keys: take it, and
            # say so (``window_warnings``; the synthesis names each cut it makes).
            r, reach = _solve_interval(partial(solve, windows=False), iv, fastest)
        _join_segments(segments, list(r.segments))
        transitions.extend(r.transitions)
        for k in total:
            total[k] += r.cost[k]
        info.append(_interval_info(a, b, iv, r, reach))
    n_frames = sum(s.n_frames for s in segments)
    return Plan(segments, transitions, info, n_frames, float(sum(i["achieved"]["distance"] for i in info)), total)


def _check_request(graph, frames: dict[str, int], keys: list[tuple[str, int]], intervals: list[Interval]) -> None:
    """Refuse a plan request whose key-frames, targets or graph cannot make a path."""
    if len(keys) < 2:
        raise InputError("give at least two --key SEQUENCE:FRAME key-frames (start and end)")
    if len(intervals) != len(keys) - 1:
        raise InputError(f"{len(keys)} key-frames make {len(keys) - 1} intervals, got targets for {len(intervals)}")
    if not graph.transitions and len({k[0] for k in keys}) > 1:
        raise InputError("the motion graph has no transitions: only a path within one sequence is possible")
    for key in keys:
        check_key(frames, key)


def _join_segments(segments: list[Segment], segs: list[Segment]) -> None:
    """Append an interval's segments to the path's ``segments`` (in place)."""
    if segments:
        # The shared key-frame ends the previous interval and starts this one.
        prev = segments[-1]
        assert prev.sequence == segs[0].sequence and prev.end == segs[0].start
        segments[-1] = replace(prev, end=segs[0].end)
        segs = segs[1:]
    segments.extend(segs)


def _interval_info(a: tuple[str, int], b: tuple[str, int], iv: Interval, r, reach) -> dict[str, Any]:
    """The report entry of the interval from key ``a`` to key ``b``: targets, achieved figures,
    cost and solver stats."""
    return {
        "from_key": f"{a[0]}:{a[1]}",
        "to_key": f"{b[0]}:{b[1]}",
        "target": {"distance": iv.distance, "frames": iv.frames},
        "achieved": {"distance": r.distance, "frames": r.frames},
        "cost": r.cost,
        "solver": r.solver,
        **({"unreachable": reach} if reach is not None else {}),
    }


def misses_distance(metres: float, target: float, tolerance: float = MISS_TOLERANCE) -> bool:
    """Whether ``metres`` misses the distance ``target`` by more than ``tolerance`` of it
    (distances within 5 cm always pass).

    Parameters
    ----------
    metres, target : float
    tolerance : float
        Allowed relative miss.

    Returns
    -------
    bool
    """
    return abs(metres - target) > max(tolerance * target, 0.05)


def _solve_interval(solve, iv: Interval, fastest: float) -> tuple[Any, dict | None]:
    """One interval's optimal path, kept short when its distance target cannot be met: no
    longer than its time target, or without one than the key-to-key path (no distance target).

    A distance the data cannot cover in ``iv.frames`` would otherwise lengthen the path by as
    many frames as w_dist / w_time trades for it (a metre for 33 frames at the chapter's
    weights), and without a time target loop in-place sway for thousands of frames; chasing it
    is also what makes a search slow (the studio's 25 m in 120 frames ran out of memory). So a
    time target the fastest root step cannot fill with the distance is solved under a hard cap
    of that many frames at once, and any other path longer than its time target (or, without
    one, missing the distance) is checked against the best path within the cap. When that path
    misses the distance by more than ``MISS_TOLERANCE``, it is the interval's, and its distance
    is what ``reach_warnings`` says, the figure the plan then meets.

    Parameters
    ----------
    solve : callable
        ``solve(**overrides)``: ``optimal_path`` of the interval with its targets bound.
    iv : Interval
        Its targets.
    fastest : float
        The largest root step of any sequence, metres per frame: no path covers more per frame.

    Returns
    -------
    (PathResult, dict or None)
        The path, and None when the distance is within reach (or there is none), else
        ``{"frames": cap, "capped_by": "time target" | "key-to-key path"}``.

    Raises
    ------
    NoPathError
        From ``solve`` without a cap: no path joins the interval's key-frames.
    """

    def capped(cap: int, by: str):
        assert iv.distance is not None
        try:
            path = solve(max_frames=cap)
        except NoPathError:
            return None  # no path within the cap at all: the key-frames need more frames
        if not misses_distance(path.distance, iv.distance):
            return None  # within reach in the cap: a longer optimum is the cost's trade-off
        return path, {"frames": cap, "capped_by": by}

    if iv.distance is None:
        return solve(), None
    if iv.frames is not None:
        most = fastest * max(iv.frames - 1, 0)  # T frames make T - 1 steps
        if most < iv.distance and misses_distance(most, iv.distance):
            found = capped(iv.frames, "time target")  # out of reach for certain: do not chase it
            if found is not None:
                return found
        r = solve()
        if r.frames <= iv.frames:
            return r, None  # no longer than asked: a miss is the cost's trade-off (miss_warnings)
        return capped(iv.frames, "time target") or (r, None)
    r = solve()
    if not misses_distance(r.distance, iv.distance):
        return r, None
    key = solve(distance=None)
    return capped(key.frames, "key-to-key path") or (r, None)


def reach_warnings(plan: Plan, steps: dict[str, np.ndarray]) -> list[str]:
    """One line per distance target the data cannot meet (``unreachable`` in its interval),
    giving the distance the plan does cover: the best path no longer than the interval's time
    target, or without one than the key-to-key path.

    Parameters
    ----------
    plan : Plan
        The solved path.
    steps : dict of str to (F,) float
        The sequences the path may use, their root steps in metres (:func:`ground_steps`:
        all 0 for an in-place clip).

    Returns
    -------
    list of str
        ``"warning: ..."`` lines, empty when every target is within reach.
    """
    still = sum(1 for st in steps.values() if not np.any(st))
    why = (
        f"all {len(steps)} sequences are in place"
        if still == len(steps)
        else f"{still} of {len(steps)} sequences are in place"
        if still
        else ""
    )
    out = []
    for iv in plan.intervals:
        reach = iv.get("unreachable")
        if reach is None:
            continue
        d, got = iv["target"]["distance"], iv["achieved"]
        if reach["capped_by"] == "time target":
            said = f" in {reach['frames']} frames: the best path within them covers {got['distance']:.2f} m"
        else:
            said = (
                f": the path covers {got['distance']:.2f} m in {got['frames']} frames, no longer than "
                "the path without the target"
            )
        out.append(
            f"warning: --distance {d:g} m ({iv['from_key']} -> {iv['to_key']}) cannot be met{said}"
            + (f"; {why}" if why else "")
        )
    return out


def window_warnings(plan: Plan) -> list[str]:
    """One line per interval whose path could not hold every blend window (the search then
    drops the window rule, ``surfanim.graph.problem``): its key-frames are too close to every
    transition, so a window is shortened or cut.

    Parameters
    ----------
    plan : Plan
        The solved path.

    Returns
    -------
    list of str
        ``"warning: ..."`` lines, empty when every window fits.
    """
    return [
        f"warning: {iv['from_key']} -> {iv['to_key']}: no path holds every blend window (a key-frame "
        "lies too close to the transitions it needs), so a window is shortened or cut"
        for iv in plan.intervals
        if not iv["solver"].get("windows", True)
    ]


def miss_warnings(plan: Plan, tolerance: float = MISS_TOLERANCE) -> list[str]:
    """One line per interval whose achieved distance or frames miss its targets by more than
    ``tolerance`` (a fraction of the target; distances within 5 cm always pass). A distance
    out of reach (``unreachable``) is ``reach_warnings``' line, not repeated here.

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
        if (
            target["distance"] is not None
            and "unreachable" not in iv
            and misses_distance(got["distance"], target["distance"], tolerance)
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
