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

    return build_studio(
        n_vertices=3000, motions=["stand", "walk", "jog", "walk_turn_left", "jump_long", "jump_high", "hit"]
    )


PARAMETRIC_MOTIONS = [
    "stand",
    "walk_slow",
    "walk",
    "jog",
    "walk_turn_left",
    "walk_turn_right",
    "jump_short",
    "jump_long",
]


@pytest.fixture(scope="session")
def parametric_studio():
    """A 2,000-vertex studio with the motions of a small parametric graph: name -> sequence."""
    from surfanim.studio import build_studio

    return {s.name: s for s in build_studio(n_vertices=2000, motions=PARAMETRIC_MOTIONS)}


@pytest.fixture(scope="session")
def parametric_graph(parametric_studio):
    """(graph, roles): stand, locomotion (speed), turn (direction), jump_length."""
    from surfanim.parametric.build import build_parametric_graph

    layout = {
        "spaces": {
            "stand": {"sources": ["stand"]},
            "locomotion": {"sources": ["walk_slow", "walk", "jog"], "parameter": "speed"},
            "turn": {"sources": ["walk_turn_right", "walk", "walk_turn_left"], "parameter": "direction"},
            "jump_length": {"sources": ["jump_short", "jump_long"], "parameter": "length", "cyclic": False},
        },
        "links": [
            ["stand", "locomotion"],
            ["locomotion", "turn"],
            ["locomotion", "jump_length"],
            ["stand", "jump_length"],
        ],
        "roles": {"idle": "stand", "locomotion": "locomotion", "turn": "turn", "jump_length": "jump_length"},
    }
    return build_parametric_graph(parametric_studio, layout, log=None)


def box_mesh(size=1.0, centre=(0.0, 0.0, 0.0)):
    """A closed, outward-wound box: ``(8, 3)`` vertices and ``(12, 3)`` faces."""
    c = np.array(centre, float)
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float) - 0.5
    f = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ]
    )
    return (v * size + c).astype(np.float32), f.astype(np.int32)


@pytest.fixture
def box():
    return box_mesh()


def segment_accounting(segments, transitions, steps, *, distance=None, time=None, w_dist=1 / 0.3, w_time=1 / 10):
    """(C, frames, metres) of a path from its segments, summed with numpy slices: an
    accounting independent of ``surfanim.graph.problem.path_cost`` and of the solvers' own sums.
    Also checks that the segments and transitions fit together."""
    assert len(segments) == len(transitions) + 1
    for seg, nxt, e in zip(segments[:-1], segments[1:], transitions, strict=False):
        assert (seg["sequence"], seg["end"], nxt["sequence"], nxt["start"]) == (e["from"], e["m"], e["to"], e["n"] + 1)
    frames = sum(s["end"] - s["start"] + 1 for s in segments)
    metres = sum(float(np.sum(steps[s["sequence"]][s["start"] : s["end"]])) for s in segments)
    # A transition enters on its target's step n -> n + 1; an end-to-start loop at n = -1 on the
    # step last -> first a cycle later, which the clip's last step (index F - 2) stands for.
    metres += sum(float(steps[e["to"]][e["n"] if e["n"] >= 0 else -2]) for e in transitions)
    cost = sum(e["cost"] for e in transitions)
    if distance is not None:
        cost += w_dist * abs(metres - distance)
    if time is not None:
        cost += w_time * abs(frames - time)
    return cost, frames, metres


def decode_mp4(path, width, height):
    """Frames of an MP4 decoded by the ffmpeg binary itself, and what ffmpeg says of the stream."""
    import subprocess

    import imageio_ffmpeg

    proc = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
        capture_output=True,
        check=True,
    )
    frames = np.frombuffer(proc.stdout, np.uint8).reshape(-1, height, width, 3)
    return frames, proc.stderr.decode(errors="replace")
