# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.app.blend import BlendRequest as BlendRequest
from surfanim.app.blend import BlendResult as BlendResult
from surfanim.app.blend import run_blend as run_blend
from surfanim.app.capture import CaptureRequest as CaptureRequest
from surfanim.app.capture import CaptureResult as CaptureResult
from surfanim.app.capture import run_capture as run_capture
from surfanim.app.ingest import IngestedSequence as IngestedSequence
from surfanim.app.ingest import IngestRequest as IngestRequest
from surfanim.app.ingest import IngestResult as IngestResult
from surfanim.app.ingest import run_ingest as run_ingest
from surfanim.app.play import PlayRequest as PlayRequest
from surfanim.app.play import PlayResult as PlayResult
from surfanim.app.play import run_play as run_play
from surfanim.app.register import RegisteredSequence as RegisteredSequence
from surfanim.app.register import RegisterRequest as RegisterRequest
from surfanim.app.register import RegisterResult as RegisterResult
from surfanim.app.register import run_register as run_register
from surfanim.app.render import RenderRequest as RenderRequest
from surfanim.app.render import RenderResult as RenderResult
from surfanim.app.render import run_render as run_render
from surfanim.app.spaces import SpacesRequest as SpacesRequest
from surfanim.app.spaces import SpacesResult as SpacesResult
from surfanim.app.spaces import run_spaces as run_spaces
from surfanim.app.synthesize import SynthesisRequest as SynthesisRequest
from surfanim.app.synthesize import SynthesisResult as SynthesisResult
from surfanim.app.synthesize import run_synthesis as run_synthesis

__all__ = [
    "BlendRequest",
    "BlendResult",
    "CaptureRequest",
    "CaptureResult",
    "IngestRequest",
    "IngestResult",
    "IngestedSequence",
    "PlayRequest",
    "PlayResult",
    "RegisterRequest",
    "RegisterResult",
    "RegisteredSequence",
    "RenderRequest",
    "RenderResult",
    "SpacesRequest",
    "SpacesResult",
    "SynthesisRequest",
    "SynthesisResult",
    "run_blend",
    "run_capture",
    "run_ingest",
    "run_play",
    "run_register",
    "run_render",
    "run_spaces",
    "run_synthesis",
]
