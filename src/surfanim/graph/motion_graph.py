"""The Surface Motion Graph: sequences as nodes, transitions as edges (chapter Sec. 16.2).

JSON schema (``SurfaceMotionGraph.to_json``)::

    {"sequences": [{"name": str, "frames": int}],
     "transitions": [{"from": str, "m": int, "to": str, "n": int, "L": int,
                      "cost": float, "angle": float}],
     "params": {...}}

A transition (from, m) -> (to, n) blends the 2L + 1 frames m - L .. m + L of ``from`` with
n - L .. n + L of ``to``; ``cost`` is its distortion D and ``angle`` (radians) the rotation
about y that best aligns frame n of ``to`` with frame m of ``from``. ``from == to`` is a loop.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field


@dataclass
class SurfaceMotionGraph:
    sequences: list[dict]
    transitions: list[dict]
    params: dict = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return [s["name"] for s in self.sequences]

    def edges(self, source: str | None = None, target: str | None = None) -> list[dict]:
        return [t for t in self.transitions if (source is None or t["from"] == source) and (target is None or t["to"] == target)]

    def to_dict(self) -> dict:
        return {"sequences": self.sequences, "transitions": self.transitions, "params": self.params}

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_dict(cls, d: dict) -> "SurfaceMotionGraph":
        return cls(list(d["sequences"]), list(d["transitions"]), dict(d.get("params", {})))

    def to_networkx(self):
        """A ``networkx.MultiDiGraph``: one node per sequence (attribute ``frames``), one edge
        per transition (attributes ``m, n, L, cost, angle``)."""
        import networkx as nx

        g = nx.MultiDiGraph()
        for s in self.sequences:
            g.add_node(s["name"], frames=s["frames"])
        for t in self.transitions:
            g.add_edge(t["from"], t["to"], **{k: t[k] for k in ("m", "n", "L", "cost", "angle")})
        return g
