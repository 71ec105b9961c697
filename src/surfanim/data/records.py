"""Small frozen records passed between stages.

Inside the library these are attribute-access dataclasses; they become dicts only where JSON
is read or written (``to_dict`` / ``from_dict``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True, slots=True)
class FrameSource:
    """One stored frame that an output frame shows, and with what weight.

    A new motion (a concatenative synthesis, a controller run) shows at every output frame one
    or more source frames: ``sequence`` at the (fractional, time-warped) ``frame``, blended with
    ``weight`` (the weights of one output frame sum to 1). 4D Video Textures colour the output
    from exactly these frames' multi-view images.

    Attributes
    ----------
    sequence : str
        Name of the stored sequence.
    frame : float
        Frame index in that sequence, fractional where time-warped.
    weight : float
        Blend weight; the weights of one output frame sum to 1.
    """

    sequence: str
    frame: float
    weight: float

    def to_dict(self) -> dict[str, Any]:
        """``{"sequence": ..., "frame": ..., "weight": ...}`` for JSON."""
        return asdict(self)
