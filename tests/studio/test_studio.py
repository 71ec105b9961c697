"""The studio against its own exactly known ground truth."""

import numpy as np
import pytest

from surfanim.studio import build_studio, remesh_frame
from surfanim.studio.character import build_character
from surfanim.studio.skinning import skirt_offsets


@pytest.fixture(scope="module")
def character():
    return build_character(3000)


def edge_use_counts(faces):
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return counts


def surface_area(v, f):
    t = np.asarray(v, np.float64)[f]
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()


def signed_volume(v, f):
    t = v[f].astype(np.float64)
    return np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6


def test_character_is_one_closed_textured_surface(character):
    c = character
    assert np.all(edge_use_counts(c.faces) == 2)  # watertight and manifold
    assert 0.05 < signed_volume(c.vertices, c.faces) < 0.2  # outward, a person's volume in m^3
    assert 1.70 < c.vertices[:, 1].max() < 1.80 and abs(c.vertices[:, 1].min()) < 0.01
    assert 2400 < len(c.vertices) < 3600
    assert c.uv_faces.shape == c.faces.shape and c.texture.shape[2] == 3
    assert np.allclose(c.bone_weight.sum(1), 1, atol=1e-5)
    assert (c.skirt > 0.5).sum() > 50  # a skirt that can swing


def test_vertex_count_follows_request():
    for n in (5000, 12000):
        v = len(build_character(n).vertices)
        assert abs(v - n) / n < 0.15


def lowest_speeds(seq, height=0.002):
    v = seq.vertices.astype(np.float64)
    low = (v[:-1, :, 1] < height) & (v[1:, :, 1] < height)
    speed = np.linalg.norm(v[1:, :, [0, 2]] - v[:-1, :, [0, 2]], axis=2) * seq.fps
    return speed[low]


def test_feet_do_not_slide_and_never_sink(studio_db):
    for seq in studio_db:
        truth = seq.metadata["ground_truth"]
        s = lowest_speeds(seq)
        assert s.size > 0
        assert s.max() < 0.05, (seq.name, s.max())  # vs 1.3 to 3.5 m/s of travel
        assert seq.vertices[:, :, 1].min() > -0.003, seq.name
        assert len(truth["contacts"]["l"]) == seq.n_frames


@pytest.mark.parametrize("name", ["walk", "jog"])
def test_speed_matches_ground_truth(studio_db, name):
    seq = studio_db[name]
    truth = seq.metadata["ground_truth"]
    c = seq.centroids()
    cycle = truth["cycle_frames"]
    k = int((seq.n_frames - 1) // cycle)
    a, b = 0, int(round(k * cycle))
    measured = (c[b, 2] - c[a, 2]) / ((b - a) / seq.fps)
    assert measured == pytest.approx(truth["speed"], rel=0.02)


def test_turn_rate_matches_ground_truth(studio_db):
    seq = studio_db["walk_turn_left"]
    truth = seq.metadata["ground_truth"]
    c = seq.centroids()
    cycle = int(round(truth["cycle_frames"]))
    d0 = c[cycle] - c[0]
    d1 = c[-1] - c[-1 - cycle]
    turned = np.arctan2(d1[0], d1[2]) - np.arctan2(d0[0], d0[2])
    elapsed = (seq.n_frames - 1 - cycle) / seq.fps
    assert np.degrees(turned) / elapsed == pytest.approx(truth["turn_rate_deg_s"], rel=0.05)


@pytest.mark.parametrize("name", ["jump_long", "jump_high"])
def test_jump_length_height_and_flight(studio_db, name):
    seq = studio_db[name]
    truth = seq.metadata["ground_truth"]
    v = seq.vertices
    low0 = v[0][v[0, :, 1] < 0.002]
    low1 = v[-1][v[-1, :, 1] < 0.002]
    assert low1[:, 2].mean() - low0[:, 2].mean() == pytest.approx(truth["jump_length"], abs=0.01)
    flight = np.array(truth["contacts"]["l"]) == 0
    assert flight.sum() >= 3
    assert v[flight, :, 1].min() > 0.01  # airborne frames really are in the air
    c = seq.centroids()
    rise = c[:, 1].max() - c[0, 1]
    assert rise == pytest.approx(truth["jump_height"], abs=0.06)


def test_punch_reaches_forward(studio_db):
    seq = studio_db["hit"]
    f = seq.metadata["ground_truth"]["punch_frame"]
    reach = seq.vertices[:, :, 2].max(axis=1)
    assert reach[f] > 0.5 and reach[0] < 0.3


def test_skirt_spring_lags_behind_acceleration():
    fps = 25.0
    still = np.zeros((50, 3))
    assert np.allclose(skirt_offsets(still, fps), 0)
    # The pelvis starts moving forward (+z): the hem first swings back (-z), then settles.
    t = np.arange(100) / fps
    pelvis = np.stack([0 * t, 0 * t, np.where(t > 1, 0.5 * (t - 1) ** 2, 0)], 1)
    lag = skirt_offsets(pelvis, fps)
    assert lag[30:40, 2].mean() < -0.005
    assert np.linalg.norm(lag, axis=1).max() <= 0.10 + 1e-9


def test_remesh_changes_connectivity_not_surface(character):
    rng = np.random.default_rng(0)
    v, f = character.vertices, character.faces
    v2, f2 = remesh_frame(v, f, rng)
    assert len(v2) > len(v) and not np.array_equal(f2[: len(f)], f[: len(f2)])
    area = surface_area(v, f)
    area2 = surface_area(v2, f2)
    assert area2 == pytest.approx(area, rel=1e-5)
    assert np.all(edge_use_counts(f2) == 2)


def test_studio_database_is_deterministic_and_remesh_gives_3d_video():
    a = build_studio(n_vertices=2000, motions=["wave"], seed=1)
    b = build_studio(n_vertices=2000, motions=["wave"], seed=1)
    np.testing.assert_array_equal(a["wave"].vertices, b["wave"].vertices)
    r = build_studio(n_vertices=2000, motions=["wave"], remesh=True, seed=1)
    seq = r["wave"]
    assert not seq.consistent_topology
    assert len(set(seq.vertex_counts.tolist())) > 1
    assert r.metadata["ground_truth"]["wave"]["motion"] == "wave"
    with pytest.raises(ValueError, match="unknown studio motion"):
        build_studio(n_vertices=2000, motions=["moonwalk"])
