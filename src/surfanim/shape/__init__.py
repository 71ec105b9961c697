"""Shape histograms of every frame and the rotation-invariant similarity matrix (in process
and on dask); closest points on a mesh, and 3D video reconstructed from a known surface."""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "histogram": [
            "HistogramParams",
            "database_histograms",
            "close_holes",
            "frame_anchor",
            "frame_heading",
            "frame_histogram",
            "weld",
        ],
        "proximity": ["closest_points"],
        "reconstruct": ["SurfaceTruth", "load_truth", "reconstruct_frame", "reconstruct_sequence", "write_truth"],
        "similarity": ["pair_angle", "shift_to_angle", "similarity_matrix", "similarity_matrix_direct"],
        "voxel": ["voxelize"],
    },
)
