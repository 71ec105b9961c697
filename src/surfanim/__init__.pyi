# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim import app as app
from surfanim import appearance as appearance
from surfanim import blend as blend
from surfanim import data as data
from surfanim import graph as graph
from surfanim import io as io
from surfanim import parametric as parametric
from surfanim import render as render
from surfanim import shape as shape
from surfanim import solvers as solvers
from surfanim import studio as studio
from surfanim import synthesis as synthesis
from surfanim import viewer as viewer
from surfanim.api import similarity as similarity
from surfanim.api import synthesize as synthesize
from surfanim.api import transitions as transitions
from surfanim.data.database import Database as Database
from surfanim.data.sequence import MeshSequence as MeshSequence
from surfanim.data.store import Store as Store
from surfanim.data.store import load_database as load_database
from surfanim.data.store import save_database as save_database
from surfanim.errors import DuplicateSequenceError as DuplicateSequenceError
from surfanim.errors import InputError as InputError
from surfanim.errors import InvalidMeshError as InvalidMeshError
from surfanim.errors import NoPathError as NoPathError
from surfanim.errors import ParameterError as ParameterError
from surfanim.errors import RenderError as RenderError
from surfanim.errors import StoreError as StoreError
from surfanim.errors import StoreLockedError as StoreLockedError
from surfanim.errors import SurfanimError as SurfanimError
from surfanim.errors import TopologyMismatchError as TopologyMismatchError
from surfanim.errors import UnknownSequenceError as UnknownSequenceError
from surfanim.graph.motion_graph import SurfaceMotionGraph as SurfaceMotionGraph
from surfanim.graph.records import Transition as Transition
from surfanim.graph.transitions import TransitionParams as TransitionParams
from surfanim.io.ingest import read_source as read_source
from surfanim.shape.histogram import HistogramParams as HistogramParams
from surfanim.studio import build_studio as build_studio

__version__: str

__all__ = [
    "Database",
    "DuplicateSequenceError",
    "HistogramParams",
    "InputError",
    "InvalidMeshError",
    "MeshSequence",
    "NoPathError",
    "ParameterError",
    "RenderError",
    "Store",
    "StoreError",
    "StoreLockedError",
    "SurfaceMotionGraph",
    "SurfanimError",
    "TopologyMismatchError",
    "Transition",
    "TransitionParams",
    "UnknownSequenceError",
    "__version__",
    "build_studio",
    "load_database",
    "read_source",
    "save_database",
    "similarity",
    "synthesize",
    "transitions",
]
