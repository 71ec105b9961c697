# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.graph.build import build_graph as build_graph
from surfanim.graph.build import export_similarity as export_similarity
from surfanim.graph.motion_graph import SurfaceMotionGraph as SurfaceMotionGraph
from surfanim.graph.path import PathResult as PathResult
from surfanim.graph.path import optimal_path as optimal_path
from surfanim.graph.plots import plot_graph as plot_graph
from surfanim.graph.plots import plot_similarity as plot_similarity
from surfanim.graph.problem import Targets as Targets
from surfanim.graph.problem import build_problem as build_problem
from surfanim.graph.problem import path_cost as path_cost
from surfanim.graph.records import Segment as Segment
from surfanim.graph.records import Transition as Transition
from surfanim.graph.transitions import TransitionParams as TransitionParams
from surfanim.graph.transitions import find_transitions as find_transitions

__all__ = [
    "PathResult",
    "Segment",
    "SurfaceMotionGraph",
    "Targets",
    "Transition",
    "TransitionParams",
    "build_graph",
    "build_problem",
    "export_similarity",
    "find_transitions",
    "optimal_path",
    "path_cost",
    "plot_graph",
    "plot_similarity",
]
