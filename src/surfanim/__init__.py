"""surfanim: surface-based character animation from 4D video.

The core (data model, store, mesh I/O) imports only numpy; rendering, USD and the
studio's heavier helpers are imported when first used, so ``import surfanim`` is fast.
"""

from surfanim.data.database import Database
from surfanim.data.sequence import MeshSequence
from surfanim.errors import (
    InvalidMeshError,
    StoreError,
    StoreLockedError,
    SurfanimError,
    TopologyMismatchError,
)

__version__ = "0.1.0"

__all__ = [
    "Database",
    "InvalidMeshError",
    "MeshSequence",
    "StoreError",
    "StoreLockedError",
    "SurfanimError",
    "TopologyMismatchError",
    "__version__",
]
