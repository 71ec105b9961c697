"""The optimal path as the chapter's integer program (Huang et al. 2009), solved by HiGHS.

Formulation. Every sequence contributes the frame positions where something can happen (the
start and end key-frames, the leave frame m - L of each transition out of it, the ready frame
n + L of each transition into it: ``surfanim.graph.problem``'s window rule), joined in frame
order by *chain* arcs; each transition is an arc from (from, m - L) to (to, n + L) playing the
frames of its window between them (without the window rule, (from, m) to (to, n + 1), one
frame). A path is a walk from the start position to the end
position, and with z_a the number of times it uses arc a:

    time = 1 + sum_transitions z_a t_a + sum_chains z_a (p' - p)        (frames, Eq. 16.5)
    dist = sum_transitions z_a x_a + sum_chains z_a (cum(p') - cum(p))   (Eq. 16.3)
    C_tran = sum_transitions z_a D_a                                     (Eq. 16.6)

(t_a, x_a the frames and metres a transition arc plays: 1 and step_to(n) without the window
rule), all linear in z, so C = C_tran + w_dist e_d + w_time e_t with e_d >= |dist - d_V| and
e_t >= |time - t_V| written as two inequalities each. Flow conservation (one unit out of the
start, into the end) makes z a walk plus closed loops; a loop that shares no position with the
walk could not be played, so after each solve every such component S of the used arcs gets the
cut  sum_{a inside S} z_a <= M sum_{a entering S} z_a  (M = the frame cap) and the program is
solved again, until the used arcs are connected. An Euler trail of the counts is then the path.
"""

from __future__ import annotations

import time as _time

import numpy as np

from surfanim.errors import SurfanimError
from surfanim.graph.problem import PathProblem, SolverResult, Targets, leave_frame, ready_frame, usable_transitions

__all__ = ["solve"]


def solve(problem: PathProblem, targets: Targets, *, time_limit: float = 600.0, max_rounds: int = 200) -> SolverResult:
    """The optimal path of ``problem`` under ``targets`` by the integer program on HiGHS.

    Parameters
    ----------
    problem : PathProblem
        From ``build_problem`` (its frames, cumulative metres, transitions and key-frames).
    targets : Targets
        ``frame_cap`` caps the walk's length (default 4 t_V + 1000 with a time target); it is
        also the big-M of the connectivity cuts.
    time_limit : float
        Seconds HiGHS may spend on each round.
    max_rounds : int
        Rounds of connectivity cuts before giving up.

    Returns
    -------
    SolverResult
        ``stats``: ``seconds`` and ``cuts`` (connectivity cuts added).

    Raises
    ------
    NoPathError
        When no path joins the key-frames (the program is infeasible).
    SurfanimError
        When HiGHS stops without proving optimality, or the used arcs are still disconnected
        after ``max_rounds`` rounds.
    """
    t0 = _time.perf_counter()
    found = _program(
        problem,
        targets.distance,
        targets.time,
        targets.w_dist,
        targets.w_time,
        targets.frame_cap,
        time_limit=time_limit,
        max_rounds=max_rounds,
    )
    seconds = _time.perf_counter() - t0
    if found is None:
        raise problem.no_path()
    edges, frames, metres, cuts = found
    return SolverResult(tuple(edges), frames, metres, {"seconds": seconds, "cuts": cuts})


def _position_graph(p: PathProblem):
    """Nodes (sequence, frame), arcs (tail, head, frames, metres, cost, transition id or -1).

    A transition's arc leaves from its window's first frame m - L (``leave_frame``) and lands
    on its target's ready frame (``ready_frame``), playing the frames between: w .. m, then
    n + 1 .. r - 1. A chain arc only runs forward, so a walk takes a transition only where the
    segment's ready frame is at or before its leave frame: the window rule, exactly (without
    ``p.windows`` w = m and r = n + 1, the plain graph).
    """
    names = list(p.frames)
    usable = usable_transitions(p.frames, p.transitions)
    leave = {k: leave_frame(p.transitions[k], p.windows) for k in usable}
    ready = {k: ready_frame(p.transitions[k], p.windows) for k in usable}
    # A window that starts before its source's frame 0 or readies past its target's last frame
    # fits in no segment.
    usable = [k for k in usable if leave[k] >= 0 and ready[k] < p.frames[p.transitions[k].target]]
    pos: dict[str, set[int]] = {s: set() for s in names}
    pos[p.start[0]].add(p.start[1])
    pos[p.end[0]].add(p.end[1])
    for k in usable:
        e = p.transitions[k]
        pos[e.source].add(leave[k])
        pos[e.target].add(ready[k])
    node: dict[tuple[str, int], int] = {}
    for s in names:
        for f in sorted(pos[s]):
            node[(s, f)] = len(node)
    tail, head, dt, dx, dc, tid = [], [], [], [], [], []
    for s in names:
        fs = sorted(pos[s])
        for a, b in zip(fs[:-1], fs[1:], strict=False):
            tail.append(node[(s, a)])
            head.append(node[(s, b)])
            dt.append(b - a)
            dx.append(p.cum[s][b] - p.cum[s][a])
            dc.append(0.0)
            tid.append(-1)
    for k in usable:
        e = p.transitions[k]
        src, dst, w, r = p.cum[e.source], p.cum[e.target], leave[k], ready[k]
        tail.append(node[(e.source, w)])
        head.append(node[(e.target, r)])
        dt.append(e.m - w + 1 + r - (e.n + 1))  # frames w .. m and n + 1 .. r - 1
        dx.append(src[e.m] - src[w] + p.entry_dx[k] + dst[r] - dst[e.n + 1])
        dc.append(float(e.cost))
        tid.append(k)
    return node, (
        np.array(tail, np.int64),
        np.array(head, np.int64),
        np.array(dt, np.float64),
        np.array(dx, np.float64),
        np.array(dc, np.float64),
        np.array(tid, np.int64),
    )


def _program(p: PathProblem, distance, time, w_dist, w_time, max_frames, *, time_limit: float, max_rounds: int):
    """(transition ids, frames, metres, cuts added) of the optimal path, or None."""
    # scipy.optimize takes about 0.4 s to import: only when this solver runs.
    import scipy.sparse as sp
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse.csgraph import connected_components

    node, (tail, head, dt, dx, dc, tid) = _position_graph(p)
    n_nodes, n_arcs = len(node), len(tail)
    src, dst = node[p.start], node[p.end]
    cap = max_frames if max_frames is not None else 4 * int(time) + 1000
    has_d, timed = distance is not None, time is not None
    # Variables: z (n_arcs, integer), e_d, e_t (continuous).
    n_var = n_arcs + 2
    cost = np.concatenate([dc, [w_dist if has_d else 0.0, w_time if timed else 0.0]])
    arcs = np.arange(n_arcs)
    inc = sp.csr_matrix(
        (
            np.concatenate([np.ones(n_arcs), -np.ones(n_arcs)]),
            (np.concatenate([tail, head]), np.concatenate([arcs, arcs])),
        ),
        shape=(n_nodes, n_var),
    )
    supply = np.zeros(n_nodes)
    supply[src] += 1.0
    supply[dst] -= 1.0
    rows = [LinearConstraint(inc, supply, supply)]
    time_row = np.concatenate([1.0 + 0 * dt, [0.0, 0.0]])
    time_row[:n_arcs] = dt  # chain arcs: p' - p frames; transition arcs: the frames they play
    rows.append(LinearConstraint(time_row[None], -np.inf, cap - 1))
    if has_d:
        r = np.concatenate([dx, [0.0, 0.0]])
        e = np.zeros(n_var)
        e[n_arcs] = 1.0
        rows.append(LinearConstraint(np.vstack([r - e, -r - e]), -np.inf, [distance, -distance]))
    if timed:
        e = np.zeros(n_var)
        e[n_arcs + 1] = 1.0
        # time = 1 + time_row . z
        rows.append(LinearConstraint(np.vstack([time_row - e, -time_row - e]), -np.inf, [time - 1, 1 - time]))
    integrality = np.concatenate([np.ones(n_arcs), [0, 0]])
    bounds = Bounds(np.zeros(n_var), np.concatenate([np.full(n_arcs, float(cap)), [np.inf, np.inf]]))
    cuts = 0
    for _ in range(max_rounds):
        res = milp(
            cost,
            constraints=rows,
            integrality=integrality,
            bounds=bounds,
            options={"mip_rel_gap": 0.0, "time_limit": time_limit, "disp": False},
        )
        if res.status == 2 or res.x is None:  # infeasible
            return None
        if res.status != 0:
            raise SurfanimError(f"HiGHS stopped without proving optimality: {res.message}")
        z = np.rint(res.x[:n_arcs]).astype(np.int64)
        used = z > 0
        g = sp.coo_matrix((np.ones(used.sum()), (tail[used], head[used])), shape=(n_nodes, n_nodes))
        n_comp, label = connected_components(g, directed=True, connection="weak")
        involved = np.zeros(n_comp, bool)
        involved[label[tail[used]]] = True
        loose = [c for c in np.flatnonzero(involved) if c != label[src]]
        if not loose:
            return _euler(z, tail, head, tid, src, dst, n_nodes), int(1 + dt @ z), float(dx @ z), cuts
        for comp in loose:
            inside = (label[tail] == comp) & (label[head] == comp)
            entering = (label[tail] != comp) & (label[head] == comp)
            row = np.zeros(n_var)
            row[:n_arcs] = inside.astype(float) - cap * entering.astype(float)
            rows.append(LinearConstraint(row[None], -np.inf, 0.0))
            cuts += 1
    raise SurfanimError(f"HiGHS path: still disconnected after {max_rounds} rounds of cuts")


def _euler(z, tail, head, tid, src, dst, n_nodes) -> list[int]:
    """Transition ids, in order, along an Euler trail of the arc counts from src to dst
    (Hierholzer's algorithm; the counts are connected and balanced by construction)."""
    out: list[list[int]] = [[] for _ in range(n_nodes)]
    for a in np.flatnonzero(z):
        out[tail[a]].extend([int(a)] * int(z[a]))
    stack, trail = [(src, -1)], []
    while stack:
        v, a_in = stack[-1]
        if out[v]:
            a = out[v].pop()
            stack.append((int(head[a]), a))
        else:
            stack.pop()
            if a_in >= 0:
                trail.append(a_in)
    trail.reverse()
    return [int(tid[a]) for a in trail if tid[a] >= 0]
