"""The optimal path through a Surface Motion Graph (chapter Eq. 16.1-16.7), exact.

``optimal_path`` builds one interval's problem (``surfanim.graph.problem``), hands it to the
chosen solver (``surfanim.solvers.SOLVERS``: ``"label"``, the default, or ``"milp"``) and
recounts the path the solver found with ``path_cost``: the reported figures never depend on a
solver's sums. See ``surfanim.graph.problem`` for the frame accounting and
``surfanim.solvers`` for the solvers.

Intervals between consecutive key-frames are independent (the key-frames are fixed), so a
path through K key-frames is K - 1 solves; the frame shared by two intervals counts once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from surfanim.graph.problem import Targets, build_problem, path_cost
from surfanim.graph.records import Segment, Transition
from surfanim.solvers import Solver, get_solver

__all__ = ["PathResult", "optimal_path", "path_cost"]


@dataclass(frozen=True, slots=True)
class PathResult:
    """The optimal path of one interval and its figures, by direct frame accounting.

    Attributes
    ----------
    segments : list of Segment
        In play order, from the start key-frame to the end key-frame.
    transitions : list of Transition
        The graph's transitions between consecutive segments, in order.
    frames : int
        Frames played, both key-frames included.
    distance : float
        Metres covered.
    cost : dict
        ``total``, ``transition``, ``distance`` and ``time``: C(P) and its three terms.
    solver : dict
        ``name``, ``windows`` (whether the blend windows were required to fit), ``seconds``
        and the solver's own counts (``labels`` or ``cuts``).
    """

    segments: list[Segment]
    transitions: list[Transition]
    frames: int
    distance: float
    cost: dict[str, float] = field(default_factory=dict)
    solver: dict[str, Any] = field(default_factory=dict)


def optimal_path(
    frames: dict[str, int],
    steps: dict[str, np.ndarray],
    transitions: list[Transition],
    start: tuple[str, int],
    end: tuple[str, int],
    *,
    distance: float | None = None,
    time: int | None = None,
    w_dist: float = 1 / 0.3,
    w_time: float = 1 / 10,
    solver: Solver = "label",
    max_frames: int | None = None,
    windows: bool = True,
) -> PathResult:
    """The path of least C(P) from key-frame ``start`` to key-frame ``end``.

    Parameters
    ----------
    frames, steps, transitions, start, end
        As for ``surfanim.graph.problem.build_problem`` (frame counts, per-frame ground steps
        in metres, the graph's transitions with non-negative costs, the two key-frames).
    distance : float, optional
        The soft distance target d_V, metres.
    time : int, optional
        The soft time target t_V, frames, both key-frames included.
    w_dist, w_time : float
        Cost per metre off ``distance``, per frame off ``time``.
    solver : {"label", "milp"}
        A key of ``surfanim.solvers.SOLVERS``.
    max_frames : int, optional
        Caps the path length (default: none with a time target, where the limit follows from
        the cost; 100,000 without).
    windows : bool
        Take a transition only where its blend window fits in the segments around it (the
        default; ``surfanim.graph.problem``), so concatenation never cuts; False: the plain
        accounting, any segment of at least one frame.

    Returns
    -------
    PathResult

    Raises
    ------
    InputError
        When a target or weight is out of range (see ``Targets``), ``steps`` does not fit
        ``frames``, a transition cost is negative, or ``solver`` names no solver.
    NoPathError
        When a key-frame is not a frame of a known sequence, or no path joins the two.
    SurfanimError
        When the solver gives up (the label search's memory budget, HiGHS unproven).
    """
    targets = Targets(distance, time, w_dist, w_time, max_frames)
    p = build_problem(frames, steps, transitions, start, end, windows=windows)
    found = get_solver(solver)(p, targets)
    edges = list(found.edges)
    # Recount by direct frame accounting: the reported figures never depend on a solver's sums.
    recount = path_cost(edges, frames, steps, transitions, start, end, targets, windows=windows)
    assert recount is not None, "solver returned transitions that do not form a path"
    return _assemble(
        edges, transitions, start, end, recount, targets, {"name": solver, "windows": windows, **found.stats}
    )


def _assemble(edges, transitions, start, end, recount, targets: Targets, solver: dict[str, Any]) -> PathResult:
    total, frames, dist = recount
    segments, seq, s0 = [], start[0], start[1]
    for k in edges:
        e = transitions[k]
        segments.append(Segment(seq, s0, e.m))
        seq, s0 = e.target, e.n + 1
    segments.append(Segment(seq, s0, end[1]))
    d_cost, t_cost = targets.penalties(dist, frames)
    cost = {
        "total": float(total),
        "transition": float(sum(transitions[k].cost for k in edges)),
        "distance": d_cost,
        "time": t_cost,
    }
    return PathResult(segments, [transitions[k] for k in edges], frames, float(dist), cost, solver)
