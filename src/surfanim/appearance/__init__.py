"""4D Video Textures: multi-view captures, view-dependent rendering, flow alignment."""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "cameras": ["Camera", "camera_ring", "look_at_camera", "read_calibration", "write_calibration"],
        "capture": [
            "Capture",
            "ViewFiles",
            "attach_views",
            "find_views",
            "load_capture",
            "read_views",
            "write_capture",
        ],
        "fvv": [
            "align_by_flow",
            "blend_renders",
            "lumigraph_weights",
            "psnr",
            "render_view",
            "ssim",
            "vertex_visibility",
        ],
        "texture": ["SourceView", "free_viewpoint_video", "texture_sequence", "texture_video", "write_4dvt"],
        "views": ["ViewRenderer"],
    },
)
