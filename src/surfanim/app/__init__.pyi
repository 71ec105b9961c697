# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.app.blend import BlendRequest as BlendRequest
from surfanim.app.blend import BlendResult as BlendResult
from surfanim.app.blend import run_blend as run_blend
from surfanim.app.synthesize import SynthesisRequest as SynthesisRequest
from surfanim.app.synthesize import SynthesisResult as SynthesisResult
from surfanim.app.synthesize import run_synthesis as run_synthesis

__all__ = [
    "BlendRequest",
    "BlendResult",
    "SynthesisRequest",
    "SynthesisResult",
    "run_blend",
    "run_synthesis",
]
