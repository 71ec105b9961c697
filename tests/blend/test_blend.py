"""Blending: identities, independent quality metrics, hybrid convergence, time-warping."""

import numpy as np
import pytest

from conftest import shared
from surfanim.blend import HybridBlender, NonlinearBlender, align_rigid_y, apply_rigid_y, blend, linear_blend
from surfanim.blend.nonlinear import polar
from surfanim.blend.timewarp import blend_sequences, time_warp
from surfanim.errors import TopologyMismatchError


def bent_cylinder(bend, n_ring=24, n_len=48, r=0.08, length=1.0):
    """A closed tube whose centreline is an arc turning ``bend`` radians over its length."""
    th = np.linspace(0, 2 * np.pi, n_ring, endpoint=False)
    rings = []
    for tt in np.linspace(0, 1, n_len):
        phi = bend * tt
        c = (
            np.array([0.0, tt * length, 0.0])
            if abs(bend) < 1e-9
            else np.array([(1 - np.cos(phi)) / bend, np.sin(phi) / bend, 0.0]) * length
        )
        u = np.array([np.cos(phi), -np.sin(phi), 0.0])
        rings.append(c + r * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * np.array([0.0, 0.0, 1.0])))
    v = np.concatenate(rings)
    f = []
    for i in range(n_len - 1):
        for j in range(n_ring):
            a, b = i * n_ring + j, i * n_ring + (j + 1) % n_ring
            f += [(a, b + n_ring, b), (a, a + n_ring, b + n_ring)]
    n = len(v)
    v = np.vstack([v, rings[0].mean(0), rings[-1].mean(0)])
    o = (n_len - 1) * n_ring
    for j in range(n_ring):
        f += [(n, j, (j + 1) % n_ring), (n + 1, o + (j + 1) % n_ring, o + j)]
    return v.astype(np.float32), np.array(f, np.int32)


def edges(f):
    return np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])


def edge_error(x, ref_lengths, e):
    length = np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)
    return float(np.mean(np.abs(length - ref_lengths) / ref_lengths))


def volume(x, f):
    t = np.asarray(x, np.float64)[f]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6)


def test_identities_and_continuity():
    v0, f = bent_cylinder(0.0)
    v1, _ = bent_cylinder(np.pi / 2)
    meshes = np.stack([v0, v1])
    b = NonlinearBlender(v0, f)
    np.testing.assert_allclose(b.blend(np.stack([v1, v1]), [0.4, 0.6]), v1, atol=1e-5)  # with itself
    np.testing.assert_allclose(b.blend(meshes, [1, 0]), v0, atol=1e-5)
    np.testing.assert_allclose(b.blend(meshes, [0, 1]), v1, atol=1e-5)
    ws = np.linspace(0, 1, 11)
    out = [b.blend(meshes, [1 - w, w]) for w in ws]
    steps = [np.abs(out[k + 1] - out[k]).max() for k in range(10)]
    assert max(steps) < 3 * min(steps) + 1e-4  # varies smoothly, no jump
    np.testing.assert_allclose(blend(meshes, [0.5, 0.5], faces=f), b.blend(meshes, [0.5, 0.5]), atol=1e-5)
    # The hybrid is exact at its samples (w = 0.5 is one of 9) and close in between.
    np.testing.assert_allclose(
        blend(meshes, [0.5, 0.5], faces=f, method="hybrid"), b.blend(meshes, [0.5, 0.5]), atol=1e-5
    )
    assert np.abs(blend(meshes, [0.4, 0.6], faces=f, method="hybrid") - b.blend(meshes, [0.4, 0.6])).max() < 0.01


def test_bent_cylinder_keeps_lengths_and_volume():
    v0, f = bent_cylinder(0.0)
    v1, _ = bent_cylinder(np.pi)
    e = edges(f)
    l0 = np.linalg.norm(v0[e[:, 0]] - v0[e[:, 1]], axis=1)
    l1 = np.linalg.norm(v1[e[:, 0]] - v1[e[:, 1]], axis=1)
    b = NonlinearBlender(v0, f)
    for w in (0.25, 0.5, 0.75):
        ref = (1 - w) * l0 + w * l1
        vol = (1 - w) * volume(v0, f) + w * volume(v1, f)
        nl = b.blend(np.stack([v0, v1]), [1 - w, w])
        li = linear_blend(np.stack([v0, v1]), [1 - w, w])
        # measured: edges 0.03 % vs 25 % at w = 0.5, volume -0.01 % vs -50 %
        assert edge_error(nl, ref, e) < 0.01 < 0.1 < edge_error(li, ref, e)
        assert abs(volume(nl, f) / vol - 1) < 0.01 and abs(volume(li, f) / vol - 1) > 0.3


def test_samba_frames_blend_better_than_linear():
    from surfanim.io.ingest import read_source

    seq = read_source(shared("vlasic_samba"))[0]
    a, c = seq.vertices[20], seq.vertices[75]
    angle, t = align_rigid_y(c, a)
    c = apply_rigid_y(c, angle, t)
    f = seq.faces
    e = edges(f)
    la = np.linalg.norm(a[e[:, 0]] - a[e[:, 1]], axis=1)
    lc = np.linalg.norm(c[e[:, 0]] - c[e[:, 1]], axis=1)
    ref = 0.5 * (la + lc)
    nl = blend(np.stack([a, c]), [0.5, 0.5], faces=f)
    li = linear_blend(np.stack([a, c]), [0.5, 0.5])
    assert edge_error(nl, ref, e) < 0.7 * edge_error(li, ref, e)


def test_hybrid_approaches_nonlinear():
    v0, f = bent_cylinder(0.0)
    v1, _ = bent_cylinder(np.pi)
    meshes = np.stack([v0, v1])
    b = NonlinearBlender(v0, f)
    probes = np.linspace(0.05, 0.95, 7)
    exact = [b.blend(meshes, [1 - w, w]) for w in probes]
    errors = []
    for k in (2, 3, 5, 9, 17):
        h = HybridBlender(b, meshes, samples=k)
        errors.append(max(np.abs(h.blend(w) - x).max() for w, x in zip(probes, exact, strict=False)))
    assert all(errors[i + 1] < errors[i] for i in range(len(errors) - 1))
    assert errors[-1] < 0.05 * errors[0]


def test_polar_decomposition():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(2)
    r = Rotation.random(500, random_state=3).as_matrix()
    a = rng.normal(size=(500, 3, 3))
    s = np.einsum("tij,tkj->tik", a, a) * 0.2 + np.eye(3)  # symmetric positive definite
    rot, stretch = polar(r @ s)
    np.testing.assert_allclose(rot, r, atol=1e-8)
    np.testing.assert_allclose(stretch, s, atol=1e-8)


def test_rigid_y_alignment_recovers_a_known_motion():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(200, 3)).astype(np.float32)
    dst = apply_rigid_y(src, 0.7, np.array([1.5, 0.0, -2.0]))
    angle, t = align_rigid_y(src, dst)
    assert angle == pytest.approx(0.7, abs=1e-6)
    np.testing.assert_allclose(t, [1.5, 0.0, -2.0], atol=1e-5)


def test_refuses_other_connectivity():
    v0, f = bent_cylinder(0.0)
    b = NonlinearBlender(v0, f)
    with pytest.raises(TopologyMismatchError):
        b.blend(np.stack([v0[:-5], v0[:-5]]), [0.5, 0.5])


def test_time_warp_aligns_foot_contacts(studio_db):
    from surfanim.studio import build_studio

    db = build_studio(n_vertices=2000, motions=["walk_slow", "walk_fast"])
    slow, fast = db["walk_slow"], db["walk_fast"]
    warp = time_warp([slow.vertices, fast.vertices])
    assert np.all(np.diff(warp, axis=1) > 0)  # strictly monotone
    k = np.arange(warp.shape[1])
    for side in ("l", "r"):
        s = np.array(slow.metadata["ground_truth"]["foot_strikes_s"][side]) * slow.fps
        f = np.array(fast.metadata["ground_truth"]["foot_strikes_s"][side]) * fast.fps
        n = min(len(s), len(f)) - 1  # the last strike can fall off the end of the shorter clip
        us = np.interp(s[:n], warp[0], k)
        uf = np.interp(f[:n], warp[1], k)
        # within 2 frames of the slow walk (its cycle is 30 frames)
        assert np.max(np.abs(us - uf)) < 2.0, (side, us, uf)
    out = blend_sequences([slow.vertices, fast.vertices], slow.faces, [0.5, 0.5], method="linear")
    assert len(out) == round(0.5 * slow.n_frames + 0.5 * fast.n_frames)


def test_blend_command(studio_db, tmp_path, capsys):
    from surfanim import Database
    from surfanim.cli import main
    from surfanim.data.store import load_database, save_database

    source = save_database(Database([studio_db["walk"], studio_db["jog"]]), tmp_path / "db")
    before = source.content_hash
    code = main(
        [
            "blend",
            str(tmp_path / "db"),
            "--sequences",
            "walk,jog",
            "--weights",
            "0.5,0.5",
            "-o",
            str(tmp_path / "out"),
            "--name",
            "walk_jog",
            "--no-video",
            "--quiet",
        ]
    )
    assert code == 0, capsys.readouterr().err
    # The source database is not changed unless --into asks (a later synthesize finds what was ingested).
    from surfanim.data.store import Store

    assert Store.open(tmp_path / "db").content_hash == before and Store.open(tmp_path / "db").sequence_names == [
        "walk",
        "jog",
    ]
    db = load_database(tmp_path / "out" / "store")
    seq = db["walk_jog"]
    assert seq.metadata["blend"]["weights"] == [0.5, 0.5]
    speed = seq.distance_travelled() / (seq.n_frames / seq.fps)
    assert 1.3 < speed < 2.5  # between the walk's 1.3 and the jog's 2.5 m/s
    assert (tmp_path / "out" / "walk_jog.glb").exists()
    args = ["blend", str(tmp_path / "db"), "--sequences", "walk,jog", "--weights", "0.5,0.5", "--name", "walk_jog"]
    assert main([*args, "-o", str(tmp_path / "out2"), "--no-video", "-q", "--into", str(tmp_path / "db")]) == 0
    assert "walk_jog" in Store.open(tmp_path / "db").sequence_names
    np.testing.assert_array_equal(load_database(tmp_path / "db")["walk_jog"].vertices, seq.vertices)
    assert main([*args, "-o", str(tmp_path / "out3"), "--no-video", "-q", "--into", str(tmp_path / "db")]) == 2
    assert "already a sequence" in capsys.readouterr().err and not (tmp_path / "out3").exists()
    assert main([*args, "-o", str(tmp_path / "new"), "--no-video", "-q", "--into", str(tmp_path / "new_db")]) == 0
    assert Store.open(tmp_path / "new_db").sequence_names == ["walk_jog"]
    assert (
        main(["blend", str(tmp_path / "db"), "--sequences", "walk", "--weights", "1", "-o", str(tmp_path / "o2")]) == 2
    )
    assert "at least 2" in capsys.readouterr().err


def test_align_from_angle_turns_about_the_anchor():
    from surfanim.blend.align import align_from_angle

    rng = np.random.default_rng(5)
    src = rng.normal(size=(50, 3)).astype(np.float32)
    anchor_src = src.mean(0)
    anchor_dst = np.array([3.0, 7.0, -1.0])
    out, t = align_from_angle(src, np.pi / 2, anchor_src, anchor_dst)
    # The anchor lands on the target's ground position (its height is kept) ...
    moved = apply_rigid_y(anchor_src[None], np.pi / 2, t)[0]
    np.testing.assert_allclose(moved[[0, 2]], anchor_dst[[0, 2]], atol=1e-5)
    assert moved[1] == pytest.approx(anchor_src[1], abs=1e-6)
    # ... and the shape turned a quarter about y: +z goes to +x.
    d_src = src[1] - src[0]
    d_out = out[1] - out[0]
    np.testing.assert_allclose(d_out, [d_src[2], d_src[1], -d_src[0]], atol=1e-5)


def test_repeated_blend_reuses_the_decomposition(studio_db, monkeypatch):
    import time

    walk, jog = studio_db["walk"], studio_db["jog"]
    meshes = np.stack([walk.vertices[10], jog.vertices[7]])
    calls = []
    decompose = NonlinearBlender.decompose
    monkeypatch.setattr(
        NonlinearBlender, "decompose", lambda self, m, **kw: calls.append(1) or decompose(self, m, **kw)
    )
    first = blend(meshes, [0.3, 0.7], faces=walk.faces, reference=walk.vertices[0])
    again = blend(meshes.copy(), [0.3, 0.7], faces=walk.faces, reference=walk.vertices[0])  # same content
    np.testing.assert_array_equal(again, first)
    assert len(calls) == 1
    other = blend(meshes, [0.6, 0.4], faces=walk.faces, reference=walk.vertices[0])  # other weights: cached too
    assert len(calls) == 1 and not np.array_equal(other, first)
    moved = meshes.copy()
    moved[1, 0, 0] += 1e-3
    blend(moved, [0.3, 0.7], faces=walk.faces, reference=walk.vertices[0])  # other content: decomposed
    assert len(calls) == 2

    # Timing: the best of five, to ride out a loaded machine. A fresh mesh pair each time for
    # the from-scratch figure (the decomposition is ~40 % of it at 3,000 vertices since the
    # rigid alignment and the volume step: cached 0.53-0.62x measured quietly, 2-core VM).
    blender = NonlinearBlender(walk.vertices[0], walk.faces)
    scratch, cached = [], []
    for k in range(5):
        fresh = meshes + np.float32(1e-4 * (k + 1))
        t = time.perf_counter()
        blender.blend(fresh, [0.3, 0.7])
        scratch.append(time.perf_counter() - t)
        t = time.perf_counter()
        blender.blend(fresh, [0.3, 0.7])
        cached.append(time.perf_counter() - t)
    assert min(cached) < 0.8 * min(scratch)


def test_decomposition_cache_is_bounded(monkeypatch):
    import surfanim.blend.nonlinear as nonlinear

    v0, f = bent_cylinder(0.0)
    per_pair = 2 * len(f) * (4 + 9) * 8
    monkeypatch.setattr(nonlinear, "BLEND_CACHE_BYTES", int(2.5 * per_pair))  # read by each new blender
    b = NonlinearBlender(v0, f)
    for k in range(5):
        b.blend(np.stack([v0, bent_cylinder(0.2 * k)[0]]), [0.5, 0.5])
    assert len(b._cache) == 2 and b._cache.nbytes == 2 * per_pair


def turned(x, rotation):
    """``x`` turned by the (3, 3) ``rotation`` about its vertex centroid (float64)."""
    x = np.asarray(x, np.float64)
    c = x.mean(0)
    return (x - c) @ rotation.T + c


def rigid_residual(x, target):
    """RMS distance, metres, of ``x`` from ``target`` after the best rigid motion (Kabsch)."""
    x, target = np.asarray(x, np.float64), np.asarray(target, np.float64)
    p, q = x - x.mean(0), target - target.mean(0)
    u, _, vt = np.linalg.svd(q.T @ p)
    r = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    return float(np.sqrt(np.mean(np.sum((p @ r.T - q) ** 2, 1))))


def test_blend_with_itself_turned_is_the_turn_interpolated(studio_db):
    # A mesh blended with itself turned by R, at weights (1 - a, a), is the mesh turned by R^a
    # about its centroid: the blend's rigid pose is the slerp of the inputs' (any axis).
    from scipy.spatial.transform import Rotation

    walk = studio_db["walk"]
    x = walk.vertices[12].astype(np.float64)
    axes = {"vertical, 90 degrees": np.array([0.0, np.pi / 2, 0.0]), "random axis, 150 degrees": None}
    rng = np.random.default_rng(11)
    for label, rotvec in axes.items():
        if rotvec is None:
            axis = rng.normal(size=3)
            rotvec = np.radians(150) * axis / np.linalg.norm(axis)
        r = Rotation.from_rotvec(rotvec)
        other = turned(x, r.as_matrix())
        for a in (0.5, 0.25, 0.8):
            out = blend(np.stack([x, other]), [1 - a, a], faces=walk.faces)
            expect = turned(x, Rotation.from_rotvec(a * rotvec).as_matrix())
            err = np.abs(out - expect).max()
            assert err < 1e-5, (label, a, err)  # measured 4e-7 to 5e-7 m (the regularisation's shrink)
    # With itself, at any weights and any number of copies, the blend is the mesh.
    for w in ([0.3, 0.7], [0.2, 0.5, 0.3]):
        out = blend(np.stack([x] * len(w)), w, faces=walk.faces, reference=walk.vertices[0])
        assert np.abs(out - x).max() < 1e-5


def blend_figures(a, b, faces, w=0.5):
    """Per frame pair of ``a, b (F, V, 3)``: the non-linear blend, its volume error against the
    sources' weighted mean volume, and its mean edge-length error against their interpolated
    edge lengths."""
    e = edges(faces)
    out = np.stack([blend(np.stack([p, q]), [1 - w, w], faces=faces) for p, q in zip(a, b, strict=True)])
    vol = np.array(
        [
            volume(x, faces) / ((1 - w) * volume(p, faces) + w * volume(q, faces)) - 1
            for x, p, q in zip(out, a, b, strict=True)
        ]
    )

    def lengths(x):
        return np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)

    edge = np.array(
        [
            edge_error(x, (1 - w) * lengths(p) + w * lengths(q), e)
            for x, p, q in zip(out, np.asarray(a, np.float64), np.asarray(b, np.float64), strict=True)
        ]
    )
    return out, vol, edge


def unique_edges(f):
    return np.unique(np.sort(edges(f), 1), axis=0)


def nearest_frame_error(x, frame_lengths, e):
    """Mean relative edge-length error of ``x`` against the real frame (of ``frame_lengths``,
    (F, E)) whose edge lengths are closest, and that frame's index."""
    length = np.linalg.norm(np.asarray(x, np.float64)[e[:, 0]] - np.asarray(x, np.float64)[e[:, 1]], axis=1)
    err = np.mean(np.abs(length - frame_lengths) / frame_lengths, axis=1)
    return float(err.min()), int(err.argmin())


def test_studio_blend_keeps_the_body_at_any_relative_heading(studio_db):
    # The walk against itself half a cycle later, turned 0, 90, 166 and 180 degrees about the
    # vertical and about two random axes. Before the rigid alignment a half turn lost up to
    # 48 % of the volume (edges 10.6 % off); now every heading gives the same body, with the
    # sources' mean volume.
    from scipy.spatial.transform import Rotation

    walk = studio_db["walk"]
    f = walk.faces
    a = walk.vertices[0:40:8].astype(np.float64)
    b = walk.vertices[15:55:8].astype(np.float64)
    e = unique_edges(f)
    assert len(edges(f)) == 2 * len(e)  # closed: volume is meaningful
    frames = walk.vertices.astype(np.float64)
    lengths = np.linalg.norm(frames[:, e[:, 0]] - frames[:, e[:, 1]], axis=2)
    turns = [Rotation.from_rotvec([0.0, np.radians(d), 0.0]).as_matrix() for d in (0, 90, 166, 180)]
    turns += list(Rotation.random(2, random_state=4).as_matrix())
    base = None
    for r in turns:
        out, vol, edge = blend_figures(a, np.stack([turned(x, r) for x in b]), f)
        near = np.array([nearest_frame_error(x, lengths, e)[0] for x in out])
        # measured at every heading: volume within 1e-7 of the sources' mean (+0.1..+1.2 %
        # without the volume step); edges 0.54 % mean, 0.64 % worst against the sources' mean
        # lengths, 2.2 % mean, 2.6 % worst against the walk's nearest real frame
        assert np.abs(vol).max() < 1e-4 and edge.max() < 0.02 and near.max() < 0.05, (vol, edge, near)
        if base is None:
            base = out
        else:
            assert max(rigid_residual(x, y) for x, y in zip(out, base, strict=True)) < 1e-4


def test_samba_halves_blend_at_any_relative_heading():
    # The samba capture's first half against its second (frame i with 87 + i; every 4th pair
    # and all of 44-56, where the skirt of the Poisson solution alone gained 3.4-6.1 %), the
    # second turned 0, 90 and 180 degrees about the vertical and by two random rotations.
    # Before the rigid alignment the half turn lost up to 80 % of the volume; before the
    # volume step the skirt pairs gained up to 6.1 %. Now every heading gives one body with
    # the sources' mean volume.
    from scipy.spatial.transform import Rotation

    from surfanim.data.geometry import rotation_y
    from surfanim.io.ingest import read_source

    seq = read_source(shared("vlasic_samba"))[0]
    f = seq.faces
    frames = seq.vertices.astype(np.float64)
    e = unique_edges(f)
    assert len(e) * 2 == len(edges(f))  # closed
    blender = NonlinearBlender(frames[0], f)
    assert blender.closed
    idx = np.union1d(np.arange(0, 87, 4), np.arange(44, 57))
    a, b = frames[idx], frames[87 + idx]
    lengths = np.linalg.norm(frames[:, e[:, 0]] - frames[:, e[:, 1]], axis=2)  # (175, E)
    # The floor of the nearest-real-frame measure for any blend that interpolates edge
    # lengths: the sources' mean lengths themselves are 5.3 % (mean), 7.0 % (worst) from the
    # capture's nearest frame, as the halves' frames differ by 11.4 %.
    floor = np.array(
        [np.mean(np.abs(0.5 * (lengths[i] + lengths[87 + i]) - lengths) / lengths, axis=1).min() for i in idx]
    )
    turns = [rotation_y(np.radians(d)) for d in (0, 90, 180)] + list(Rotation.random(2, random_state=3).as_matrix())
    base = None
    for r in turns:
        out = np.stack([blender.blend(np.stack([p, turned(q, r)]), [0.5, 0.5]) for p, q in zip(a, b, strict=True)])
        vol = np.array(
            [volume(x, f) / (0.5 * volume(p, f) + 0.5 * volume(q, f)) - 1 for x, p, q in zip(out, a, b, strict=True)]
        )
        near = np.array([nearest_frame_error(x, lengths, e)[0] for x in out])
        mean_lengths = np.array(
            [
                edge_error(x, 0.5 * (lengths[i] + lengths[87 + i]), e)
                for x, i in zip(out.astype(np.float64), idx, strict=True)
            ]
        )
        # measured, every heading: volume within 1e-8 of the target (the Poisson solution
        # alone: +0.7 .. +6.1 %); edges against the nearest real frame 5.7 % mean (these pairs),
        # 7.05 % worst, at most 0.3 % above the floor; against the sources' mean lengths 1.3 %
        # mean, 2.4 % worst (1.0 % and 1.9 % without the volume step)
        assert np.abs(vol).max() < 0.03, vol
        assert np.all(near < floor + 0.005) and near.max() < 0.075, (near, floor)
        assert mean_lengths.max() < 0.03, mean_lengths
        if base is None:
            base = out
        else:  # the same body at every heading
            assert max(rigid_residual(x, y) for x, y in zip(out, base, strict=True)) < 1e-4


def test_volume_kernels_against_references():
    # The signed volume, its gradient and its cubic along a path, against numpy's triple
    # products, central differences and direct evaluation; closedness on a closed, an open and
    # a mis-oriented tube.
    from surfanim.blend._volume import (
        centre_columns_kernel,
        closed_surface,
        signed_volumes_kernel,
        volume_cubic_kernel,
        volume_gradient_kernel,
    )

    v, f = bent_cylinder(1.0, n_ring=8, n_len=6)
    f = f.astype(np.int64)
    rng = np.random.default_rng(5)
    x = v.astype(np.float64) + rng.normal(scale=0.005, size=v.shape) + [3.0, -2.0, 1.0]
    out = np.empty(2)
    signed_volumes_kernel(np.stack([x, x[:, [0, 2, 1]]]), f, out)  # a mirror image: negative
    assert out[0] == pytest.approx(volume(x, f), rel=1e-12) and out[1] == pytest.approx(-volume(x, f), rel=1e-12)
    grad = np.empty_like(x)
    volume_gradient_kernel(x, f, grad)
    h = 1e-6
    fd = np.zeros_like(x)
    for i in range(len(x)):
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, c] += h
            xm[i, c] -= h
            fd[i, c] = (volume(xp, f) - volume(xm, f)) / (2 * h)
    np.testing.assert_allclose(grad, fd, atol=1e-9)
    u = rng.normal(size=x.shape)
    c = np.empty(4)
    volume_cubic_kernel(x, u, f, c)
    for lam in (-0.3, 0.1, 0.7):
        assert np.polyval(c[::-1], lam) == pytest.approx(volume(x + lam * u, f), rel=1e-10)
    centred = x.copy()
    centre_columns_kernel(centred)
    np.testing.assert_allclose(centred, x - x.mean(0), atol=1e-14)
    assert closed_surface(f, len(x))
    assert not closed_surface(f[1:], len(x))  # a hole
    flipped = f.copy()
    flipped[0] = flipped[0, [0, 2, 1]]
    assert not closed_surface(flipped, len(x))  # every edge in two triangles, one turned wrong


def test_volume_step_is_the_constrained_poisson_minimum():
    # keep_volume against an independent constrained minimisation (SciPy's SLSQP) of the same
    # Poisson energy about a blend, on a small tube asked for 5 % more volume: the same volume
    # and, to second order in the correction, the same energy and positions.
    from scipy.optimize import minimize

    v0, f = bent_cylinder(0.0, n_ring=8, n_len=6)
    v1, _ = bent_cylinder(np.pi / 2, n_ring=8, n_len=6)
    f = f.astype(np.int64)
    b = NonlinearBlender(v0, f)
    free = b.blend(np.stack([v0, v1]), [0.5, 0.5]).astype(np.float64)
    target = 1.05 * volume(free, f)
    kept = b.keep_volume(free, target)
    assert volume(kept, f) == pytest.approx(target, rel=1e-9)
    np.testing.assert_allclose(kept.mean(0), free.mean(0), atol=1e-12)
    # The Poisson energy about its minimum ``free``: (x - free)^T A (x - free), A the
    # factorised matrix (cotangent Laplacian plus the tiny regulariser), rebuilt densely.
    n = len(v0)
    a = np.linalg.inv(b._solver.solve(np.eye(n)))
    a = 0.5 * (a + a.T)

    def energy(flat):
        d = flat.reshape(-1, 3) - free
        return float(np.einsum("vc,vw,wc->", d, a, d))

    def volume_gradient(flat):  # numpy: d/dp0 of p0 . (p1 x p2) / 6 is (p1 x p2) / 6, per corner
        t = flat.reshape(-1, 3)[f]
        g = np.zeros((n, 3))
        for c in range(3):
            np.add.at(g, f[:, c], np.cross(t[:, (c + 1) % 3], t[:, (c + 2) % 3]) / 6)
        return g.reshape(-1) / target

    res = minimize(
        energy,
        free.reshape(-1),
        jac=lambda flat: 2 * (a @ (flat.reshape(-1, 3) - free)).reshape(-1),
        constraints=[
            {"type": "eq", "fun": lambda flat: volume(flat.reshape(-1, 3), f) / target - 1, "jac": volume_gradient}
        ],
        method="SLSQP",
        options={"maxiter": 500, "ftol": 1e-15},
    )
    assert res.success, res.message
    ref = res.x.reshape(-1, 3)
    ref += free.mean(0) - ref.mean(0)
    moved = np.abs(kept - free).max()
    # measured: energy 1.000015 times SLSQP's, positions within 0.6 % of the 5.5 mm moved
    assert energy(kept.reshape(-1)) <= 1.001 * energy(ref.reshape(-1))
    assert np.abs(kept - ref).max() < 0.02 * moved


def test_open_meshes_keep_the_poisson_solution():
    # An open tube (no caps) encloses no volume: the blend is the Poisson solution as before.
    v0, f = bent_cylinder(0.0)
    v1, _ = bent_cylinder(np.pi)
    ring = 24
    open_f = f[: -2 * ring]  # the caps are the last faces
    b = NonlinearBlender(v0, open_f)
    assert not b.closed and b.volumes(np.stack([v0, v1])) is None
    assert NonlinearBlender(v0, f).closed
    meshes = np.stack([v0, v1])
    q, s = b.decompose(meshes)
    lin = linear_blend(meshes, [0.5, 0.5])
    free = b.blend_decomposed(q, s, np.array([0.5, 0.5]), lin)
    np.testing.assert_array_equal(b.blend(meshes, [0.5, 0.5]), free)
    np.testing.assert_array_equal(b.keep_volume(free.astype(np.float64), 1.0), free.astype(np.float64))


def test_volume_step_is_rotation_and_translation_covariant():
    # Both inputs moved by one rigid motion: the blend (volume step included: here the Poisson
    # solution is 2.2 % short of the target volume and the step moves it up to 2.7 mm) moves
    # with them; with itself and at weights (0, 1) it is the input.
    from scipy.spatial.transform import Rotation

    v0, f = bent_cylinder(0.0)
    v1, _ = bent_cylinder(np.pi / 2)
    v1 = (v1 * np.float32(1.2)).astype(np.float32)
    b = NonlinearBlender(v0, f)
    meshes = np.stack([v0, v1]).astype(np.float64)
    q, s = b.decompose(meshes)
    w = np.array([0.4, 0.6])
    free = b.blend_decomposed(q, s, w, linear_blend(meshes, w))
    out = b.blend(meshes, w)
    assert np.abs(out - free).max() > 1e-4  # the step does something here
    r = Rotation.from_rotvec([0.3, -1.2, 2.0]).as_matrix()
    t = np.array([0.5, -2.0, 3.0])
    moved = b.blend(meshes @ r.T + t, w)
    np.testing.assert_allclose(moved, out @ r.T + t, atol=2e-5)
    np.testing.assert_allclose(b.blend(np.stack([v1, v1]), [0.3, 0.7]), v1, atol=1e-5)
    np.testing.assert_allclose(b.blend(meshes, [0.0, 1.0]), v1, atol=1e-5)


def _pieces_blend_error(vertices, faces, other) -> float:
    """Largest distance of the 0.5/0.5 non-linear blend from the 0.5/0.5 linear one, metres."""
    blender = NonlinearBlender(vertices, faces)
    meshes = np.stack([vertices, other]).astype(np.float64)
    out = blender.blend(meshes, [0.5, 0.5])
    return float(np.linalg.norm(out - meshes.mean(0), axis=1).max())


def test_separate_pieces_stay_where_the_inputs_put_them():
    """Two boxes apart, the second moved: each box of the blend sits halfway (the Laplacian
    leaves every piece's translation free; before, the pieces were all pulled onto the one
    centroid, 0.5 m off)."""
    from conftest import box_mesh

    v1, f1 = box_mesh(0.2, (-0.5, 0.3, 0.0))
    v2, f2 = box_mesh(0.2, (0.5, 0.3, 0.0))
    v = np.vstack([v1, v2]).astype(np.float64)
    f = np.vstack([f1, f2 + len(v1)])
    moved = v.copy()
    moved[len(v1) :] += [0.0, 0.0, 0.4]
    assert _pieces_blend_error(v, f, moved) < 1e-6


def test_a_triangle_soup_blends_in_place():
    """The Khronos Fox is a triangle soup (every triangle its own three vertices): a blend of
    two of its Run frames stays on the frames (before: 720 of 1,728 vertices pulled up to
    0.93 m onto the centroid, and a looped Run jumped 5x its own largest step)."""
    from surfanim.io.ingest import read_source

    run = next(s for s in read_source(shared("fox", "Fox.glb"), scale=0.01, fps=25) if s.name == "Run")
    a, b = run.vertices[27].astype(np.float64), run.vertices[2].astype(np.float64)
    step = float(np.linalg.norm(np.diff(run.vertices, axis=0), axis=-1).max())
    assert _pieces_blend_error(a, run.faces, a) < 1e-5  # a frame blended with itself is itself (as other tests, 1e-5 m)
    assert _pieces_blend_error(a, run.faces, b) < step  # between the two frames, not collapsed
