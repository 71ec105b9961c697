"""Offscreen OpenGL rendering of sequences to images and H.264 video."""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "camera": ["camera_path"],
        "gl": ["OffscreenRenderer"],
        "video": ["VideoWriter", "render_frame", "render_sequence", "render_stills"],
    },
)
