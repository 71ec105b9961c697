"""The studio's 4D Parametric Motion Graph: which of its motions make which spaces.

``STUDIO_LAYOUT`` is a layout in the format of ``surfanim.parametric.build`` (the ``--spaces``
JSON file) over the studio's motion library; ``default_layout`` restricts it to the motions a
database has, which is the layout used where none is given.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

__all__ = ["STUDIO_LAYOUT", "default_layout"]

STUDIO_LAYOUT: dict[str, Any] = {
    "spaces": {
        "stand": {"sources": ["stand"]},
        "locomotion": {"sources": ["walk_slow", "walk", "walk_fast", "jog", "run"], "parameter": "speed"},
        "turn": {"sources": ["walk_turn_right", "walk", "walk_turn_left"], "parameter": "direction"},
        "jump_length": {"sources": ["jump_short", "jump_long"], "parameter": "length", "cyclic": False},
        "jump_height": {"sources": ["jump_low", "jump_high"], "parameter": "height", "cyclic": False},
    },
    "links": [
        ["stand", "locomotion"],
        ["locomotion", "turn"],
        ["locomotion", "jump_length"],
        ["stand", "jump_length"],
        ["stand", "jump_height"],
        ["locomotion", "jump_height"],
    ],
    "roles": {
        "idle": "stand",
        "locomotion": "locomotion",
        "turn": "turn",
        "jump_length": "jump_length",
        "jump_height": "jump_height",
    },
}


def default_layout(sequence_names: Iterable[str]) -> dict:
    """The layout of a database given none: the studio's, adapted to the motions present.

    A space keeps the sources the database has, if they still span its parameter (two or
    more) or it needs none; otherwise it is left out, with its links. Roles stay as the studio
    names them (``build_parametric_graph`` drops the optional ones whose space is missing and
    says which of idle and locomotion is).

    Parameters
    ----------
    sequence_names : iterable of str
        The database's sequences (a store's ``sequence_names``, or a name -> sequence dict).

    Returns
    -------
    dict
        A layout, ``{"spaces": ..., "links": ..., "roles": ...}``, sharing nothing with
        ``STUDIO_LAYOUT``.
    """
    have = set(sequence_names)
    spaces: dict[str, Any] = {}
    for name, d in STUDIO_LAYOUT["spaces"].items():
        sources = [s for s in d["sources"] if s in have]
        if len(sources) >= (2 if d.get("parameter") else 1):
            spaces[name] = {**d, "sources": sources}
    links = [list(link) for link in STUDIO_LAYOUT["links"] if link[0] in spaces and link[1] in spaces]
    return {"spaces": spaces, "links": links, "roles": dict(STUDIO_LAYOUT["roles"])}
