"""The Surface Motion Graph: sequences as nodes, transitions as edges (chapter Sec. 16.2).

JSON schema (``SurfaceMotionGraph.to_json``)::

    {"sequences": [{"name": str, "frames": int}],
     "transitions": [{"from": str, "m": int, "to": str, "n": int, "L": int,
                      "cost": float, "angle": float}],
     "params": {...}}

A transition (from, m) -> (to, n) blends the 2L + 1 frames m - L .. m + L of ``from`` with
n - L .. n + L of ``to``; ``cost`` is its distortion D and ``angle`` (radians) the rotation
about y that best aligns frame n of ``to`` with frame m of ``from``. ``from == to`` is a loop.
In memory a transition is a :class:`~surfanim.graph.records.Transition` (``from`` is its
``source``, ``to`` its ``target``); the dicts above exist only in JSON.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from surfanim.graph.records import Transition
from surfanim.graph.transitions import TransitionParams
from surfanim.shape.histogram import HistogramParams

__all__ = ["SurfaceMotionGraph", "Transition"]


@dataclass
class SurfaceMotionGraph:
    """Sequences, the transitions between them and the parameters that built them.

    Attributes
    ----------
    sequences : list of dict
        ``{"name": str, "frames": int}`` per sequence, in database order.
    transitions : list of Transition
        The edges; ``source == target`` is a loop.
    params : dict
        The parameters that built the graph (``"transitions"``, ``"histogram"``), as JSON.
    """

    sequences: list[dict]
    transitions: list[Transition]
    params: dict = field(default_factory=dict)

    @classmethod
    def from_database(
        cls, db, *, histogram: HistogramParams | None = None, params: TransitionParams | None = None
    ) -> SurfaceMotionGraph:
        """The graph of an in-memory :class:`~surfanim.data.database.Database` (nothing cached;
        :func:`surfanim.graph.build.build_graph` builds it from a store, caching every stage).

        Parameters
        ----------
        db : Database
        histogram : HistogramParams, optional
            Shape histogram bins and rotation step (default ``HistogramParams()``).
        params : TransitionParams, optional
            Blend windows, transitions kept per pair, shortest loop (default ``TransitionParams()``).

        Returns
        -------
        SurfaceMotionGraph

        Raises
        ------
        InputError
            The database is empty.

        Examples
        --------
        >>> import surfanim
        >>> db = surfanim.build_studio(n_vertices=2000, motions=["stand", "walk"])
        >>> graph = surfanim.SurfaceMotionGraph.from_database(db)
        >>> graph.names
        ['stand', 'walk']
        >>> all(t.source in graph.names and t.target in graph.names for t in graph.edges())
        True
        """
        from surfanim.graph.transitions import database_transitions

        histogram = histogram or HistogramParams()
        params = params or TransitionParams()
        found = database_transitions(db, histogram, params)
        return cls([{"name": s.name, "frames": s.n_frames} for s in db], found, {"transitions": params.to_dict()})

    @property
    def names(self) -> list[str]:
        """The sequence names, in database order."""
        return [s["name"] for s in self.sequences]

    def edges(self, source: str | None = None, target: str | None = None) -> list[Transition]:
        """The transitions leaving ``source`` and entering ``target``.

        Parameters
        ----------
        source, target : str, optional
            Sequence names; None matches any sequence.

        Returns
        -------
        list of Transition
            In the graph's order.
        """
        return [
            t
            for t in self.transitions
            if (source is None or t.source == source) and (target is None or t.target == target)
        ]

    def subset(self, names: list[str], *, option: str = "--sequences") -> SurfaceMotionGraph:
        """The graph of sequences ``names`` only: their transitions among themselves.

        Parameters
        ----------
        names : list of str
            Sequences of this graph, at least one.
        option : str
            The command-line option they came from, for the message.

        Returns
        -------
        SurfaceMotionGraph
            Its ``params`` record the subset under ``"sequences"``.

        Raises
        ------
        UnknownSequenceError
            A name that is not a sequence of the graph.
        InputError
            ``names`` is empty.
        """
        from surfanim.errors import InputError, UnknownSequenceError

        if not names:
            raise InputError(f"{option}: name at least one sequence")
        known = self.names
        missing = [n for n in names if n not in known]
        if missing:
            raise UnknownSequenceError(
                f"{option}: no sequence {missing[0]!r} in the database (known: {', '.join(known)})"
            )
        keep = set(names)
        return SurfaceMotionGraph(
            [s for s in self.sequences if s["name"] in keep],
            [t for t in self.transitions if t.source in keep and t.target in keep],
            {**self.params, "sequences": [n for n in known if n in keep]},
        )

    def to_dict(self) -> dict:
        """The JSON form of the module docstring."""
        return {
            "sequences": self.sequences,
            "transitions": [t.to_dict() for t in self.transitions],
            "params": self.params,
        }

    def to_json(self, indent: int | None = 2) -> str:
        """The JSON text of :meth:`to_dict`.

        Parameters
        ----------
        indent : int or None
            Spaces per level; None writes one line.

        Returns
        -------
        str
        """
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_dict(cls, d: dict) -> SurfaceMotionGraph:
        """The graph of a JSON dict (``to_dict``'s form).

        Parameters
        ----------
        d : dict
            ``{"sequences": [...], "transitions": [...], "params": {...}}``; ``params`` may be
            missing.

        Returns
        -------
        SurfaceMotionGraph

        Raises
        ------
        KeyError
            When ``"sequences"`` or ``"transitions"`` is missing, or a transition lacks a key.
        """
        return cls(list(d["sequences"]), [Transition.from_dict(t) for t in d["transitions"]], dict(d.get("params", {})))

    def to_networkx(self):
        """A ``networkx.MultiDiGraph``: one node per sequence (attribute ``frames``), one edge
        per transition (attributes ``m, n, L, cost, angle``)."""
        import networkx as nx

        g = nx.MultiDiGraph()
        for s in self.sequences:
            g.add_node(s["name"], frames=s["frames"])
        for t in self.transitions:
            g.add_edge(t.source, t.target, m=t.m, n=t.n, L=t.L, cost=t.cost, angle=t.angle)
        return g
