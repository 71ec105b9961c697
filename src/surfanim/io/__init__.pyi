# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.io.export import export_sequence as export_sequence
from surfanim.io.gltf import load_gltf as load_gltf
from surfanim.io.ingest import read_source as read_source
from surfanim.io.meshfile import read_mesh as read_mesh
from surfanim.io.meshfile import read_obj as read_obj
from surfanim.io.meshfile import read_ply as read_ply
from surfanim.io.meshfile import write_obj as write_obj
from surfanim.io.meshfile import write_ply as write_ply
from surfanim.io.usd import read_usd as read_usd
from surfanim.io.usd import write_usd as write_usd

__all__ = [
    "export_sequence",
    "load_gltf",
    "read_mesh",
    "read_obj",
    "read_ply",
    "read_source",
    "read_usd",
    "write_obj",
    "write_ply",
    "write_usd",
]
