# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.render.camera import camera_path as camera_path
from surfanim.render.gl import OffscreenRenderer as OffscreenRenderer
from surfanim.render.video import VideoWriter as VideoWriter
from surfanim.render.video import render_frame as render_frame
from surfanim.render.video import render_sequence as render_sequence
from surfanim.render.video import render_stills as render_stills

__all__ = [
    "OffscreenRenderer",
    "VideoWriter",
    "camera_path",
    "render_frame",
    "render_sequence",
    "render_stills",
]
