"""Enclosed volume of closed triangle meshes, its gradient, and its cubic along a path (numba).

The signed volume of a closed, consistently oriented mesh is ``sum_t p0 . (p1 x p2) / 6``
over its triangles (the divergence theorem); it does not depend on the origin, so every kernel
takes the positions about the mesh's vertex centroid (the sums then cancel less). Along a straight path ``x + l u`` each triangle's triple product is a cubic in
``l``, so the volume is one too, with coefficients summed in one pass.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def signed_volumes_kernel(meshes, faces, out):
    """Signed volumes ``out (N,)`` of ``meshes (N, V, 3) float64`` on ``faces (T, 3) int64``
    (each about its own vertex centroid)."""
    nv = meshes.shape[1]
    for n in range(meshes.shape[0]):
        v = meshes[n]
        cx, cy, cz = 0.0, 0.0, 0.0
        for i in range(nv):
            cx += v[i, 0]
            cy += v[i, 1]
            cz += v[i, 2]
        cx, cy, cz = cx / nv, cy / nv, cz / nv
        acc = 0.0
        for t in range(faces.shape[0]):
            i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
            ax, ay, az = v[i0, 0] - cx, v[i0, 1] - cy, v[i0, 2] - cz
            bx, by, bz = v[i1, 0] - cx, v[i1, 1] - cy, v[i1, 2] - cz
            px, py, pz = v[i2, 0] - cx, v[i2, 1] - cy, v[i2, 2] - cz
            acc += ax * (by * pz - bz * py) + ay * (bz * px - bx * pz) + az * (bx * py - by * px)
        out[n] = acc / 6.0


@nb.njit(cache=True, nogil=True)
def volume_gradient_kernel(x, faces, out):
    """``out (V, 3)``: the gradient of the signed volume of ``x (V, 3) float64`` with respect
    to each vertex, ``sum over its triangles (p_j - p_i) x (p_k - p_i) / 6`` (i, j, k in the
    triangle's order): a third of the area-weighted normals of the triangles around it. On a
    closed mesh it sums to zero (the volume ignores translation)."""
    out[:] = 0.0
    for t in range(faces.shape[0]):
        i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
        ax, ay, az = x[i1, 0] - x[i0, 0], x[i1, 1] - x[i0, 1], x[i1, 2] - x[i0, 2]
        bx, by, bz = x[i2, 0] - x[i0, 0], x[i2, 1] - x[i0, 1], x[i2, 2] - x[i0, 2]
        nx, ny, nz = (ay * bz - az * by) / 6.0, (az * bx - ax * bz) / 6.0, (ax * by - ay * bx) / 6.0
        for i in (i0, i1, i2):
            out[i, 0] += nx
            out[i, 1] += ny
            out[i, 2] += nz


@nb.njit(cache=True, nogil=True)
def centre_columns_kernel(a):
    """Subtract from ``a (V, 3) float64`` its mean row, in place (numpy's ``a.mean(0)`` on a
    (V, 3) array is a strided reduction: 0.3 ms at 10k rows, this 0.02)."""
    n = a.shape[0]
    sx, sy, sz = 0.0, 0.0, 0.0
    for i in range(n):
        sx += a[i, 0]
        sy += a[i, 1]
        sz += a[i, 2]
    sx, sy, sz = sx / n, sy / n, sz / n
    for i in range(n):
        a[i, 0] -= sx
        a[i, 1] -= sy
        a[i, 2] -= sz


@nb.njit(cache=True, nogil=True)
def volume_cubic_kernel(x, u, faces, out):
    """``out (4,)``: coefficients ``c0..c3`` of the signed volume of ``x + l u`` (both
    ``(V, 3) float64``) as ``c0 + c1 l + c2 l^2 + c3 l^3``, positions taken about ``x``'s
    vertex centroid."""
    c0, c1, c2, c3 = 0.0, 0.0, 0.0, 0.0
    nv = x.shape[0]
    cx, cy, cz = 0.0, 0.0, 0.0
    for i in range(nv):
        cx += x[i, 0]
        cy += x[i, 1]
        cz += x[i, 2]
    cx, cy, cz = cx / nv, cy / nv, cz / nv
    for t in range(faces.shape[0]):
        i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
        ax, ay, az = x[i0, 0] - cx, x[i0, 1] - cy, x[i0, 2] - cz
        bx, by, bz = x[i1, 0] - cx, x[i1, 1] - cy, x[i1, 2] - cz
        px, py, pz = x[i2, 0] - cx, x[i2, 1] - cy, x[i2, 2] - cz
        dax, day, daz = u[i0, 0], u[i0, 1], u[i0, 2]
        dbx, dby, dbz = u[i1, 0], u[i1, 1], u[i1, 2]
        dpx, dpy, dpz = u[i2, 0], u[i2, 1], u[i2, 2]
        # b x p, b' x p + b x p', b' x p'
        sx, sy, sz = by * pz - bz * py, bz * px - bx * pz, bx * py - by * px
        mx = (dby * pz - dbz * py) + (by * dpz - bz * dpy)
        my = (dbz * px - dbx * pz) + (bz * dpx - bx * dpz)
        mz = (dbx * py - dby * px) + (bx * dpy - by * dpx)
        qx, qy, qz = dby * dpz - dbz * dpy, dbz * dpx - dbx * dpz, dbx * dpy - dby * dpx
        c0 += ax * sx + ay * sy + az * sz
        c1 += dax * sx + day * sy + daz * sz + ax * mx + ay * my + az * mz
        c2 += dax * mx + day * my + daz * mz + ax * qx + ay * qy + az * qz
        c3 += dax * qx + day * qy + daz * qz
    out[0], out[1], out[2], out[3] = c0 / 6.0, c1 / 6.0, c2 / 6.0, c3 / 6.0


def closed_surface(faces: np.ndarray, n_vertices: int) -> bool:
    """Whether ``faces (T, 3) int`` form a closed, consistently oriented surface: every
    directed edge appears once and its reverse once (so every edge has exactly two triangles,
    turning opposite ways), the condition for the signed volume to be the enclosed one."""
    f = np.asarray(faces, np.int64)
    if len(f) == 0:
        return False
    a = f.reshape(-1)
    b = f[:, [1, 2, 0]].reshape(-1)
    forward = np.sort(a * n_vertices + b)
    if np.any(forward[1:] == forward[:-1]):
        return False
    return bool(np.array_equal(forward, np.sort(b * n_vertices + a)))
