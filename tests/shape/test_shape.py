"""Shape histograms and the similarity matrix, against brute force and known invariants."""

import numpy as np
import pytest

from conftest import box_mesh, shared
from surfanim.data.geometry import rotation_y
from surfanim.shape.histogram import (
    _RINGS,
    HistogramParams,
    close_holes,
    coarse,
    database_histograms,
    frame_anchor,
    frame_heading,
    frame_histogram,
    weld,
)
from surfanim.shape.similarity import (
    NOISE,
    Spectra,
    pair_angle,
    prepare,
    similarity_block,
    similarity_matrix,
    similarity_matrix_direct,
    spectra,
)
from surfanim.shape.voxel import voxelize


def exact_volume(v, f):
    t = np.asarray(v, np.float64)[f]
    return abs(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum()) / 6


def test_box_volume_exact_and_orientation_free():
    v, f = box_mesh(0.8, centre=(0.1, 0.4, -0.2))
    for faces in (f, f[:, ::-1]):
        occ, _ = voxelize(v, faces, 0.05)
        assert occ.sum() * 0.05**3 == pytest.approx(0.8**3, rel=1e-9)


def test_occupancy_is_the_volume_in_each_voxel(studio_db):
    """The clipped-column fractions are the volume inside each voxel: the sum is the mesh's
    exact volume, columns along x, y or z give the same voxels (independent clippings), and
    moving the mesh by d changes them by at most its area times d; a holed mesh falls back to
    the rays there."""
    from surfanim.shape.voxel import _kernels, grid_for, occupancy

    seq = studio_db["walk"]
    v, f = seq.vertices[10].astype(np.float64), seq.faces.astype(np.int64)
    voxel = 0.03
    origin, shape = grid_for(v, voxel, anchor=v.mean(0))
    frac, _ = occupancy(v, f, voxel, origin, shape)
    assert 0 < (frac > 1e-9).sum() - (frac > 1 - 1e-9).sum()  # partial voxels exist
    per_axis = [_kernels()["columns"](v, f, a, origin, voxel, np.array(shape))[0] for a in range(3)]
    for a in range(3):
        # Unclipped: the winding number's integral (the arms cross the body: up to 1.6 in a voxel).
        assert per_axis[a].sum() * voxel**3 == pytest.approx(exact_volume(v, f), rel=1e-9)
        np.testing.assert_allclose(np.clip(per_axis[a], 0, 1), frac, rtol=0, atol=1e-9)
    assert 0.99 * exact_volume(v, f) < frac.sum() * voxel**3 < exact_volume(v, f)  # overlaps once
    d = 1e-4
    moved, _ = occupancy(v + [d, 0.3 * d, -0.5 * d], f, voxel, origin, shape)
    area = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum() / 2
    assert 0 < np.abs(moved - frac).sum() * voxel**3 <= area * d * np.linalg.norm([1, 0.3, 0.5])
    keep = np.random.default_rng(3).random(len(f)) > 0.01
    holed, _ = occupancy(v, f[keep], voxel, origin, shape)
    assert holed.sum() * voxel**3 == pytest.approx(exact_volume(v, f), rel=0.03)


def test_character_volume_closed_open_and_overlapping(studio_db):
    seq = studio_db["stand"]
    v, f = seq.vertices[0], seq.faces
    exact = exact_volume(v, f)
    vol = voxelize(v, f, 0.015)[0].sum() * 0.015**3
    assert vol == pytest.approx(exact, rel=0.03)
    # A capture with holes: 3 % of the faces missing.
    keep = np.random.default_rng(1).random(len(f)) > 0.03
    open_vol = voxelize(v, f[keep], 0.015)[0].sum() * 0.015**3
    assert open_vol == pytest.approx(exact, rel=0.04)
    # Interpenetrating parts: the body plus a copy of its arm region pushed into it counts once.
    shifted = v + [0.05, 0, 0]
    both_v = np.vstack([v, shifted])
    both_f = np.vstack([f, f + len(v)])
    union = voxelize(both_v, both_f, 0.015)[0].sum() * 0.015**3
    assert exact < union < 2 * exact * 0.9  # overlap counted once, not twice or cancelled by parity


def generalized_winding(points, v, f):
    """Exact generalized winding numbers by solid angles (van Oosterom and Strackee)."""
    a = v[f[:, 0]][None] - points[:, None]
    b = v[f[:, 1]][None] - points[:, None]
    c = v[f[:, 2]][None] - points[:, None]
    la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
    num = np.einsum("ptk,ptk->pt", a, np.cross(b, c))
    den = (
        la * lb * lc
        + np.einsum("ptk,ptk->pt", a, b) * lc
        + np.einsum("ptk,ptk->pt", b, c) * la
        + np.einsum("ptk,ptk->pt", c, a) * lb
    )
    return 2 * np.arctan2(num, den).sum(axis=1) / (4 * np.pi)


def test_interpenetrating_robot_agrees_with_exact_winding_numbers():
    from surfanim.io.ingest import read_source

    seq = read_source(shared("robot_expressive", "RobotExpressive.glb"), scale=0.38)[0]
    v, f = seq.vertices[0].astype(np.float64), seq.faces
    voxel = 0.02
    occ, origin = voxelize(v, f, voxel)
    rng = np.random.default_rng(0)
    idx = np.argwhere(np.ones(occ.shape, bool))
    pick = idx[rng.choice(len(idx), 1500, replace=False)]
    centres = origin + (pick + 0.5) * voxel
    inside = np.abs(generalized_winding(centres, v, f)) > 0.5
    agree = (occ[tuple(pick.T)] == inside).mean()
    assert agree > 0.97
    assert occ.sum() > 0


def _box_fractions(lo, hi, voxel, origin, shape):
    """Inside fraction of every voxel of the axis-aligned box [lo, hi]: the product over the
    axes of the overlap of the voxel's interval with the box's, for the brute-force histogram."""
    out = np.ones(shape)
    for axis in range(3):
        edges = origin[axis] + np.arange(shape[axis] + 1) * voxel
        overlap = np.clip(np.minimum(edges[1:], hi[axis]) - np.maximum(edges[:-1], lo[axis]), 0, None) / voxel
        out *= overlap.reshape([-1 if b == axis else 1 for b in range(3)])
    return out


def test_histogram_brute_force_reference():
    v, f = box_mesh(0.6, centre=(0.0, 0.5, 0.0))
    v = (v.astype(np.float64) * [1.0, 0.8, 0.55] @ rotation_y(0.3).T) + [0.05, 0, 0]  # a cuboid, turned
    voxel, radius, S, T, P = 0.05, 0.6, 3, 4, 8
    h, total, heading = frame_histogram(v, f, radius=radius, voxel=voxel, shells=S, theta=T, phi_fine=P)
    assert heading == pytest.approx(frame_heading(v, f))
    local = (v - frame_anchor(v, f)) @ rotation_y(-heading).T  # the canonical pose (a closed box: no caps)
    occ, origin = voxelize(local, f, voxel, anchor=np.zeros(3))  # only for the grid
    frac = _box_fractions(local.min(0), local.max(0), voxel, origin, occ.shape)  # axis-aligned now
    assert frac.sum() * voxel**3 == pytest.approx(exact_volume(local, f), rel=1e-9)
    ref = np.zeros((S, T, P))
    for ijk in np.argwhere(frac > 0):  # plain loops: the definition, about the anchor (0)
        c = origin + (ijk + 0.5) * voxel
        for dx in (-0.25, 0.25):
            for dy in (-0.25, 0.25):
                for dz in (-0.25, 0.25):
                    d = c + np.array([dx, dy, dz]) * voxel
                    r = np.linalg.norm(d)
                    s = min(int(r / radius * S), S - 1)
                    t = min(int(np.arccos(d[1] / r) / np.pi * T), T - 1)
                    p = int(np.floor((np.arctan2(d[0], d[2]) + np.pi) / (2 * np.pi) * P + 0.5)) % P
                    ref[s, t, p] += frac[tuple(ijk)] * voxel**3 / 8
    np.testing.assert_allclose(h, ref, rtol=1e-6, atol=1e-12)
    assert total == pytest.approx(frac.sum() * voxel**3, rel=1e-6)


def brute_distance(ha, hb, sub):
    """min over every sub-bin rotation of || coarse(a) - coarse(rotated b) ||, in float64."""
    a = coarse(ha.astype(np.float64), sub)
    best, arg = np.inf, 0
    for s in range(ha.shape[-1]):
        d = np.linalg.norm(a - coarse(np.roll(hb.astype(np.float64), s, axis=-1), sub))
        if d < best:
            best, arg = d, s
    return best, arg


def brute_all_shifts(hist, sub):
    """(fine, N, N) float64: || coarse(a_r) - coarse(b_s rolled by k) || for every shift k, from
    the definition (one roll and one pairwise distance per shift, no expansion)."""
    a = coarse(hist.astype(np.float64), sub).reshape(len(hist), -1)
    out = []
    for k in range(hist.shape[-1]):
        b = coarse(np.roll(hist.astype(np.float64), k, axis=-1), sub).reshape(len(hist), -1)
        out.append(np.sqrt(np.maximum(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1), 0.0)))
    return np.stack(out)


# Float32 epsilons of ||a||^2 + ||b||^2 that two evaluations of D^2 may differ by: each
# kernel rounds its features to float32 once (eps/2 of each value, so at most eps ||a|| ||b||,
# i.e. eps/2 of the sum, on a.b and eps on -2 a.b) and accumulates the ~1,000-term products in
# float32 (blocked, with fused multiply-adds: a few eps in practice), and a comparison adds both
# sides' errors. Measured on the studio frames: at most 2.1 (correlation) and 4.6 (direct)
# against float64, 4.8 between the two kernels.
F32_EPS_OF_NORMS = 8


def assert_float32_close(dist, ref, norms, floor=True):
    """``|dist^2 - ref^2| <= F32_EPS_OF_NORMS * eps32 * norms`` (norms: ``||a||^2 + ||b||^2`` of
    the centred histograms); where ``floor`` and either side is 0 (the kernels' float32-noise
    floor, ``NOISE * norms``), the other may be up to that floor plus the same margin."""
    d2, r2 = np.asarray(dist, np.float64) ** 2, np.asarray(ref, np.float64) ** 2
    tol = F32_EPS_OF_NORMS * np.finfo(np.float32).eps * norms
    if floor:
        tol = np.where((d2 == 0) | (r2 == 0), tol + NOISE * norms, tol)
    bad = np.abs(d2 - r2) > tol
    assert not bad.any(), (
        f"{bad.sum()} of {bad.size} entries: worst |dD^2| / eps32 norms = "
        f"{(np.abs(d2 - r2) / (np.finfo(np.float32).eps * norms)).max():.2f}"
    )


def assert_is_rotation_minimum(dist, shift, hist, sub, tol):
    """Distances equal the minimum over shifts, and each returned shift achieves it (ties in the
    argmin may resolve either way): independent of either kernel. The upper triangle only: with
    sub-bins, pooling is not rotation-equivariant, so c(s, r) is defined as the mirror."""
    every = brute_all_shifts(hist, sub)
    best = every.min(axis=0)
    at_shift = np.take_along_axis(every, shift[None].astype(np.int64), axis=0)[0]
    off = np.triu(np.ones((len(hist), len(hist)), bool), 1)
    np.testing.assert_allclose(dist[off], best[off], rtol=0, atol=tol)
    np.testing.assert_allclose(at_shift[off], best[off], rtol=0, atol=tol)


@pytest.mark.parametrize("kernel", [similarity_matrix, similarity_matrix_direct])
def test_similarity_matrix_matches_brute_force(kernel):
    rng = np.random.default_rng(3)
    h = rng.random((37, 3, 4, 12)).astype(np.float32)
    dist, shift = kernel(h, sub=2, block=16)  # several blocks, off-diagonal and diagonal
    for r in range(37):
        for s in range(r + 1, 37):
            d, arg = brute_distance(h[r], h[s], 2)
            assert dist[r, s] == pytest.approx(d, abs=1e-5)
            assert shift[r, s] == arg  # random histograms: no near-ties here
    np.testing.assert_array_equal(dist, dist.T)
    assert np.all(np.diag(dist) == 0)
    np.testing.assert_array_equal((shift + shift.T) % 12, 0)


@pytest.mark.parametrize(
    "shape, sub, block",
    [
        ((41, 3, 4, 12), 2, 16),  # phi 6, even
        ((33, 2, 3, 15), 3, 10),  # phi 5, odd: no Nyquist frequency
        ((29, 2, 5, 7), 1, 29),  # phi 7, no sub-bins, one block
        ((23, 2, 2, 4), 2, 8),  # phi 2: cosine features only
        ((19, 5, 10, 40), 2, 1024),  # the defaults
    ],
)
def test_correlation_kernel_equals_direct_minimum(shape, sub, block):
    """The cross-correlation kernel against the one-product-per-rotation one and against the
    definition, on random histograms of several bin layouts (odd and even phi, sub 1-3)."""
    rng = np.random.default_rng(sum(shape))
    h = rng.random(shape).astype(np.float32)
    dist, shift = similarity_matrix(h, sub, block=block)
    ref, ref_shift = similarity_matrix_direct(h, sub, block=block)
    scale = float(np.median(ref))
    np.testing.assert_allclose(dist, ref, rtol=0, atol=1e-6 * scale + 1e-6)
    assert_is_rotation_minimum(dist, shift, h, sub, tol=1e-5 * scale)
    assert_is_rotation_minimum(ref, ref_shift, h, sub, tol=1e-5 * scale)
    np.testing.assert_array_equal((shift.astype(int) + shift.T) % shape[-1], 0)


def test_correlation_kernel_exact_copies_are_zero():
    """Copies rolled by whole sub-bins are at distance exactly 0 (below the float32 noise floor)
    and the shift found undoes the roll."""
    rng = np.random.default_rng(5)
    h = rng.random((6, 5, 10, 40)).astype(np.float32)
    rolls = np.array([1, 7, 13, 20, 33, 39])
    copies = np.stack([np.roll(x, k, axis=-1) for x, k in zip(h, rolls, strict=True)])
    dist, shift = similarity_matrix(np.concatenate([h, copies]), 2)
    i = np.arange(6)
    np.testing.assert_array_equal(dist[i, 6 + i], 0.0)
    np.testing.assert_array_equal(shift[i, 6 + i], (-rolls) % 40)


def test_correlation_kernel_on_studio_frames(studio_db):
    """Real histograms (walk, jog and hit of the studio, every third frame): the correlation
    kernel equals the direct one and the definition to float32 rounding."""
    from surfanim.data.database import Database

    db = Database([studio_db[name] for name in ("walk", "jog", "hit")])
    hist, _, _, _ = database_histograms(db, HistogramParams(radius=1.1))
    hist = hist[::3]
    dist, shift = similarity_matrix(hist, 2, block=32)
    ref, _ = similarity_matrix_direct(hist, 2, block=32)
    # Both kernels expand ||a - b||^2 = ||a||^2 + ||b||^2 - 2 a.b in float32: their error is a
    # few float32 epsilons of the squared norms, in D^2, whatever D is (near frames, with D
    # small beside the norms, carry the most in D: 4e-7 at D = 7e-4 where sqrt(norms) = 0.038).
    x = prepare(hist, 2).astype(np.float64)  # the centred values both kernels multiply
    sq = (x.reshape(2, len(hist), -1) ** 2).sum(-1).max(0)
    norms = sq[:, None] + sq[None, :]
    assert_float32_close(dist, ref, norms)
    every = brute_all_shifts(hist, 2)
    best = every.min(axis=0)
    at_shift = np.take_along_axis(every, shift[None].astype(np.int64), axis=0)[0]
    off = np.triu(np.ones(dist.shape, bool), 1)
    assert_float32_close(dist[off], best[off], norms[off])
    assert_float32_close(at_shift[off], best[off], norms[off], floor=False)  # float64 both


def test_similarity_block_needs_column_features():
    h = np.random.default_rng(0).random((4, 2, 3, 8)).astype(np.float32)
    sp = spectra(h, 2)
    assert isinstance(sp, Spectra)
    with pytest.raises(ValueError, match="column features"):
        similarity_block(sp, sp.rows_only())


def test_rotated_and_translated_copies(studio_db):
    seq = studio_db["hit"]
    v, f = seq.vertices[30].astype(np.float64), seq.faces
    centre = v.mean(0)
    step = 2 * np.pi / 40  # the default rotation step: 20 bins x 2 sub-bins
    frames = [v, v + [1.3, 0.0, -0.7]]
    for k in (3, 10, 17):
        frames.append((v - centre) @ rotation_y(k * step).T + centre)
    other = seq.vertices[0].astype(np.float64)  # a different pose
    frames.append(other)
    out = [frame_histogram(x, f, radius=1.1, voxel=0.02, shells=5, theta=10, phi_fine=40) for x in frames]
    hist = np.stack([o[0] for o in out])
    heads = np.array([o[2] for o in out])
    hist = (hist / hist[0].sum()).astype(np.float32)
    dist, shift = similarity_matrix(hist, sub=2)
    pose_change = dist[0, -1]
    assert dist[0, 1] < 1e-6  # translation: the grid moves with the body
    for col, k in zip((2, 3, 4), (3, 10, 17), strict=False):
        assert dist[0, col] < 0.25 * pose_change  # sampling noise only
        # The best rotation undoes the one applied (shift is the rotation of the column frame).
        assert pair_angle(shift[0, col], 40, heads[0], heads[col]) == pytest.approx(-k * step, abs=step + 1e-9)


def test_voxel_size_independence(studio_db):
    sub_db = type(studio_db)([studio_db["walk"]])
    h1, p1, _, _ = database_histograms(sub_db, HistogramParams(voxel=0.02, radius=1.0))
    h2, p2, _, _ = database_histograms(sub_db, HistogramParams(voxel=0.014, radius=1.0))
    sums = h1.reshape(len(h1), -1).sum(1)
    assert sums.mean() == pytest.approx(1.0, abs=1e-4)  # normalised by the mean frame volume
    diff = np.linalg.norm((h1 - h2).reshape(len(h1), -1), axis=1)
    between_poses = np.linalg.norm((h1[0] - h1[13]).ravel())
    assert np.median(diff) < 0.5 * between_poses


def test_prepare_centring_does_not_change_distances():
    rng = np.random.default_rng(0)
    h = rng.random((6, 2, 3, 8)).astype(np.float32) + 5.0  # a large common offset
    p = prepare(h, 2)
    raw = np.stack([np.moveaxis(coarse(h.astype(np.float64), 2, o).reshape(6, 6, -1), 2, 1) for o in range(2)])
    d_prep = np.linalg.norm(p[0, 1] - np.roll(p[1, 2], 3, axis=0))
    d_raw = np.linalg.norm(raw[0, 1] - np.roll(raw[1, 2], 3, axis=0))
    assert d_prep == pytest.approx(d_raw, rel=1e-5)


def _turned_copies_figures(frames, faces, test_frames, angles, radius):
    """(ratio, error) per test frame and angle: the distance of a frame to a copy turned by the
    angle about y and moved 2.9 m, over the mean of its adjacent-frame distances, and the
    recovered angle's error in degrees. Distances go through the whole similarity matrix with
    the database's centring, as in the pipeline."""
    P = dict(radius=radius, voxel=radius / 40, shells=5, theta=10, phi_fine=40)
    base = [frame_histogram(v, faces, **P) for v in frames]
    copies, meta = [], []
    for i in test_frames:
        v = frames[i]
        c = v.mean(0)
        for deg in angles:
            w = (v - c) @ rotation_y(np.radians(deg)).T + c + [2.9, 0.3, -1.1]
            copies.append(frame_histogram(w, faces, **P))
            meta.append((i, deg))
    allh = base + copies
    mean_volume = np.mean([b[1] for b in base])
    hist = (np.stack([h[0] for h in allh]) / mean_volume).astype(np.float32)
    heads = np.array([h[2] for h in allh])
    dist, shift = similarity_matrix(hist, 2)
    n = len(frames)
    out = []
    for k, (i, deg) in enumerate(meta):
        adjacent = np.mean([dist[i, j] for j in (i - 1, i + 1) if 0 <= j < n])
        a = pair_angle(shift[i, n + k], 40, heads[i], heads[n + k])
        err = np.degrees(np.angle(np.exp(1j * (a + np.radians(deg)))))  # the copy is undone by -deg
        out.append((dist[i, n + k] / adjacent, abs(err)))
    return np.array(out)


ANGLES = (13, 45, 77, 161)


def test_turned_copies_any_angle_studio(studio_db):
    seq = studio_db["walk"]
    frames = [seq.vertices[i].astype(np.float64) for i in range(8, 16)]
    figures = _turned_copies_figures(frames, seq.faces, range(2, 6), ANGLES, radius=1.1)
    assert figures[:, 0].max() <= 0.05  # was up to ~0.7x with the world-fixed grid
    assert figures[:, 1].max() <= 3.0


def _samba(indices):
    import trimesh

    out = []
    for i in indices:
        m = trimesh.load(shared("vlasic_samba", f"mesh_{i:04d}.obj"), process=False)
        out.append((np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)))
    return out


def test_turned_copies_any_angle_samba_moving():
    meshes = _samba(range(59, 71))  # a moving part of the dance
    frames = [v for v, _ in meshes]
    radius = 1.1 * max(np.linalg.norm(v - v.mean(0), axis=1).max() for v in frames)
    figures = _turned_copies_figures(frames, meshes[0][1], range(1, 11), ANGLES, radius)
    assert figures[:, 0].max() <= 0.05  # was 0.4-1.0x before canonical headings
    assert figures[:, 1].max() <= 3.0


def test_turned_copies_any_angle_samba_nearly_still():
    meshes = _samba(range(156, 168))  # the dancer nearly still: adjacent frames very alike
    frames = [v for v, _ in meshes]
    radius = 1.1 * max(np.linalg.norm(v - v.mean(0), axis=1).max() for v in frames)
    figures = _turned_copies_figures(frames, meshes[0][1], range(1, 11), ANGLES, radius)
    # One flipped voxel is ~0.15x of these frames' adjacent distance: a turned copy must give
    # exactly the same voxels (crossings on a voxel centre are settled by winding numbers).
    assert figures[:, 0].max() <= 0.05  # was 4-12x
    assert figures[:, 1].max() <= 3.0


def test_heading_turns_with_the_mesh(studio_db):
    seq = studio_db["hit"]
    v, f = seq.vertices[30].astype(np.float64), seq.faces
    h = frame_heading(v, f)
    for deg in (13, 77, 161):
        w = v @ rotation_y(np.radians(deg)).T + [3.0, 0.0, 1.0]
        d = (frame_heading(w, f) - h - np.radians(deg)) % np.pi
        assert min(d, np.pi - d) < 1e-9


def _cut_holes(v, f, rng, n_holes=6, per=33):
    """Faces with ``n_holes`` holes of ``per`` faces each (the faces nearest a random one)."""
    cen = v[f].mean(1)
    keep = np.ones(len(f), bool)
    for s in rng.choice(len(f), n_holes, replace=False):
        keep[np.argsort(np.linalg.norm(cen - cen[s], axis=1))[:per]] = False
    return f[keep]


def _holes_figures(frames, faces, test_frames, radius, rng):
    """Distance of each test frame to itself with holes cut, over its mean adjacent distance."""
    P = dict(radius=radius, voxel=radius / 40, shells=5, theta=10, phi_fine=40)
    base = [frame_histogram(v, faces, **P) for v in frames]
    holed = [frame_histogram(frames[i], _cut_holes(frames[i], faces, rng), **P) for i in test_frames]
    mean_volume = np.mean([b[1] for b in base])
    hist = (np.stack([h[0] for h in base + holed]) / mean_volume).astype(np.float32)
    dist, _ = similarity_matrix(hist, 2)
    n = len(frames)
    return np.array([dist[i, n + k] / np.mean([dist[i, j] for j in (i - 1, i + 1)]) for k, i in enumerate(test_frames)])


def test_open_meshes_samba():
    meshes = _samba(range(59, 71))
    frames = [v for v, _ in meshes]
    radius = 1.1 * max(np.linalg.norm(v - v.mean(0), axis=1).max() for v in frames)
    ratios = _holes_figures(frames, meshes[0][1], range(1, 11), radius, np.random.default_rng(0))
    # Closed by curved caps, the holes move the volume's heading by hundredths of a degree;
    # 0.001x mean, 0.005x max with exact voxel volumes (0.003x / 0.010x with ray fractions,
    # 0.04x / 0.13x with straight fans and whole voxels).
    assert np.mean(ratios) <= 0.02
    assert ratios.max() <= 0.06


def _distance(a, b, sub=2):
    """The similarity matrix's distance (the smallest over rotations of the coarse
    histograms' difference), in float64: the matrix reports float32 noise, below 1e-6 of the
    squared norms, as 0, which is ~0.15x of the stillest frames' adjacent distance."""
    a = coarse(a, sub)
    return min(np.linalg.norm(a - coarse(np.roll(b, s, axis=-1), sub)) for s in range(b.shape[-1]))


def _still_holes_ratios(frames, faces, test, radius, seeds):
    """(seeds, test frames): each test frame against itself with 6 holes of 33 faces cut, over
    its mean distance to the frames before and after it (``frames`` holds every test frame's
    neighbours: ``frames[i]`` is the frame ``i``)."""
    P = dict(radius=radius, voxel=radius / 40, shells=5, theta=10, phi_fine=40)
    base = {i: frame_histogram(v, faces, **P) for i, v in frames.items()}
    mean_volume = np.mean([b[1] for b in base.values()])
    h = {i: b[0] / mean_volume for i, b in base.items()}
    adjacent = {i: np.mean([_distance(h[i], h[j]) for j in (i - 1, i + 1)]) for i in test}
    out = np.zeros((len(seeds), len(test)))
    for a, seed in enumerate(seeds):
        rng = np.random.default_rng(seed)
        for b, i in enumerate(test):
            holed = frame_histogram(frames[i], _cut_holes(frames[i], faces, rng), **P)[0] / mean_volume
            out[a, b] = _distance(h[i], holed) / adjacent[i]
    return out, adjacent


# Samba's ten stillest frames by their mean adjacent distance (standing at the start and the
# end of the dance): 0.0005, a thirtieth of the moving frames 60-69's 0.015.
SAMBA_STILL = (3, 4, 7, 8, 9, 10, 163, 164, 167, 168)


@pytest.fixture(scope="module")
def samba_still_holes():
    need = sorted({j for i in SAMBA_STILL for j in (i - 1, i, i + 1)})
    meshes = dict(zip(need, _samba(need), strict=True))
    frames = {i: v for i, (v, _) in meshes.items()}
    radius = 1.1 * max(np.linalg.norm(v - v.mean(0), axis=1).max() for v in frames.values())
    closed_v, closed_f = meshes[SAMBA_STILL[0]]
    cv, cf = close_holes(closed_v, closed_f)  # a closed frame is left as it is
    assert np.array_equal(cv, closed_v) and np.array_equal(cf, closed_f)
    return _still_holes_ratios(frames, closed_f, SAMBA_STILL, radius, seeds=(0, 1, 2))


def test_open_meshes_samba_nearly_still(samba_still_holes):
    """On the stillest frames a frame's own holes must stay small against the tiny distance to
    its neighbours: 0.08x mean over 3 seeds, 0.18x max with exact voxel volumes (0.10x /
    0.42x with ray fractions, 0.17x / 0.48x with straight fans and ray fractions, 0.30x /
    0.68x with straight fans and whole voxels)."""
    ratios, adjacent = samba_still_holes
    assert max(adjacent.values()) <= 0.001  # nearly still indeed (moving frames: ~0.015)
    assert ratios.mean() <= 0.12


def test_open_meshes_samba_nearly_still_worst_case(samba_still_holes):
    """The goal: every still frame's 6 holes within 0.2x of its adjacent distance (0.18x;
    0.42x with ray fractions, where a ray grazing a cap 1 mm off the missing patch moved one
    voxel by 0.68, 16 cm^3 for 2 cm^3 of volume)."""
    ratios, _ = samba_still_holes
    assert ratios.max() <= 0.2


def test_open_meshes_studio_standing():
    """The studio character standing (its adjacent distance 0.00025, half samba's stillest), at
    its default 10,000 vertices: 0.18x mean over 3 seeds, 0.69x max with exact voxel volumes
    (0.19x / 0.59x with ray fractions, 0.37x / 1.07x with straight fans, 0.54x / 1.06x with
    straight fans and whole voxels)."""
    from surfanim.studio import build_studio

    seq = build_studio(motions=["stand"])["stand"]
    frames = {i: seq.vertices[i].astype(np.float64) for i in range(7, 17)}
    ratios, _ = _still_holes_ratios(frames, seq.faces, range(8, 16), 1.1, seeds=(0, 1, 2))
    assert ratios.mean() <= 0.3
    assert ratios.max() <= 0.8


def test_open_meshes_studio(studio_db):
    """At 3,000 vertices the walker's 33-face holes are large against its limbs (one wraps
    half a knee): 0.11x mean, 0.30x max (0.11x / 0.27x with ray fractions; 0.255x / 0.43x
    with domed caps and whole voxels)."""
    seq = studio_db["walk"]
    frames = [seq.vertices[i].astype(np.float64) for i in range(8, 16)]
    ratios = _holes_figures(frames, seq.faces, range(1, 7), 1.1, np.random.default_rng(1))
    assert np.mean(ratios) <= 0.2
    assert ratios.max() <= 0.35


@pytest.fixture(scope="module")
def studio_walk_fine():
    """The studio walk at the studio's default resolution (10,000 vertices), frames 8-15."""
    from surfanim.studio import build_studio

    seq = build_studio(motions=["walk"])["walk"]
    return [seq.vertices[i].astype(np.float64) for i in range(8, 16)], seq.faces


def test_open_meshes_studio_fine(studio_walk_fine):
    """A frame vs the same frame with ~200 faces removed in 6 holes (of ~20,000), against the
    distance between adjacent frames, through the float32 similarity matrix (most distances of
    a frame to its holed copy fall below its noise floor and read 0): 0.002x mean, 0.007x max
    (0.002x / 0.006x with ray fractions; 0.39x / 1.0x with the surface heading and no caps).
    In float64, 3 seeds: 0.008x / 0.053x (0.010x / 0.054x with ray fractions)."""
    frames, faces = studio_walk_fine
    ratios = _holes_figures(frames, faces, range(1, 7), 1.1, np.random.default_rng(1))
    assert np.mean(ratios) <= 0.2
    assert ratios.max() <= 0.35


def _soup(v, f):
    """Every face with its own three vertices (a triangle soup), moved by float noise."""
    w = v[f].reshape(-1, 3).astype(np.float64)
    w += np.random.default_rng(0).uniform(-1e-9, 1e-9, w.shape)
    return w, np.arange(len(w)).reshape(-1, 3)


def test_weld_joins_coincident_vertices_only():
    v, f = box_mesh(0.8)
    w, g = _soup(v, f)
    rep = weld(w, g)
    assert len(np.unique(rep)) == 8  # the box's corners, each from its 4-6 copies
    assert np.all(rep <= np.arange(len(w))) and np.array_equal(rep[rep], rep)
    assert np.abs(w - w[rep]).max() < 1e-8
    # Vertices a thousandth of the size apart stay apart; unreferenced ones are never merged.
    near = np.vstack([w, w[:1] + [1e-3, 0, 0], w[:1]])
    faces = np.vstack([g, [[0, 1, len(w)]]])
    rep = weld(near, faces)
    assert rep[len(w)] == len(w) and rep[len(w) + 1] == len(w) + 1


def test_unwelded_meshes_are_capped_like_welded_ones():
    import trimesh

    v, f = box_mesh(0.8, centre=(0.1, 0.4, -0.2))
    # A closed box split into a triangle soup needs no caps.
    w, g = _soup(v, f)
    cv, cf = close_holes(w, g)
    assert len(cv) == len(w) and len(cf) == len(g)
    # An ellipsoid with a hole of 5 faces, and the same as a soup: the same cap, one apex.
    m = trimesh.creation.icosphere(subdivisions=2)
    v = np.asarray(m.vertices) * [0.5, 0.35, 0.2] + [0.1, 0.9, -0.3]
    f = np.asarray(m.faces)
    f = f[np.argsort(np.linalg.norm(v[f].mean(1) - v[f[0]].mean(0), axis=1))[5:]]
    ref_v, ref_f = close_holes(v, f)
    sv, sf = close_holes(*_soup(v, f))
    rim = (len(ref_f) - len(f)) // (2 * _RINGS + 1)  # boundary edges of the one hole
    assert len(ref_v) - len(v) == 1 + _RINGS * rim and len(sv) - 3 * len(f) == 1 + _RINGS * rim
    assert len(sf) - len(f) == len(ref_f) - len(f) > 0
    np.testing.assert_allclose(sv[3 * len(f)], ref_v[len(v)], atol=1e-7)  # the apex
    assert frame_heading(sv, sf) == pytest.approx(frame_heading(ref_v, ref_f), abs=1e-6)
    np.testing.assert_allclose(frame_anchor(sv, sf), frame_anchor(ref_v, ref_f), atol=1e-7)
    assert exact_volume(sv, sf) == pytest.approx(exact_volume(ref_v, ref_f), rel=1e-6)


def test_hopelessly_open_meshes_are_not_capped():
    # Triangles that do not meet (every side on the boundary even after welding): no caps.
    rng = np.random.default_rng(0)
    v = rng.uniform(-1, 1, (30, 3))
    f = np.arange(30).reshape(-1, 3)
    cv, cf = close_holes(v, f)
    assert len(cv) == 30 and np.array_equal(cf, f)


def test_unwelded_characters_keep_their_volume():
    """RobotExpressive (split at UV seams) and the Fox (a triangle soup) close up once welded:
    the Fox needs no caps, the robot 39 small ones (open rivets and sockets), and the volumes
    are those of the uncapped meshes."""
    from surfanim.io.ingest import read_source

    for name, scale, loops in (("robot_expressive/RobotExpressive.glb", 0.38, 39), ("fox/Fox.glb", 0.01, 0)):
        seq = read_source(shared(*name.split("/")), scale=scale)[0]
        v, f = seq.vertices[0].astype(np.float64), seq.faces
        cv, cf = close_holes(v, f)
        rim = (len(cf) - len(f)) // (2 * _RINGS + 1)
        assert len(cv) - len(v) - _RINGS * rim == loops  # one apex a loop
        assert exact_volume(cv, cf) == pytest.approx(exact_volume(v, f), rel=0.01)
        P = dict(radius=1.5, voxel=1.5 / 40, shells=5, theta=10, phi_fine=40)
        assert frame_histogram(v, f, **P)[1] == pytest.approx(exact_volume(v, f), rel=0.05)


def test_api_angles_undo_a_turn(studio_db):
    """The angles surfanim.similarity reports (shift plus the difference of canonical headings)
    undo a turn of a whole sequence by an angle off the search lattice."""
    from surfanim import Database, MeshSequence
    from surfanim.api import similarity

    walk = studio_db["walk"]
    part = walk.vertices[:6].astype(np.float64)
    turn = np.radians(33.0)
    c = part.reshape(-1, 3).mean(0)
    turned = (part - c) @ rotation_y(turn).T + c + [1.5, 0.0, 2.0]
    db = Database([MeshSequence("a", part, walk.faces), MeshSequence("b", turned, walk.faces)])
    dist, angle = similarity(db)
    own = np.diag(dist[:6, 6:])
    assert own.max() <= 0.05 * np.mean(np.diag(dist[:6, :6], 1))
    err = np.angle(np.exp(1j * (np.diag(angle[:6, 6:]) + turn)))  # turned frame j back onto i
    assert np.degrees(np.abs(err)).max() <= 3.0
