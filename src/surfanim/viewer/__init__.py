"""The browser viewer (viser): an interactive character served on this machine."""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "server": ["Viewer", "is_loopback", "serve", "warn_if_open"],
        "playback": ["SequenceViewer", "view"],
        "surface": ["Appearance", "Surface", "appearance_of", "split_seams"],
    },
)
