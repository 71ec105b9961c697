"""Closest points on a triangle mesh, vectorised: what registration fits to and how its
residuals are measured.

A KD-tree over the triangles' centroids gives each query point its ``k`` nearest triangles;
the exact closest point on each (Ericson, *Real-Time Collision Detection*, 5.1.5) is computed
for all of them at once and the nearest kept. For a mesh whose triangles are of similar size
(a reconstruction, a scan, a character) the closest triangle is among the few nearest
centroids; ``k`` bounds the work.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MeshSurface", "closest_on_triangles", "vertex_normals"]


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals ``(V, 3)`` (zero where a vertex has no area)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # twice the area, along the normal
    n = np.zeros_like(v)
    for c in range(3):
        np.add.at(n, f[:, c], fn)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closest point to each ``p`` on its triangle ``(a, b, c)``, and its barycentrics.

    Parameters
    ----------
    p, a, b, c : (..., 3) float
        Query points and triangle corners, broadcast together.

    Returns
    -------
    points : (..., 3) float64
    barycentric : (..., 3) float64
        Non-negative, summing to 1: ``points = u a + v b + w c``.
    """
    p, a, b, c = (np.asarray(x, np.float64) for x in (p, a, b, c))
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp, cp = p - b, p - c
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        # Inside the face: the barycentrics from the signed areas.
        denom = va + vb + vc
        v_in, w_in = vb / denom, vc / denom
        # On an edge: the projection's parameter along it.
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    shape = np.broadcast_shapes(d1.shape, d6.shape)
    bary = np.empty((*shape, 3))
    bary[...] = np.stack([1 - v_in - w_in, v_in, w_in], axis=-1)
    regions = [
        (vc <= 0) & (d1 >= 0) & (d3 <= 0), np.stack([1 - t_ab, t_ab, 0 * t_ab], -1),  # edge ab
        (vb <= 0) & (d2 >= 0) & (d6 <= 0), np.stack([1 - t_ac, 0 * t_ac, t_ac], -1),  # edge ac
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), np.stack([0 * t_bc, 1 - t_bc, t_bc], -1),  # edge bc
        (d1 <= 0) & (d2 <= 0), np.array([1.0, 0.0, 0.0]),  # corner a
        (d3 >= 0) & (d4 <= d3), np.array([0.0, 1.0, 0.0]),  # corner b
        (d6 >= 0) & (d5 <= d6), np.array([0.0, 0.0, 1.0]),  # corner c
    ]  # fmt: skip
    # Corners last so that they win where a degenerate triangle puts a point in several regions.
    for mask, value in zip(regions[::2], regions[1::2], strict=True):
        bary = np.where(mask[..., None], value, bary)
    bary = np.nan_to_num(bary, nan=1 / 3)
    points = bary[..., :1] * a + bary[..., 1:2] * b + bary[..., 2:] * c
    return points, bary


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", x, y)


@dataclass(frozen=True)
class MeshSurface:
    """A triangle mesh ready for closest-point queries.

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (T, 3) int64
    normals : (V, 3) float64
        Unit vertex normals.
    face_normals : (T, 3) float64
        Unit face normals.
    tree : scipy.spatial.cKDTree
        Over the triangles' centroids.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    face_normals: np.ndarray
    tree: object

    @classmethod
    def of(cls, vertices: np.ndarray, faces: np.ndarray) -> MeshSurface:
        """The surface of a mesh (its KD-tree built once)."""
        from scipy.spatial import cKDTree

        v = np.asarray(vertices, np.float64)
        f = np.asarray(faces, np.int64)
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        length = np.linalg.norm(fn, axis=1, keepdims=True)
        fn = np.divide(fn, length, out=np.zeros_like(fn), where=length > 0)
        return cls(v, f, vertex_normals(v, f), fn, cKDTree(v[f].mean(axis=1)))

    def closest(self, points: np.ndarray, k: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each point's closest point on the surface, among its ``k`` nearest triangles.

        Parameters
        ----------
        points : (P, 3) float
        k : int
            Triangles tried per point (by centroid distance).

        Returns
        -------
        closest : (P, 3) float64
        distance : (P,) float64
        triangle : (P,) int64
        barycentric : (P, 3) float64
        """
        p = np.asarray(points, np.float64)
        k = min(k, len(self.faces))
        _, tri = self.tree.query(p, k=k)  # type: ignore[attr-defined]
        tri = np.asarray(tri).reshape(len(p), k)
        corners = self.vertices[self.faces[tri]]  # (P, k, 3, 3)
        q, bary = closest_on_triangles(p[:, None], corners[:, :, 0], corners[:, :, 1], corners[:, :, 2])
        d2 = np.einsum("pki,pki->pk", q - p[:, None], q - p[:, None])
        best = np.argmin(d2, axis=1)
        rows = np.arange(len(p))
        return q[rows, best], np.sqrt(d2[rows, best]), tri[rows, best], bary[rows, best]

    def normals_at(self, triangle: np.ndarray, barycentric: np.ndarray) -> np.ndarray:
        """Unit normals interpolated from the vertex normals at surface points."""
        n = np.einsum("pk,pki->pi", barycentric, self.normals[self.faces[triangle]])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        fallback = self.face_normals[triangle]
        return np.where(length > 1e-12, n / np.maximum(length, 1e-12), fallback)
