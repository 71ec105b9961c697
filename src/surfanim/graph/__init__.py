"""Surface Motion Graphs: the stages that build one, the graph, and its optimal paths."""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "build": ["build_graph", "export_similarity"],
        "motion_graph": ["SurfaceMotionGraph"],
        "path": ["PathResult", "optimal_path"],
        "plots": ["plot_graph", "plot_similarity"],
        "problem": ["Targets", "build_problem", "path_cost"],
        "records": ["Segment", "Transition"],
        "transitions": ["TransitionParams", "find_transitions"],
    },
)
