"""Volumetric shape histograms (chapter Eq. 16.11).

The volume a mesh encloses, its holes closed by domed caps (:func:`close_holes`), is
voxelised (filled, robust to interpenetration, see :mod:`surfanim.shape.voxel`) and its
occupied voxels are binned in spherical coordinates (r, theta, phi) about their centre of
mass, after turning the frame to a canonical heading (:func:`frame_heading`): ``shells`` radial shells of equal width out to a
radius fixed for the whole database, ``theta`` polar bins from the up axis (y), and ``phi``
azimuth bins about it, each split into ``sub`` sub-bins so that rotations can be searched in
steps finer than a bin. A rotation about y by one sub-bin is a circular shift of the last axis.

Bin values are occupied volume (voxel count times voxel volume) divided by the database's
mean frame volume, so they do not depend on the voxel size beyond sampling error, sum to
about 1, and differences of size between frames still count.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from surfanim.data.geometry import rotation_y
from surfanim.errors import ParameterError
from surfanim.shape.voxel import occupancy


@dataclass(frozen=True)
class HistogramParams:
    """Parameters of the shape histograms; ``None`` voxel/radius are chosen from the data.

    Attributes
    ----------
    shells : int
        Radial shells of equal width out to ``radius``.
    theta : int
        Polar bins from the up axis (y), equal in angle.
    phi : int
        Azimuth bins about y.
    sub : int
        Sub-bins per azimuth bin: the rotation search step is ``360 / (phi * sub)`` degrees.
    voxel : float or None
        Voxel edge, metres; default ``radius / 40``.
    radius : float or None
        Outer radius of the last shell, metres; default the largest extent of any frame
        about its vertex mean, plus 10 % (:func:`database_radius`).

    Raises
    ------
    ParameterError
        A count is not a positive integer, ``voxel`` or ``radius`` is not positive, or
        ``phi * sub`` exceeds 32767 (shifts are stored as int16).
    """

    shells: int = 5
    theta: int = 10
    phi: int = 20
    sub: int = 2  # rotation search step = 360 / (phi * sub) degrees (9 by default)
    voxel: float | None = None  # metres; default radius / 40
    radius: float | None = None  # metres; default the largest extent of any frame about its centroid

    def __post_init__(self) -> None:
        for name in ("shells", "theta", "phi", "sub"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value <= 0:
                raise ParameterError(f"{name} must be a positive integer, got {value!r}", name)
        for name in ("voxel", "radius"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be positive (metres), got {value!r}", name)
        if self.phi * self.sub > 32767:  # shifts are stored as int16
            raise ParameterError(f"phi times sub is too large ({self.phi * self.sub} > 32767)", "phi", "sub")

    def to_dict(self) -> dict:
        """The fields as a JSON-serialisable dict."""
        return asdict(self)

    @property
    def bins(self) -> int:
        """Coarse bins per histogram, ``shells * theta * phi``."""
        return self.shells * self.theta * self.phi


_SUBSAMPLES = np.array([[x, y, z] for x in (-0.25, 0.25) for y in (-0.25, 0.25) for z in (-0.25, 0.25)])


# Apex height of a hole's cap over the height of a spherical patch meeting the rim's surface
# tangentially, for a cap without cross curves (a loop of two vertices): the spokes from the
# rim to the apex are then cubics tangent to the surface, so the sphere's own height.
_DOME = 1.0
# Rings of points on each spoke of a cap, between the rim and the apex (2 rim-to-apex ring
# bands of triangles and the fan at the apex); 4 and 8 measured alike on samba.
_RINGS = 2
# Cross curves: each rim vertex's spoke follows the Hermite cubic from it to the rim vertex
# most opposite it, tangent to the surface at both ends (leaving each into the hole, across
# its rim, with a circular arc's tangent length), and the apex is the mean of the curves'
# middles. It follows a hole wrapping a limb (curved across, straight along) and one eating
# the edge of a thin foot (a C across it), where one rotationally symmetric dome per hole
# lost or added volume. Samba's 10 stillest frames, frame vs itself with 6 holes of 33
# faces, 6 seeds: 0.117x the adjacent distance in the mean (0.133x with the spokes to a
# sphere's apex, 0.18x with the straight fan); the studio standing, 0.22x (0.39x).
_CROSS = True
# Vertices closer than this times the diagonal of the mesh's bounding box are one vertex
# (welded) when holes are looked for: copies split at UV seams or normal creases, and the
# corners of a triangle soup, coincide to the bit or to float rounding (~1e-7 of the size),
# while distinct vertices of real meshes are thousands of times further apart
# (RobotExpressive's nearest distinct pair: 2.8e-4 of its diagonal).
_WELD = 1e-6
# Largest fraction of the faces' sides on the boundary, after welding, for which holes are
# closed. A closed surface with a few holes has a few percent at most (six holes of 33 faces
# on the 3,000-vertex studio walker: 1.6 %; RobotExpressive's 39 open rims: 2.4 %); more is
# not a surface with holes but separate sheets, a soup whose triangles do not meet, or a
# shredded capture, whose rims a fan would not close sensibly (a lone triangle's cap cancels
# it; a sheet's cap encloses an arbitrary volume). Those are voxelised as they are, which
# the winding numbers tolerate (:func:`~surfanim.shape.voxel.voxelize`).
_MAX_BOUNDARY = 0.05


def weld(vertices: np.ndarray, faces: np.ndarray, tol: float = _WELD) -> np.ndarray:
    """Representative of every vertex: the smallest index among the referenced vertices
    within ``tol`` times the mesh's bounding-box diagonal of it (transitively).

    Copies of one point (a mesh split at UV seams or normal creases, a triangle soup) get one
    index, so the faces ``rep[faces]`` share the edges they share in space. Unreferenced
    vertices are their own representatives and are never merged. The search sorts the
    referenced vertices along a direction oblique to the axes and compares each with the
    next ones while their projections are within the tolerance: exact (nothing within
    ``tol`` is missed, unlike rounding to a grid, whose cell borders split close pairs) and
    O(V log V), since axis-aligned or symmetric vertex layouts do not tie on that direction.

    Parameters
    ----------
    vertices : (V, 3) float
        Vertex positions.
    faces : (T, 3) int
        Triangles.
    tol : float
        Euclidean distance, relative to the diagonal of the referenced vertices' bounding box.

    Returns
    -------
    (V,) int64
        ``rep[i] <= i``, and ``rep[rep] == rep``.
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    return _weld_kernel()(v, f, float(tol))


_WELDK: dict[str, Any] = {}


def _weld_kernel():
    """:func:`weld` (numba): a sweep along a sorted oblique projection, then union-find."""
    if _WELDK:
        return _WELDK["k"]
    import numba as nb

    # An oblique unit direction (components in the ratios 1 : phi : phi^2 - 1.9), so that
    # lattice-aligned or mirror-symmetric vertices do not share projections.
    u = np.array([1.0, 1.6180339887, 0.7180339887])
    u /= np.linalg.norm(u)

    @nb.njit(cache=True, nogil=True)
    def find(parent, i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    # Module globals, not closure cells: numba keys a cached kernel by its closure's contents,
    # and a dispatcher in a cell pickles differently in every process, so the kernel missed
    # its cache and compiled again in every run (see shape/voxel.py's _clip).
    global _find
    _find = find

    @nb.njit(cache=True, nogil=True)
    def weld_(v, f, rel, u):
        nv = v.shape[0]
        used = np.zeros(nv, np.bool_)
        for t in range(f.shape[0]):
            for j in range(3):
                used[f[t, j]] = True
        idx = np.nonzero(used)[0]
        parent = np.arange(nv)
        if idx.size < 2:
            return parent
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        for i in idx:
            for d in range(3):
                lo[d] = min(lo[d], v[i, d])
                hi[d] = max(hi[d], v[i, d])
        tol = rel * np.sqrt(np.sum((hi - lo) ** 2))
        tol2 = tol * tol
        proj = np.empty(idx.size)
        for a in range(idx.size):
            i = idx[a]
            proj[a] = v[i, 0] * u[0] + v[i, 1] * u[1] + v[i, 2] * u[2]
        order = np.argsort(proj)
        for a in range(order.size):
            i = idx[order[a]]
            pa = proj[order[a]]
            for b in range(a + 1, order.size):
                if proj[order[b]] - pa > tol:
                    break
                j = idx[order[b]]
                dx, dy, dz = v[j, 0] - v[i, 0], v[j, 1] - v[i, 1], v[j, 2] - v[i, 2]
                if dx * dx + dy * dy + dz * dz <= tol2:
                    ri, rj = _find(parent, i), _find(parent, j)
                    if ri != rj:
                        parent[max(ri, rj)] = min(ri, rj)
        for k in range(nv):
            parent[k] = _find(parent, k)
        return parent

    def kernel(v, f, rel):
        return weld_(v, f, rel, u)

    _WELDK["k"] = kernel
    return kernel


def close_holes(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mesh with every hole closed by a curved cap of triangles.

    Coincident vertices are welded first (:func:`weld`), so a mesh split at UV seams or
    normal creases, or a triangle soup, is taken for the surface it is in space: only real
    holes are capped. Each connected set of boundary edges (edges of one face only, after
    welding) is closed by a cap: from every rim vertex a spoke of :data:`_RINGS` points runs
    to one apex, along the Hermite cubic to the rim vertex most opposite it about the rim's
    vector area, tangent to the surface at both ends (:data:`_CROSS`); the apex is the mean
    of those curves' middles. The cap meets the surface round the rim tangentially, so it
    follows the missing patch's bulge, a limb's curvature across it and a thin part's edge;
    a flat cap loses that volume, which on a near-round footprint turns the canonical
    heading by degrees. A loop without cross curves gets cubic spokes to an apex
    :data:`_DOME` times the height of a spherical patch meeting the rim tangentially. A
    mesh with more than :data:`_MAX_BOUNDARY` (5 %) of its faces' sides still on the
    boundary after welding is not a surface with a few holes (separate sheets, a soup whose
    triangles do not meet) and is returned unchanged, as is a closed mesh. Only referenced
    vertices are read, so a hole whose vertices are missing too is closed the same way.

    Parameters
    ----------
    vertices : (V, 3) float
        Vertex positions, metres.
    faces : (T, 3) int
        Triangles, consistently wound.

    Returns
    -------
    vertices : (V + L + R * B', 3) float64
        ``vertices``, one apex per hole (L holes), then the spokes' points (``R`` =
        :data:`_RINGS` per rim vertex, B' rim vertices).
    faces : (T + (2 R + 1) B, 3) int64
        ``faces`` (unchanged: welding only decides the topology) followed by the caps'
        triangles, ``2 R + 1`` per boundary edge, wound like its face, on the welded vertices.
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    if not len(f):
        return v, f
    if not len(_holes_kernel()(v, f, _DOME, _RINGS, _CROSS, True)[1]):
        return v, f  # closed in its indices already: nothing to weld or cap
    apex, cap = _holes_kernel()(v, weld(v, f)[f], _DOME, _RINGS, _CROSS, False)
    if not len(cap) or len(cap) // (2 * _RINGS + 1) > _MAX_BOUNDARY * 3 * len(f):
        return v, f
    return np.vstack([v, apex]), np.vstack([f, cap])


def frame_heading(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Canonical heading of a mesh: the principal axis of the horizontal second moments of
    the volume it encloses, about its centroid, with its holes closed (:func:`close_holes`).

    It turns exactly with the mesh (a copy turned by ``a`` about y has heading ``+ a``, mod
    pi), so turning every frame by minus its heading before voxelising makes a turned copy
    voxelise like the original, instead of being resampled by the lattice. The volume's
    moments move far less with holes than the surface's (a hole removes only its cap's
    sagitta, and the dome restores most of that) and their axis is better conditioned on a
    near-round footprint. The axis has no sign (heading mod pi): the rotation search over
    every shift still runs and covers both.

    Parameters
    ----------
    vertices : (V, 3) float
        Vertex positions, metres, y up.
    faces : (T, 3) int
        Triangles.

    Returns
    -------
    float
        Radians in [0, pi), in the sense of :func:`~surfanim.data.geometry.rotation_y` (0 is
        +z, pi/2 is +x); 0 for a degenerate mesh.
    """
    return _volume_frame(*close_holes(vertices, faces))[0]


def frame_anchor(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Centroid of the volume a mesh encloses, with its holes closed (:func:`close_holes`):
    the point :func:`frame_histogram` turns the frame about and puts on a voxel corner.

    Unlike the vertex mean, neither holes nor the vertices they lack move it much.

    Parameters
    ----------
    vertices : (V, 3) float
        Vertex positions, metres.
    faces : (T, 3) int
        Triangles.

    Returns
    -------
    (3,) float64
        Metres; the mean of the faces' corners for a degenerate (zero-volume) mesh.
    """
    return _volume_frame(*close_holes(vertices, faces))[1]


def _volume_frame(v: np.ndarray, f: np.ndarray) -> tuple[float, np.ndarray]:
    """(heading, centroid) of the volume a closed mesh encloses (the moments kernel)."""
    vol, m1, m2, ref = _moments_kernel()(np.ascontiguousarray(v, dtype=np.float64), f)
    if vol < 0:  # inside-out: every moment has the wrong sign
        vol, m1, m2 = -vol, -m1, -m2
    if not vol > 0:
        return 0.0, ref
    c = m1 / vol
    # Central moments by the parallel axis theorem.
    cxx, cxz, czz = m2[0] - vol * c[0] * c[0], m2[1] - vol * c[0] * c[2], m2[2] - vol * c[2] * c[2]
    # Variance along (sin h, cos h) is const + (czz - cxx)/2 cos 2h + cxz sin 2h.
    return float(0.5 * np.arctan2(2.0 * cxz, czz - cxx) % np.pi), ref + c


_MOMENTS: dict[str, Any] = {}


def _moments_kernel():
    """Volume and first and horizontal second moments of the solid a closed surface bounds
    (numba, one pass over the triangles): each triangle and the origin span a signed
    tetrahedron of volume det/6, whose integral of p p^T is vol/20 (sum_i p_i p_i^T + s s^T),
    s the sum of its corners (the origin adds nothing). The origin is the mean of the faces'
    corners (a first pass), so the coordinates are small and the moments cancel less; it is
    returned with them."""
    if _MOMENTS:
        return _MOMENTS["k"]
    import numba as nb

    @nb.njit(cache=True, nogil=True)
    def moments(v, f):
        ref = np.zeros(3)
        for t in range(f.shape[0]):
            for j in range(3):
                for d in range(3):
                    ref[d] += v[f[t, j], d]
        if f.shape[0]:
            ref /= 3.0 * f.shape[0]
        ox, oy, oz = ref[0], ref[1], ref[2]
        total = 0.0
        m1 = np.zeros(3)
        m2 = np.zeros(3)  # xx, xz, zz
        for t in range(f.shape[0]):
            a, b, c = f[t, 0], f[t, 1], f[t, 2]
            ax, ay, az = v[a, 0] - ox, v[a, 1] - oy, v[a, 2] - oz
            bx, by, bz = v[b, 0] - ox, v[b, 1] - oy, v[b, 2] - oz
            cx, cy, cz = v[c, 0] - ox, v[c, 1] - oy, v[c, 2] - oz
            vol = (ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)) / 6.0
            sx, sy, sz = ax + bx + cx, ay + by + cy, az + bz + cz
            total += vol
            m1[0] += vol * sx / 4.0
            m1[1] += vol * sy / 4.0
            m1[2] += vol * sz / 4.0
            m2[0] += vol * (ax * ax + bx * bx + cx * cx + sx * sx) / 20.0
            m2[1] += vol * (ax * az + bx * bz + cx * cz + sx * sz) / 20.0
            m2[2] += vol * (az * az + bz * bz + cz * cz + sz * sz) / 20.0
        return total, m1, m2, ref

    _MOMENTS["k"] = moments
    return moments


_HOLES: dict[str, Any] = {}
_find = None  # union-find root, set by the kernels' factories
_fast_atan2 = None  # set by _bin_kernel


def _holes_kernel():
    """Curved caps of a mesh's holes (numba; O(T) plus the square of each loop's length for
    the cross curves' mates): returns the apexes and spoke points ``(L + R B', 3)`` and the
    cap triangles ``((2 R + 1) B, 3)`` (new points' indices from ``V``); with ``probe``, no
    points and at most one row, as soon as the boundary edges are known (whether the mesh is
    closed). Boundary edges are found on a table of each vertex's outgoing edges, grouped
    into holes by union-find and numbered in order of their first edge (deterministic)."""
    if _HOLES:
        return _HOLES["k"]
    import numba as nb

    @nb.njit(cache=True, nogil=True)
    def find(parent, i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    # Module globals, not closure cells: numba keys a cached kernel by its closure's contents,
    # and a dispatcher in a cell pickles differently in every process, so the kernel missed
    # its cache and compiled again in every run (see shape/voxel.py's _clip).
    global _find
    _find = find

    @nb.njit(cache=True, nogil=True)
    def holes(v, f, dome, rings, cross, probe):
        nv, nt = v.shape[0], f.shape[0]
        # Outgoing edges a -> b per vertex, each with the face it belongs to.
        start = np.zeros(nv + 1, np.int64)
        for t in range(nt):
            for j in range(3):
                start[f[t, j] + 1] += 1
        for i in range(nv):
            start[i + 1] += start[i]
        fill = start[:-1].copy()
        dest = np.empty(3 * nt, np.int64)
        face = np.empty(3 * nt, np.int64)
        for t in range(nt):
            for j in range(3):
                a = f[t, j]
                dest[fill[a]] = f[t, (j + 1) % 3]
                face[fill[a]] = t
                fill[a] += 1
        # Boundary edges: the undirected edge belongs to this face only.
        ba = np.empty(3 * nt, np.int64)
        bb = np.empty(3 * nt, np.int64)
        nb_ = 0
        for t in range(nt):
            for j in range(3):
                a, b = f[t, j], f[t, (j + 1) % 3]
                if a == b:
                    continue
                uses = 0
                for e in range(start[a], start[a + 1]):
                    uses += dest[e] == b
                for e in range(start[b], start[b + 1]):
                    uses += dest[e] == a
                if uses == 1:
                    ba[nb_] = a
                    bb[nb_] = b
                    nb_ += 1
        if nb_ == 0 or probe:  # probe: only whether there is any boundary
            return np.zeros((0, 3)), np.zeros((min(nb_, 1), 3), np.int64)
        parent = np.arange(nv)
        for e in range(nb_):
            ra, rb = _find(parent, ba[e]), _find(parent, bb[e])
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
        label = -np.ones(nv, np.int64)
        comp = np.empty(nb_, np.int64)
        nl = 0
        for e in range(nb_):
            r = _find(parent, ba[e])
            if label[r] < 0:
                label[r] = nl
                nl += 1
            comp[e] = label[r]
        # Rim centroids (over each boundary edge's start vertex), then vector areas of the fans.
        cen = np.zeros((nl, 3))
        cnt = np.zeros(nl)
        for e in range(nb_):
            cen[comp[e]] += v[ba[e]]
            cnt[comp[e]] += 1.0
        for k in range(nl):
            cen[k] /= cnt[k]
        axis = np.zeros((nl, 3))
        for e in range(nb_):
            p, q, c = v[ba[e]], v[bb[e]], cen[comp[e]]
            axis[comp[e]] += np.cross(p - q, c - q)  # the cap triangle (b, a, apex)
        for k in range(nl):
            n = np.sqrt(np.sum(axis[k] ** 2))
            if n > 0:
                axis[k] /= n
        # Each rim vertex's spoke to the apex: its radial offset from the cap's axis (rho),
        # its height along the axis over the rim's centroid, and the surface's slope there,
        # tan(alpha), alpha the tilt of its vertex normal away from the axis (outward from the
        # centre: the surface rises towards the middle of the hole).
        spoke_r = np.zeros((nv, 3))
        spoke_h = np.zeros(nv)
        spoke_m = np.zeros(nv)
        spoke_k = -np.ones(nv, np.int64)
        spoke_n = np.zeros((nv, 3))
        top = np.zeros(nl)  # the apex height: the mean of rho tan(alpha / 2), a sphere's
        for e in range(nb_):
            for a in (ba[e], bb[e]):
                k = comp[e]
                if spoke_k[a] >= 0:
                    continue
                spoke_k[a] = k
                normal = np.zeros(3)
                for g in range(start[a], start[a + 1]):
                    t = face[g]
                    p0, p1, p2 = v[f[t, 0]], v[f[t, 1]], v[f[t, 2]]
                    normal += np.cross(p1 - p0, p2 - p0)
                nn = np.sqrt(np.sum(normal**2))
                if nn > 0.0:
                    spoke_n[a] = normal / nn
                d = v[a] - cen[k]
                spoke_h[a] = np.sum(d * axis[k])
                r = d - spoke_h[a] * axis[k]
                spoke_r[a] = r
                rho = np.sqrt(np.sum(r**2))
                if nn == 0.0 or rho == 0.0:
                    continue
                sin_a = min(max(np.sum(normal * r) / (nn * rho), -0.99), 0.99)
                spoke_m[a] = rho * np.tan(np.arcsin(sin_a))
        for e in range(nb_):
            a, k = ba[e], comp[e]
            rho = np.sqrt(np.sum(spoke_r[a] ** 2))
            sin_a = spoke_m[a] / np.sqrt(rho * rho + spoke_m[a] ** 2) if rho > 0.0 else 0.0
            top[k] += rho * np.tan(0.5 * np.arcsin(sin_a))
        # Cross curves: each rim vertex's Hermite cubic to the rim vertex most opposite it
        # about the axis, leaving both tangent to the surface (tangents along the chord
        # projected on each one's tangent plane, their length that of a circular arc's).
        mate = -np.ones(nv, np.int64)
        t0 = np.zeros((nv, 3))
        t1 = np.zeros((nv, 3))
        mid_sum = np.zeros((nl, 3))
        mid_cnt = np.zeros(nl)
        if cross:
            first = np.zeros(nl + 1, np.int64)
            for a in range(nv):
                if spoke_k[a] >= 0:
                    first[spoke_k[a] + 1] += 1
            for k in range(nl):
                first[k + 1] += first[k]
            slot = first[:-1].copy()
            members = np.empty(first[nl], np.int64)
            for a in range(nv):
                if spoke_k[a] >= 0:
                    members[slot[spoke_k[a]]] = a
                    slot[spoke_k[a]] += 1
            # Into the hole from each rim vertex: in its tangent plane, across the rim (the
            # boundary runs a -> next with the surface on its left, seen from outside).
            nxt = -np.ones(nv, np.int64)
            prv = -np.ones(nv, np.int64)
            for e in range(nb_):
                nxt[ba[e]] = bb[e]
                prv[bb[e]] = ba[e]
            inward = np.zeros((nv, 3))
            inward_ok = np.zeros(nv, np.bool_)
            for m in range(first[nl]):
                a = members[m]
                if nxt[a] < 0 or prv[a] < 0:
                    continue
                d = np.cross(v[nxt[a]] - v[prv[a]], spoke_n[a])
                nd = np.sqrt(np.sum(d**2))
                if nd > 0.0:
                    inward[a] = d / nd
                    inward_ok[a] = True
            for k in range(nl):
                for m in range(first[k], first[k + 1]):
                    a = members[m]
                    ra = np.sqrt(np.sum(spoke_r[a] ** 2))
                    best = 2.0
                    for m2 in range(first[k], first[k + 1]):
                        b = members[m2]
                        rb = np.sqrt(np.sum(spoke_r[b] ** 2))
                        if b == a or ra == 0.0 or rb == 0.0:
                            continue
                        c_ = np.sum(spoke_r[a] * spoke_r[b]) / (ra * rb)
                        if c_ < best:
                            best, mate[a] = c_, b
                    b = mate[a]
                    if b < 0:
                        continue
                    chord = v[b] - v[a]
                    ln = np.sqrt(np.sum(chord**2))
                    if ln == 0.0:
                        mate[a] = -1
                        continue
                    u = chord / ln
                    da = inward[a] if inward_ok[a] else u
                    db = -inward[b] if inward_ok[b] else u
                    cos2b = min(max(np.sum(da * db), -0.95), 1.0)  # the arc's turn, 2 beta
                    cos_b = np.sqrt(0.5 * (1.0 + cos2b))
                    length = ln / (0.5 * (1.0 + cos_b))  # 4 R tan(beta / 2) for a circle's arc
                    t0[a] = length * da
                    t1[a] = length * db
                    mid_sum[k] += 0.5 * (v[a] + v[b]) + 0.125 * (t0[a] - t1[a])
                    mid_cnt[k] += 1.0
        apex = np.empty((nl, 3))
        for k in range(nl):
            if mid_cnt[k] > 0:
                apex[k] = mid_sum[k] / mid_cnt[k]
            else:
                apex[k] = cen[k] + dome * (top[k] / cnt[k]) * axis[k]
        # Rings of points on the spokes at s = 1 - j / (rings + 1) (s = 1 at the rim, 0 at the
        # apex): c + s r + y(s) axis, y the cubic with y(1) the rim vertex's height, slope
        # -rho tan(alpha) there (tangent to the surface), y(0) the apex's and flat at the top.
        ring = -np.ones((nv, max(rings, 1)), np.int64)
        n_ring = 0
        for a in range(nv):
            if spoke_k[a] >= 0:
                for j in range(rings):
                    ring[a, j] = n_ring
                    n_ring += 1
        pts = np.empty((nl + n_ring, 3))
        pts[:nl] = apex
        for a in range(nv):
            k = spoke_k[a]
            if k < 0:
                continue
            y0 = dome * top[k] / cnt[k]
            # Monotone between the rim and the apex (Fritsch and Carlson's limit, |slope| at
            # most 3 times the rise): a steep rim (a hole wrapping a foot's sole edge) would
            # otherwise overshoot the apex by its tan(alpha).
            rise = 3.0 * (y0 - spoke_h[a])
            slope = min(max(spoke_m[a], min(rise, 0.0)), max(rise, 0.0))
            if mate[a] >= 0 and mid_cnt[k] > 0:
                # On the cross curve, from the rim (t = 0) to its middle (t = 1/2), moved
                # towards the apex (the mean of the middles) as it nears it.
                b = mate[a]
                mid = 0.5 * (v[a] + v[b]) + 0.125 * (t0[a] - t1[a])
                for j in range(rings):
                    sp = 1.0 - (j + 1.0) / (rings + 1.0)
                    t = 0.5 * (1.0 - sp)
                    h00 = 2 * t**3 - 3 * t**2 + 1
                    h10 = t**3 - 2 * t**2 + t
                    h01 = -2 * t**3 + 3 * t**2
                    h11 = t**3 - t**2
                    p = h00 * v[a] + h10 * t0[a] + h01 * v[b] + h11 * t1[a]
                    pts[nl + ring[a, j]] = p + (1.0 - sp) * (apex[k] - mid)
                continue
            for j in range(rings):
                sp = 1.0 - (j + 1.0) / (rings + 1.0)
                h00 = 2 * sp**3 - 3 * sp**2 + 1
                h01 = -2 * sp**3 + 3 * sp**2
                h11 = sp**3 - sp**2
                y = h00 * y0 + h01 * spoke_h[a] - h11 * slope
                pts[nl + ring[a, j]] = cen[k] + sp * spoke_r[a] + y * axis[k]
        cap = np.empty((nb_ * (2 * rings + 1), 3), np.int64)
        c = 0
        for e in range(nb_):
            a, b = ba[e], bb[e]
            pa, pb = a, b  # the previous ring's points (the rim's at first)
            for j in range(rings):
                qa, qb = nv + nl + ring[a, j], nv + nl + ring[b, j]
                cap[c, 0], cap[c, 1], cap[c, 2] = pb, pa, qa
                cap[c + 1, 0], cap[c + 1, 1], cap[c + 1, 2] = pb, qa, qb
                c += 2
                pa, pb = qa, qb
            cap[c, 0], cap[c, 1], cap[c, 2] = pb, pa, nv + comp[e]
            c += 1
        return pts, cap

    _HOLES["k"] = holes
    return holes


def frame_histogram(
    vertices: np.ndarray, faces: np.ndarray, *, radius: float, voxel: float, shells: int, theta: int, phi_fine: int
) -> tuple[np.ndarray, float, float]:
    """Raw histogram of the volume one mesh encloses, in its canonical heading.

    The mesh's holes are closed (:func:`close_holes`), it is turned about y by minus its
    :func:`frame_heading` about its volume's centroid (:func:`frame_anchor`), and it is
    voxelised on a grid with a voxel corner on that centroid, each voxel weighted by its
    inside fraction (:func:`~surfanim.shape.voxel.occupancy`: partial volume, which moves
    continuously with the surface). Every voxel with a nonzero fraction, split in 2 x 2 x 2
    samples of an eighth of it, is binned about the centroid (the grid's anchor, the origin
    of the canonical pose): shell by radius (beyond ``radius`` counts in the last shell),
    polar bin by angle from +y, azimuth sub-bin by angle about y. A copy turned by any angle
    about y and moved anywhere gives the same mesh in the grid (up to the pi ambiguity of the
    heading, a symmetry of the lattice), so the same fractions, and rotation invariance no
    longer depends on the search step. The samples sit on a lattice fixed to the centroid, so
    the histogram is a fixed linear map of the fractions: a small change of the surface (a
    hole's cap) changes it by little, where binning about the voxels' own centre of mass
    would move every sample when one voxel changed.

    Parameters
    ----------
    vertices : (V, 3) float
        Vertex positions, metres, y up.
    faces : (T, 3) int
        Triangles.
    radius : float
        Outer radius of the last shell, metres.
    voxel : float
        Voxel edge, metres.
    shells, theta : int
        Radial shells and polar bins.
    phi_fine : int
        Azimuth sub-bins (``phi * sub``).

    Returns
    -------
    hist : (shells, theta, phi_fine) float64
        Enclosed volume per bin (inside fractions times the voxel volume), m^3, of the frame
        turned to its canonical heading.
    volume : float
        Total enclosed volume (the sum of the fractions times the voxel volume), m^3.
    heading : float
        The canonical heading, radians (:func:`frame_heading`): the histogram is of the frame
        turned by ``-heading``.
    """
    v, f = close_holes(vertices, faces)
    heading, anchor = _volume_frame(v, f)
    local = (v - anchor) @ rotation_y(-heading).T  # canonical pose, anchor at the origin
    # The closed mesh: every column closes, so every fraction is the exact volume in its voxel.
    fraction, origin = occupancy(local, f, voxel, anchor=np.zeros(3))
    corner = np.round(origin / voxel)  # whole voxels: the grid has a corner on the anchor
    cos_edges = np.cos(np.arange(1, theta) * np.pi / theta)  # decreasing
    h = _bin_kernel()(fraction, corner, float(voxel), float(radius), shells, theta, phi_fine, _SUBSAMPLES, cos_edges)
    vol = voxel**3
    return h * (vol / len(_SUBSAMPLES)), float(fraction.sum()) * vol, heading


_BIN: dict[str, Any] = {}  # the compiled kernel, built on first use


def _bin_kernel():
    """Spherical binning of the voxels' inside fractions about the grid's anchor (numba):
    ``corner`` is the integer lattice index of voxel (0, 0, 0)'s corner, the anchor at 0.
    Each voxel is split into 2x2x2 samples of an eighth of its fraction, so one straddling a
    bin boundary counts partly on each side (far less sampling noise); phi sub-bin k is
    centred on -pi + k * step, which keeps bin edges half a step off the voxel grid's axes
    and diagonals. The samples sit on a lattice fixed to the anchor, so each falls in the
    same bin in every frame: the histogram is a fixed linear map of the fractions."""
    if _BIN:
        return _BIN["k"]
    import numba as nb

    @nb.njit(cache=True, nogil=True, inline="always")
    def fast_atan2(y, x):
        """atan2 to about 1e-5 rad (a minimax polynomial on [0, 1])."""
        ax, ay = abs(x), abs(y)
        if ax == 0.0 and ay == 0.0:
            return 0.0
        swap = ay > ax
        t = ax / ay if swap else ay / ax
        t2 = t * t
        a = t * (
            0.99997726
            + t2 * (-0.33262347 + t2 * (0.19354346 + t2 * (-0.11643287 + t2 * (0.05265332 + t2 * -0.01172120))))
        )
        if swap:
            a = 0.5 * np.pi - a
        if x < 0.0:
            a = np.pi - a
        return -a if y < 0.0 else a

    # Module globals, not closure cells: numba keys a cached kernel by its closure's contents,
    # and a dispatcher in a cell pickles differently in every process, so the kernel missed
    # its cache and compiled again in every run (see shape/voxel.py's _clip).
    global _fast_atan2
    _fast_atan2 = fast_atan2

    @nb.njit(cache=True, nogil=True)
    def bin_voxels(occ, corner, voxel, radius, shells, theta, phi_fine, subs, cos_edges):
        nx, ny, nz = occ.shape
        h = np.zeros((shells, theta, phi_fine))
        two_pi = 2.0 * np.pi
        for i in range(nx):
            for j in range(ny):
                for k in range(nz):
                    weight = occ[i, j, k]
                    if weight == 0.0:
                        continue
                    # Sample positions from integer lattice indices: the same floats for a
                    # point of space whatever the grid's extent.
                    x0 = corner[0] + i + 0.5
                    y0 = corner[1] + j + 0.5
                    z0 = corner[2] + k + 0.5
                    for s in range(subs.shape[0]):
                        dx = (x0 + subs[s, 0]) * voxel
                        dy = (y0 + subs[s, 1]) * voxel
                        dz = (z0 + subs[s, 2]) * voxel
                        r = np.sqrt(dx * dx + dy * dy + dz * dz)
                        sh = min(int(r / radius * shells), shells - 1)
                        ct = dy / r if r > 0 else 1.0
                        th = 0
                        while th < theta - 1 and ct < cos_edges[th]:
                            th += 1
                        ph = int(np.floor((_fast_atan2(dx, dz) + np.pi) / two_pi * phi_fine + 0.5)) % phi_fine
                        h[sh, th, ph] += weight
        return h

    _BIN["k"] = bin_voxels
    return bin_voxels


def database_radius(db) -> float:
    """Largest distance of any vertex from its frame's vertex mean, over the database, with a
    margin (the volume's centre of mass is not the vertex mean).

    Parameters
    ----------
    db : Database or iterable of MeshSequence

    Returns
    -------
    float
        1.1 times the largest distance, metres; 0 for no frames.
    """
    best = 0.0
    for seq in db:
        for i in range(seq.n_frames):
            v = seq.frame_vertices(i)
            best = max(best, float(np.linalg.norm(v - v.mean(axis=0), axis=1).max()))
    return best * 1.1


def resolve_params(db, params: HistogramParams) -> HistogramParams:
    """``params`` with ``radius`` and ``voxel`` chosen from ``db`` where they are None.

    Parameters
    ----------
    db : Database or iterable of MeshSequence
        Read only when ``params.radius`` is None.
    params : HistogramParams

    Returns
    -------
    HistogramParams
        With float ``radius`` (default :func:`database_radius`) and ``voxel`` (default
        ``radius / 40``), metres.

    Raises
    ------
    ParameterError
        The radius comes out as zero (no frames, or every frame a point).
    """
    radius = params.radius or database_radius(db)
    voxel = params.voxel or radius / 40.0
    if voxel <= 0 or radius <= 0:
        raise ParameterError("voxel and radius must be positive", "voxel", "radius")
    return HistogramParams(params.shells, params.theta, params.phi, params.sub, float(voxel), float(radius))


def database_histograms(db, params: HistogramParams = HistogramParams(), *, progress=None):
    """Histograms of every frame of ``db`` in global frame order.

    Parameters
    ----------
    db : Database or re-iterable of MeshSequence
        A :class:`~surfanim.data.database.Database` or any re-iterable of sequences with an
        ``n_frames`` total (a store view that loads one sequence at a time).
    params : HistogramParams
        Bin counts; ``voxel`` and ``radius`` are resolved with :func:`resolve_params`.
    progress : callable, optional
        ``progress(done, total)`` after each frame.

    Returns
    -------
    hist : (N, shells, theta, phi * sub) float32
        Occupied volume per bin divided by the mean frame volume (each sums to about the
        frame's volume relative to the mean).
    params : HistogramParams
        The resolved parameters.
    volumes : (N,) float64
        Occupied volume of each frame, m^3.
    headings : (N,) float64
        Canonical heading of each frame, radians (:func:`frame_heading`); the histograms are
        of the frames turned by minus these, so a pair's rotation is the searched shift plus
        the difference of their headings (:func:`~surfanim.shape.similarity.pair_angle`).

    Raises
    ------
    ParameterError
        As :func:`resolve_params`.
    """
    p = resolve_params(db, params)
    assert p.radius is not None and p.voxel is not None  # resolved
    radius, voxel = p.radius, p.voxel
    n = db.n_frames
    fine = p.phi * p.sub
    raw = np.zeros((n, p.shells, p.theta, fine), np.float64)
    volumes = np.zeros(n)
    headings = np.zeros(n)
    from concurrent.futures import ThreadPoolExecutor

    from surfanim.cpu import free_cores

    def one(seq, i):
        return frame_histogram(
            seq.frame_vertices(i),
            seq.frame_faces(i),
            radius=radius,
            voxel=voxel,
            shells=p.shells,
            theta=p.theta,
            phi_fine=fine,
        )

    g = 0
    # Frames are independent and the kernels release the GIL (numba nogil, numpy): one thread
    # per free core (1.5-1.8x on two cores); results come back in frame order.
    with ThreadPoolExecutor(max_workers=free_cores(), thread_name_prefix="surfanim-histograms") as pool:
        for seq in db:
            for result in pool.map(lambda i, seq=seq: one(seq, i), range(seq.n_frames)):
                raw[g], volumes[g], headings[g] = result
                g += 1
                if progress is not None:
                    progress(g, n)
    mean_volume = volumes.mean() if n and volumes.mean() > 0 else 1.0
    return (raw / mean_volume).astype(np.float32), p, volumes, headings


def coarse(hist_fine: np.ndarray, sub: int, offset: int = 0) -> np.ndarray:
    """Coarse histogram of a fine one rotated by ``offset`` sub-bins.

    The rotation is a circular shift of the last axis, then each run of ``sub`` sub-bins is
    summed into one bin.

    Parameters
    ----------
    hist_fine : (..., phi * sub) ndarray
        Fine histograms.
    sub : int
        Sub-bins per bin.
    offset : int
        Rotation about y, in sub-bins.

    Returns
    -------
    (..., phi) ndarray
        Coarse histograms.
    """
    rolled = np.roll(hist_fine, offset, axis=-1) if offset else hist_fine
    return rolled.reshape(rolled.shape[:-1] + (-1, sub)).sum(axis=-1)
