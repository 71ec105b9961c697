"""Batched 3x3 polar decomposition by the quaternion eigenvector method (numba).

The rotation ``R`` of ``J = R S`` that the SVD path returns, ``U diag(1, 1, det(U V^T)) V^T``,
is the rotation nearest to ``J`` (largest ``tr(R^T J)``), reflections included: a matrix with
``det J < 0`` gets the proper rotation whose stretch has its smallest singular value negated.
With ``R`` written as a unit quaternion q, ``tr(R^T J) = q^T K q`` for a symmetric, traceless
4x4 ``K`` built linearly from ``J`` (Horn 1987; Bar-Itzhack 2000), so q is the eigenvector of
``K``'s largest eigenvalue. That eigenvalue is ``s1 + s2 + sign(det J) s3`` (the singular
values), and the gap to the next is ``2 (s2 + sign(det J) s3)``: nothing about the size of the
rotation enters, so half turns are as easy as no turn (unlike iterations that start at the
identity, which stall there).

Per matrix, in float64: ``J`` scaled to unit Frobenius norm (no overflow, and tolerances are
relative); the largest root of ``K``'s characteristic polynomial
``l^4 - 2 l^2 - 8 det(J) l + det(K)`` by Newton from ``sqrt(3)``, an upper bound of every
root, from where Newton descends monotonically onto the largest; then q as the column of
``adj(K - l I) = c q q^T`` with the largest diagonal entry, so that column holds q times
``c q_i`` with ``q_i^2 >= 1/4``. Its diagonal, ``c q_i^2``, measures the product of the
eigenvalue gaps: where it is below :data:`UNSURE` the rotation is (nearly) not unique — rank-1
or zero matrices, reflections with two equal small singular values — and the kernel marks the
matrix for the caller to decompose by SVD, so that those keep exactly the SVD path's answer.
"""

from __future__ import annotations

import numba as nb
import numpy as np

#: ``max_i |adj(K - l I)_ii|`` (J scaled to unit norm) below which a matrix goes to the SVD.
#: It is ``|c| q_i^2 >= |c| / 4`` with ``c`` the product of the three eigenvalue gaps (12.3 for
#: a rotation). Measured on sigma = (1, s2, 0): the rotation's error against the exact one is
#: ~1e-16 / s2 down to s2 = 1e-5 (as the SVD's), but 1e-8 at s2 = 1e-6 where the diagonal is
#: ~2e-6; at 1e-4 every matrix kept is within 1e-11 there. None of the studio's walk and jog
#: gradients (3.6 million) falls below it.
UNSURE = 1e-4


@nb.njit(cache=True, nogil=True)
def polar_quat_kernel(j, quats, stretch, unsure):
    """Rotations as quaternions and stretches of ``j (M, 3, 3) float64`` (see the module).

    Writes ``quats (M, 4)`` (w, x, y, z; w >= 0), ``stretch (M, 3, 3)`` (``R^T J``) and
    ``unsure (M,) bool`` (rotation left to the caller; its outputs are the identity and ``J``).
    """
    k = np.empty((4, 4))
    adj = np.empty((4, 4))
    for t in range(j.shape[0]):
        a = j[t]
        norm = 0.0
        for p in range(3):
            for r in range(3):
                norm += a[p, r] * a[p, r]
        norm = np.sqrt(norm)
        if not (norm > 1e-300 and norm < 1e300):  # zero, inf or nan: the SVD decides
            unsure[t] = True
            quats[t, 0], quats[t, 1], quats[t, 2], quats[t, 3] = 1.0, 0.0, 0.0, 0.0
            stretch[t] = a
            continue
        s = 1.0 / norm
        m00, m01, m02 = a[0, 0] * s, a[0, 1] * s, a[0, 2] * s
        m10, m11, m12 = a[1, 0] * s, a[1, 1] * s, a[1, 2] * s
        m20, m21, m22 = a[2, 0] * s, a[2, 1] * s, a[2, 2] * s
        k[0, 0] = m00 + m11 + m22
        k[1, 1] = m00 - m11 - m22
        k[2, 2] = -m00 + m11 - m22
        k[3, 3] = -m00 - m11 + m22
        k[0, 1] = k[1, 0] = m21 - m12
        k[0, 2] = k[2, 0] = m02 - m20
        k[0, 3] = k[3, 0] = m10 - m01
        k[1, 2] = k[2, 1] = m01 + m10
        k[1, 3] = k[3, 1] = m02 + m20
        k[2, 3] = k[3, 2] = m12 + m21
        det_j = m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20) + m02 * (m10 * m21 - m11 * m20)
        c1 = -8.0 * det_j
        c0 = _adjugate(k, adj)
        lam = np.sqrt(3.0)
        for _ in range(100):
            # Monotone from above; a double root (an unsure matrix) converges linearly.
            p = ((lam * lam - 2.0) * lam + c1) * lam + c0
            dp = (4.0 * lam * lam - 4.0) * lam + c1
            if not dp > 0.0:
                break
            step = p / dp
            lam -= step
            if step < 1e-15:
                break
        size = 0.0
        for sweep in range(2):
            # The root's error over the gap leaks into q; the second sweep starts from the
            # Rayleigh quotient of the first q, whose error is squared (accurate to rounding).
            for d in range(4):
                k[d, d] -= lam
            _adjugate(k, adj)
            for d in range(4):
                k[d, d] += lam
            best = 0
            for d in range(1, 4):
                if abs(adj[d, d]) > abs(adj[best, best]):
                    best = d
            size = abs(adj[best, best])
            if not size >= UNSURE:
                break
            qw, qx, qy, qz = adj[0, best], adj[1, best], adj[2, best], adj[3, best]
            inv = 1.0 / np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw, qx, qy, qz = qw * inv, qx * inv, qy * inv, qz * inv
            if sweep == 0:
                lam = (
                    k[0, 0] * qw * qw
                    + k[1, 1] * qx * qx
                    + k[2, 2] * qy * qy
                    + k[3, 3] * qz * qz
                    + 2.0 * (k[0, 1] * qw * qx + k[0, 2] * qw * qy + k[0, 3] * qw * qz)
                    + 2.0 * (k[1, 2] * qx * qy + k[1, 3] * qx * qz + k[2, 3] * qy * qz)
                )
        if not size >= UNSURE:
            unsure[t] = True
            quats[t, 0], quats[t, 1], quats[t, 2], quats[t, 3] = 1.0, 0.0, 0.0, 0.0
            stretch[t] = a
            continue
        unsure[t] = False
        inv = 1.0
        if qw < 0.0:  # the SVD path's quaternions have w >= 0
            inv = -inv
        qw, qx, qy, qz = qw * inv, qx * inv, qy * inv, qz * inv
        quats[t, 0], quats[t, 1], quats[t, 2], quats[t, 3] = qw, qx, qy, qz
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _quat_matrix(qw, qx, qy, qz)
        for c in range(3):
            stretch[t, 0, c] = r00 * a[0, c] + r10 * a[1, c] + r20 * a[2, c]
            stretch[t, 1, c] = r01 * a[0, c] + r11 * a[1, c] + r21 * a[2, c]
            stretch[t, 2, c] = r02 * a[0, c] + r12 * a[1, c] + r22 * a[2, c]


@nb.njit(cache=True, nogil=True, inline="always")
def _adjugate(m, out):
    """Writes the adjugate of the 4x4 ``m`` into ``out`` and returns ``det(m)`` (the 2x2
    minors of the top and bottom row pairs, shared by all sixteen cofactors)."""
    s0 = m[0, 0] * m[1, 1] - m[1, 0] * m[0, 1]
    s1 = m[0, 0] * m[1, 2] - m[1, 0] * m[0, 2]
    s2 = m[0, 0] * m[1, 3] - m[1, 0] * m[0, 3]
    s3 = m[0, 1] * m[1, 2] - m[1, 1] * m[0, 2]
    s4 = m[0, 1] * m[1, 3] - m[1, 1] * m[0, 3]
    s5 = m[0, 2] * m[1, 3] - m[1, 2] * m[0, 3]
    c5 = m[2, 2] * m[3, 3] - m[3, 2] * m[2, 3]
    c4 = m[2, 1] * m[3, 3] - m[3, 1] * m[2, 3]
    c3 = m[2, 1] * m[3, 2] - m[3, 1] * m[2, 2]
    c2 = m[2, 0] * m[3, 3] - m[3, 0] * m[2, 3]
    c1 = m[2, 0] * m[3, 2] - m[3, 0] * m[2, 2]
    c0 = m[2, 0] * m[3, 1] - m[3, 0] * m[2, 1]
    out[0, 0] = m[1, 1] * c5 - m[1, 2] * c4 + m[1, 3] * c3
    out[0, 1] = -m[0, 1] * c5 + m[0, 2] * c4 - m[0, 3] * c3
    out[0, 2] = m[3, 1] * s5 - m[3, 2] * s4 + m[3, 3] * s3
    out[0, 3] = -m[2, 1] * s5 + m[2, 2] * s4 - m[2, 3] * s3
    out[1, 0] = -m[1, 0] * c5 + m[1, 2] * c2 - m[1, 3] * c1
    out[1, 1] = m[0, 0] * c5 - m[0, 2] * c2 + m[0, 3] * c1
    out[1, 2] = -m[3, 0] * s5 + m[3, 2] * s2 - m[3, 3] * s1
    out[1, 3] = m[2, 0] * s5 - m[2, 2] * s2 + m[2, 3] * s1
    out[2, 0] = m[1, 0] * c4 - m[1, 1] * c2 + m[1, 3] * c0
    out[2, 1] = -m[0, 0] * c4 + m[0, 1] * c2 - m[0, 3] * c0
    out[2, 2] = m[3, 0] * s4 - m[3, 1] * s2 + m[3, 3] * s0
    out[2, 3] = -m[2, 0] * s4 + m[2, 1] * s2 - m[2, 3] * s0
    out[3, 0] = -m[1, 0] * c3 + m[1, 1] * c1 - m[1, 2] * c0
    out[3, 1] = m[0, 0] * c3 - m[0, 1] * c1 + m[0, 2] * c0
    out[3, 2] = -m[3, 0] * s3 + m[3, 1] * s1 - m[3, 2] * s0
    out[3, 3] = m[2, 0] * s3 - m[2, 1] * s1 + m[2, 2] * s0
    return s0 * c5 - s1 * c4 + s2 * c3 + s3 * c2 - s4 * c1 + s5 * c0


@nb.njit(cache=True, nogil=True, inline="always")
def _quat_matrix(qw, qx, qy, qz):
    """The rotation matrix of the unit quaternion ``(qw, qx, qy, qz)``, row by row as nine floats
    (scalars, not an array, so the kernels that inline it allocate nothing per triangle)."""
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qz * qw)
    r02 = 2.0 * (qx * qz + qy * qw)
    r10 = 2.0 * (qx * qy + qz * qw)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qx * qw)
    r20 = 2.0 * (qx * qz - qy * qw)
    r21 = 2.0 * (qy * qz + qx * qw)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    return r00, r01, r02, r10, r11, r12, r20, r21, r22


@nb.njit(cache=True, nogil=True)
def gradients_kernel(vertices, faces, ref_inv, out):
    """Deformation gradients ``out (N, T, 3, 3)`` of ``vertices (N, V, 3) float64`` on
    ``faces (T, 3) int64``: each triangle's frame [e1, e2, n / sqrt|n|] (columns) times the
    reference frame's inverse ``ref_inv (T, 3, 3)`` (one pass; numpy's gather and batched
    3x3 product took 5 ms of a 10k-vertex pair, this takes under 1)."""
    for m in range(vertices.shape[0]):
        v = vertices[m]
        for t in range(faces.shape[0]):
            i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
            ax, ay, az = v[i1, 0] - v[i0, 0], v[i1, 1] - v[i0, 1], v[i1, 2] - v[i0, 2]
            bx, by, bz = v[i2, 0] - v[i0, 0], v[i2, 1] - v[i0, 1], v[i2, 2] - v[i0, 2]
            nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
            s = 1.0 / np.sqrt(max(np.sqrt(nx * nx + ny * ny + nz * nz), 1e-20))
            nx, ny, nz = nx * s, ny * s, nz * s
            r = ref_inv[t]
            for c in range(3):
                out[m, t, 0, c] = ax * r[0, c] + bx * r[1, c] + nx * r[2, c]
                out[m, t, 1, c] = ay * r[0, c] + by * r[1, c] + ny * r[2, c]
                out[m, t, 2, c] = az * r[0, c] + bz * r[1, c] + nz * r[2, c]


@nb.njit(cache=True, nogil=True)
def mean_gradient_kernel(quats, stretch, area, out):
    """Area-weighted sums ``out (N, 3, 3)`` of each mesh's deformation gradients rebuilt from
    their decomposition, ``sum_t area[t] R(quats[n, t]) stretch[n, t]``, for ``quats (N, T, 4)``
    (unit, w x y z), ``stretch (N, T, 3, 3)`` and ``area (T,)`` (one pass, no (N, T, 3, 3)
    temporary: 0.1 ms for a 10k-vertex pair where rebuilding the gradients in numpy took 2)."""
    for n in range(quats.shape[0]):
        acc = np.zeros((3, 3))
        for t in range(quats.shape[1]):
            a = area[t]
            if a == 0.0:
                continue
            qw, qx, qy, qz = quats[n, t, 0], quats[n, t, 1], quats[n, t, 2], quats[n, t, 3]
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = _quat_matrix(qw, qx, qy, qz)
            s = stretch[n, t]
            for c in range(3):
                acc[0, c] += a * (r00 * s[0, c] + r01 * s[1, c] + r02 * s[2, c])
                acc[1, c] += a * (r10 * s[0, c] + r11 * s[1, c] + r12 * s[2, c])
                acc[2, c] += a * (r20 * s[0, c] + r21 * s[1, c] + r22 * s[2, c])
        out[n] = acc
