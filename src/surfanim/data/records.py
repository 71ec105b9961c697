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


@dataclass(frozen=True, slots=True)
class SequenceEntry:
    """What the store's manifest records of one sequence: enough to plan, check and answer
    ``info`` without reading an array (:attr:`surfanim.data.store.Store.entries`).

    Attributes
    ----------
    name, path, hash : str
        The sequence, its group in the store, its content hash.
    frames, vertices, faces : int
        Frame count; per frame (3D video: the largest frame's counts).
    fps, duration : float
        Frames per second; seconds.
    consistent_topology : bool
        4D video (one connectivity).
    topology : str or None
        The connectivity's hash (None for 3D video).
    bounds : ((float, float, float), (float, float, float))
        Lower and upper corners, metres.
    distance : float
        Root distance travelled, metres.
    in_place : bool or None
        Root speed below ``IN_PLACE_SPEED`` (None in a store that predates it).
    cyclic : bool or None
        Declared at ingest (None: detected when the graph is built).
    textured, colors : bool
        Whether the sequence has a texture, vertex colours.
    body_height : float or None
        The median over frames of a frame's own vertical extent, metres: the performer's
        height in a pose, which a jump does not raise (None in a store that predates it).
    """

    name: str
    path: str
    hash: str
    frames: int
    vertices: int
    faces: int
    fps: float
    duration: float
    consistent_topology: bool
    topology: str | None
    bounds: tuple
    distance: float
    in_place: bool | None = None
    cyclic: bool | None = None
    textured: bool = False
    colors: bool = False
    body_height: float | None = None

    @property
    def height(self) -> float:
        """The vertical extent of the bounds, metres."""
        return float(self.bounds[1][1] - self.bounds[0][1])

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SequenceEntry:
        """From the manifest's JSON entry (keys a later version adds are ignored)."""
        return cls(
            name=d["name"],
            path=d["path"],
            hash=d["hash"],
            frames=int(d["frames"]),
            vertices=int(d["vertices"]),
            faces=int(d["faces"]),
            fps=float(d["fps"]),
            duration=float(d["duration"]),
            consistent_topology=bool(d["consistent_topology"]),
            topology=d.get("topology"),
            bounds=tuple(tuple(float(x) for x in corner) for corner in d["bounds"]),
            distance=float(d.get("distance", 0.0)),
            in_place=d.get("in_place"),
            cyclic=d.get("cyclic"),
            textured=bool(d.get("textured", False)),
            colors=bool(d.get("colors", False)),
            body_height=None if d.get("body_height") is None else float(d["body_height"]),
        )
