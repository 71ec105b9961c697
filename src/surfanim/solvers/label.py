"""The label-search solver (default): exact, numba (kernels in ``_label_kernels``).

A search over (state, frames played) of the problem's state graph with dominance and lower-bound
pruning (see ``_label_kernels``' docstring). It runs in passes with a cost limit: the first pass's
limit is the root's lower bound (times ``LIMIT_GROWTH``), raised by ``LIMIT_GROWTH`` while no
path is under it; the first path found under a limit is optimal, as everything pruned had a
lower bound at or above the limit.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from surfanim.cpu import numba_threads
from surfanim.errors import MemoryLimitError
from surfanim.graph.problem import PathProblem, SolverResult, Targets
from surfanim.memory import BUDGET_SHARE, available_memory, check_memory, format_bytes

__all__ = ["BIN_METRES", "LIMIT_GROWTH", "MAX_BINS", "MAX_BIN_ENTRIES", "solve"]

#: Binned bound (label search, distance and time targets): bins of at least this many metres,
#: at most ``MAX_BINS`` of them, and no table over ``MAX_BIN_ENTRIES`` entries (uint16) -
#: beyond that the search runs on the lambda bound alone.
BIN_METRES, MAX_BINS, MAX_BIN_ENTRIES = 0.25, 128, 1 << 27

#: Label search passes: the cost limit starts at the root's lower bound and grows by this
#: factor while no path is under it. A pass's work grows steeply with its limit (at 20
#: sequences and 500 frames: 32k labels at the optimum, 306k at 1.1x it, 6.6M at 1.25x), so
#: small steps from below beat a heuristic upper bound, which lands well above the optimum.
LIMIT_GROWTH = 1.05


def solve(problem: PathProblem, targets: Targets) -> SolverResult:
    """The optimal path of ``problem`` under ``targets`` by label search.

    Parameters
    ----------
    problem : PathProblem
        From ``build_problem``.
    targets : Targets

    Returns
    -------
    SolverResult
        ``stats``: ``seconds`` and ``labels`` (created over all passes).

    Raises
    ------
    NoPathError
        When no path joins the key-frames (within ``targets.frame_cap`` frames).
    MemoryLimitError
        When the bound tables do not fit in memory, or a pass would need more labels than memory allows (at most 2^25).
    """
    t0 = _time.perf_counter()
    found = _search(problem, targets.distance, targets.time, targets.w_dist, targets.w_time, targets.frame_cap)
    seconds = _time.perf_counter() - t0
    if found is None:
        raise problem.no_path()
    edges, frames, metres, labels = found
    return SolverResult(tuple(edges), frames, metres, {"seconds": seconds, "labels": labels})


#: The label store's most labels, and the least it is given before a search is refused.
MAX_LABELS = 1 << 25
MIN_LABELS = 1 << 20
#: Bytes per label at the store's peak: 5 int64 + 2 float64, times 1.5 while it doubles.
LABEL_BYTES = 84


def _search(p: PathProblem, distance, time, w_dist, w_time, cap):
    """(transition ids, frames, metres, labels created) of the optimal path, or None."""
    # The numba kernels load (and compile or read their cache) only when a path is searched,
    # so `import surfanim.solvers` stays light for the command line.
    from surfanim.solvers import _label_kernels as kernels

    has_d, timed = distance is not None, time is not None
    d = float(distance) if has_d else 0.0
    T = int(time) if timed else 0
    w_dist, w_time = float(w_dist), float(w_time)
    lo0u, lopu = kernels.untimed_bound_tables(p.states, w_dist)
    if not np.isfinite(lo0u[0]):
        return None  # the end key-frame cannot be reached at all
    lam, lolam = 0.0, np.zeros(len(lo0u))
    if has_d and not timed:
        lam, lolam = kernels.cost_per_metre_table(p.states, w_dist)
    labels = 0
    limit = None  # the pass's cost limit; None until the root bound is known
    reach = 1.0  # before that, how far past T (in cost units of time) the tables reach
    # lam = 0 first; then +-w_dist and fractions of it (see timed_bound_tables).
    lams = np.array(
        [0.0] + [sgn * w_dist * f for f in (1.0, 0.25, 0.0625, 0.015625) for sgn in (1, -1)] if has_d else [0.0]
    )
    tabs = _TimedTables(lams)
    while True:
        lo = np.zeros((1, 1, 1))
        t_cap = cap
        if timed:
            t_cap = _timed_cap(p, tabs, T, limit if limit is not None else reach, w_time, cap, has_d, d)
            assert tabs.tables is not None  # built on the first pass (tabs.cap starts at -1)
            lo = tabs.tables  # exact frame counts: a longer table serves a shorter cap
        # One argument for the kernels: the targets, this pass's cap and the tables.
        bounds = kernels.BoundTables(
            timed,
            T,
            has_d,
            d,
            w_dist,
            w_time,
            int(t_cap),
            lo,
            lams,
            lo0u,
            lopu,
            float(lam),
            lolam,
            tabs.binned,
            float(tabs.delta),
        )
        if limit is None:
            root = kernels._bound(0, p.pos.st_pos[0], 0, 0.0, 0.0, 1e300, bounds)
            if np.isfinite(root):
                limit = root * LIMIT_GROWTH + 1e-4
            elif cap is not None and t_cap >= cap:
                return None
            else:
                reach *= 4.0  # every path is longer than the tables reach: look further
            continue
        cost, n_frames, dist, arcs, n = _label_pass(p, bounds, limit, tabs.nbytes if timed else 0.0)
        labels += int(n)
        if np.isfinite(cost):
            return [int(p.states.arc_to[a]) - 1 for a in arcs], int(n_frames), float(dist), labels
        if cap is not None and t_cap >= cap and limit > 1e12:
            return None
        limit = limit * LIMIT_GROWTH + 1e-6


@dataclass
class _TimedTables:
    """The timed bound tables (per lam of ``lams``) the passes of one search share, rebuilt
    only when a pass needs a longer cap, with their binned bound (``delta`` 0: none)."""

    lams: np.ndarray
    tables: np.ndarray | None = None
    cap: int = -1
    nbytes: float = 0.0
    binned: np.ndarray = field(default_factory=lambda: np.zeros((1, 1, 1), np.uint16))
    delta: float = 0.0


def _timed_cap(p: PathProblem, tabs: _TimedTables, T: int, horizon: float, w_time: float, cap, has_d: bool, d: float):
    """This pass's frame cap for a path of ``T`` frames whose cost may reach ``horizon``, the
    tables in ``tabs`` (re)built where they do not reach it."""
    from surfanim.solvers import _label_kernels as kernels

    # A path longer than T + limit / w_time frames costs more than the limit by itself.
    t_cap = T + int(np.ceil(horizon / w_time)) + 1
    if cap is not None:
        t_cap = min(t_cap, cap)
    if t_cap <= tabs.cap:
        return t_cap
    # Built with room for the limit to double, so the next passes reuse them.
    build_cap = T + int(np.ceil(2 * horizon / w_time)) + 1
    if cap is not None:
        build_cap = min(build_cap, cap)
    t_cap = max(t_cap, build_cap)
    tabs.nbytes = 8.0 * len(p.pos.pos_fin_dt) * (t_cap + 1) * len(tabs.lams)
    check_memory(
        tabs.nbytes + LABEL_BYTES * MIN_LABELS,
        f"the path search over {t_cap} frames",
        "lower --frames, add a key-frame between the two, or try --solver milp",
    )
    tabs.tables = kernels.timed_bound_tables(p.pos, t_cap, tabs.lams)
    tabs.delta = max(BIN_METRES, (d + 1.0) / (MAX_BINS - 2)) if has_d else 0.0
    nb = int((d + 1.0) / tabs.delta) + 2 if has_d else 0  # beyond d + 1 m one open-ended bin
    if has_d and len(p.pos.pos_fin_dt) * (t_cap + 1) * nb <= MAX_BIN_ENTRIES:
        with numba_threads():  # parallel: as many threads as cores are free now
            tabs.binned = kernels.binned_tables(p.pos, t_cap, tabs.delta, nb)
    else:
        tabs.binned, tabs.delta = np.zeros((1, 1, 1), np.uint16), 0.0
    tabs.cap = t_cap
    return t_cap


def _label_pass(p: PathProblem, bounds, limit: float, tables_bytes: float):
    """One label search under the cost ``limit``: (cost, frames, metres, arcs, labels made)."""
    from surfanim.solvers import _label_kernels as kernels

    # The label store may grow into the memory the tables leave (up to MAX_LABELS).
    room = BUDGET_SHARE * available_memory() - tables_bytes
    max_labels = int(min(MAX_LABELS, max(MIN_LABELS, room / LABEL_BYTES)))
    # Its bucket loops are parallel: the thread count is chosen again each pass, so a pass
    # that starts after another program does takes one thread (``surfanim.cpu``).
    with numba_threads():
        cost, n_frames, dist, arcs, n = kernels.label_search(p.states, p.pos.st_pos, bounds, limit, max_labels)
    if n < 0:
        raise MemoryLimitError(
            f"the path search outgrew its memory budget ({max_labels} labels, "
            f"{format_bytes(max_labels * LABEL_BYTES)}): add a key-frame between the two, loosen a target, "
            "or try --solver milp"
        )
    return cost, n_frames, dist, arcs, n
