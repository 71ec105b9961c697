# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.data.database import Database as Database
from surfanim.data.geometry import ground_path_length as ground_path_length
from surfanim.data.geometry import surface_centroids as surface_centroids
from surfanim.data.geometry import vertex_normals as vertex_normals
from surfanim.data.hashing import sequence_hash as sequence_hash
from surfanim.data.records import FrameSource as FrameSource
from surfanim.data.sequence import MeshSequence as MeshSequence
from surfanim.data.store import StageResult as StageResult
from surfanim.data.store import Store as Store
from surfanim.data.store import load_database as load_database
from surfanim.data.store import save_database as save_database

__all__ = [
    "Database",
    "FrameSource",
    "MeshSequence",
    "StageResult",
    "Store",
    "ground_path_length",
    "load_database",
    "save_database",
    "sequence_hash",
    "surface_centroids",
    "vertex_normals",
]
