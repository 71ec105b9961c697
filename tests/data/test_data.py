import numpy as np
import pytest

from conftest import box_mesh, shared
from surfanim import Database, InvalidMeshError, MeshSequence
from surfanim.data.geometry import (
    ground_path_length,
    packed_surface_centroids,
    root_path_length,
    root_steps,
    surface_centroids,
    vertex_normals,
)
from surfanim.errors import DuplicateSequenceError


def seq_from_box(box, frames=3, name="box", shift=(0.1, 0.0, 0.0)):
    v, f = box
    verts = np.stack([v + np.array(shift, np.float32) * i for i in range(frames)])
    return MeshSequence(name, verts, f)


def test_sequence_layouts(box):
    s = seq_from_box(box)
    assert s.consistent_topology and s.n_frames == 3 and s.n_vertices == 8 and s.n_faces == 12
    assert s.vertices.dtype == np.float32 and s.faces.dtype == np.int32
    v, f = box
    s3 = MeshSequence("r", [v, v[:6]], [f, f[f.max(1) < 6]])
    assert not s3.consistent_topology and s3.n_frames == 2
    assert s3.frame_vertices(1).shape == (6, 3)


def three_d_video(seed=0, counts=(8, 5, 11, 6)):
    """Per-frame lists of independent random meshes: vertices, faces (local), RGBA colours."""
    rng = np.random.default_rng(seed)
    verts = [(rng.random((n, 3)) - 0.5).astype(np.float32) + np.float32(0.3 * i) for i, n in enumerate(counts)]
    faces = [rng.integers(0, n, (2 * n - 3, 3)).astype(np.int32) for n in counts]
    colors = [rng.integers(0, 255, (n, 4), dtype=np.uint8) for n in counts]
    return verts, faces, colors


def test_3d_video_is_packed_and_read_per_frame():
    verts, faces, colors = three_d_video()
    s = MeshSequence.from_frames("recon", verts, faces, colors=colors, fps=12.0)
    assert not s.consistent_topology and (s.n_frames, s.n_vertices, s.n_faces) == (4, 8, 13)
    # Packed: one array each, cut by offsets that rise from 0 by each frame's count.
    assert s.vertices.shape == (30, 3) and s.vertices.dtype == np.float32
    assert s.faces.shape == (48, 3) and s.faces.dtype == np.int32
    assert s.colors.shape == (30, 4) and s.colors.dtype == np.uint8
    assert s.vertex_offsets.dtype == np.int64 and s.face_offsets.dtype == np.int64
    assert s.vertex_offsets.tolist() == [0, 8, 13, 24, 30] and s.face_offsets.tolist() == [0, 13, 20, 39, 48]
    assert s.vertex_counts.tolist() == [8, 5, 11, 6] and s.face_counts.tolist() == [13, 7, 19, 9]
    for i in range(4):
        v, f = s.frame(i)
        np.testing.assert_array_equal(v, verts[i])
        np.testing.assert_array_equal(f, faces[i])  # local indices, as given
        np.testing.assert_array_equal(s.frame_vertices(i), verts[i])
        np.testing.assert_array_equal(s.frame_faces(i), faces[i])
        np.testing.assert_array_equal(s.frame_colors(i), colors[i])
    np.testing.assert_array_equal(s.frame_vertices(-1), verts[-1])
    with pytest.raises(IndexError):
        s.frame_vertices(4)
    # The constructor takes the lists too, and the packed arrays themselves.
    same = MeshSequence("recon", verts, faces, fps=12.0, colors=colors)
    packed = MeshSequence(
        "recon",
        s.vertices,
        s.faces,
        fps=12.0,
        colors=s.colors,
        vertex_offsets=s.vertex_offsets,
        face_offsets=s.face_offsets,
    )
    for other in (same, packed):
        for field in ("vertices", "faces", "colors", "vertex_offsets", "face_offsets"):
            np.testing.assert_array_equal(getattr(other, field), getattr(s, field))
    # A 4D sequence answers the same accessors.
    v, f = box_mesh()
    s4 = MeshSequence("box", np.stack([v, v + 1]), f, colors=np.zeros((8, 3), np.uint8))
    assert s4.vertex_counts.tolist() == [8, 8] and s4.face_counts.tolist() == [12, 12]
    np.testing.assert_array_equal(s4.frame(1)[0], v + 1)
    assert s4.frame(1)[1] is s4.faces and s4.frame_colors(1) is s4.colors


def test_3d_video_centroids_and_bounds_match_each_frame_alone():
    verts, faces, _ = three_d_video(seed=3, counts=(9, 4, 7, 12, 5))
    faces[1] = np.array([[0, 0, 1], [2, 2, 2]], np.int32)  # zero area: falls back to the vertex mean
    s = MeshSequence.from_frames("recon", verts, faces)
    brute = np.stack([surface_centroids(v[None], f)[0] for v, f in zip(verts, faces, strict=False)])
    np.testing.assert_allclose(s.centroids(), brute, atol=1e-6)
    np.testing.assert_allclose(s.centroids()[1], verts[1].mean(0), atol=1e-7)
    lo = np.array([v.min(0) for v in verts], np.float64)
    hi = np.array([v.max(0) for v in verts], np.float64)
    np.testing.assert_array_equal(s.frame_bounds(), np.stack([lo, hi], axis=1))
    np.testing.assert_array_equal(s.bounds(), [lo.min(0), hi.max(0)])
    assert s.distance_travelled() == pytest.approx(root_path_length(brute, s.fps), abs=1e-5)


@pytest.mark.parametrize("block_faces", [1, 50, 100, 10_000])
def test_3d_video_centroids_across_blocks(block_faces):
    """Frames split over blocks of any size (even below one frame's faces) give each frame's own centroid."""
    verts, faces, _ = three_d_video(seed=5, counts=(30, 20, 40, 25, 35, 10))
    s = MeshSequence.from_frames("recon", verts, faces)
    brute = np.stack([surface_centroids(v[None], f)[0] for v, f in zip(verts, faces, strict=False)])
    c = packed_surface_centroids(s.vertices, s.faces, s.vertex_offsets, s.face_offsets, block_faces=block_faces)
    np.testing.assert_allclose(c, brute, atol=1e-6)


def test_packed_validation_names_the_frame():
    verts, faces, colors = three_d_video()
    s = MeshSequence.from_frames("recon", verts, faces)
    bad_f = s.faces.copy()
    bad_f[s.face_offsets[2]] = [0, 1, 11]  # frame 2 has 11 vertices: index 11 is out of range
    with pytest.raises(InvalidMeshError, match="'recon', frame 2: face index out of range"):
        MeshSequence("recon", s.vertices, bad_f, vertex_offsets=s.vertex_offsets, face_offsets=s.face_offsets)
    bad_v = s.vertices.copy()
    bad_v[s.vertex_offsets[3] + 1] = np.nan
    with pytest.raises(InvalidMeshError, match="frame 3: 1 vertices have NaN"):
        MeshSequence("recon", bad_v, s.faces, vertex_offsets=s.vertex_offsets, face_offsets=s.face_offsets)
    with pytest.raises(InvalidMeshError, match="vertex_offsets must rise from 0 to 30"):
        MeshSequence("recon", s.vertices, s.faces, vertex_offsets=s.vertex_offsets[:-1], face_offsets=s.face_offsets)
    with pytest.raises(InvalidMeshError, match="vertex_offsets give 3 frames, face_offsets 4"):
        MeshSequence("recon", s.vertices, s.faces, vertex_offsets=[0, 8, 13, 30], face_offsets=s.face_offsets)
    with pytest.raises(InvalidMeshError, match="both vertex_offsets and face_offsets"):
        MeshSequence("recon", s.vertices, s.faces, vertex_offsets=s.vertex_offsets)
    with pytest.raises(InvalidMeshError, match="frame 1: empty mesh"):
        MeshSequence("recon", s.vertices, s.faces, vertex_offsets=[0, 8, 8, 24, 30], face_offsets=s.face_offsets)
    with pytest.raises(InvalidMeshError, match="colors must have shape"):
        MeshSequence(
            "recon", s.vertices, s.faces, colors=colors[0], vertex_offsets=s.vertex_offsets, face_offsets=s.face_offsets
        )
    with pytest.raises(InvalidMeshError, match="frame 1: colors have 3 channels, frame 0's 4"):
        MeshSequence.from_frames("recon", verts, faces, colors=[colors[0], colors[1][:, :3]] + colors[2:])
    with pytest.raises(InvalidMeshError, match="frame 2: colors must have shape"):
        MeshSequence.from_frames("recon", verts, faces, colors=colors[:2] + [colors[3], colors[2]])


def test_distance_is_ground_path_of_centroid(box):
    s = seq_from_box(box, frames=5, shift=(0.3, 0.2, 0.4))
    # y movement does not count; each step moves 0.5 m on the ground.
    assert s.distance_travelled() == pytest.approx(4 * 0.5, rel=1e-6)
    assert ground_path_length(np.zeros((1, 3))) == 0.0


def test_centroid_is_area_weighted_and_triangulation_independent(box):
    v, f = box
    c = surface_centroids(v[None], f)[0]
    assert np.allclose(c, 0.0, atol=1e-6)
    # Splitting one face at its centre adds a vertex but does not move the surface centroid.
    tri = f[0]
    mid = v[tri].mean(0)
    v2 = np.vstack([v, mid])
    f2 = np.vstack([f[1:], [[tri[0], tri[1], 8], [tri[1], tri[2], 8], [tri[2], tri[0], 8]]])
    assert np.allclose(surface_centroids(v2[None], f2)[0], c, atol=1e-6)
    assert not np.allclose(v2.mean(0), v.mean(0))


def test_vertex_normals_point_outwards(box):
    v, f = box
    n = vertex_normals(v, f)
    assert np.all(np.einsum("ij,ij->i", n, v) > 0)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)


def _set(a, index, value):
    a = a.copy()
    a[index] = value
    return a


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda v, f: (_set(v, (1, 3, 0), np.nan), f), "frame 1"),
        (lambda v, f: (_set(v, (2, 0, 1), np.inf), f), "frame 2"),
        (lambda v, f: (v, f + 1), "out of range"),
        (lambda v, f: (v, -f), "out of range"),
        (lambda v, f: (v[:0], f), "no frames"),
        (lambda v, f: (v[:, :0], f), "empty mesh"),
        (lambda v, f: (v, f[:0]), "empty mesh"),
        (lambda v, f: (v, f.astype(float)), "integers"),
        (lambda v, f: (v[..., :2], f), "shape"),
    ],
)
def test_validation_names_sequence_and_frame(box, mutate, message):
    v, f = box
    verts = np.stack([v, v, v])
    bad_v, bad_f = mutate(verts, f)
    with pytest.raises(InvalidMeshError, match=message) as err:
        MeshSequence("walk", bad_v, bad_f)
    assert "walk" in str(err.value)


def test_nan_frame_detected_not_only_first(box):
    v, f = box
    verts = np.stack([v] * 5)
    verts[3, 2, 1] = np.nan
    with pytest.raises(InvalidMeshError, match="frame 3"):
        MeshSequence("jog", verts, f)


def test_per_frame_validation_names_frame(box):
    v, f = box
    bad = v.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InvalidMeshError, match="frame 1"):
        MeshSequence("recon", [v, bad], [f, f])


def test_uv_and_texture_validation(box):
    v, f = box
    tex = np.zeros((4, 4, 3), np.uint8)
    ok = MeshSequence("t", v[None], f, uv=np.zeros((8, 2)), texture=tex)
    assert ok.uv.dtype == np.float32
    with pytest.raises(InvalidMeshError, match="per-vertex uv"):
        MeshSequence("t", v[None], f, uv=np.zeros((5, 2)))
    with pytest.raises(InvalidMeshError, match="uv_faces"):
        MeshSequence("t", v[None], f, uv=np.zeros((5, 2)), uv_faces=f)
    with pytest.raises(InvalidMeshError, match="needs uv"):
        MeshSequence("t", v[None], f, texture=tex)
    with pytest.raises(InvalidMeshError, match="one connectivity"):
        MeshSequence("t", [v], [f], uv=np.zeros((8, 2)))


def test_database_index_and_duplicates(box):
    a = seq_from_box(box, frames=3, name="a")
    b = seq_from_box(box, frames=4, name="b")
    db = Database([a, b])
    assert db.n_frames == 7
    assert list(db.frame_offsets) == [0, 3, 7]
    assert db.global_index("b", 2) == 5
    for g in range(7):
        name, frame = db.locate(g)
        assert db.global_index(name, frame) == g
    with pytest.raises(IndexError):
        db.global_index("a", 3)
    with pytest.raises(IndexError):
        db.locate(7)
    with pytest.raises(DuplicateSequenceError, match="'a'"):
        db.add(seq_from_box(box, name="a"))
    with pytest.raises(KeyError, match="known: a, b"):
        db["c"]


def test_shared_topology(box):
    v, f = box
    a = seq_from_box(box, name="a")
    b = seq_from_box(box, name="b")
    assert Database([a, b]).shared_topology
    other = MeshSequence("c", np.stack([v]), f[:, ::-1])
    assert not Database([a, other]).shared_topology
    recon = MeshSequence("r", [v], [f])
    assert not Database([a, recon]).shared_topology


def test_root_keeps_a_straight_walk_and_cancels_sway():
    """The root averages a cycle of sway away: a straight walk keeps its length to the ends, an
    in-place loop travels ~0 m though its centroid sways metres in all."""
    fps, t = 25.0, np.arange(100) / 25.0
    sway = np.stack(
        [0.05 * np.sin(2 * np.pi * t / 1.2), 0.02 * np.sin(4 * np.pi * t / 1.2), 0.03 * np.cos(4 * np.pi * t / 1.2)], 1
    )
    walk = sway + np.stack([np.zeros_like(t), np.zeros_like(t), 1.3 * t], 1)
    assert root_path_length(walk, fps) == pytest.approx(1.3 * 99 / fps, rel=0.005)
    assert ground_path_length(sway) > 1.0  # what the raw centroid path counted
    assert root_path_length(sway, fps) < 0.05
    steps = root_steps(walk, fps)
    assert steps.shape == (100,) and steps[-1] == 0.0
    np.testing.assert_allclose(steps[:-1], 1.3 / fps, rtol=0.02)  # even at the ends: no padding shrinks them
    loop = sway[:31]  # one cycle whose last frame is its first: the window is the whole clip
    assert root_path_length(loop, fps) == pytest.approx(0.0, abs=1e-9)
    assert root_path_length(walk[:1], fps) == 0.0


@pytest.mark.parametrize("name", ["walk", "jog", "walk_turn_left"])
def test_studio_distance_is_ground_truth_speed_times_duration(studio_db, name):
    seq = studio_db[name]
    truth = seq.metadata["ground_truth"]["speed"] * (seq.n_frames - 1) / seq.fps
    assert seq.distance_travelled() == pytest.approx(truth, rel=0.02)
    assert not seq.in_place
    assert studio_db["stand"].in_place


@pytest.fixture(scope="module")
def robot_store(tmp_path_factory):
    from surfanim.cli import main
    from surfanim.data.store import Store

    glb = shared("robot_expressive", "RobotExpressive.glb")
    db = tmp_path_factory.mktemp("robot") / "robot"
    assert main(["-q", "ingest", str(glb), "--scale", "0.38", "-o", str(db)]) == 0
    return Store.open(db)


def test_in_place_game_clips_travel_nothing(robot_store, capsys):
    """RobotExpressive's clips are in place: their centroid sways 0.15-0.34 m a loop (the raw
    path), their root ~0 m; the info table and JSON mark them."""
    import json

    from surfanim.cli import main

    entries = {e["name"]: e for e in robot_store.describe()["sequences"]}
    for name in ("Walking", "Running", "Idle"):
        e = entries[name]
        assert e["distance"] / e["duration"] < 0.05, (name, e["distance"])
        assert e["in_place"] is True
        seq = robot_store.load_sequence(name)
        assert seq.in_place and seq.distance_travelled() == pytest.approx(e["distance"], abs=1e-5)
    assert entries["Death"]["in_place"] is False  # it falls over: the root moves
    assert main(["info", str(robot_store.path)]) == 0
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()[2:]}
    assert rows["Walking"].endswith("in place") and not rows["Death"].endswith("in place")
    assert main(["info", "--json", str(robot_store.path)]) == 0
    assert {s["name"]: s["in_place"] for s in json.loads(capsys.readouterr().out)["sequences"]}["Running"] is True
