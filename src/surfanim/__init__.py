"""surfanim: surface-based character animation from 4D video.

The front door (see the README's Python section)::

    import surfanim

    db = surfanim.build_studio()                       # or surfanim.load_database("mydb")
    dist, angle = surfanim.similarity(db)              # (N, N) shape dissimilarity, best turn
    graph = surfanim.SurfaceMotionGraph.from_database(db)
    result = surfanim.synthesize(db, [("stand", 0), ("hit", 45)], distance=10, frames=250)
    mesh = surfanim.blend(meshes, [0.3, 0.7], faces=faces)  # the callable surfanim.blend package

The core (data model, store, mesh I/O) imports only numpy; everything else is imported when
first used, so ``import surfanim`` is fast.
"""

from surfanim._lazy import attach
from surfanim.data.database import Database
from surfanim.data.sequence import MeshSequence
from surfanim.errors import (
    DuplicateSequenceError,
    InputError,
    InvalidMeshError,
    NoPathError,
    ParameterError,
    RenderError,
    StoreError,
    StoreLockedError,
    SurfanimError,
    TopologyMismatchError,
    UnknownSequenceError,
)

__version__ = "0.1.0"

__getattr__, __dir__, _lazy_all = attach(
    __name__,
    {
        "api": ["similarity", "synthesize", "transitions"],
        "data.store": ["Store", "load_database", "save_database"],
        "graph.motion_graph": ["SurfaceMotionGraph"],
        "graph.records": ["Transition"],
        "graph.transitions": ["TransitionParams"],
        "io.ingest": ["read_source"],
        "shape.histogram": ["HistogramParams"],
        "studio": ["build_studio"],
    },
    submodules=(
        "app",
        "appearance",
        "blend",
        "data",
        "graph",
        "io",
        "parametric",
        "render",
        "shape",
        "solvers",
        "studio",
        "synthesis",
        "viewer",
    ),
)
__all__ = [
    "Database",
    "DuplicateSequenceError",
    "InputError",
    "InvalidMeshError",
    "MeshSequence",
    "NoPathError",
    "ParameterError",
    "RenderError",
    "StoreError",
    "StoreLockedError",
    "SurfanimError",
    "TopologyMismatchError",
    "UnknownSequenceError",
    "__version__",
    *_lazy_all,
]
