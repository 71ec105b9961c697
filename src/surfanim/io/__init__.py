"""Reading captures (OBJ/PLY frame folders, glTF/GLB clips, USD) and writing sequences
(USD, GLB, OBJ/PLY folders)."""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "export": ["export_sequence"],
        "gltf": ["load_gltf"],
        # Not the function ingest: once its module is imported, Python binds the name
        # surfanim.io.ingest to the module, so the re-export would give either by import order.
        "ingest": ["read_source"],
        "meshfile": ["read_mesh", "read_obj", "read_ply", "write_obj", "write_ply"],
        "usd": ["read_usd", "write_usd"],
    },
)
