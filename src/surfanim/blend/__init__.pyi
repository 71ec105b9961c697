# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.blend.align import align_rigid_y as align_rigid_y
from surfanim.blend.align import apply_rigid_y as apply_rigid_y
from surfanim.blend.api import blend as blend
from surfanim.blend.nonlinear import HybridBlender as HybridBlender
from surfanim.blend.nonlinear import NonlinearBlender as NonlinearBlender
from surfanim.blend.nonlinear import linear_blend as linear_blend
from surfanim.blend.timewarp import blend_sequences as blend_sequences
from surfanim.blend.timewarp import time_warp as time_warp

__all__ = [
    "HybridBlender",
    "NonlinearBlender",
    "align_rigid_y",
    "apply_rigid_y",
    "blend",
    "blend_sequences",
    "linear_blend",
    "time_warp",
]
