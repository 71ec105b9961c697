"""Issue 24 point 6: frames that jump like unrelated poses are told from real motion, however
fast or coarsely sampled (surfanim.data.continuity; docs/formats.md)."""

import itertools

import numpy as np
import pytest

from conftest import shared
from surfanim.data.continuity import (
    MIN_FRAMES,
    N_ORDERS,
    frame_continuity,
    order_p_value,
    rms_distances,
)
from surfanim.data.sequence import MeshSequence


def as_sequence(vertices, faces, name="poses"):
    return MeshSequence(name, np.ascontiguousarray(vertices, dtype=np.float32), faces)


def random_poses(clips, n, rng):
    """``n`` frames, each of a random clip at a random frame: unrelated poses of one mesh."""
    out = []
    for _ in range(n):
        c = clips[rng.integers(len(clips))]
        out.append(c.vertices[rng.integers(c.n_frames)])
    return as_sequence(np.stack(out), clips[0].faces)


def share_flagged(clips, n, draws, seed=0):
    rng = np.random.default_rng(seed)
    return np.mean([frame_continuity(random_poses(clips, n, rng)).unrelated for _ in range(draws)])


@pytest.fixture(scope="module")
def studio10():
    from surfanim.studio import build_studio

    return list(build_studio(n_vertices=2000, fps=10))


# -- the kernels against brute force ------------------------------------------------------------


def test_rms_distances_are_the_brute_force_ones():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(7, 50, 3)) + [3.0, 1.0, -2.0]  # far from the origin: the Gram trick's cancellation
    brute = np.sqrt(((v[:, None] - v[None]) ** 2).sum(-1).mean(-1))
    np.testing.assert_allclose(rms_distances(v), brute, atol=1e-9)


def test_order_p_value_is_the_exact_share_of_all_orders():
    """Monte Carlo p against the enumeration of all 7! orders of a random distance matrix."""
    rng = np.random.default_rng(1)
    x = rng.normal(size=(7, 4))
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    observed = np.diagonal(d, 1).mean()
    perms = np.array(list(itertools.permutations(range(7))))
    exact = np.mean(d[perms[:, :-1], perms[:, 1:]].mean(1) <= observed + 1e-12)
    assert order_p_value(d) == pytest.approx(exact, abs=3 / np.sqrt(N_ORDERS))
    line = np.abs(np.subtract.outer(np.arange(12.0), np.arange(12.0)))  # a straight path: its order is best
    assert order_p_value(line) < 0.01


def test_the_test_is_invariant_to_moving_the_whole_sequence(studio10):
    walk = next(s for s in studio10 if s.name == "walk")
    c, s_ = np.cos(0.7), np.sin(0.7)
    rot = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]])
    moved = as_sequence(walk.vertices @ rot.T + [5.0, 0.0, -3.0], walk.faces)
    a, b = frame_continuity(walk), frame_continuity(moved)
    assert a.p == b.p and a.jump == pytest.approx(b.jump, rel=1e-4) and a.size == pytest.approx(b.size, rel=1e-4)


# -- quiet on motion, however fast --------------------------------------------------------------


@pytest.mark.parametrize("fps", [10, 5])
def test_quiet_on_every_studio_motion_at_low_rates(fps, studio10):
    from surfanim.studio import build_studio

    clips = studio10 if fps == 10 else list(build_studio(n_vertices=2000, fps=fps))
    for s in clips:
        c = frame_continuity(s)
        assert c is not None and not c.unrelated, (s.name, c)
        assert c.p < 0.05, (s.name, c)  # the order is more continuous than random orders


def test_fires_on_unrelated_studio_poses(studio10):
    """Ten frames of random motions at random times: flagged in (nearly) every draw, as the
    docs say (p >= 0.05 is the null's 95%)."""
    assert share_flagged(studio10, 10, 60) >= 0.85


def test_a_performer_standing_still_is_not_unrelated_poses(studio10):
    """Frames that differ by noise alone are in no order either (p is large), but they do not jump."""
    stand = next(s for s in studio10 if s.name == "stand")
    rng = np.random.default_rng(2)
    still = np.repeat(stand.vertices[:1], 30, axis=0) + rng.normal(scale=0.001, size=(30, stand.n_vertices, 3))
    c = frame_continuity(as_sequence(still, stand.faces))
    assert c.p > 0.01 and not c.unrelated and c.jump < 0.01 * c.size


def test_short_sequences_are_not_tested(studio10):
    assert frame_continuity(as_sequence(studio10[0].vertices[: MIN_FRAMES - 1], studio10[0].faces)) is None


def test_3d_video_quiet_on_motion_fires_when_shuffled():
    from surfanim.studio import build_studio

    jog = next(iter(build_studio(n_vertices=2000, motions=["jog"], fps=10, remesh=True)))
    assert not jog.consistent_topology
    c = frame_continuity(jog)
    assert c.p < 0.01 and not c.unrelated, c
    order = np.random.default_rng(4).permutation(jog.n_frames)
    shuffled = MeshSequence.from_frames(
        "shuffled", [jog.frame_vertices(i) for i in order], [jog.frame_faces(i) for i in order]
    )
    assert frame_continuity(shuffled).unrelated


# -- real data -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def samba():
    from surfanim.io.ingest import read_source

    return read_source(shared("vlasic_samba"))[0]


def test_samba_is_motion_and_its_shuffled_frames_are_not(samba):
    c = frame_continuity(samba)
    assert not c.unrelated and c.p < 0.001 and c.ratio < 0.1, c
    rng = np.random.default_rng(5)
    shuffled = as_sequence(samba.vertices[rng.permutation(samba.n_frames)], samba.faces)
    c = frame_continuity(shuffled)
    assert c.unrelated and c.ratio > 0.8, c
    # Ten shuffled samba frames, as in the folder of ten shapes: (nearly) always flagged.
    assert share_flagged([samba], 10, 60) >= 0.85
    # Every 17th frame in order (a 1.5 fps sampling of the dance) is still the dance's order.
    assert not frame_continuity(as_sequence(samba.vertices[::17][:10], samba.faces)).unrelated


@pytest.mark.parametrize(("path", "fps"), [("robot_expressive/RobotExpressive.glb", 10), ("fox/Fox.glb", 10)])
def test_gltf_clips_baked_at_10_fps_are_quiet_and_mixed_frames_fire(path, fps):
    from surfanim.io.ingest import read_source

    clips = read_source(shared(*path.split("/")), fps=fps)
    tested = [(s.name, frame_continuity(s)) for s in clips]
    assert all(not c.unrelated for _, c in tested if c is not None), tested
    assert any(c is not None for _, c in tested)
    if len(clips) > 3:  # the robot's 14 clips: frames of random clips are unrelated poses
        assert share_flagged(read_source(shared(*path.split("/")), fps=25), 10, 60) >= 0.85
