# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.viewer.playback import SequenceViewer as SequenceViewer
from surfanim.viewer.playback import view as view
from surfanim.viewer.server import Viewer as Viewer
from surfanim.viewer.server import is_loopback as is_loopback
from surfanim.viewer.server import serve as serve
from surfanim.viewer.server import warn_if_open as warn_if_open
from surfanim.viewer.surface import Appearance as Appearance
from surfanim.viewer.surface import Surface as Surface
from surfanim.viewer.surface import appearance_of as appearance_of
from surfanim.viewer.surface import split_seams as split_seams

__all__ = [
    "Appearance",
    "SequenceViewer",
    "Surface",
    "Viewer",
    "appearance_of",
    "is_loopback",
    "serve",
    "split_seams",
    "view",
    "warn_if_open",
]
