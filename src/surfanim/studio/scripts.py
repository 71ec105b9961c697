"""Scripted runs of the studio's character (``surfanim play --script``, format in
``surfanim.parametric.script``)."""

from __future__ import annotations

__all__ = ["DEMO_SCRIPT"]

#: The demo's script: stand -> walk -> speed up -> turn left -> jump -> stop.
DEMO_SCRIPT = {
    "seconds": 17.0,
    "commands": [
        {"t": 1.0, "speed": 1.3},
        {"t": 4.0, "speed": 2.2},
        {"t": 7.0, "speed": 1.3, "direction": 25.0},
        {"t": 10.0, "direction": 0.0},
        {"t": 11.5, "jump": {"length": 0.8}},
        {"t": 14.5, "stop": True},
    ],
}
