"""``surfanim capture``: the studio rig's multi-view video of stored sequences, into the store."""

from __future__ import annotations

from dataclasses import dataclass

from surfanim.errors import ParameterError

__all__ = ["CaptureRequest", "CaptureResult", "run_capture"]

#: The rig's bounds: cameras in the ring and the square image size in pixels.
CAMERAS_RANGE, SIZE_RANGE = (2, 64), (64, 4096)


@dataclass(frozen=True)
class CaptureRequest:
    """Which sequences to capture, with what rig; checked when made.

    Attributes
    ----------
    sequences : tuple of str or None
        Textured 4D-video sequences of the store (None: every one).
    cameras : int
        Cameras in the ring, 2..64.
    size : int
        Square image size, 64..4096 pixels.
    every : int
        Capture every ``every``-th frame (1: all).

    Raises
    ------
    ParameterError
        A value out of its range.

    Examples
    --------
    >>> from surfanim.app import CaptureRequest
    >>> CaptureRequest(cameras=1)
    Traceback (most recent call last):
    ...
    surfanim.errors.ParameterError: cameras must be 2..64, got 1
    """

    sequences: tuple[str, ...] | None = None
    cameras: int = 8
    size: int = 512
    every: int = 1

    def __post_init__(self) -> None:
        if self.sequences is not None:
            object.__setattr__(self, "sequences", tuple(self.sequences))
        if not CAMERAS_RANGE[0] <= self.cameras <= CAMERAS_RANGE[1]:
            raise ParameterError(f"cameras must be 2..64, got {self.cameras}", "cameras")
        if not SIZE_RANGE[0] <= self.size <= SIZE_RANGE[1]:
            raise ParameterError(f"size must be 64..4096 pixels, got {self.size}", "size")
        if self.every < 1:
            raise ParameterError(f"every must be at least 1, got {self.every}", "every")


@dataclass(frozen=True)
class CaptureResult:
    """What was captured.

    Attributes
    ----------
    request : CaptureRequest
        What was asked.
    store : str
        The store the captures went into.
    sequences : dict of str to (int, tuple of int)
        Per sequence captured, its cameras and the frames they saw.
    """

    request: CaptureRequest
    store: str
    sequences: dict[str, tuple[int, tuple[int, ...]]]

    def to_json(self) -> dict:
        """The store, the rig and per sequence its cameras and frames (``capture --json``)."""
        rq = self.request
        return {
            "store": self.store,
            "cameras": rq.cameras,
            "size": rq.size,
            "every": rq.every,
            "sequences": [{"name": n, "cameras": c, "frames": list(f)} for n, (c, f) in self.sequences.items()],
        }


def run_capture(store, request: CaptureRequest, *, log=None) -> CaptureResult:
    """Render the studio rig's views of the request's sequences into ``store``.

    Parameters
    ----------
    store : Store
        Where the sequences are and the captures go (replacing earlier ones).
    request : CaptureRequest
        Which sequences, with what rig.
    log : callable, optional
        ``log(message)`` for notes.

    Returns
    -------
    CaptureResult

    Raises
    ------
    UnknownSequenceError
        A sequence the store does not hold.
    InputError
        A sequence that is not textured 4D video.
    """
    from surfanim.studio.capture import studio_capture

    rq = request
    names = list(rq.sequences) if rq.sequences is not None else store.sequence_names
    store.require(names, option="--sequences")
    frames = None
    if rq.every > 1:
        counts = {e.name: e.frames for e in store.entries}
        frames = {n: list(range(0, counts[n], rq.every)) for n in names}
    captured = studio_capture(store, names, cameras=rq.cameras, size=rq.size, frames=frames, log=log)
    seen = {n: (len(c.cameras), tuple(int(f) for f in c.frames)) for n, c in captured.items()}
    return CaptureResult(rq, str(store.path), seen)
