"""Mesh blending: rigid alignment, linear and non-linear (Poisson) blends, hybrid real-time
blending and time-warping. ``blend(meshes, weights, method=...)`` is the entry point."""

from surfanim.blend.align import align_rigid_y, apply_rigid_y
from surfanim.blend.api import blend
from surfanim.blend.nonlinear import HybridBlender, NonlinearBlender, linear_blend

__all__ = ["HybridBlender", "NonlinearBlender", "align_rigid_y", "apply_rigid_y", "blend", "linear_blend"]
