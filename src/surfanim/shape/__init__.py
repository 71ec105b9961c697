"""Shape histograms of every frame and the rotation-invariant similarity matrix (in process
and on dask)."""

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
        "similarity": ["pair_angle", "shift_to_angle", "similarity_matrix", "similarity_matrix_direct"],
        "voxel": ["voxelize"],
    },
)
