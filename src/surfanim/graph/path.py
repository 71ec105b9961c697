"""The optimal path through a Surface Motion Graph (chapter Eq. 16.1-16.7), exact.

Frame accounting. A path is a list of segments; segment k plays frames start_k..end_k of
sequence s_k. A transition (i, m) -> (j, n) ends a segment at frame m of S_i and starts the
next at frame n + 1 of S_j (the 2L + 1 blended frames are centred there: the blend changes
what is shown, not how many frames there are). time(P) = sum of (end_k - start_k + 1) frames;
dist(P) = the ground-plane displacements of consecutive output frames, taken from the source
frames (within a segment frame f -> f + 1 of its sequence; across a transition the step
n -> n + 1 of S_j). C(P) = C_tran + w_dist |dist - d_V| + w_time |time - t_V|, C_tran the sum
of the transitions' D. Loops and repeated edges are allowed: a walk cycle repeated k times is
how a path covers 10 m.

Two exact solvers, cross-checked in the tests against each other and against brute force:

- ``"label"`` (default): a label search over (state, frames played) with dominance and
  lower-bound pruning, in numba (``label_search.py``). It runs with a guessed cost limit,
  raised until a path under the limit exists; the first such path is optimal, as everything
  pruned had a lower bound at or above the limit.
- ``"milp"``: the chapter's integer program (Huang et al. 2009) on HiGHS (``milp.py``):
  integer traversal counts on a graph of frame positions, time and distance linear in the
  counts, connectivity enforced by lazily added cuts.

Intervals between consecutive key-frames are independent (the key-frames are fixed), so a
path through K key-frames is K - 1 solves; the frame shared by two intervals counts once.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from surfanim.errors import InputError, NoPathError, SurfanimError
from surfanim.graph.records import Segment, Transition


#: Binned bound (label search, distance and time targets): bins of at least this many metres,
#: at most ``MAX_BINS`` of them, and no table over ``MAX_BIN_ENTRIES`` entries (uint16) -
#: beyond that the search runs on the lambda bound alone.
BIN_METRES, MAX_BINS, MAX_BIN_ENTRIES = 0.25, 128, 1 << 27

#: Label search passes: the cost limit starts at the root's lower bound and grows by this
#: factor while no path is under it. A pass's work grows steeply with its limit (at 20
#: sequences and 500 frames: 32k labels at the optimum, 306k at 1.1x it, 6.6M at 1.25x), so
#: small steps from below beat a heuristic upper bound, which lands well above the optimum.
LIMIT_GROWTH = 1.05


@dataclass
class PathResult:
    segments: list[Segment]
    transitions: list[Transition]  # the graph's transitions, in order
    frames: int
    distance: float
    cost: dict = field(default_factory=dict)  # total, transition, distance, time
    solver: dict = field(default_factory=dict)  # name, seconds, ...


@dataclass
class PathProblem:
    """One interval's search graph, as arrays (see ``label_search``'s docstring).

    State 0 is the start key-frame; state 1 + k is "just took transition k". Arc a goes from
    state s to ``arc_to[a]`` adding ``arc_dt`` frames, ``arc_dx`` metres and ``arc_dc`` cost.
    """

    frames: dict
    cum: dict  # per sequence (F,): metres from frame 0 to frame f along the sequence
    transitions: list
    start: tuple
    end: tuple
    arc_ptr: np.ndarray
    arc_to: np.ndarray
    arc_dt: np.ndarray
    arc_dx: np.ndarray
    arc_dc: np.ndarray
    fin_dt: np.ndarray
    fin_dx: np.ndarray
    pos: "PositionGraph | None" = None


@dataclass
class PositionGraph:
    """The same arcs grouped by where they leave, for the bound tables.

    An arc from state s (entering its sequence at frame s0) to the exit at frame m plays
    m - s0 + 1 frames and covers X_e - cum[s0] metres, X_e = cum[m] + the step it enters on. So
    in per-sequence absolute coordinates (frames tau = r + s0, metres xi = x + cum[s0]) every
    state of a sequence sees the same completions, restricted to the exits at or after s0: a
    suffix minimum over the sequence's exit frames. Groups are the distinct exit frames of a
    sequence in decreasing order; ``grp_prev`` is the group before (later frame) or -1.
    """

    grp_m: np.ndarray  # (G,) exit frame
    grp_prev: np.ndarray  # (G,)
    grp_ptr: np.ndarray  # (G + 1,) exits of group g: grp_ptr[g] .. grp_ptr[g + 1]
    ex_pos: np.ndarray  # (E,) position reached
    ex_x: np.ndarray  # (E,) X_e
    ex_dc: np.ndarray  # (E,) transition cost
    # Positions: the distinct (sequence, entry frame s0) of the states, one table row each.
    pos_grp: np.ndarray  # (P,) first group at or after s0, or -1
    pos_s0: np.ndarray  # (P,)
    pos_cum: np.ndarray  # (P,) cum[s0]
    pos_fin_dt: np.ndarray  # (P,) frames to the end key-frame from s0, -1 where it is not ahead
    pos_fin_dx: np.ndarray  # (P,)
    st_pos: np.ndarray  # (n_states,) each state's position
    ring: int  # more than any sequence's frame count: rows of a group live this many steps


def check_key(frames: dict, key: tuple) -> None:
    name, f = key
    if name not in frames:
        raise NoPathError(f"unknown sequence {name!r} in key-frame {name}:{f} (known: {', '.join(frames)})")
    if not 0 <= f < frames[name]:
        raise NoPathError(f"key-frame {name}:{f} is outside {name} (frames 0..{frames[name] - 1})")


def usable_transitions(frames: dict[str, int], transitions: list[dict]) -> list[int]:
    """Indices of the transitions a path can take: both ends in known sequences, m a frame of
    the source and n + 1 a frame of the target (one that lands on a target's last frame leads
    nowhere)."""
    return [k for k, e in enumerate(transitions)
            if e.source in frames and e.target in frames and 0 <= e.m < frames[e.source]
            and 0 <= e.n and e.n + 1 < frames[e.target]]


def build_problem(frames: dict[str, int], steps: dict[str, np.ndarray], transitions: list[dict],
                  start: tuple[str, int], end: tuple[str, int]) -> PathProblem:
    for key in (start, end):
        check_key(frames, key)
    for s in frames:
        if len(steps[s]) != frames[s]:
            raise InputError(f"steps of {s!r} has {len(steps[s])} entries for {frames[s]} frames")
    cost = np.array([float(e.cost) for e in transitions])
    if (cost < 0).any():
        raise InputError("transition costs must be non-negative")
    cum = {s: np.concatenate([[0.0], np.cumsum(np.asarray(steps[s], np.float64)[:-1])]) for s in frames}
    names = list(frames)
    seq_of = {s: i for i, s in enumerate(names)}
    usable = usable_transitions(frames, transitions)
    n_states = 1 + len(transitions)
    state_seq = np.full(n_states, -1)
    state_s0 = np.zeros(n_states, np.int64)
    state_seq[0], state_s0[0] = seq_of[start[0]], start[1]
    # Per transition: where it leaves (m) and the metres of the step n -> n + 1 it enters on.
    exit_m = np.zeros(len(transitions), np.int64)
    entry_dx = np.zeros(len(transitions))
    for k in usable:
        e = transitions[k]
        state_seq[1 + k], state_s0[1 + k] = seq_of[e.target], e.n + 1
        exit_m[k], entry_dx[k] = e.m, steps[e.target][e.n]
    # Out-transitions per sequence.
    out = {i: [] for i in range(len(names))}
    for k in usable:
        out[seq_of[transitions[k].source]].append(k)
    out_k = {i: np.array(ks, np.int64) for i, ks in out.items()}
    ptr = [0]
    to, dt, dx, dc = [], [], [], []
    for s in range(n_states):
        i, s0 = state_seq[s], state_s0[s]
        if i < 0:  # an unusable transition's state: no arcs
            ks = np.empty(0, np.int64)
            ms, along = ks, np.zeros(0)
        else:
            ks = out_k[i][exit_m[out_k[i]] >= s0]
            ms = exit_m[ks]
            along = cum[names[i]][ms] - cum[names[i]][s0]
        to.append(1 + ks)
        dt.append(ms - s0 + 1)
        dx.append(along + entry_dx[ks])
        dc.append(cost[ks])
        ptr.append(ptr[-1] + len(ks))
    fin_dt = np.full(n_states, -1, np.int64)
    fin_dx = np.zeros(n_states)
    ok = (state_seq == seq_of[end[0]]) & (state_s0 <= end[1])
    fin_dt[ok] = end[1] - state_s0[ok] + 1
    fin_dx[ok] = cum[end[0]][end[1]] - cum[end[0]][state_s0[ok]]
    # Position graph: per sequence its exits grouped by frame, latest first.
    grp_m, grp_prev, grp_ptr, ex_k = [], [], [0], []
    st_grp = np.full(n_states, -1, np.int64)
    for i, name in enumerate(names):
        ks = out_k[i]
        ms = np.unique(exit_m[ks])[::-1]
        g0 = len(grp_m)
        for j, m in enumerate(ms):
            grp_m.append(m)
            grp_prev.append(g0 + j - 1 if j else -1)
            ex_k.extend(ks[exit_m[ks] == m])
            grp_ptr.append(len(ex_k))
        mine = np.flatnonzero(state_seq == i)
        # The first group at or after s0 is the one with the smallest m >= s0.
        n_at_or_after = np.searchsorted(-ms, -state_s0[mine], side="right")
        st_grp[mine] = np.where(n_at_or_after > 0, g0 + n_at_or_after - 1, -1)
    ex_k = np.asarray(ex_k, np.int64)
    # States entering the same frame of the same sequence have the same completions: one
    # position (table row) each; unusable transitions' states share a dead row.
    key = np.where(state_seq >= 0, state_seq * (max(frames.values()) + 1) + state_s0, -1)
    keys, st_pos = np.unique(key, return_inverse=True)
    first_state = np.zeros(len(keys), np.int64)
    first_state[st_pos[::-1]] = np.arange(n_states)[::-1]
    pos_cum = np.array([cum[names[state_seq[s]]][state_s0[s]] if state_seq[s] >= 0 else 0.0 for s in first_state])
    ex_x = np.array([cum[transitions[k].source][exit_m[k]] for k in ex_k]).reshape(-1) + entry_dx[ex_k]
    pos = PositionGraph(np.asarray(grp_m, np.int64), np.asarray(grp_prev, np.int64), np.asarray(grp_ptr, np.int64),
                        st_pos[1 + ex_k].astype(np.int64), ex_x, cost[ex_k], st_grp[first_state],
                        state_s0[first_state].astype(np.int64), pos_cum, fin_dt[first_state], fin_dx[first_state],
                        st_pos.astype(np.int64), max(frames.values()) + 1)
    return PathProblem(frames, cum, transitions, start, end, np.asarray(ptr, np.int64), np.concatenate(to),
                       np.concatenate(dt), np.concatenate(dx), np.concatenate(dc), fin_dt, fin_dx, pos)


def position_arrays(p: PathProblem) -> tuple:
    """The position graph, in the argument order of the bound-table kernels."""
    g = p.pos
    return (g.grp_m, g.grp_prev, g.grp_ptr, g.ex_pos, g.ex_x, g.ex_dc, g.pos_grp, g.pos_s0, g.pos_cum, g.ring,
            g.pos_fin_dt, g.pos_fin_dx)


def _solve_label(p: PathProblem, distance, time, w_dist, w_time, max_frames):
    """(transition ids, frames, metres, labels created) of the optimal path, or None."""
    from surfanim.graph import label_search as ls

    has_d, timed = distance is not None, time is not None
    d = float(distance) if has_d else 0.0
    T = int(time) if timed else 0
    lo0u, lopu = ls.untimed_bound_tables(p.arc_ptr, p.arc_to, p.arc_dx, p.arc_dc, p.fin_dt, p.fin_dx, w_dist)
    if not np.isfinite(lo0u[0]):
        return None  # the end key-frame cannot be reached at all
    lam, lolam = 0.0, np.zeros(len(lo0u))
    if has_d and not timed:
        lam, lolam = ls.cost_per_metre_table(p.arc_ptr, p.arc_to, p.arc_dx, p.arc_dc, p.fin_dt, p.fin_dx, w_dist)
    labels = 0
    limit = None  # the pass's cost limit; None until the root bound is known
    reach = 1.0  # before that, how far past T (in cost units of time) the tables reach
    # lam = 0 first; then +-w_dist and fractions of it (see timed_bound_tables).
    lams = np.array([0.0] + [sgn * w_dist * f for f in (1.0, 0.25, 0.0625, 0.015625) for sgn in (1, -1)]
                    if has_d else [0.0])
    tables, tables_cap = None, -1
    binned, delta = np.zeros((1, 1, 1), np.uint16), 0.0  # delta 0: no binned bound
    while True:
        lo = np.zeros((1, 1, 1))
        t_cap = max_frames
        if timed:
            # A path longer than T + limit / w_time frames costs more than the limit by itself.
            t_cap = T + int(np.ceil((limit if limit is not None else reach) / w_time)) + 1
            if max_frames is not None:
                t_cap = min(t_cap, max_frames)
            if t_cap > tables_cap:
                # Built with room for the limit to double, so the next passes reuse them.
                build_cap = T + int(np.ceil(2 * (limit if limit is not None else reach) / w_time)) + 1
                if max_frames is not None:
                    build_cap = min(build_cap, max_frames)
                t_cap = max(t_cap, build_cap)
                tables = ls.timed_bound_tables(*position_arrays(p), t_cap, lams)
                delta = max(BIN_METRES, (d + 1.0) / (MAX_BINS - 2)) if has_d else 0.0
                nb = int((d + 1.0) / delta) + 2 if has_d else 0  # beyond d + 1 m one open-ended bin
                if has_d and len(p.pos.pos_fin_dt) * (t_cap + 1) * nb <= MAX_BIN_ENTRIES:
                    binned = ls.binned_tables(*position_arrays(p), t_cap, delta, nb)
                else:
                    binned, delta = np.zeros((1, 1, 1), np.uint16), 0.0
                tables_cap = t_cap
            lo = tables  # exact frame counts: a longer table serves a shorter cap
        if limit is None:
            root = ls._bound(0, p.pos.st_pos[0], 0, 0.0, 0.0, 1e300, timed, T, has_d, d, w_dist, w_time, t_cap, lo, lams, lo0u, lopu, lam, lolam, binned, delta)
            if np.isfinite(root):
                limit = root * LIMIT_GROWTH + 1e-4
            elif max_frames is not None and t_cap >= max_frames:
                return None
            else:
                reach *= 4.0  # every path is longer than the tables reach: look further
            continue
        cost, n_frames, dist, arcs, n = ls.label_search(p.arc_ptr, p.arc_to, p.arc_dt, p.arc_dx, p.arc_dc, p.fin_dt,
                                                        p.fin_dx, p.pos.st_pos, timed, T, has_d, d, w_dist, w_time, t_cap,
                                                        lo, lams, lo0u, lopu, lam, lolam, binned, delta, limit)
        if n < 0:
            raise SurfanimError("the path search outgrew its memory budget (2^25 labels): add a key-frame between the "
                                "two, loosen a target, or try --solver milp")
        labels += int(n)
        if np.isfinite(cost):
            return [int(p.arc_to[a]) - 1 for a in arcs], int(n_frames), float(dist), labels
        if max_frames is not None and t_cap >= max_frames and limit > 1e12:
            return None
        limit = limit * LIMIT_GROWTH + 1e-6


def optimal_path(frames: dict[str, int], steps: dict[str, np.ndarray], transitions: list[dict],
                 start: tuple[str, int], end: tuple[str, int], *, distance: float | None = None,
                 time: int | None = None, w_dist: float = 1 / 0.3, w_time: float = 1 / 10,
                 solver: str = "label", max_frames: int | None = None) -> "PathResult":
    """The path of least C(P) from key-frame ``start`` to key-frame ``end``.

    frames : frame count of every sequence; steps : per sequence ``(F,)`` ground distance from
    frame f to f + 1 (the last entry unused); transitions : dicts with from, m, to, n, cost.
    distance (metres) and time (frames, both key-frames included) are the optional soft
    targets d_V and t_V. solver : ``"label"`` or ``"milp"``. max_frames caps the path length
    (default: none with a time target, where the limit follows from the cost; 100,000 without).
    """
    if distance is not None and not (np.isfinite(distance) and distance >= 0):
        raise InputError(f"distance target must be a non-negative number of metres, got {distance}")
    if time is not None and not time >= 1:
        raise InputError(f"time target must be at least 1 frame, got {time}")
    if not (w_dist >= 0 and w_time > 0 and np.isfinite(w_dist) and np.isfinite(w_time)):
        raise InputError(f"weights must be finite, w_dist >= 0 and w_time > 0 (got {w_dist}, {w_time})")
    p = build_problem(frames, steps, transitions, start, end)
    if max_frames is None and time is None:
        max_frames = 100_000
    t0 = _time.perf_counter()
    if solver == "label":
        found = _solve_label(p, distance, time, w_dist, w_time, max_frames)
        extra = {"labels": found[3]} if found else {}
    elif solver == "milp":
        from surfanim.graph.milp import solve_milp

        found = solve_milp(p, distance, time, w_dist, w_time, max_frames)
        extra = {"cuts": found[3]} if found else {}
    else:
        raise InputError(f"unknown solver {solver!r} (choose label or milp)")
    seconds = _time.perf_counter() - t0
    if found is None:
        raise NoPathError(f"no path joins {start[0]}:{start[1]} to {end[0]}:{end[1]} in the graph")
    edges = found[0]
    # Recount by direct frame accounting: the reported figures never depend on a solver's sums.
    total, n_frames, dist = path_cost(edges, frames, steps, transitions, start, end, distance=distance, time=time,
                                      w_dist=w_dist, w_time=w_time)
    result = _assemble(edges, transitions, start, end, n_frames, dist, total, distance, time, w_dist, w_time)
    result.solver = {"name": solver, "seconds": seconds, **extra}
    return result


def _assemble(edges, transitions, start, end, frames, dist, total, distance, time, w_dist, w_time) -> PathResult:
    segments, seq, s0 = [], start[0], start[1]
    for k in edges:
        e = transitions[k]
        segments.append(Segment(seq, s0, e.m))
        seq, s0 = e.target, e.n + 1
    segments.append(Segment(seq, s0, end[1]))
    c_tran = float(sum(transitions[k].cost for k in edges))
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
        if e.source != seq or e.m < s0 or s0 >= frames[seq]:
            return None
        for f in range(s0, e.m):
            x += steps[seq][f]
        t += e.m - s0 + 1
        x += steps[e.target][e.n]
        c += e.cost
        seq, s0 = e.target, e.n + 1
    if seq != end[0] or end[1] < s0 or s0 >= frames[seq]:
        return None
    for f in range(s0, end[1]):
        x += steps[seq][f]
    t += end[1] - s0 + 1
    return (c + (w_dist * abs(x - distance) if distance is not None else 0.0)
            + (w_time * abs(t - time) if time is not None else 0.0)), t, x
