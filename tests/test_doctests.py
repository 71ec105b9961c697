"""The Examples of the front door's docstrings run as written (issue 26.4), on a tiny studio."""

import doctest
import importlib

import pytest

FRONT_DOOR = [
    "surfanim.api",
    "surfanim.blend.api",
    "surfanim.data.store",
    "surfanim.graph.motion_graph",
    "surfanim.io.ingest",
    "surfanim.studio",
]


@pytest.mark.parametrize("name", FRONT_DOOR)
def test_front_door_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no Examples"
    assert result.failed == 0
