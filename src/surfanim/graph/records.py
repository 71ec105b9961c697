"""The records of a Surface Motion Graph and of a path through it.

Inside the library a transition and a path segment are these frozen dataclasses; they become
dicts only where JSON is read or written (``to_dict`` / ``from_dict``). The dict keys are the
JSON schema of ``graph.json``, of the store's cached graph and of ``report.json`` (see
``surfanim.graph.motion_graph``), so those files keep one format whatever the records' field
names: a transition's source is ``"from"`` there (a Python keyword, hence ``source`` here).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["Segment", "Transition"]


@dataclass(frozen=True, slots=True)
class Transition:
    """One edge of the graph: frame ``m`` of ``source`` -> frame ``n`` of ``target``.

    The transition blends the 2L + 1 frames m - L .. m + L of ``source`` with n - L .. n + L of
    ``target`` (chapter Eq. 16.8-16.10); a path plays ``source`` up to frame m and goes on at
    frame n + 1 of ``target``. ``source == target`` is a loop.

    Attributes
    ----------
    source : str
        The sequence the transition leaves (``"from"`` in JSON).
    m : int
        Frame of ``source`` at the centre of the window: the last frame played before it.
    target : str
        The sequence it enters (``"to"`` in JSON).
    n : int
        Frame of ``target`` at the centre of the window; play goes on at n + 1.
    L : int
        Half-length of the blend window, in frames.
    cost : float
        Its distortion D(m, n, L) (histogram distance units, non-negative).
    angle : float
        Radians: the rotation about y that best aligns frame n of ``target`` with frame m of
        ``source``.
    """

    source: str
    m: int
    target: str
    n: int
    L: int
    cost: float
    angle: float

    @property
    def is_loop(self) -> bool:
        """Whether the transition returns into its own sequence."""
        return self.source == self.target

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: ``{"from", "m", "to", "n", "L", "cost", "angle"}``, in that order."""
        return {
            "from": self.source,
            "m": self.m,
            "to": self.target,
            "n": self.n,
            "L": self.L,
            "cost": self.cost,
            "angle": self.angle,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Transition:
        """The record of a JSON transition (the keys of ``to_dict``; any others are ignored).

        Parameters
        ----------
        d : dict
            ``{"from", "m", "to", "n", "L", "cost", "angle"}``.

        Returns
        -------
        Transition

        Raises
        ------
        KeyError
            When one of the keys of ``to_dict`` is missing.
        """
        return cls(
            str(d["from"]), int(d["m"]), str(d["to"]), int(d["n"]), int(d["L"]), float(d["cost"]), float(d["angle"])
        )


@dataclass(frozen=True, slots=True)
class Segment:
    """Frames ``start`` .. ``end`` (both included) of ``sequence``, played in order.

    A path is a list of segments joined by transitions: segment k ends at frame m of the k-th
    transition and segment k + 1 starts at its frame n + 1.

    Attributes
    ----------
    sequence : str
        The sequence played.
    start, end : int
        Its first and last frame played, both included.
    """

    sequence: str
    start: int
    end: int

    @property
    def n_frames(self) -> int:
        """Frames played: ``end - start + 1``."""
        return self.end - self.start + 1

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: ``{"sequence", "start", "end"}``."""
        return {"sequence": self.sequence, "start": self.start, "end": self.end}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Segment:
        """The record of a JSON segment.

        Parameters
        ----------
        d : dict
            ``{"sequence", "start", "end"}``.

        Returns
        -------
        Segment

        Raises
        ------
        KeyError
            When ``"sequence"``, ``"start"`` or ``"end"`` is missing.
        """
        return cls(str(d["sequence"]), int(d["start"]), int(d["end"]))
