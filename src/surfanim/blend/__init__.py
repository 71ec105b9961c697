"""Mesh blending: rigid alignment, linear and non-linear (Poisson) blends, hybrid real-time
blending and time-warping.

The package is callable: ``surfanim.blend(meshes, weights, faces=..., method=...)`` is
:func:`surfanim.blend.api.blend`, the one entry point for every blending method.
"""

import sys
import types

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "align": ["align_rigid_y", "apply_rigid_y"],
        "api": ["blend"],
        "nonlinear": ["HybridBlender", "NonlinearBlender", "linear_blend"],
        "timewarp": ["blend_sequences", "time_warp"],
    },
)


class _CallableModule(types.ModuleType):
    # ``surfanim.blend`` is both this package and the front door's blend function: Python
    # binds a subpackage to its parent's attribute when it is first imported, so the package
    # itself must be what a user calls.
    def __call__(self, *args, **kwargs):
        from surfanim.blend.api import blend

        return blend(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
