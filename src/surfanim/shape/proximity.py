"""Exact closest points on a triangle mesh, vectorised.

:func:`closest_points` finds, for every query point, the nearest point of a mesh as a triangle
index and barycentric coordinates (the form a correspondence is stored in). Candidates come
from a k-d tree over sample points of the triangles (each triangle's centroid, and for a
triangle larger than most, the centroids of a finer subdivision, so every point of a
triangle is within ``reach`` of one of its samples, ``reach`` about the median triangle's
radius); the answer is exact, not the nearest sample's triangle: a triangle none of whose
samples were among a query's ``k`` nearest lies at least ``d_k - reach`` from it (``d_k`` the
k-th sample's distance), so a query whose best distance is below that bound is settled and
the others are searched again with more candidates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SurfaceIndex", "closest_points", "point_triangle"]

#: Candidate samples per query in the first pass. On the studio's 10k-vertex character
#: (its reconstruction at 1 cm, 29k queries) 8 settled 9 % of the queries, 16 settled 67 %
#: and 32 settled 99.6 %; the rest take a second pass with four times as many.
FIRST_CANDIDATES = 32


def point_triangle(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Barycentric coordinates of the point of each triangle ``abc`` closest to ``p``.

    The Voronoi-region test of Ericson, *Real-Time Collision Detection* (2005), 5.1.5, over
    arrays: the closest point is a corner, a point of an edge or the projection inside.

    Parameters
    ----------
    p, a, b, c : (..., 3) float64
        Query points and the triangles' corners, broadcast together.

    Returns
    -------
    (..., 3) float64
        Barycentric coordinates (non-negative, summing to 1) of the closest point
        ``u a + v b + w c``. A degenerate triangle gets the closest of its corners and edges.
    """
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    vc, vb, va = d1 * d4 - d3 * d2, d5 * d2 - d1 * d6, d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        inv = 1.0 / (va + vb + vc)
    v_in, w_in = vb * inv, vc * inv
    zero, one = np.zeros_like(d1), np.ones_like(d1)
    # Regions in Ericson's order: corner a, corner b, edge ab, corner c, edge ac, edge bc, face.
    regions = [
        (d1 <= 0) & (d2 <= 0),
        (d3 >= 0) & (d4 <= d3),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        (d6 >= 0) & (d5 <= d6),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
    ]
    v = np.select(regions, [zero, one, t_ab, zero, zero, 1 - t_bc], v_in)
    w = np.select(regions, [zero, zero, zero, one, t_ac, t_bc], w_in)
    bary = np.stack([1 - v - w, v, w], axis=-1)
    bad = ~np.isfinite(bary).all(axis=-1)
    if bad.any():  # degenerate (zero-area) triangle in the face region: its nearest corner
        corners = np.stack(np.broadcast_arrays(a, b, c), axis=-2)[bad]
        near = np.argmin(((corners - np.broadcast_to(p, bary.shape)[bad][..., None, :]) ** 2).sum(-1), axis=-1)
        bary[bad] = np.eye(3)[near]
    return np.clip(bary, 0.0, 1.0)


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", x, y)


def closest_points(
    points: np.ndarray, vertices: np.ndarray, faces: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The point of a triangle mesh nearest to each query point, exactly.

    Parameters
    ----------
    points : (N, 3) float
        Query points, metres.
    vertices : (V, 3) float
        The mesh's vertices.
    faces : (T, 3) int
        Its triangles (any surface: open, non-manifold, several parts).

    Returns
    -------
    triangle : (N,) int32
        Index of the triangle holding the nearest point (the lowest-indexed of equals).
    barycentric : (N, 3) float64
        Its barycentric coordinates in that triangle (non-negative, summing to 1).
    distance : (N,) float64
        Distance from each query to its nearest point.

    Notes
    -----
    Cost: one k-d tree query of 32 neighbours per point and 32 point-triangle projections
    (about 60 flops each); queries farther from the mesh than about its triangles' size
    need more candidates and are searched again with four times as many. To query one mesh
    several times, build its :class:`SurfaceIndex` once.
    """
    return SurfaceIndex.of(vertices, faces).closest(points)


@dataclass(frozen=True)
class SurfaceIndex:
    """A triangle mesh ready for exact closest-point queries: its triangles' corners, the
    k-d tree over their sample points, each sample's triangle and the bound ``reach``.

    Attributes
    ----------
    triangles : (T, 3, 3) float64
    tree : scipy.spatial.cKDTree
    owner : (S,) int64
    reach : float
        The farthest any point of a triangle lies from its nearest sample of it.
    """

    triangles: np.ndarray
    tree: object
    owner: np.ndarray
    reach: float

    @classmethod
    def of(cls, vertices: np.ndarray, faces: np.ndarray) -> SurfaceIndex:
        """The index of a mesh ``vertices (V, 3)``, ``faces (T, 3)``."""
        from scipy.spatial import cKDTree

        tri = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)]
        samples, owner, reach = _samples(tri)
        # An unbalanced tree builds in half the time and answers as fast (a tree per frame).
        return cls(tri, cKDTree(samples, balanced_tree=False, compact_nodes=False), owner, reach)

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`closest_points` of ``points (N, 3)`` on this mesh: ``(triangle, barycentric,
        distance)``. Uses the cores free now (the k-d tree's workers, numba's threads)."""
        from surfanim.cpu import free_cores, numba_threads

        p = np.asarray(points, np.float64)
        tri, owner, reach, tree = self.triangles, self.owner, self.reach, self.tree
        T, N = len(owner), len(p)
        triangle = np.zeros(N, np.int64)
        bary = np.zeros((N, 3))
        dist = np.full(N, np.inf)
        todo = np.arange(N)
        nearest = _kernels()["nearest_of"]
        k = min(FIRST_CANDIDATES, T)
        cores = free_cores()
        while len(todo):
            d_cand, cand = tree.query(p[todo], k=k, workers=cores)  # type: ignore[attr-defined]
            cand = owner[cand.reshape(len(todo), -1)]
            d_cand = d_cand.reshape(len(todo), -1)
            with numba_threads(cores):
                t_best, b_best, d_best = nearest(p[todo], tri, np.ascontiguousarray(cand, np.int64))
            triangle[todo], bary[todo], dist[todo] = t_best, b_best, d_best
            if k >= T:
                break
            # Untried triangles lie at least (k-th centroid distance - reach) away.
            todo = todo[d_best > d_cand[:, -1] - reach]
            k = min(4 * k, T)
        return triangle.astype(np.int32), bary, dist


#: Subdivision of a large triangle's samples, at most this many per edge (a triangle 30 times
#: the median's size is rare; beyond it the bound only loosens).
MAX_SUBDIVISION = 32


def _samples(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Sample points of triangles ``tri (T, 3, 3)``, the triangle of each, and the farthest
    any point of a triangle lies from its nearest sample of it.

    A triangle of centroid radius ``r`` (centroid to farthest corner) is cut into ``n**2``
    similar parts, ``n = ceil(r / h)`` with ``h`` the median radius; each part's centroid is
    within ``r / n`` of all its points.
    """
    centroids = tri.mean(axis=1)
    if not len(tri):
        return centroids, np.zeros(0, np.int64), 0.0
    radius = np.sqrt(((tri - centroids[:, None]) ** 2).sum(-1)).max(axis=1)
    h = max(float(np.median(radius)), 1e-12)
    n = np.clip(np.ceil(radius / h), 1, MAX_SUBDIVISION).astype(np.int64)
    points, owner = [centroids[n == 1]], [np.flatnonzero(n == 1)]
    for m in np.unique(n[n > 1]):  # a few sizes: the loop is over subdivision levels
        which = np.flatnonzero(n == m)
        points.append(np.einsum("sc,tcd->tsd", _part_centroids(int(m)), tri[which]).reshape(-1, 3))
        owner.append(np.repeat(which, m * m))
    return np.concatenate(points), np.concatenate(owner), float((radius / n).max())


def _part_centroids(n: int) -> np.ndarray:
    """Barycentric coordinates ``(n**2, 3)`` of the centroids of a triangle's ``n**2`` parts
    (cut by lines parallel to its edges at every ``1/n``)."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    up = (i + j <= n - 1).ravel()
    down = (i + j <= n - 2).ravel()
    u = np.concatenate([(i.ravel()[up] + 1 / 3), (i.ravel()[down] + 2 / 3)]) / n
    v = np.concatenate([(j.ravel()[up] + 1 / 3), (j.ravel()[down] + 2 / 3)]) / n
    return np.stack([1 - u - v, u, v], axis=1)


_KERNELS: dict = {}


def _kernels() -> dict:
    if _KERNELS:
        return _KERNELS
    import numba as nb

    @nb.njit(cache=True, nogil=True, parallel=True)
    def nearest_of(p, tri, cand):
        """Per point, the nearest of its candidate triangles ``cand (N, k)``: the triangle,
        its barycentrics and the distance (ties to the lowest triangle index). Ericson's
        Voronoi-region test, one scalar pair at a time (:func:`point_triangle` over arrays)."""
        n, k = cand.shape
        best_t = np.zeros(n, np.int64)
        best_b = np.zeros((n, 3))
        best_d = np.full(n, np.inf)
        for i in nb.prange(n):
            for j in range(k):
                t = cand[i, j]
                u, v, w = _region(p[i], tri[t, 0], tri[t, 1], tri[t, 2])
                d2 = 0.0
                for c in range(3):
                    e = u * tri[t, 0, c] + v * tri[t, 1, c] + w * tri[t, 2, c] - p[i, c]
                    d2 += e * e
                if d2 < best_d[i] or (d2 == best_d[i] and t < best_t[i]):
                    best_d[i], best_t[i] = d2, t
                    best_b[i, 0], best_b[i, 1], best_b[i, 2] = u, v, w
        return best_t, best_b, np.sqrt(best_d)

    @nb.njit(cache=True, nogil=True, inline="always")
    def _region(p, a, b, c):
        ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        ac0, ac1, ac2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
        d1 = ab0 * (p[0] - a[0]) + ab1 * (p[1] - a[1]) + ab2 * (p[2] - a[2])
        d2 = ac0 * (p[0] - a[0]) + ac1 * (p[1] - a[1]) + ac2 * (p[2] - a[2])
        if d1 <= 0.0 and d2 <= 0.0:
            return 1.0, 0.0, 0.0
        d3 = ab0 * (p[0] - b[0]) + ab1 * (p[1] - b[1]) + ab2 * (p[2] - b[2])
        d4 = ac0 * (p[0] - b[0]) + ac1 * (p[1] - b[1]) + ac2 * (p[2] - b[2])
        if d3 >= 0.0 and d4 <= d3:
            return 0.0, 1.0, 0.0
        vc = d1 * d4 - d3 * d2
        if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
            den = d1 - d3  # zero on an edge of no length (a degenerate triangle): its first end
            s = d1 / den if den != 0.0 else 0.0
            return 1.0 - s, s, 0.0
        d5 = ab0 * (p[0] - c[0]) + ab1 * (p[1] - c[1]) + ab2 * (p[2] - c[2])
        d6 = ac0 * (p[0] - c[0]) + ac1 * (p[1] - c[1]) + ac2 * (p[2] - c[2])
        if d6 >= 0.0 and d5 <= d6:
            return 0.0, 0.0, 1.0
        vb = d5 * d2 - d1 * d6
        if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
            den = d2 - d6
            s = d2 / den if den != 0.0 else 0.0
            return 1.0 - s, 0.0, s
        va = d3 * d6 - d5 * d4
        if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
            den = (d4 - d3) + (d5 - d6)
            s = (d4 - d3) / den if den != 0.0 else 0.0
            return 0.0, 1.0 - s, s
        total = va + vb + vc
        if total <= 0.0:  # no area, so no face region: its first corner
            return 1.0, 0.0, 0.0
        v = vb / total
        w = vc / total
        return 1.0 - v - w, v, w

    _KERNELS["nearest_of"] = nearest_of
    return _KERNELS
