"""The optimal path through a Surface Motion Graph (chapter Eq. 16.1-16.7), exact.

Frame accounting. A path is a list of segments; segment k plays frames start_k..end_k of
sequence s_k. A transition (i, m) -> (j, n) ends a segment at frame m of S_i and starts the
next at frame n + 1 of S_j. time(P) = sum of (end_k - start_k + 1) frames; dist(P) = the
ground-plane displacements of consecutive output frames, taken from the source frames (within a
segment frame f -> f + 1 of its sequence; across a transition the step n -> n + 1 of S_j).
C(P) = C_tran + w_dist |dist - d_V| + w_time |time - t_V|, C_tran the sum of the transitions' D.

Search. A state is where the next segment starts: the start key-frame, or "just took
transition e". From a state, a label (frames played, metres, C_tran) either finishes in the end
key-frame's sequence or takes any transition out of the current sequence at a frame not
before the segment's start. Labels are expanded best-first by an admissible lower bound
(distance and time only grow), so the first finished label whose cost is at most the best
remaining bound is optimal. A label is dropped when another at the same state (and, with a
time target, the same frame count) has c1 + w_dist |x1 - x2| <= c2: whatever follows, it can
end no worse. Loops and repeated edges are allowed (a walk cycle repeated k times is how a
path covers 10 m).

Status (issue 5, in progress): exact and checked against brute force on small graphs, but a
pure-Python label search: on the full studio graph (14 sequences, 784 transitions) with a
250-frame time target it runs for minutes. To do: vectorise the expansion per state (numba),
tighter bounds, the chapter's integer program on HiGHS as the cross-check, synthesis.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np

from surfanim.errors import SurfanimError


class NoPathError(SurfanimError):
    """No path joins two key-frames."""


@dataclass
class PathResult:
    segments: list[dict]  # {"sequence", "start", "end"}
    transitions: list[dict]  # the graph's transition dicts, in order
    frames: int
    distance: float
    cost: dict = field(default_factory=dict)  # total, transition, distance, time


def _lower_bound(c, x, t, d_target, t_target, w_dist, w_time):
    lb = c
    if d_target is not None:
        lb += w_dist * max(0.0, x - d_target)
    if t_target is not None:
        lb += w_time * max(0.0, t - t_target)
    return lb


def optimal_path(frames: dict[str, int], steps: dict[str, np.ndarray], transitions: list[dict],
                 start: tuple[str, int], end: tuple[str, int], *, distance: float | None = None,
                 time: int | None = None, w_dist: float = 1 / 0.3, w_time: float = 1 / 10,
                 max_frames: int | None = None) -> PathResult:
    """The path of least C(P) from key-frame ``start`` to key-frame ``end``.

    frames : frame count of every sequence; steps : per sequence ``(F,)`` ground distance from
    frame f to f + 1 (the last entry unused); transitions : dicts with from, m, to, n, cost.
    distance (metres) and time (frames) are the optional soft targets d_V and t_V.
    max_frames caps the search when there is a time target but no path yet bounds it
    (default 10 t_V + 1000).
    """
    for name, f in (start, end):
        if name not in frames:
            raise NoPathError(f"unknown sequence {name!r} (known: {', '.join(frames)})")
        if not 0 <= f < frames[name]:
            raise NoPathError(f"key-frame {name}:{f} is outside {name} (0..{frames[name] - 1})")
    cum = {s: np.concatenate([[0.0], np.cumsum(np.asarray(steps[s], np.float64)[:-1])]) for s in frames}
    out_edges: dict[str, list[int]] = {s: [] for s in frames}
    for k, t in enumerate(transitions):
        out_edges[t["from"]].append(k)
    cap = max_frames if max_frames is not None else (10 * time + 1000 if time is not None else None)

    def final_cost(c, x, t):
        return (c + (w_dist * abs(x - distance) if distance is not None else 0.0)
                + (w_time * abs(t - time) if time is not None else 0.0))

    # Labels: (lower bound, tiebreak, state, frames, metres, C_tran, parent label id)
    labels: list[tuple] = []  # id -> (state, t, x, c, parent, edge)
    fronts: dict = {}
    heap: list = []
    best = (np.inf, None)

    def push(state, t, x, c, parent, edge):
        key = (state, t) if time is not None else state
        front = fronts.setdefault(key, [])
        for x2, c2 in front:
            if c2 + (w_dist * abs(x - x2) if distance is not None else 0.0) <= c:
                return  # dominated
        front[:] = [(x2, c2) for x2, c2 in front if not (c + (w_dist * abs(x - x2) if distance is not None else 0.0) <= c2)]
        front.append((x, c))
        labels.append((state, t, x, c, parent, edge))
        lb = _lower_bound(c, x, t, distance, time, w_dist, w_time)
        heapq.heappush(heap, (lb, len(labels) - 1))

    push(("start",), 0, 0.0, 0.0, -1, None)
    while heap:
        lb, lid = heapq.heappop(heap)
        if lb >= best[0]:
            break
        state, t, x, c, _, _ = labels[lid]
        seq, s0 = (start[0], start[1]) if state == ("start",) else (transitions[state[1]]["to"], transitions[state[1]]["n"] + 1)
        if s0 >= frames[seq]:
            continue
        if seq == end[0] and end[1] >= s0:
            tf = t + end[1] - s0 + 1
            xf = x + cum[seq][end[1]] - cum[seq][s0]
            cost = final_cost(c, xf, tf)
            if cost < best[0]:
                best = (cost, (lid, tf, xf))
        for k in out_edges[seq]:
            e = transitions[k]
            if e["m"] < s0:
                continue
            t2 = t + e["m"] - s0 + 1
            if cap is not None and t2 > cap:
                continue
            x2 = x + cum[seq][e["m"]] - cum[seq][s0] + float(steps[e["to"]][e["n"]])
            c2 = c + float(e["cost"])
            if _lower_bound(c2, x2, t2, distance, time, w_dist, w_time) < best[0]:
                push(("edge", k), t2, x2, c2, lid, k)
    if best[1] is None:
        raise NoPathError(f"no path joins {start[0]}:{start[1]} to {end[0]}:{end[1]} in the graph")
    lid, tf, xf = best[1]
    edges = []
    while lid >= 0:
        _, _, _, _, parent, edge = labels[lid]
        if edge is not None:
            edges.append(edge)
        lid = parent
    edges.reverse()
    return _assemble(edges, transitions, start, end, tf, xf, best[0], distance, time, w_dist, w_time)


def _assemble(edges, transitions, start, end, frames, dist, total, distance, time, w_dist, w_time) -> PathResult:
    segments, seq, s0 = [], start[0], start[1]
    for k in edges:
        e = transitions[k]
        segments.append({"sequence": seq, "start": s0, "end": e["m"]})
        seq, s0 = e["to"], e["n"] + 1
    segments.append({"sequence": seq, "start": s0, "end": end[1]})
    c_tran = float(sum(transitions[k]["cost"] for k in edges))
    return PathResult(segments, [transitions[k] for k in edges], frames, float(dist), {
        "total": float(total), "transition": c_tran,
        "distance": w_dist * abs(dist - distance) if distance is not None else 0.0,
        "time": w_time * abs(frames - time) if time is not None else 0.0,
    })


def path_cost(path_edges: list[int], frames, steps, transitions, start, end, *, distance=None, time=None,
              w_dist=1 / 0.3, w_time=1 / 10):
    """C(P) of an explicit transition sequence by direct frame accounting, or None if invalid
    (a reference for tests)."""
    seq, s0 = start
    t = 0
    x = 0.0
    c = 0.0
    for k in path_edges:
        e = transitions[k]
        if e["from"] != seq or e["m"] < s0 or s0 >= frames[seq]:
            return None
        for f in range(s0, e["m"]):
            x += steps[seq][f]
        t += e["m"] - s0 + 1
        x += steps[e["to"]][e["n"]]
        c += e["cost"]
        seq, s0 = e["to"], e["n"] + 1
    if seq != end[0] or end[1] < s0 or s0 >= frames[seq]:
        return None
    for f in range(s0, end[1]):
        x += steps[seq][f]
    t += end[1] - s0 + 1
    return (c + (w_dist * abs(x - distance) if distance is not None else 0.0)
            + (w_time * abs(t - time) if time is not None else 0.0)), t, x
