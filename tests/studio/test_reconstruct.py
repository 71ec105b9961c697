"""Reconstructed 3D video against the exact surface it was made from (issue 27.1).

Every check uses an independent reference: brute-force closest points (the array form of
the point-triangle test, over every triangle), the true mesh's own volume, the truth's points
read back through the store, and a turned and moved copy of the same frame.
"""

import numpy as np
import pytest

from conftest import shared
from surfanim.cli import main
from surfanim.errors import ParameterError
from surfanim.shape.proximity import closest_points, point_triangle
from surfanim.shape.reconstruct import load_truth, reconstruct_frame, reconstruct_sequence

VOXEL = 0.02


@pytest.fixture(scope="module")
def walk():
    from surfanim.studio import build_studio

    return build_studio(n_vertices=2000, motions=["walk"], fps=5)["walk"]


@pytest.fixture(scope="module")
def samba():
    from surfanim.io.meshfile import read_mesh

    m = read_mesh(shared("vlasic_samba", "mesh_0000.obj"), load_texture=False)
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


def brute_closest(p, v, f):
    """Distance from each point to the nearest of all triangles (no tree, no pruning)."""
    t = np.asarray(v, np.float64)[f]
    b = point_triangle(p[:, None], t[None, :, 0], t[None, :, 1], t[None, :, 2])
    return np.linalg.norm(np.einsum("ntc,tcd->ntd", b, t) - p[:, None], axis=-1).min(axis=1)


def signed_volume(v, f):
    t = np.asarray(v, np.float64)[f]
    return np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6


def edge_use_counts(faces):
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0, return_counts=True)[1]


def errors(verts, truth, v, f):
    return np.linalg.norm(truth.points(v, f) - verts, axis=1)


def check_truth(verts, truth, v, f, voxel, rng):
    """The truth is on the true mesh, near the vertex, and the nearest point there is."""
    assert truth.triangle.dtype == np.int32 and truth.barycentric.dtype == np.float32
    assert len(truth.triangle) == len(verts) and truth.triangle.max() < len(f)
    assert (truth.barycentric >= 0).all() and np.allclose(truth.barycentric.sum(1), 1, atol=1e-6)
    d = errors(verts, truth, v, f)
    assert np.percentile(d, 95) < voxel / 4 and d.max() < voxel
    pick = rng.choice(len(verts), 150, replace=False)
    assert np.allclose(d[pick], brute_closest(verts[pick].astype(np.float64), v, f), atol=1e-5)
    return d


def test_studio_frame_lies_on_the_true_surface(walk):
    v, f = walk.frame_vertices(3), walk.frame_faces(3)
    verts, faces, truth = reconstruct_frame(v, f, VOXEL)
    check_truth(verts, truth, v, f, VOXEL, np.random.default_rng(1))
    assert np.all(edge_use_counts(faces) == 2)  # closed, manifold
    # Partial-volume marching cubes keeps the volume: within 3 % at 2 cm, 10 % asked at 1 cm.
    assert signed_volume(verts, faces) == pytest.approx(signed_volume(v, f), rel=0.03)


def test_finer_voxels_are_closer(walk):
    v, f = walk.frame_vertices(0), walk.frame_faces(0)
    means = [errors(*reconstruct_frame(v, f, vox)[::2], v, f).mean() for vox in (0.04, 0.02)]
    assert means[1] < 0.7 * means[0]


def test_samba_frame_lies_on_the_true_surface(samba):
    v, f = samba
    verts, faces, truth = reconstruct_frame(v, f, VOXEL)
    check_truth(verts, truth, v, f, VOXEL, np.random.default_rng(2))
    assert signed_volume(verts, faces) == pytest.approx(signed_volume(v, f), rel=0.05)


def test_closest_points_equal_brute_force_away_from_the_surface(samba):
    v, f = samba
    rng = np.random.default_rng(3)
    p = v[rng.choice(len(v), 200)] + rng.normal(0, 0.05, (200, 3))  # up to ~15 cm off
    tri, bary, dist = closest_points(p, v, f)
    assert np.allclose(dist, brute_closest(p, v, f), atol=1e-9)
    on = np.einsum("nc,ncd->nd", bary, v[f[tri]])
    assert np.allclose(np.linalg.norm(on - p, axis=1), dist, atol=1e-9)


def test_error_statistics_do_not_depend_on_pose_in_the_world(walk):
    v, f = walk.frame_vertices(2).astype(np.float64), walk.frame_faces(2)
    c, s = np.cos(0.7), np.sin(0.7)
    turn = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    moved = v @ turn.T + np.array([1.234, 0.0, -0.567])
    stats = []
    for w in (v, moved):
        verts, faces, truth = reconstruct_frame(w, f, VOXEL)
        d = errors(verts, truth, w, f)
        stats.append((d.mean(), np.percentile(d, 95), len(verts), signed_volume(verts, faces)))
    (m0, p0, n0, vol0), (m1, p1, n1, vol1) = stats
    assert m1 == pytest.approx(m0, rel=0.15) and p1 == pytest.approx(p0, rel=0.15)
    assert n1 == pytest.approx(n0, rel=0.05) and vol1 == pytest.approx(vol0, rel=0.01)


def test_noise_moves_vertices_along_normals_by_the_asked_deviation(walk):
    v, f = walk.frame_vertices(1), walk.frame_faces(1)
    clean, _, _ = reconstruct_frame(v, f, VOXEL)
    noisy, _, truth = reconstruct_frame(v, f, VOXEL, noise=0.004, rng=np.random.default_rng(5))
    step = np.linalg.norm(noisy - clean, axis=1)
    assert np.std(np.concatenate([step, -step])) == pytest.approx(0.004, rel=0.05)
    # The truth is the point the vertex stood for before the noise: the same as without it.
    assert np.allclose(truth.points(v, f), reconstruct_frame(v, f, VOXEL)[2].points(v, f), atol=1e-6)


def test_holes_open_the_surface(walk):
    v, f = walk.frame_vertices(1), walk.frame_faces(1)
    closed = reconstruct_frame(v, f, VOXEL)
    verts, faces, truth = reconstruct_frame(v, f, VOXEL, holes=3, rng=np.random.default_rng(6))
    assert (edge_use_counts(closed[1]) == 1).sum() == 0
    assert (edge_use_counts(faces) == 1).sum() > 10  # open boundary edges around the holes
    assert len(faces) < len(closed[1]) and len(truth.triangle) == len(verts)
    assert faces.max() == len(verts) - 1 and len(np.unique(faces)) == len(verts)  # no stray vertex
    check_truth(verts, truth, v, f, VOXEL, np.random.default_rng(7))


def test_sequence_has_its_own_connectivity_every_frame(walk):
    short = walk.__class__("walk", walk.vertices[:3], walk.faces, fps=walk.fps, metadata=walk.metadata)
    r = reconstruct_sequence(short, 0.03)
    seq, truth = r.sequence, r.truth
    assert not seq.consistent_topology and seq.n_frames == 3
    assert len(set(seq.vertex_counts.tolist())) > 1 or not np.array_equal(seq.frame_faces(0), seq.frame_faces(1))
    assert np.array_equal(truth.vertex_offsets, seq.vertex_offsets)
    assert seq.metadata["reconstruction"]["voxel"] == 0.03 and seq.metadata["ground_truth"]
    for i in range(3):
        d = errors(seq.frame_vertices(i), truth.frame(i), short.frame_vertices(i), short.faces)
        assert np.percentile(d, 95) < 0.03 / 4


@pytest.mark.parametrize(
    ("kw", "word"),
    [({"voxel": 0.0}, "voxel"), ({"voxel": 2.0}, "voxel"), ({"noise": -1.0}, "noise"), ({"holes": -2}, "holes")],
)
def test_bad_options_are_refused_naming_them(walk, kw, word):
    args = {"voxel": VOXEL, **kw}
    with pytest.raises(ParameterError, match=word) as e:
        reconstruct_frame(walk.frame_vertices(0), walk.faces, args.pop("voxel"), **args)
    assert e.value.names == (word,)


def test_cli_studio_reconstruct_then_info(tmp_path, capsys):
    db = tmp_path / "db"
    assert main(["studio", "-o", str(db), "--vertices", "2000", "--fps", "2", "--reconstruct", "0.04", "-q"]) == 0
    assert "reconstructed at 0.04 m" in capsys.readouterr().out
    assert main(["info", str(db)]) == 0
    out = capsys.readouterr().out
    assert "3D video reconstructed at 0.04 m voxels" in out and "4D" not in out.split("bounds (m)")[1]
    # The truth of every sequence comes back from the store, as arrays, and points at the
    # performed surface.
    from surfanim.data.store import Store
    from surfanim.studio import build_studio

    store = Store.open(db)
    seq = store.load_sequence("walk")
    truth = load_truth(store, "walk")
    assert truth is not None and np.array_equal(truth.vertex_offsets, seq.vertex_offsets)
    true = build_studio(n_vertices=2000, motions=["walk"], fps=2)["walk"]
    d = errors(seq.frame_vertices(1), truth.frame(1), true.frame_vertices(1), true.faces)
    assert np.percentile(d, 95) < 0.01


@pytest.mark.parametrize(
    ("extra", "said"),
    [
        (["--reconstruct", "0"], "--reconstruct must be a voxel size"),
        (["--reconstruct", "5"], "--reconstruct must be a voxel size"),
        (["--reconstruct", "0.02", "--remesh"], "--reconstruct makes 3D video of its own: not with --remesh"),
        (["--reconstruct", "0.02", "--capture"], "not with --reconstruct"),
        (["--reconstruct", "0.02", "--noise", "-0.1"], "--noise must be"),
        (["--reconstruct", "0.02", "--holes", "-1"], "--holes must be"),
        (["--noise", "0.001"], "--noise and holes apply to a reconstruction: add --reconstruct"),
    ],
)
def test_cli_refuses_bad_reconstruction_options(tmp_path, capsys, extra, said):
    out = tmp_path / "db"
    assert main(["studio", "-o", str(out), "--vertices", "2000", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0], err
    assert not out.exists()


def test_capture_refuses_3d_video_in_one_line(tmp_path, capsys):
    db = tmp_path / "db"
    assert main(["studio", "-o", str(db), "--vertices", "2000", "--fps", "2", "--remesh", "-q"]) == 0
    capsys.readouterr()
    assert main(["capture", str(db), "--sequences", "walk", "--cameras", "2", "--size", "64"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "walk is 3D video; register it first" in err[0], err
    assert not (db / "derived").exists() or not any((db / "derived").iterdir())


def test_closest_points_on_degenerate_triangles():
    """A triangle with a repeated corner (an edge of no length) or of one point, as marching
    cubes can make: closest points found, no division by zero (the registration of a 1 cm
    studio reconstruction stopped on one)."""
    from surfanim.shape.proximity import closest_points

    v = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 0]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    p = np.array([[0.5, 0.2, 0.3], [1, 0, 0], [0, 0, 0], [2, 0, 0], [0, 1, 0], [-1, 0, 0]], float)
    tri, bary, d = closest_points(p, v, f)
    np.testing.assert_allclose(d, [np.hypot(0.2, 0.3), 0, 0, 1, 0, 1], atol=1e-9)
    assert np.isfinite(bary).all() and np.allclose(bary.sum(axis=1), 1) and (bary >= -1e-12).all()
