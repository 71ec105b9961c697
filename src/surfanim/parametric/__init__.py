"""4D Parametric Motion Graphs: parametric spaces, the graph of them and its controller."""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "build": ["build_parametric_graph", "read_layout"],
        "commands": ["Direction", "EnterSpace", "Jump", "SetParameter", "Speed", "Stop", "decode_command"],
        "controller": ["Controller", "Roles", "Status", "run_script"],
        "graph": ["ParametricGraph"],
        "script": ["check_script", "read_script"],
        "space": ["Space", "SpaceSpec", "build_space"],
    },
)
