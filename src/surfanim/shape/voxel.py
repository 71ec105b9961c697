"""Filled voxelisation robust to open and interpenetrating meshes.

For each of the three axes, rays through the voxel centres are intersected with every
triangle, each crossing adding +1 when the ray enters the surface (it crosses a face whose
normal opposes the ray) and -1 when it leaves; the running sum along a ray is the winding
number of the surface about each voxel centre along that ray. Winding numbers count
interpenetrating parts correctly (inside two parts is 2, still inside), unlike parity. A hole
corrupts only the rays that pass through it, so a voxel is occupied when at least two of the
three axis estimates say so (ray-stabbing vote, after Nooruddin and Turk 2003).

The kernels are numba-compiled loops over triangles (each touches the few rays its
projection covers), so a 20k-triangle frame voxelises in about a millisecond.
"""

from __future__ import annotations

import numpy as np

_RAY_JITTER = 1.37e-4  # fraction of a voxel: keeps rays off exact vertices and edges of grid-aligned meshes
# Fraction of a voxel: a crossing this close to a voxel centre leaves the voxel to the exact
# winding number (well above the jitter's effect on a crossing's depth, and rare).
_TIE = 2e-3
# A column's total (projected area, in voxel faces) beyond rounding: the surface is open there.
_OPEN_COLUMN = 1e-9


def _numba():
    import numba

    return numba


_KERNELS: dict = {}
_clip = None  # set by _kernels() (see there)


def _kernels():
    if _KERNELS:
        return _KERNELS
    nb = _numba()

    @nb.njit(cache=True, nogil=True)
    def winding_along_axis(v, f, axis, origin, voxel, shape, jitter, tie):
        """Winding numbers ``(shape) int16`` about the voxel centres, from rays along ``axis``;
        ``(shape) bool``: a crossing lies within ``tie`` voxels of the centre (the estimate
        there is decided by rounding and by the rays' jitter, which a turned copy does not
        share); and ``(shape) float32``: the winding number integrated along the ray over
        each voxel's length (its inside fraction along that ray, for winding 0 or 1), a
        continuous function of the crossings' depths."""
        a = axis
        u = (axis + 1) % 3
        w = (axis + 2) % 3
        nu, nw, na = shape[u], shape[w], shape[a]
        acc = np.zeros((nu, nw, na + 1), np.int16)
        # Per voxel segment [k - 1/2, k + 1/2) along the ray: the crossings before it (step,
        # at k + 1 for a crossing in segment k) and the part of the segment past each crossing
        # in it (part), so the integral over segment k is sum(step[:k + 1]) + part[k].
        step = np.zeros((nu, nw, na + 1), np.int16)
        part = np.zeros((nu, nw, na))
        near = np.zeros((shape[0], shape[1], shape[2]), np.bool_)
        idx = np.zeros(3, np.int64)
        for t in range(f.shape[0]):
            i0, i1, i2 = f[t, 0], f[t, 1], f[t, 2]
            # Triangle in ray-grid units (u, w) and along the axis (a).
            pu0 = (v[i0, u] - origin[u]) / voxel - 0.5 - jitter
            pw0 = (v[i0, w] - origin[w]) / voxel - 0.5 - 0.61803 * jitter
            pu1 = (v[i1, u] - origin[u]) / voxel - 0.5 - jitter
            pw1 = (v[i1, w] - origin[w]) / voxel - 0.5 - 0.61803 * jitter
            pu2 = (v[i2, u] - origin[u]) / voxel - 0.5 - jitter
            pw2 = (v[i2, w] - origin[w]) / voxel - 0.5 - 0.61803 * jitter
            area = (pu1 - pu0) * (pw2 - pw0) - (pu2 - pu0) * (pw1 - pw0)
            if area == 0.0:
                continue  # edge-on to this axis: no ray crosses it
            # Entering (+1) when the face normal points against +axis.
            sign = 1 if area < 0 else -1
            lo_u = max(int(np.ceil(min(pu0, pu1, pu2))), 0)
            hi_u = min(int(np.floor(max(pu0, pu1, pu2))), nu - 1)
            lo_w = max(int(np.ceil(min(pw0, pw1, pw2))), 0)
            hi_w = min(int(np.floor(max(pw0, pw1, pw2))), nw - 1)
            inv = 1.0 / area
            a0 = (v[i0, a] - origin[a]) / voxel - 0.5
            a1 = (v[i1, a] - origin[a]) / voxel - 0.5
            a2 = (v[i2, a] - origin[a]) / voxel - 0.5
            for iu in range(lo_u, hi_u + 1):
                for iw in range(lo_w, hi_w + 1):
                    b0 = ((pu1 - iu) * (pw2 - iw) - (pu2 - iu) * (pw1 - iw)) * inv
                    b1 = ((pu2 - iu) * (pw0 - iw) - (pu0 - iu) * (pw2 - iw)) * inv
                    b2 = 1.0 - b0 - b1
                    if b0 < 0.0 or b1 < 0.0 or b2 < 0.0:
                        continue
                    depth = b0 * a0 + b1 * a1 + b2 * a2  # in voxel-centre units
                    kr = int(np.floor(depth + 0.5))
                    if abs(depth - kr) < tie and 0 <= kr < na:
                        idx[u] = iu
                        idx[w] = iw
                        idx[a] = kr
                        near[idx[0], idx[1], idx[2]] = True
                    if kr < 0:
                        step[iu, iw, 0] += sign
                    elif kr < na:
                        step[iu, iw, kr + 1] += sign
                        part[iu, iw, kr] += sign * (kr + 0.5 - depth)
                    k = int(np.ceil(depth))  # first voxel centre past the crossing
                    if k < 0:
                        k = 0
                    elif k > na:
                        k = na
                    acc[iu, iw, k] += sign
        # Running sums along each ray, written in (x, y, z) layout.
        out = np.zeros((shape[0], shape[1], shape[2]), np.int16)
        frac = np.zeros((shape[0], shape[1], shape[2]), np.float32)
        for iu in range(nu):
            for iw in range(nw):
                s = 0
                before = 0
                for k in range(na):
                    s += acc[iu, iw, k]
                    before += step[iu, iw, k]
                    idx[u] = iu
                    idx[w] = iw
                    idx[a] = k
                    out[idx[0], idx[1], idx[2]] = s
                    frac[idx[0], idx[1], idx[2]] = before + part[iu, iw, k]
        return out, near, frac

    @nb.njit(cache=True, nogil=True)
    def vote(gx, gy, gz):
        """Occupied where at least two of the three axis estimates have winding >= 1
        (<= -1 for an inside-out mesh, judged by the sign of the total)."""
        total = 0
        for i in range(gx.shape[0]):
            for j in range(gx.shape[1]):
                for k in range(gx.shape[2]):
                    total += gx[i, j, k] + gy[i, j, k] + gz[i, j, k]
        sign = -1 if total < 0 else 1
        occ = np.zeros(gx.shape, np.bool_)
        for i in range(gx.shape[0]):
            for j in range(gx.shape[1]):
                for k in range(gx.shape[2]):
                    n = (sign * gx[i, j, k] >= 1) + (sign * gy[i, j, k] >= 1) + (sign * gz[i, j, k] >= 1)
                    occ[i, j, k] = n >= 2
        return occ

    @nb.njit(cache=True, nogil=True)
    def disputed(gx, gy, gz, near, sign):
        """Voxels the vote may get wrong: the axis estimates disagree, a crossing lies on the
        centre (``near``), or the rays of two or more axes through the voxel do not return to
        zero (each missed a crossing at a hole, so two wrong estimates could outvote the
        right one)."""
        nx, ny, nz = gx.shape
        out = np.zeros(gx.shape, np.bool_)
        for i in range(nx):
            for j in range(ny):
                for k in range(nz):
                    a = sign * gx[i, j, k] >= 1
                    b = sign * gy[i, j, k] >= 1
                    c = sign * gz[i, j, k] >= 1
                    # The last voxel of a ray lies past the surface: its count is the ray's total.
                    broken = (gx[nx - 1, j, k] != 0) + (gy[i, ny - 1, k] != 0) + (gz[i, j, nz - 1] != 0)
                    out[i, j, k] = (a != b) or (b != c) or broken >= 2 or near[i, j, k]
        return out

    @nb.njit(cache=True, nogil=True)
    def fractions(gx, gy, gz, fx, fy, fz, sign):
        """Inside fraction ``(shape) float64`` of every voxel: the mean, over the axes whose
        ray through the voxel returns to zero (crossed no hole), of that ray's fraction
        (sign-corrected, clipped to [0, 1]); and ``(shape) bool``, the voxels with fewer
        than two such axes, left to the exact winding number."""
        nx, ny, nz = gx.shape
        occ = np.zeros(gx.shape)
        need = np.zeros(gx.shape, np.bool_)
        for i in range(nx):
            for j in range(ny):
                for k in range(nz):
                    ok_x = gx[nx - 1, j, k] == 0  # the last voxel's count is the ray's total
                    ok_y = gy[i, ny - 1, k] == 0
                    ok_z = gz[i, j, nz - 1] == 0
                    n = ok_x + ok_y + ok_z
                    if n < 2:
                        need[i, j, k] = True
                        continue
                    total = 0.0
                    if ok_x:
                        total += min(max(sign * fx[i, j, k], 0.0), 1.0)
                    if ok_y:
                        total += min(max(sign * fy[i, j, k], 0.0), 1.0)
                    if ok_z:
                        total += min(max(sign * fz[i, j, k], 0.0), 1.0)
                    occ[i, j, k] = total / n
        return occ, need

    @nb.njit(cache=True, nogil=True)
    def solid_angle_winding(points, v, f):
        """Generalized winding numbers ``(P,)`` about ``points``: the signed solid angles of
        every triangle over 4 pi (van Oosterom and Strackee), exact for open meshes."""
        out = np.zeros(points.shape[0])
        rel = np.empty((v.shape[0], 3))
        dist = np.empty(v.shape[0])
        for p in range(points.shape[0]):
            # Corners relative to the point, and their lengths, once per vertex (a vertex is
            # shared by ~6 triangles): the loop over triangles only gathers.
            for q in range(v.shape[0]):
                dx, dy, dz = v[q, 0] - points[p, 0], v[q, 1] - points[p, 1], v[q, 2] - points[p, 2]
                rel[q, 0], rel[q, 1], rel[q, 2] = dx, dy, dz
                dist[q] = np.sqrt(dx * dx + dy * dy + dz * dz)
            total = 0.0
            for t in range(f.shape[0]):
                i0, i1, i2 = f[t, 0], f[t, 1], f[t, 2]
                ax, ay, az = rel[i0, 0], rel[i0, 1], rel[i0, 2]
                bx, by, bz = rel[i1, 0], rel[i1, 1], rel[i1, 2]
                cx, cy, cz = rel[i2, 0], rel[i2, 1], rel[i2, 2]
                la, lb, lc = dist[i0], dist[i1], dist[i2]
                det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
                den = la * lb * lc + (ax * bx + ay * by + az * bz) * lc
                den += (bx * cx + by * cy + bz * cz) * la + (cx * ax + cy * ay + cz * az) * lb
                total += 2.0 * np.arctan2(det, den)
            out[p] = total / (4.0 * np.pi)
        return out

    @nb.njit(cache=True, nogil=True)
    def clip(poly, n, out, axis, bound, keep_above):
        """Sutherland-Hodgman: the ``n`` points of ``poly`` ((m, 3) rows u, w, depth) on the
        side ``coordinate >= bound`` (``keep_above``) or ``<= bound`` of one coordinate,
        into ``out``; returns their count."""
        m = 0
        for i in range(n):
            j = (i + 1) % n
            a = poly[i, axis] - bound
            b = poly[j, axis] - bound
            if not keep_above:
                a, b = -a, -b
            if a >= 0.0:
                out[m, 0], out[m, 1], out[m, 2] = poly[i, 0], poly[i, 1], poly[i, 2]
                m += 1
            if (a >= 0.0) != (b >= 0.0):
                t = a / (a - b)
                for c in range(3):
                    out[m, c] = poly[i, c] + t * (poly[j, c] - poly[i, c])
                m += 1
        return m

    # A module global, not a closure cell: numba keys a cached kernel by its closure's
    # contents, and a dispatcher in a cell pickles differently in every process, so the
    # kernel missed its cache and compiled again (~25 s) in every run.
    global _clip
    _clip = clip

    @nb.njit(cache=True, nogil=True)
    def column_volumes(v, f, axis, origin, voxel, shape):
        """Exact inside fraction ``(shape) float64`` of every voxel (winding 0 or 1; signed,
        not clipped) and ``(nu, nw) float64``, each column's total (0 for a closed surface):
        every triangle is clipped to the voxel columns along ``axis`` and to the voxels'
        slabs along it; a piece of projected area A (signed: + entering) and mean depth d
        in slab k adds A (k + 1 - d) to voxel k and A to every voxel past it. By the
        divergence theorem the sum over a voxel is the volume inside it."""
        a = axis
        u = (axis + 1) % 3
        w = (axis + 2) % 3
        nu, nw, na = shape[u], shape[w], shape[a]
        step = np.zeros((nu, nw, na + 1))
        part = np.zeros((nu, nw, na))
        p0 = np.empty((12, 3))
        p1 = np.empty((12, 3))
        for t in range(f.shape[0]):
            for c in range(3):
                q = f[t, c]
                p0[c, 0] = (v[q, u] - origin[u]) / voxel
                p0[c, 1] = (v[q, w] - origin[w]) / voxel
                p0[c, 2] = (v[q, a] - origin[a]) / voxel
            area = (p0[1, 0] - p0[0, 0]) * (p0[2, 1] - p0[0, 1]) - (p0[2, 0] - p0[0, 0]) * (p0[1, 1] - p0[0, 1])
            if area == 0.0:
                continue
            lo_u = max(int(np.floor(min(p0[0, 0], p0[1, 0], p0[2, 0]))), 0)
            hi_u = min(int(np.floor(max(p0[0, 0], p0[1, 0], p0[2, 0]))), nu - 1)
            lo_w = max(int(np.floor(min(p0[0, 1], p0[1, 1], p0[2, 1]))), 0)
            hi_w = min(int(np.floor(max(p0[0, 1], p0[1, 1], p0[2, 1]))), nw - 1)
            for iu in range(lo_u, hi_u + 1):
                for iw in range(lo_w, hi_w + 1):
                    for c in range(3):
                        p1[c, 0], p1[c, 1], p1[c, 2] = p0[c, 0], p0[c, 1], p0[c, 2]
                    n = _clip(p1, 3, p0[3:], 0, float(iu), True)
                    # p0[3:] is scratch; copy the clipped polygon back to p1 in turn.
                    for i in range(n):
                        p1[i, 0], p1[i, 1], p1[i, 2] = p0[3 + i, 0], p0[3 + i, 1], p0[3 + i, 2]
                    n = _clip(p1, n, p0[3:], 0, float(iu + 1), False)
                    for i in range(n):
                        p1[i, 0], p1[i, 1], p1[i, 2] = p0[3 + i, 0], p0[3 + i, 1], p0[3 + i, 2]
                    n = _clip(p1, n, p0[3:], 1, float(iw), True)
                    for i in range(n):
                        p1[i, 0], p1[i, 1], p1[i, 2] = p0[3 + i, 0], p0[3 + i, 1], p0[3 + i, 2]
                    n = _clip(p1, n, p0[3:], 1, float(iw + 1), False)
                    if n < 3:
                        continue
                    cell = p0[3 : 3 + n].copy()
                    dmin, dmax = cell[0, 2], cell[0, 2]
                    for i in range(1, n):
                        dmin = min(dmin, cell[i, 2])
                        dmax = max(dmax, cell[i, 2])
                    k_lo = max(int(np.floor(dmin)), 0)
                    k_hi = min(int(np.floor(dmax)), na - 1)
                    for k in range(k_lo, k_hi + 1):
                        if k_lo == k_hi:
                            m = n
                            piece = cell
                        else:
                            m = _clip(cell, n, p1, 2, float(k), True)
                            piece = p0[3:]
                            m = _clip(p1, m, piece, 2, float(k + 1), False)
                        if m < 3:
                            continue
                        # Signed area and the integral of depth over the piece (a fan).
                        s_area = 0.0
                        s_depth = 0.0
                        for i in range(1, m - 1):
                            da = (piece[i, 0] - piece[0, 0]) * (piece[i + 1, 1] - piece[0, 1]) - (
                                piece[i + 1, 0] - piece[0, 0]
                            ) * (piece[i, 1] - piece[0, 1])
                            s_area += da
                            s_depth += da * (piece[0, 2] + piece[i, 2] + piece[i + 1, 2]) / 3.0
                        s_area *= -0.5  # entering (+) where the projected area is negative
                        s_depth *= -0.5
                        step[iu, iw, k + 1] += s_area
                        part[iu, iw, k] += s_area * (k + 1) - s_depth
        frac = np.zeros((shape[0], shape[1], shape[2]))
        total = np.zeros((nu, nw))
        idx = np.zeros(3, np.int64)
        for iu in range(nu):
            for iw in range(nw):
                before = 0.0
                for k in range(na):
                    before += step[iu, iw, k]
                    idx[u] = iu
                    idx[w] = iw
                    idx[a] = k
                    frac[idx[0], idx[1], idx[2]] = before + part[iu, iw, k]
                total[iu, iw] = before + step[iu, iw, na]
        return frac, total

    _KERNELS["columns"] = column_volumes
    _KERNELS["vote"] = vote
    _KERNELS["disputed"] = disputed
    _KERNELS["fractions"] = fractions
    _KERNELS["gwn"] = solid_angle_winding
    _KERNELS["winding"] = winding_along_axis
    return _KERNELS


def grid_for(
    vertices: np.ndarray, voxel: float, pad: int = 1, anchor: np.ndarray | None = None
) -> tuple[np.ndarray, tuple[int, int, int]]:
    """Origin (corner) and shape of a voxel grid covering ``vertices`` with ``pad`` voxels spare.

    With ``anchor`` (e.g. the mesh's centroid) a voxel *corner* sits exactly on it, so the grid
    moves with the body (a translated copy is sampled identically, not with a new sub-voxel
    offset) and no layer of voxel centres lies on the planes through the anchor.

    Parameters
    ----------
    vertices : (V, 3) float
        Points to cover, metres.
    voxel : float
        Voxel edge, metres.
    pad : int
        Spare voxels on every side.
    anchor : (3,) float, optional
        A point that falls on a voxel corner.

    Returns
    -------
    origin : (3,) float64
        Corner of voxel (0, 0, 0).
    shape : (int, int, int)
        Voxel counts ``(nx, ny, nz)``.
    """
    lo = vertices.min(axis=0) - pad * voxel
    hi = vertices.max(axis=0) + pad * voxel
    if anchor is not None:
        lo = anchor - voxel * np.ceil((anchor - lo) / voxel)
    nx, ny, nz = (int(x) for x in np.ceil((hi - lo) / voxel).astype(int) + 1)
    return lo.astype(np.float64), (nx, ny, nz)


def winding_grids(vertices: np.ndarray, faces: np.ndarray, voxel: float, origin: np.ndarray, shape) -> list[np.ndarray]:
    """Winding numbers about every voxel centre, estimated along x, y and z.

    Parameters
    ----------
    vertices : (V, 3) float
        Vertex positions, metres.
    faces : (T, 3) int
        Triangles.
    voxel : float
        Voxel edge, metres.
    origin : (3,) float
        Corner of voxel (0, 0, 0).
    shape : (int, int, int)
        Voxel counts ``(nx, ny, nz)``.

    Returns
    -------
    list of three (nx, ny, nz) int16
        The estimates from rays along x, y and z.
    """
    return [g for g, _, _ in _winding_and_ties(vertices, faces, voxel, origin, shape)]


def _winding_and_ties(vertices, faces, voxel, origin, shape) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per axis, the winding grid, the voxels with a crossing on their centre, and the
    winding integrated over each voxel's length along the axis."""
    k = _kernels()["winding"]
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    shp = np.array(shape, np.int64)
    o = np.asarray(origin, np.float64)
    return [k(v, f, axis, o, float(voxel), shp, _RAY_JITTER, _TIE) for axis in range(3)]


def voxelize(
    vertices: np.ndarray,
    faces: np.ndarray,
    voxel: float,
    origin: np.ndarray | None = None,
    shape: tuple[int, int, int] | None = None,
    anchor: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Filled occupancy of the volume a mesh encloses.

    Parameters
    ----------
    vertices : (V, 3) float
        Vertex positions, metres.
    faces : (T, 3) int
        Triangles; open and interpenetrating surfaces are allowed.
    voxel : float
        Edge length of a voxel, metres.
    origin : (3,) float, optional
        Corner of voxel (0, 0, 0); with ``shape``, the grid. By default (either missing) a
        grid just covering the mesh, see :func:`grid_for`.
    shape : (int, int, int), optional
        Voxel counts ``(nx, ny, nz)``.
    anchor : (3,) float, optional
        For the default grid: a point on a voxel corner (:func:`grid_for`).

    Returns
    -------
    occupied : (nx, ny, nz) bool
        Voxel centres at ``origin + (index + 0.5) * voxel``.
    origin : (3,) float64
        The grid's corner.
    """
    if origin is None or shape is None:
        origin, shape = grid_for(np.asarray(vertices, np.float64), voxel, anchor=anchor)
    k = _kernels()
    (gx, tx, _), (gy, ty, _), (gz, tz, _) = _winding_and_ties(vertices, faces, voxel, origin, shape)
    occupied = k["vote"](gx, gy, gz)
    # Settle the few voxels the vote may get wrong (at holes, thin parts, surfaces through a
    # voxel centre) by the exact generalized winding number: it needs no closed surface and
    # does not depend on the grid's axes, so a turned copy settles them the same way.
    sign = -1 if int(gx.sum(dtype=np.int64) + gy.sum(dtype=np.int64) + gz.sum(dtype=np.int64)) < 0 else 1
    idx = np.argwhere(k["disputed"](gx, gy, gz, tx | ty | tz, sign))
    if len(idx):
        origin = np.asarray(origin, np.float64)
        centres = origin + (idx + 0.5) * voxel
        v = np.ascontiguousarray(vertices, dtype=np.float64)
        w = k["gwn"](centres, v, np.ascontiguousarray(faces, dtype=np.int64))
        occupied[tuple(idx.T)] = sign * w > 0.5
    return occupied, np.asarray(origin, np.float64)


def occupancy(
    vertices: np.ndarray,
    faces: np.ndarray,
    voxel: float,
    origin: np.ndarray | None = None,
    shape: tuple[int, int, int] | None = None,
    anchor: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Inside fraction of every voxel: the volume of the enclosed region inside it, a
    partial-volume :func:`voxelize` that moves continuously with the mesh.

    Every triangle is clipped to the voxel columns along y and to the voxels' slabs along
    them; by the divergence theorem each piece adds its projected area times the length of
    the voxel past it, so a voxel's fraction is exactly the volume inside it (winding 0 or
    1), and the fractions sum to the mesh's volume. A surface moved by ``d`` changes a
    voxel's fraction by at most its area in the voxel times ``d``: no sampling at voxel
    centres or along rays, whose inside length jumps where a ray grazes the surface (a
    cap 1 mm off the missing patch moved one voxel of samba by 0.68 with rays through
    voxel centres, 16 cm^3 where the volume changed by 2 cm^3).

    A column whose pieces do not sum to zero (the surface is open there: a hole) keeps the
    ray estimate: per axis, the inside length of the ray through the voxel's centre; the
    mean over the axes whose ray returns to zero (crossed no hole), each clipped to [0, 1],
    or where the rays of two or more axes are spoilt, the exact generalized winding number
    about the centre, 0 or 1, as in :func:`voxelize`. Where interpenetrating parts give
    winding 2 inside a voxel, its fraction is clipped to 1 (the union's fraction is at most
    that).

    Parameters
    ----------
    vertices : (V, 3) float
        Vertex positions, metres.
    faces : (T, 3) int
        Triangles; open and interpenetrating surfaces are allowed.
    voxel : float
        Edge length of a voxel, metres.
    origin : (3,) float, optional
        Corner of voxel (0, 0, 0); with ``shape``, the grid (default :func:`grid_for`).
    shape : (int, int, int), optional
        Voxel counts ``(nx, ny, nz)``; the grid must cover the mesh.
    anchor : (3,) float, optional
        For the default grid: a point on a voxel corner (:func:`grid_for`).

    Returns
    -------
    fraction : (nx, ny, nz) float64
        In [0, 1]; voxel centres at ``origin + (index + 0.5) * voxel``.
    origin : (3,) float64
        The grid's corner.
    """
    if origin is None or shape is None:
        origin, shape = grid_for(np.asarray(vertices, np.float64), voxel, anchor=anchor)
    k = _kernels()
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    origin = np.asarray(origin, np.float64)
    exact, total = k["columns"](v, f, 1, origin, float(voxel), np.array(shape, np.int64))
    sign = -1.0 if exact.sum() < 0 else 1.0
    fraction = np.clip(sign * exact, 0.0, 1.0)
    open_columns = np.abs(total).T > _OPEN_COLUMN  # (nx, nz): the kernel gives (u, w) = (z, x)
    if open_columns.any():
        rays = _ray_fractions(v, f, voxel, origin, shape)
        fraction = np.where(open_columns[:, None, :], rays, fraction)
    return fraction, origin


def _ray_fractions(v, f, voxel, origin, shape) -> np.ndarray:
    """The ray estimate of every voxel's inside fraction (:func:`occupancy`'s fallback)."""
    k = _kernels()
    (gx, _, fx), (gy, _, fy), (gz, _, fz) = _winding_and_ties(v, f, voxel, origin, shape)
    sign = -1 if int(gx.sum(dtype=np.int64) + gy.sum(dtype=np.int64) + gz.sum(dtype=np.int64)) < 0 else 1
    fraction, need = k["fractions"](gx, gy, gz, fx, fy, fz, sign)
    idx = np.argwhere(need)
    if len(idx):
        centres = origin + (idx + 0.5) * voxel
        w = k["gwn"](centres, v, f)
        fraction[tuple(idx.T)] = (sign * w > 0.5).astype(np.float64)
    return fraction
