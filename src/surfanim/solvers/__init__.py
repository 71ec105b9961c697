"""Exact solvers for the optimal path through a Surface Motion Graph, behind one interface.

Every solver is a function ``solve(problem, targets) -> SolverResult`` of a
:class:`~surfanim.graph.problem.PathProblem` (one interval between two key-frames) and its
:class:`~surfanim.graph.problem.Targets`, and raises :class:`~surfanim.errors.NoPathError`
when no path joins the key-frames. ``SOLVERS`` is the one table of them (``Solver`` names its
keys, for type checkers); ``surfanim.graph.path.optimal_path(..., solver=...)`` dispatches
through it and recounts the answer with the independent ``path_cost``, so adding a solver
touches this table only. Cross-checked in the tests against each other and against brute
force:

- ``"label"`` (default, :mod:`surfanim.solvers.label`): a label search over (state, frames
  played) with dominance and lower-bound pruning, in numba, run with a cost limit raised until
  a path under it exists.
- ``"milp"`` (:mod:`surfanim.solvers.milp`): the chapter's integer program (Huang et al.
  2009) on HiGHS: integer traversal counts on a graph of frame positions, time and distance
  linear in the counts, connectivity enforced by lazily added cuts.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal, get_args

from surfanim.errors import InputError
from surfanim.graph.problem import PathProblem, SolverResult, Targets
from surfanim.solvers import label, milp

__all__ = ["SOLVERS", "Solver", "SolverResult", "get_solver"]

#: The name of a solver: the keys of ``SOLVERS``.
Solver = Literal["label", "milp"]

#: Every solver, by name.
SOLVERS: dict[str, Callable[[PathProblem, Targets], SolverResult]] = {"label": label.solve, "milp": milp.solve}

if set(SOLVERS) != set(get_args(Solver)):  # the two lines above must list the same names
    raise ImportError(f"surfanim.solvers: Solver {get_args(Solver)} and SOLVERS {tuple(SOLVERS)} disagree")


def get_solver(name: str) -> Callable[[PathProblem, Targets], SolverResult]:
    """The ``solve`` function of the solver called ``name``.

    Raises
    ------
    InputError
        When no solver has that name.
    """
    try:
        return SOLVERS[name]
    except KeyError:
        raise InputError(f"unknown solver {name!r} (choose {' or '.join(SOLVERS)})") from None
