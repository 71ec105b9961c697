"""Exact label search for the optimal Surface Motion Graph path (numba kernels).

The problem arrives as a small graph of *states*: state 0 is the start key-frame, state
1 + k means "just took transition k" (the next segment starts at frame n_k + 1 of its target).
An arc a from state s to state 1 + k' is "play the current sequence up to frame m_k', then take
transition k'": it adds ``dt`` frames, ``dx`` metres and ``dc`` transition cost, all
non-negative, ``dt >= 1``. From a state the path may instead finish at the end key-frame
(``fin_dt >= 0``: frames and metres ``fin_dt``, ``fin_dx``).

Because every arc plays at least one frame, (state, frames played) is a DAG: labels are
expanded bucket by bucket in increasing frame count, so no priority queue is needed. A label is
kept only while
- its lower bound is below the limit (the incumbent, or the pass's limit set by
  ``surfanim.solvers.label``): c + min over remaining frame counts r of [w_t |t + r - T| + max
  over lambda of (lambda (x - d) + L_lambda(r))], L_lambda(r) the least c + lambda x of any
  completion playing exactly r frames (tables from a backward DP over r on the position graph
  of ``surfanim.graph.problem.PositionGraph``, for a few lambda in [-w_d, w_d], 0 included); for every |lambda| <= w_d, c + w_d |x - d| >= c + lambda (x - d),
  so this never exceeds the true remaining cost; with a distance target also the least cost
  of a completion of r frames whose metres fall in the bin of d - x (``binned_tables``);
- no other label at the same state (and, with a time target, the same frame count) has
  c' + w_d |x - x'| <= c: whatever completes the one completes the other, no worse.
Both rules only drop labels that cannot be strictly better than one kept, so the incumbent at
the end is optimal.
"""

from __future__ import annotations

import heapq
from typing import NamedTuple

import numpy as np
from numba import njit, prange

__all__ = [
    "BoundTables",
    "binned_tables",
    "cost_per_metre_table",
    "label_search",
    "timed_bound_tables",
    "untimed_bound_tables",
]

INF = np.inf


class BoundTables(NamedTuple):
    """Everything a label's lower bound (``_bound``) reads besides the label itself: the targets
    in kernel form and the tables of one pass, one argument of the kernels (numba takes a
    named tuple of arrays and scalars as one typed argument).

    ``lo`` and ``binned`` may reach further than ``t_cap`` (exact frame counts: a longer table
    serves a shorter cap); P is the number of positions (``PositionGraph``), J of lambdas.
    """

    timed: bool  # a time target is set
    T: int  # the time target, frames (0 without one)
    has_d: bool  # a distance target is set
    d: float  # the distance target, metres (0.0 without one)
    w_d: float  # cost per metre off d
    w_t: float  # cost per frame off T
    t_cap: int  # the longest path this pass considers, frames
    lo: np.ndarray  # (P, >= t_cap + 1, J) float64 ``timed_bound_tables``; (1, 1, 1) zeros without a time target
    lams: np.ndarray  # (J,) float64, lams[0] == 0
    lo0u: np.ndarray  # (n_states,) float64 least transition cost of any completion (``untimed_bound_tables``)
    lopu: np.ndarray  # (n_states,) float64 least c + w_d x of any completion
    lam: float  # least cost per metre of any loop (``cost_per_metre_table``); 0.0 unless only d is set
    lolam: np.ndarray  # (n_states,) float64 its table of min(c - lam x)
    binned: np.ndarray  # (P, >= t_cap + 1, nb) uint16 ``binned_tables``; (1, 1, 1) when delta is 0
    delta: float  # bin width of ``binned``, metres; 0.0: no binned bound


@njit(cache=True)
def _entry_slot(s, r, pos_grp, pos_s0, grp_m, ring):
    """Ring slot of the group row that position s reads with r frames to play: its first group
    at or after its entry frame, at tau = r + s0; -1 when it has none or r frames cannot reach
    that group's exit."""
    g = pos_grp[s]
    if g < 0:
        return -1
    tau = r + pos_s0[s]
    if tau - grp_m[g] - 1 < 0:
        return -1
    return tau % ring


@njit(cache=True)
def _later_row(g, r, grp_m, grp_prev):
    """The group after g (a later exit frame) whose row for the same tau = r + m_g + 1 group g
    starts from (the suffix minimum), or -1 when there is none or that row does not exist yet."""
    pg = grp_prev[g]
    if pg < 0 or r + grp_m[g] - grp_m[pg] < 0:
        return -1
    return pg


@njit(cache=True)
def timed_bound_tables(pos, t_cap, lams):
    """For each lam in ``lams`` (``|lam| <= w_d``), the least c + lam x of a completion from
    each position of ``pos`` (a ``PositionGraph``) playing exactly r frames, r = 0 .. t_cap:
    ``(n_positions, t_cap + 1, len(lams))`` float64, inf where impossible. lam = 0 is the least transition cost; lam = +-w_d bound the metres
    a completion can cover; the lams between tighten the bound where covering a distance in a
    given time needs costly transitions.

    Built on the position graph (``surfanim.graph.problem.PositionGraph``): Q[g, tau] = least
    c + lam xi over the completions leaving by group g or a later one, in the sequence's
    absolute coordinates, kept for ``ring`` steps; a state at s0 reads Q[its group, r + s0]
    - lam cum[s0]. Exact: shifting c + lam x by a constant loses nothing."""
    grp_m, grp_prev, grp_ptr = pos.grp_m, pos.grp_prev, pos.grp_ptr
    ex_pos, ex_x, ex_dc = pos.ex_pos, pos.ex_x, pos.ex_dc
    pos_grp, pos_s0, pos_cum, ring = pos.pos_grp, pos.pos_s0, pos.pos_cum, pos.ring
    pos_fin_dt, pos_fin_dx = pos.pos_fin_dt, pos.pos_fin_dx
    n = len(pos_fin_dt)
    J = len(lams)
    G = len(grp_m)
    lo = np.full((n, t_cap + 1, J), INF)
    Q = np.full((G, ring, J), INF)
    for r in range(t_cap + 1):
        for s in range(n):
            if pos_fin_dt[s] == r:
                for j in range(J):
                    lo[s, r, j] = min(lo[s, r, j], lams[j] * pos_fin_dx[s])
            slot = _entry_slot(s, r, pos_grp, pos_s0, grp_m, ring)
            if slot < 0:
                continue
            g = pos_grp[s]
            if Q[g, slot, 0] == INF:
                continue
            for j in range(J):
                v = Q[g, slot, j] - lams[j] * pos_cum[s]
                if v < lo[s, r, j]:
                    lo[s, r, j] = v
        # Row tau = r + m_g + 1 of every group: its exits lead to completions of r frames.
        for g in range(G):
            slot = (r + grp_m[g] + 1) % ring
            pg = _later_row(g, r, grp_m, grp_prev)
            for j in range(J):
                Q[g, slot, j] = INF
            if pg >= 0:
                for j in range(J):
                    Q[g, slot, j] = Q[pg, slot, j]
            for e in range(grp_ptr[g], grp_ptr[g + 1]):
                s2 = ex_pos[e]
                if lo[s2, r, 0] == INF:
                    continue
                for j in range(J):
                    v = ex_dc[e] + lams[j] * ex_x[e] + lo[s2, r, j]
                    if v < Q[g, slot, j]:
                        Q[g, slot, j] = v
    return lo


@njit(cache=True)
def untimed_bound_tables(states, w_d):
    """Least c and c + w_d x of any completion from each state of ``states`` (a
    ``StateGraph``): two ``(n_states,)`` float64, inf where the end cannot be reached
    (Bellman-Ford; every arc weight is non-negative, so it settles in at most n_states sweeps)."""
    arc_ptr, arc_to, arc_dx = states.arc_ptr, states.arc_to, states.arc_dx
    arc_dc, fin_dt, fin_dx = states.arc_dc, states.fin_dt, states.fin_dx
    n = len(fin_dt)
    lo0 = np.full(n, INF)
    lop = np.full(n, INF)
    for s in range(n):
        if fin_dt[s] >= 0:
            lo0[s] = 0.0
            lop[s] = w_d * fin_dx[s]
    for _ in range(n + 1):
        changed = False
        for s in range(n):
            for a in range(arc_ptr[s], arc_ptr[s + 1]):
                s2 = arc_to[a]
                if lo0[s2] == INF:
                    continue
                v0 = arc_dc[a] + lo0[s2]
                vp = arc_dc[a] + w_d * arc_dx[a] + lop[s2]
                if v0 < lo0[s]:
                    lo0[s] = v0
                    changed = True
                if vp < lop[s]:
                    lop[s] = vp
                    changed = True
        if not changed:
            break
    return lo0, lop


@njit(cache=True)
def _ratio_table(states, lam):
    """min over completions of (c - lam x) per state, or an empty array when a cycle makes it
    unbounded (c - lam x < 0 around some loop)."""
    arc_ptr, arc_to, arc_dx = states.arc_ptr, states.arc_to, states.arc_dx
    arc_dc, fin_dt, fin_dx = states.arc_dc, states.fin_dt, states.fin_dx
    n = len(fin_dt)
    lo = np.full(n, INF)
    for s in range(n):
        if fin_dt[s] >= 0:
            lo[s] = -lam * fin_dx[s]
    for _ in range(n + 1):
        changed = False
        for s in range(n):
            for a in range(arc_ptr[s], arc_ptr[s + 1]):
                s2 = arc_to[a]
                if lo[s2] == INF:
                    continue
                v = arc_dc[a] - lam * arc_dx[a] + lo[s2]
                if v < lo[s] - 1e-12:
                    lo[s] = v
                    changed = True
        if not changed:
            return lo
    return np.empty(0)


def cost_per_metre_table(states, w_d, iterations=30):
    """The largest lam in [0, w_d] (to a bisection tolerance, rounded down) for which no
    loop of ``states`` (a ``StateGraph``) travels at less than lam cost per metre, and its
    ``(n_states,)`` float64 table min(c - lam x) per state.

    Every remaining metre short of the distance target then costs at least lam, so
    c + lam (d - x) + table[s] is a lower bound for a label at state s without a time target.
    """
    lo_lam, hi_lam = 0.0, float(w_d)
    best = _ratio_table(states, 0.0)
    top = _ratio_table(states, hi_lam)
    if len(top):
        return hi_lam, top
    for _ in range(iterations):
        mid = 0.5 * (lo_lam + hi_lam)
        t = _ratio_table(states, mid)
        if len(t):
            lo_lam, best = mid, t
        else:
            hi_lam = mid
    return lo_lam, best


@njit(cache=True)
def _bound(s, row, t, x, c, limit, bounds):
    """Lower bound on the cost of any path through a label at state s (table row ``row``)
    with t frames, x metres and cost c so far; ``limit`` narrows the frame counts looked at
    (a bound at or above it is all that matters). ``bounds``: the ``BoundTables``."""
    timed, T, has_d, d = bounds.timed, bounds.T, bounds.has_d, bounds.d
    w_d, w_t, t_cap = bounds.w_d, bounds.w_t, bounds.t_cap
    lo, lams, lo0u, lopu = bounds.lo, bounds.lams, bounds.lo0u, bounds.lopu
    lam, lolam, binned, delta = bounds.lam, bounds.lolam, bounds.binned, bounds.delta
    if not timed:
        v = lo0u[s]
        if has_d:
            v = max(v, w_d * (x - d) + lopu[s], lam * (d - x) + lolam[s])
        return c + v
    # Only remaining frame counts whose time penalty alone stays under the limit can matter.
    slack = (limit - c) / w_t
    if slack < 0:
        return INF
    k = int(min(slack, t_cap)) + 1
    r_lo = max(0, T - t - k)
    r_hi = min(t_cap - t, T - t + k)
    best = INF
    J = len(lams) if has_d else 1
    for r in range(r_lo, r_hi + 1):
        if lo[row, r, 0] == INF:
            continue
        v = -INF
        for j in range(J):  # lams[0] is 0: the plain transition cost
            v = max(v, lams[j] * (x - d) + lo[row, r, j])
        if delta > 0.0 and r < binned.shape[1]:  # the binned table may stop short of t_cap
            v = max(v, _binned_term(binned, row, r, d - x, (limit - c) / w_d, delta, w_d))
        v += w_t * abs(t + r - T)
        if v < best:
            best = v
    return c + best


@njit(cache=True, parallel=True)
def binned_tables(pos, t_cap, delta, nb):
    """Least transition cost of a completion from each state playing exactly r frames with
    its metres in bin b = [b delta, (b + 1) delta) (the last bin open-ended), per position of
    ``pos`` (a ``PositionGraph``):
    ``(n_positions, t_cap + 1, nb) uint16`` in quanta of ``_Q_UNIT`` rounded down (costs from
    ``_Q_MAX`` quanta on saturate there, ``_Q_NONE`` where no completion): half the memory of
    float32, which is what building it costs.

    Built on the position graph like ``timed_bound_tables``, with the group rows binned in the
    sequence's absolute metres xi. Metres are known only to a bin, so each shift (exit: +X_e,
    entry: -cum[s0]) lands an entry on the two bins its interval overlaps; every completion is
    thus counted in its true bin (and maybe a neighbour or two), which keeps every entry a
    lower bound of the least cost in its bin. Completions already in the open last bin stay
    there whatever the shift (a row's ``tail``). Unlike the lambda tables this sees that
    covering d metres in r frames may need costly transitions even when going shorter and
    going further are both cheap."""
    grp_m, grp_prev, grp_ptr = pos.grp_m, pos.grp_prev, pos.grp_ptr
    ex_pos, ex_x, ex_dc = pos.ex_pos, pos.ex_x, pos.ex_dc
    pos_grp, pos_s0, pos_cum, ring = pos.pos_grp, pos.pos_s0, pos.pos_cum, pos.ring
    pos_fin_dt, pos_fin_dx = pos.pos_fin_dt, pos.pos_fin_dx
    n = len(pos_fin_dt)
    G = len(grp_m)
    last = nb - 1
    none = _Q_NONE
    B = np.full((n, t_cap + 1, nb), none, np.uint16)
    # The finite entries of B[s, r] lie in bins first .. final: loops visit only those.
    first = np.full((n, t_cap + 1), nb, np.int64)
    final = np.full((n, t_cap + 1), -1, np.int64)
    nq = int(ex_x.max() / delta) + nb + 2 if len(ex_x) else 1
    Q = np.full((G, ring, nq), none, np.uint16)
    q_first = np.full((G, ring), nq, np.int64)
    q_final = np.full((G, ring), -1, np.int64)
    tail = np.full((G, ring), none, np.uint16)
    for r in range(t_cap + 1):
        for s in prange(n):
            if pos_fin_dt[s] == r:
                b = min(int(pos_fin_dx[s] / delta), last)
                B[s, r, b] = 0
                first[s, r] = min(first[s, r], b)
                final[s, r] = max(final[s, r], b)
            slot = _entry_slot(s, r, pos_grp, pos_s0, grp_m, ring)
            if slot < 0:
                continue
            g = pos_grp[s]
            if tail[g, slot] < B[s, r, last]:
                B[s, r, last] = tail[g, slot]
                final[s, r] = last
                first[s, r] = min(first[s, r], last)
            shift = pos_cum[s] / delta
            for q in range(q_first[g, slot], q_final[g, slot] + 1):
                v = Q[g, slot, q]
                if v == none:
                    continue
                lo_f = q - shift  # the bin's lower edge in the state's metres, in bins
                b0 = min(int(np.floor(lo_f)) if lo_f > 0 else 0, last)
                b1 = min(b0 + 1, last)
                if v < B[s, r, b0]:
                    B[s, r, b0] = v
                if v < B[s, r, b1]:
                    B[s, r, b1] = v
                first[s, r] = min(first[s, r], b0)
                final[s, r] = max(final[s, r], b1)
        # Row tau = r + m_g + 1 of every group: its exits lead to completions of r frames.
        for g in prange(G):
            slot = (r + grp_m[g] + 1) % ring
            pg = _later_row(g, r, grp_m, grp_prev)
            for q in range(q_first[g, slot], q_final[g, slot] + 1):
                Q[g, slot, q] = none
            q_first[g, slot], q_final[g, slot], tail[g, slot] = nq, -1, none
            if pg >= 0:
                for q in range(q_first[pg, slot], q_final[pg, slot] + 1):
                    Q[g, slot, q] = Q[pg, slot, q]
                q_first[g, slot], q_final[g, slot], tail[g, slot] = q_first[pg, slot], q_final[pg, slot], tail[pg, slot]
            for e in range(grp_ptr[g], grp_ptr[g + 1]):
                s2 = ex_pos[e]
                if final[s2, r] < 0:
                    continue
                # Costs in whole quanta, rounded down: every entry stays a lower bound.
                dq = int(ex_dc[e] / _Q_UNIT)
                shift = ex_x[e] / delta
                for b in range(first[s2, r], final[s2, r] + 1):
                    v = B[s2, r, b]
                    if v == none:
                        continue
                    v = np.uint16(min(int(v) + dq, _Q_MAX))
                    if b == last:
                        if v < tail[g, slot]:
                            tail[g, slot] = v
                        continue
                    q0 = int(b + shift)
                    if v < Q[g, slot, q0]:
                        Q[g, slot, q0] = v
                    if v < Q[g, slot, q0 + 1]:
                        Q[g, slot, q0 + 1] = v
                    q_first[g, slot] = min(q_first[g, slot], q0)
                    q_final[g, slot] = max(q_final[g, slot], q0 + 1)
    return B


#: Binned-table cost quantum (cost units) and its largest and "no completion" codes. Rounding
#: down at every step keeps each entry a lower bound; a saturated entry means "at least
#: _Q_MAX quanta", still a bound.
_Q_UNIT = 2.0 / 65534
_Q_MAX = 65534
_Q_NONE = np.uint16(65535)


@njit(cache=True)
def _binned_term(B, s, r, need, margin, delta, w_d):
    """min over bins of B + w_d * (distance from ``need`` metres to the bin); only bins within
    ``margin`` metres can come in under the limit."""
    nb = B.shape[2]
    if margin < 0:
        return INF
    margin = min(margin, nb * delta + abs(need))  # no wider than every bin (and no overflow)
    b_lo = max(0, int((need - margin) / delta)) if need - margin > 0 else 0
    b_hi = min(nb - 1, int((need + margin) / delta)) if need + margin > 0 else -1
    best = INF
    for b in range(b_lo, b_hi + 1):
        q = B[s, r, b]
        if q == _Q_NONE:
            continue
        v = q * _Q_UNIT
        lo_edge = b * delta
        gap = 0.0
        if need < lo_edge:
            gap = lo_edge - need
        elif b < nb - 1 and need > lo_edge + delta:
            gap = need - lo_edge - delta
        v = v + w_d * gap
        if v < best:
            best = v
    return best


@njit(cache=True)
def _final_cost(c, xf, tf, bounds):
    """C(P) of a finished path: transition cost c, xf metres, tf frames (``bounds``: BoundTables)."""
    cost = c
    if bounds.has_d:
        cost += bounds.w_d * abs(xf - bounds.d)
    if bounds.timed:
        cost += bounds.w_t * abs(tf - bounds.T)
    return cost


@njit(cache=True)
def _trace(l_parent, l_arc, best_id):
    depth = 0
    p = best_id
    while l_parent[p] >= 0:
        depth += 1
        p = l_parent[p]
    arcs = np.empty(depth, np.int64)
    p = best_id
    for i in range(depth - 1, -1, -1):
        arcs[i] = l_arc[p]
        p = l_parent[p]
    return arcs


# Label store: one int64 row (state, frames, parent label, arc taken, next label in the same
# frame bucket) and one float64 row (metres, cost) per label.
_S, _T, _PARENT, _ARC, _NEXT = 0, 1, 2, 3, 4
_X, _C = 0, 1


@njit(cache=True)
def _push(li, lf, n, state, t, x, c, parent, arc, max_labels):
    """Append a label as row n, doubling the store when full; returns the (possibly new)
    arrays, or empty ones when the store may not grow past ``max_labels``."""
    if n == len(li):
        if n >= max_labels:
            return np.empty((0, 5), np.int64), np.empty((0, 2))
        grown_i = np.empty((2 * n, 5), np.int64)
        grown_f = np.empty((2 * n, 2))
        grown_i[:n] = li
        grown_f[:n] = lf
        li, lf = grown_i, grown_f
    li[n, _S], li[n, _T], li[n, _PARENT], li[n, _ARC], li[n, _NEXT] = state, t, parent, arc, -1
    lf[n, _X], lf[n, _C] = x, c
    return li, lf


@njit(cache=True, parallel=True)
def _bucket_bounds(kept, li, lf, st_pos, states, t, limit, bounds):
    """For labels ``kept`` (all at frame count t): whether each one's bound is under ``limit``
    and, flattened per label from ``offs``, whether each of its children's is."""
    arc_ptr, arc_to, arc_dt, arc_dx, arc_dc = states.arc_ptr, states.arc_to, states.arc_dt, states.arc_dx, states.arc_dc
    t_cap = bounds.t_cap
    n = len(kept)
    offs = np.zeros(n + 1, np.int64)
    for i in range(n):
        s = li[kept[i], _S]
        offs[i + 1] = offs[i] + arc_ptr[s + 1] - arc_ptr[s]
    own_ok = np.zeros(n, np.bool_)
    child_ok = np.zeros(offs[n], np.bool_)
    for i in prange(n):
        lid = kept[i]
        s, x, c = li[lid, _S], lf[lid, _X], lf[lid, _C]
        if _bound(s, st_pos[s], t, x, c, limit, bounds) >= limit:
            continue
        own_ok[i] = True
        for a in range(arc_ptr[s], arc_ptr[s + 1]):
            t2 = t + arc_dt[a]
            if t2 > t_cap:
                continue
            s2 = arc_to[a]
            child_ok[offs[i] + a - arc_ptr[s]] = (
                _bound(s2, st_pos[s2], t2, x + arc_dx[a], c + arc_dc[a], limit, bounds) < limit
            )
    return own_ok, child_ok, offs


@njit(cache=True)
def label_search(states, st_pos, bounds, limit, max_labels=1 << 25):
    """Best path of cost < ``limit`` through ``states`` (a ``StateGraph``; ``st_pos`` maps its
    states to the table rows of ``bounds``, the pass's ``BoundTables``). Returns (cost, frames,
    metres, arcs taken in order, labels created); cost is inf when no path is cheaper than
    ``limit``, and labels is -1 when the search would need more than ``max_labels`` labels
    (56 bytes each).

    With a time target, labels are processed bucket by bucket of frames played; each bucket's
    labels are sorted by (state, metres) and the cone-dominated ones dropped in two sweeps (in
    a set sorted by x, only a label's neighbours can dominate it, so a running minimum of
    c -+ w_d x suffices). Without one, frames do not matter and metres never decrease, so
    labels are processed in order of metres (a heap) and a label is dominated when an earlier
    one at its state has c' - w_d x' <= c - w_d x.
    """
    arc_ptr, arc_to, arc_dt, arc_dx, arc_dc = states.arc_ptr, states.arc_to, states.arc_dt, states.arc_dx, states.arc_dc
    fin_dt, fin_dx = states.fin_dt, states.fin_dx
    timed, has_d, w_d, t_cap = bounds.timed, bounds.has_d, bounds.w_d, bounds.t_cap
    n_states = len(fin_dt)
    li = np.empty((1 << 14, 5), np.int64)
    lf = np.empty((1 << 14, 2))
    li, lf = _push(li, lf, 0, 0, 0, 0.0, 0.0, -1, -1, max_labels)
    n_labels = 1
    wd = w_d if has_d else 0.0
    best = limit
    best_id = -1
    best_t = 0
    best_x = 0.0

    if timed:
        head = np.full(t_cap + 1, -1, np.int64)
        head[0] = 0
        # Per (state, frames) the cheapest label so far: a quick dominance check on insertion.
        key_best = np.full(n_states * (t_cap + 1), -1, np.int64)
        for t in range(t_cap + 1):
            n_b = 0
            lid = head[t]
            while lid >= 0:
                n_b += 1
                lid = li[lid, _NEXT]
            if n_b == 0:
                continue
            ids = np.empty(n_b, np.int64)
            lid = head[t]
            for i in range(n_b):
                ids[i] = lid
                lid = li[lid, _NEXT]
            ids = ids[np.argsort(lf[ids, _X], kind="mergesort")]
            ids = ids[np.argsort(li[ids, _S], kind="mergesort")]
            keep = np.ones(n_b, np.bool_)
            g0 = 0
            while g0 < n_b:
                g1 = g0
                while g1 < n_b and li[ids[g1], _S] == li[ids[g0], _S]:
                    g1 += 1
                run = INF  # min over earlier (left) labels of c - w x
                for i in range(g0, g1):
                    q = ids[i]
                    if run + wd * lf[q, _X] <= lf[q, _C]:
                        keep[i] = False
                    else:
                        run = min(run, lf[q, _C] - wd * lf[q, _X])
                run = INF  # min over later (right) labels of c + w x, kept ones only
                for i in range(g1 - 1, g0 - 1, -1):
                    q = ids[i]
                    if not keep[i]:
                        continue
                    if run - wd * lf[q, _X] < lf[q, _C]:  # strict: of two equal labels keep the left one
                        keep[i] = False
                    else:
                        run = min(run, lf[q, _C] + wd * lf[q, _X])
                g0 = g1
            kept = ids[keep]
            # The bounds (most of the work) for the bucket's labels and all their children at
            # once, in parallel, against the limit as it stands; the pushes then run in order.
            # A bound computed with a higher limit only prunes less, so this stays exact.
            own_ok, child_ok, offs = _bucket_bounds(kept, li, lf, st_pos, states, t, best, bounds)
            for i in range(len(kept)):
                if not own_ok[i]:
                    continue
                lid = kept[i]
                s, x, c = li[lid, _S], lf[lid, _X], lf[lid, _C]
                if fin_dt[s] >= 0:
                    cost = _final_cost(c, x + fin_dx[s], t + fin_dt[s], bounds)
                    if cost < best:
                        best, best_id, best_t, best_x = cost, lid, t + fin_dt[s], x + fin_dx[s]
                for a in range(arc_ptr[s], arc_ptr[s + 1]):
                    if not child_ok[offs[i] + a - arc_ptr[s]]:
                        continue
                    t2 = t + arc_dt[a]
                    s2 = arc_to[a]
                    x2 = x + arc_dx[a]
                    c2 = c + arc_dc[a]
                    key = s2 * (t_cap + 1) + t2
                    kb = key_best[key]
                    if kb >= 0 and lf[kb, _C] + wd * abs(x2 - lf[kb, _X]) <= c2:
                        continue
                    li, lf = _push(li, lf, n_labels, s2, t2, x2, c2, lid, a, max_labels)
                    if len(li) == 0:
                        return INF, 0, 0.0, np.empty(0, np.int64), -1
                    li[n_labels, _NEXT] = head[t2]
                    head[t2] = n_labels
                    if kb < 0 or c2 < lf[kb, _C]:
                        key_best[key] = n_labels
                    n_labels += 1
    else:
        heap = [(0.0, np.int64(0))]
        left = np.full(n_states, INF)  # per state, min of c - w x over labels processed so far
        while len(heap):
            x, lid = heapq.heappop(heap)
            s, t, c = li[lid, _S], li[lid, _T], lf[lid, _C]
            if left[s] <= c - wd * x:
                continue
            left[s] = c - wd * x
            if _bound(s, st_pos[s], t, x, c, best, bounds) >= best:
                continue
            if fin_dt[s] >= 0:
                cost = _final_cost(c, x + fin_dx[s], t + fin_dt[s], bounds)
                if cost < best:
                    best, best_id, best_t, best_x = cost, int(lid), t + fin_dt[s], x + fin_dx[s]
            for a in range(arc_ptr[s], arc_ptr[s + 1]):
                t2 = t + arc_dt[a]
                if t2 > t_cap:
                    continue
                s2 = arc_to[a]
                x2 = x + arc_dx[a]
                c2 = c + arc_dc[a]
                if left[s2] <= c2 - wd * x2:
                    continue
                if _bound(s2, st_pos[s2], t2, x2, c2, best, bounds) >= best:
                    continue
                li, lf = _push(li, lf, n_labels, s2, t2, x2, c2, lid, a, max_labels)
                if len(li) == 0:
                    return INF, 0, 0.0, np.empty(0, np.int64), -1
                heapq.heappush(heap, (x2, np.int64(n_labels)))
                n_labels += 1
    if best_id < 0:
        return INF, 0, 0.0, np.empty(0, np.int64), n_labels
    return best, best_t, best_x, _trace(li[:, _PARENT], li[:, _ARC], best_id), n_labels
