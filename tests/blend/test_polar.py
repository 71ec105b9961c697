"""The quaternion polar decomposition against LAPACK's SVD and against matrices built from a
known rotation and stretch: random, half turns, rank-deficient, reflected, and the studio's
deformation gradients."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from surfanim.blend import NonlinearBlender, linear_blend
from surfanim.blend.nonlinear import polar, polar_quat
from surfanim.data.geometry import matrix_to_quat, quat_to_matrix


def svd_matrices(u, sigma, vt):
    return np.einsum("tij,tj,tjk->tik", u, sigma, vt)


def random_orthogonal(n, seed):
    u, _, vt = np.linalg.svd(np.random.default_rng(seed).normal(size=(2, n, 3, 3)))
    return u[0], vt[1]


def proper_part(u, vt):
    """The rotation nearest to ``U diag(sigma) V^T``: ``U diag(1, 1, det(U V^T)) V^T``."""
    d = np.sign(np.linalg.det(u @ vt))
    return (u * np.stack([np.ones_like(d), np.ones_like(d), d], 1)[:, None, :]) @ vt


def spd(n, seed):
    a = np.random.default_rng(seed).normal(size=(n, 3, 3))
    return np.einsum("tij,tkj->tik", a, a) * 0.2 + np.eye(3)


def check_valid(j, r, s):
    """Invariants any polar decomposition of ours must meet: R a proper rotation, J = R S,
    S symmetric, and R the nearest rotation (tr R^T J the best the SVD finds)."""
    np.testing.assert_allclose(np.einsum("tji,tjk->tik", r, r), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    np.testing.assert_allclose(r @ s, j, atol=1e-12)
    np.testing.assert_allclose(s, np.swapaxes(s, -1, -2), atol=1e-12)
    r_svd, _ = polar(j, method="svd")
    best = np.einsum("tij,tij->t", r_svd, j)
    np.testing.assert_allclose(np.einsum("tij,tij->t", r, j), best, atol=1e-12)


def test_random_matrices_match_the_svd():
    j = np.random.default_rng(0).normal(size=(20000, 3, 3))
    r, s = polar(j)
    check_valid(j, r, s)
    r_svd, s_svd = polar(j, method="svd")
    np.testing.assert_allclose(r, r_svd, atol=1e-9)
    np.testing.assert_allclose(s, s_svd, atol=1e-9)


@pytest.mark.parametrize("offset", [0.0, 1e-12, 1e-8, 1e-4, 1e-2])
def test_half_turns_recover_the_known_rotation(offset):
    # An iteration started at the identity stalls at a half turn; the eigenvector method sees
    # the same eigenvalue gap (4) at any angle.
    n = 2000
    axis = np.random.default_rng(1).normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    rot = Rotation.from_rotvec(axis * (np.pi - offset)).as_matrix()
    stretch = spd(n, 2)
    r, s = polar(rot @ stretch)
    np.testing.assert_allclose(r, rot, atol=1e-9)
    np.testing.assert_allclose(s, stretch, atol=1e-9)
    check_valid(rot @ stretch, r, s)


def test_reflections_keep_the_svd_convention():
    # det J < 0: R = U diag(1, 1, -1) V^T, a proper rotation, and S = R^T J carries the
    # reflection (its smallest singular value negated).
    n = 5000
    u, vt = random_orthogonal(n, 3)
    sigma = np.sort(np.random.default_rng(4).uniform(0.2, 2.0, (n, 3)), axis=1)[:, ::-1]
    sigma[:, 1] = np.maximum(sigma[:, 1], sigma[:, 2] + 0.05)  # R unique: s2 > s3
    sigma[:, 2] *= -np.sign(np.linalg.det(u @ vt))  # det J < 0
    j = svd_matrices(u, sigma, vt)
    assert np.all(np.linalg.det(j) < 0)
    r, s = polar(j)
    check_valid(j, r, s)
    np.testing.assert_allclose(r, proper_part(u, vt), atol=1e-9)
    assert np.all(np.linalg.det(s) < 0)
    np.testing.assert_allclose(r, polar(j, method="svd")[0], atol=1e-9)


def test_a_reflected_rotation_is_still_a_valid_decomposition():
    # R diag(1, 1, -1): every rotation about the flipped axis's plane is as near; the SVD
    # chooses, and the answer meets every invariant.
    rot = Rotation.random(500, random_state=5).as_matrix()
    j = rot @ np.diag([1.0, 1.0, -1.0])
    r, s = polar(j)
    check_valid(j, r, s)
    np.testing.assert_array_equal(r, polar(j, method="svd")[0])


@pytest.mark.parametrize("s2", [1.0, 1e-2, 1e-4, 1e-6, 1e-9, 0.0])
def test_rank_two_and_one(s2):
    # sigma = (1, s2, 0): a rank-2 gradient (a triangle flattened onto a line's plane), rank 1
    # at s2 = 0. The rotation is defined until s2 reaches 0; near there the SVD decides.
    n = 2000
    u, vt = random_orthogonal(n, 6)
    j = svd_matrices(u, np.tile([1.0, s2, 0.0], (n, 1)), vt)
    r, s = polar(j)
    check_valid(j, r, s)
    if s2 > 0:
        # SVD's own error on these is about 1e-16 / s2.
        np.testing.assert_allclose(r, proper_part(u, vt), atol=max(1e-12, 1e-15 / s2))


def test_zero_nan_single_and_float32():
    j = np.zeros((3, 3, 3))
    j[1] = np.eye(3) * 1e-200
    j[2] = np.diag([2.0, 0.0, 0.0])
    r, s = polar(j)
    check_valid(j, r, s)
    r1, s1 = polar(np.eye(3) * 2.0)  # one matrix, no batch axis
    np.testing.assert_allclose(r1, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(s1, 2 * np.eye(3), atol=1e-15)
    r0, s0 = polar(np.diag([2.0, 0.0, 0.0]))  # one matrix the SVD decides
    check_valid(np.diag([2.0, 0.0, 0.0])[None], r0[None], s0[None])
    j32 = np.random.default_rng(7).normal(size=(10, 3, 3)).astype(np.float32)
    r32, s32 = polar(j32)
    assert r32.dtype == np.float32 and s32.dtype == np.float32
    for method in ("quaternion", "svd"):  # non-finite input fails as it always did
        with pytest.raises(np.linalg.LinAlgError):
            polar_quat(np.full((2, 3, 3), np.nan), method=method)


def test_quaternions_match_the_svd_path():
    j = np.random.default_rng(8).normal(size=(5000, 3, 3))
    q, s = polar_quat(j)
    q_svd, s_svd = polar_quat(j, method="svd")
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(quat_to_matrix(q), quat_to_matrix(q_svd), atol=1e-9)
    np.testing.assert_allclose(s, s_svd, atol=1e-9)
    np.testing.assert_allclose(q, matrix_to_quat(quat_to_matrix(q)), atol=1e-12)


def test_studio_gradients_and_a_zero_area_triangle(studio_db):
    walk, jog = studio_db["walk"], studio_db["jog"]
    faces = walk.faces
    meshes = np.stack([walk.vertices[10], jog.vertices[7]]).astype(np.float64)
    ref = walk.vertices[0].astype(np.float64)
    # Collapse one triangle of the reference and a different one of the first input.
    ref[faces[0, 2]] = ref[faces[0, 0]]
    meshes[0, faces[50, 1]] = meshes[0, faces[50, 2]]
    blender = NonlinearBlender(ref, faces)
    q, s = blender.decompose(meshes)
    q_svd, s_svd = blender.decompose(meshes, method="svd")
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(s))
    # SVD's rotations are accurate to ~1e-9 where a gradient's singular values nearly coincide
    # (an almost rigid triangle); ours leave S symmetric to rounding there.
    np.testing.assert_allclose(quat_to_matrix(q), quat_to_matrix(q_svd), atol=1e-8)
    np.testing.assert_allclose(s, s_svd, atol=1e-8)
    w = np.array([0.4, 0.6])
    lin = linear_blend(meshes, w)
    np.testing.assert_allclose(
        blender.blend_decomposed(q, s, w, lin), blender.blend_decomposed(q_svd, s_svd, w, lin), atol=1e-6
    )
