"""The data model: mesh sequences, databases, the on-disk store and content hashes."""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "database": ["Database"],
        "geometry": ["ground_path_length", "surface_centroids", "vertex_normals"],
        "hashing": ["sequence_hash"],
        "records": ["FrameSource"],
        "sequence": ["MeshSequence"],
        "store": ["StageResult", "Store", "load_database", "save_database"],
    },
)
