"""Shared fixtures. Real third-party data is read from ../shared/data and skipped when absent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def shared(*parts: str) -> Path:
    """Path into ../shared/data, or skip the test when that data is not on this machine."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared data {path} is not available")
    return path


@pytest.fixture(scope="session")
def studio_db():
    """A small studio database (3,000 vertices, a few motions) shared by the session."""
    from surfanim.studio import build_studio

    return build_studio(n_vertices=3000, motions=["stand", "walk", "jog", "walk_turn_left", "jump_long", "jump_high", "hit"])


def box_mesh(size=1.0, centre=(0.0, 0.0, 0.0)):
    """A closed, outward-wound box: ``(8, 3)`` vertices and ``(12, 3)`` faces."""
    c = np.array(centre, float)
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float) - 0.5
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return (v * size + c).astype(np.float32), f.astype(np.int32)


@pytest.fixture
def box():
    return box_mesh()
