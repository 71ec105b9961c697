"""Mesh blending: rigid alignment, linear and non-linear (Poisson) blends, hybrid real-time
blending and time-warping. ``blend(meshes, weights, method=...)`` is the entry point."""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "align": ["align_rigid_y", "apply_rigid_y"],
        "api": ["blend"],
        "nonlinear": ["HybridBlender", "NonlinearBlender", "linear_blend"],
        "run": ["blend_run"],
        "timewarp": ["blend_sequences", "time_warp"],
    },
)
