# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.appearance.cameras import Camera as Camera
from surfanim.appearance.cameras import camera_ring as camera_ring
from surfanim.appearance.cameras import look_at_camera as look_at_camera
from surfanim.appearance.cameras import read_calibration as read_calibration
from surfanim.appearance.cameras import write_calibration as write_calibration
from surfanim.appearance.capture import Capture as Capture
from surfanim.appearance.capture import ViewFiles as ViewFiles
from surfanim.appearance.capture import attach_views as attach_views
from surfanim.appearance.capture import find_views as find_views
from surfanim.appearance.capture import load_capture as load_capture
from surfanim.appearance.capture import read_views as read_views
from surfanim.appearance.capture import write_capture as write_capture
from surfanim.appearance.fvv import align_by_flow as align_by_flow
from surfanim.appearance.fvv import blend_renders as blend_renders
from surfanim.appearance.fvv import lumigraph_weights as lumigraph_weights
from surfanim.appearance.fvv import psnr as psnr
from surfanim.appearance.fvv import render_view as render_view
from surfanim.appearance.fvv import ssim as ssim
from surfanim.appearance.fvv import vertex_visibility as vertex_visibility
from surfanim.appearance.texture import SourceView as SourceView
from surfanim.appearance.texture import free_viewpoint_video as free_viewpoint_video
from surfanim.appearance.texture import texture_sequence as texture_sequence
from surfanim.appearance.texture import texture_video as texture_video
from surfanim.appearance.texture import write_4dvt as write_4dvt
from surfanim.appearance.views import ViewRenderer as ViewRenderer

__all__ = [
    "Camera",
    "Capture",
    "SourceView",
    "ViewFiles",
    "ViewRenderer",
    "align_by_flow",
    "attach_views",
    "blend_renders",
    "camera_ring",
    "find_views",
    "free_viewpoint_video",
    "load_capture",
    "look_at_camera",
    "lumigraph_weights",
    "psnr",
    "read_calibration",
    "read_views",
    "render_view",
    "ssim",
    "texture_sequence",
    "texture_video",
    "vertex_visibility",
    "write_4dvt",
    "write_calibration",
    "write_capture",
]
