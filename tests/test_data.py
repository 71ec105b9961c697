import numpy as np
import pytest

from surfanim import Database, InvalidMeshError, MeshSequence
from surfanim.errors import DuplicateSequenceError
from surfanim.data.geometry import ground_path_length, surface_centroids, vertex_normals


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
