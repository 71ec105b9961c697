"""Non-linear blending of meshes with one connectivity (after Tejera, Casas and Hilton 2013).

For every triangle, the deformation gradient of each input mesh relative to a reference mesh
(Sumner and Popovic's frame of two edges and the scaled normal) is split by polar
decomposition into a rotation and a stretch. The inputs are first aligned rigidly: each mesh's
rotation relative to the reference is the rotation nearest to its area-weighted mean gradient
(orthogonal Procrustes of its triangle frames onto the reference's, :func:`rigid_rotations`),
and every triangle rotation is taken relative to it. A blend averages those relative rotations
as unit quaternions (each flipped into the hemisphere of the most weighted input's: after the
alignment they are the pose's own rotations, so the hemisphere is the same for neighbouring
triangles at any relative heading) and the stretches linearly, turns the result by the
weighted interpolation of the inputs' rigid rotations (:func:`average_rotation`, a slerp for
two meshes), then recovers vertex positions by the Poisson (gradient-domain) system of the
cotangent Laplacian, factorised once per connectivity (cholespy's sparse Cholesky; SciPy's
SuperLU where cholespy is missing), so each blend is a sparse product and back-substitution.
Its centroid is the inputs' weighted centroid (the linear blend's). On a closed surface, given
the inputs' volumes, the solve is constrained to their weighted mean volume: the least change
of the Poisson energy that makes it so, one more back-substitution along the Laplacian-smoothed
volume gradient and a cubic solved by Newton (:meth:`NonlinearBlender.keep_volume`).

Without the alignment, two meshes facing nearly opposite ways (166-180 degrees) put each
triangle's pair of rotations near a half turn apart, where the hemisphere test flips
neighbouring triangles to opposite ways round: the blend of the two halves of the samba
capture, one turned 180 degrees, lost up to 74 % of its volume.

The polar decompositions (most of a blend from scratch) are the quaternion eigenvector method
of :mod:`surfanim.blend._polar`, 15 times faster than one LAPACK SVD per triangle and equal
to it (the nearest rotation, det +1 also for reflections); :meth:`NonlinearBlender.blend`
caches them by the meshes' content.
"""

from __future__ import annotations

import hashlib
from typing import Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from surfanim.blend._volume import closed_surface
from surfanim.data.geometry import matrix_to_quat, quat_multiply, quat_to_matrix
from surfanim.errors import InputError, ParameterError, TopologyMismatchError
from surfanim.lru import ByteBudgetLRU
from surfanim.tolerances import BLEND_CACHE_BYTES


def linear_blend(meshes: np.ndarray, weights: ArrayLike) -> np.ndarray:
    """Weighted vertex average of meshes of one connectivity.

    Parameters
    ----------
    meshes : (N, V, 3) float
        The meshes, metres.
    weights : (N,) float
        Used as given (not normalised).

    Returns
    -------
    (V, 3) float32
        ``sum_n weights[n] * meshes[n]``.
    """
    w = np.asarray(weights, np.float64)
    return np.einsum("n,nvc->vc", w, np.asarray(meshes, np.float64)).astype(np.float32)


def _frames(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(..., T, 3, 3)`` per-triangle frames [e1, e2, n / sqrt|n|] as columns."""
    v = np.asarray(vertices, np.float64)
    p0, p1, p2 = v[..., faces[:, 0], :], v[..., faces[:, 1], :], v[..., faces[:, 2], :]
    e1, e2 = p1 - p0, p2 - p0
    n = np.cross(e1, e2)
    n = n / np.sqrt(np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-20))
    return np.stack([e1, e2, n], axis=-1)


def _robust_inverse(frames: np.ndarray) -> np.ndarray:
    """Inverse of each reference frame; degenerate triangles (zero area, common in real
    reconstructions) get the pseudo-inverse, so their gradient is the best least-squares one
    instead of a failure for the whole mesh."""
    det = np.linalg.det(frames)
    scale = np.einsum("tij,tij->t", frames, frames) ** 1.5 + 1e-300
    bad = ~(np.abs(det) > 1e-9 * scale)
    out = np.empty_like(frames)
    out[~bad] = np.linalg.inv(frames[~bad])
    if bad.any():
        out[bad] = np.linalg.pinv(frames[bad])
    return out


def polar(j: np.ndarray, *, method: Literal["quaternion", "svd"] = "quaternion") -> tuple[np.ndarray, np.ndarray]:
    """Polar decomposition ``J = R S``: R the rotation nearest to J (det +1), S symmetric.

    For ``det J < 0`` (a reflection) R is still a proper rotation and S has its smallest
    singular value negated, as in the SVD ``U diag(1, 1, det(U V^T)) V^T``; where R is not
    unique (rank 1 or 0, or a reflection with two equal small singular values) it is the
    SVD's choice.

    Parameters
    ----------
    j : (..., 3, 3) float
        The matrices (deformation gradients).
    method : {"quaternion", "svd"}
        ``"quaternion"``: the eigenvector method of :mod:`surfanim.blend._polar` (numba, about
        15x faster), with the SVD for the few matrices whose rotation is (nearly) not unique.
        ``"svd"``: LAPACK's SVD for every matrix (the reference).

    Returns
    -------
    r : (..., 3, 3) float
        The rotations (``j``'s float dtype).
    s : (..., 3, 3) float
        The stretches, ``R^T J``.
    """
    j = np.asarray(j)
    dtype = j.dtype if j.dtype.kind == "f" else np.dtype(np.float64)
    if method == "svd":
        return _polar_svd(j.astype(dtype, copy=False))
    q, s, unsure = _polar_quat(j)
    r = quat_to_matrix(q)
    if unsure.any():
        r[unsure], s[unsure] = _polar_svd(j.reshape(-1, 3, 3)[unsure.reshape(-1)].astype(np.float64))
    return r.astype(dtype, copy=False), s.astype(dtype, copy=False)


def polar_quat(j: np.ndarray, *, method: Literal["quaternion", "svd"] = "quaternion") -> tuple[np.ndarray, np.ndarray]:
    """:func:`polar` with the rotations as unit quaternions.

    Parameters
    ----------
    j : (..., 3, 3) float
        The matrices.
    method : {"quaternion", "svd"}
        As :func:`polar`.

    Returns
    -------
    quats : (..., 4) float64
        The rotations, (w, x, y, z) with w >= 0.
    stretch : (..., 3, 3) float64
        ``R^T J``.
    """
    if method == "svd":
        r, s = _polar_svd(np.asarray(j, np.float64))
        return matrix_to_quat(r), s
    q, s, unsure = _polar_quat(j)
    if unsure.any():
        r, s[unsure] = _polar_svd(np.asarray(j, np.float64).reshape(-1, 3, 3)[unsure.reshape(-1)])
        q[unsure] = matrix_to_quat(r)
    return q, s


def _polar_quat(j) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The numba kernel over any batch shape: quats, stretches and the unsure mask, each
    shaped like ``j``'s batch (the unsure entries hold the identity and J)."""
    from surfanim.blend._polar import polar_quat_kernel

    j = np.asarray(j, np.float64)
    if j.shape[-2:] != (3, 3):
        raise InputError(f"polar decomposition needs (..., 3, 3) matrices, got shape {j.shape}")
    batch = j.shape[:-2]
    flat = np.ascontiguousarray(j.reshape(-1, 3, 3))
    n = len(flat)
    q, s, unsure = np.empty((n, 4)), np.empty((n, 3, 3)), np.empty(n, np.bool_)
    polar_quat_kernel(flat, q, s, unsure)
    return q.reshape(*batch, 4), s.reshape(*batch, 3, 3), unsure.reshape(batch)


def _polar_svd(j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``J = R S`` by LAPACK's SVD, ``R = U diag(1, 1, det(U V^T)) V^T`` (in j's dtype)."""
    u, _, vt = np.linalg.svd(j)
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, 2] *= d[..., None]
    r = u @ vt
    return r, np.swapaxes(r, -1, -2) @ j


def _left_product_matrix(a: np.ndarray) -> np.ndarray:
    """``(..., 4, 4)`` matrices ``L`` with ``L @ b = a b`` (so many triangles' quaternions are
    turned by one rotation in a single batched matrix product)."""
    w, x, y, z = np.moveaxis(np.asarray(a, np.float64), -1, 0)
    return np.stack(
        [
            np.stack([w, -x, -y, -z], -1),
            np.stack([x, w, -z, y], -1),
            np.stack([y, z, w, -x], -1),
            np.stack([z, -y, x, w], -1),
        ],
        -2,
    )


def rigid_rotations(quats: np.ndarray, stretch: np.ndarray, area: np.ndarray) -> np.ndarray:
    """Each mesh's rigid rotation relative to the reference, from its decomposition.

    The rotation nearest to the area-weighted sum of the mesh's deformation gradients
    ``sum_t area_t R_t S_t``: the orthogonal Procrustes (Kabsch) fit of the reference's
    triangle frames onto the mesh's, so a mesh that is the reference turned by R gets exactly
    R, and a mesh turned by R gets R times its own rotation (polar decomposition commutes with
    rotations).

    Parameters
    ----------
    quats : (N, T, 4) float
        Triangle rotations from :meth:`NonlinearBlender.decompose`.
    stretch : (N, T, 3, 3) float
        Their stretches.
    area : (T,) float
        Non-negative triangle weights (the reference's areas).

    Returns
    -------
    (N, 4) float64
        Unit quaternions (w, x, y, z), w >= 0.
    """
    from surfanim.blend._polar import mean_gradient_kernel

    quats = np.ascontiguousarray(quats, np.float64)
    stretch = np.ascontiguousarray(stretch, np.float64)
    mean = np.empty((len(quats), 3, 3))
    mean_gradient_kernel(quats, stretch, np.ascontiguousarray(area, np.float64), mean)
    return polar_quat(mean)[0]


def average_rotation(quats: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted interpolation of rotations: the most weighted one turned by the weighted mean
    of the others' rotations relative to it (axis times angle, each the short way round).

    For two rotations this is exactly their slerp, ``q0 (q0^-1 q1)^w1``, so the blend of a mesh
    and itself turned by R at weights (1 - a, a) is the mesh turned by R^a; for more it is the
    first-order (tangent-space) mean about the most weighted rotation.

    Parameters
    ----------
    quats : (N, 4) float
        Unit quaternions (w, x, y, z).
    weights : (N,) float
        Non-negative, summing to 1.

    Returns
    -------
    (4,) float64
        The unit quaternion of the interpolated rotation.
    """
    q = np.asarray(quats, np.float64)
    w = np.asarray(weights, np.float64)
    lead = q[int(np.argmax(w))]
    rel = quat_multiply(lead * np.array([1.0, -1.0, -1.0, -1.0]), q)  # lead^-1 q_n
    rel *= np.where(rel[:, :1] < 0, -1.0, 1.0)  # the short way round (a half turn: either way)
    sin_half = np.linalg.norm(rel[:, 1:], axis=1)
    half = np.arctan2(sin_half, rel[:, 0])
    axis = rel[:, 1:] / np.maximum(sin_half, 1e-300)[:, None]
    v = (w * half) @ axis  # weighted mean of half-angle times axis
    h = float(np.linalg.norm(v))
    step = np.concatenate([[np.cos(h)], (np.sinc(h / np.pi)) * v])  # sin(h) / h * v
    out = quat_multiply(lead, step)
    return out / np.linalg.norm(out)


def cotangent_weights(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Half-cotangent of the angle at each triangle corner (the weight of the opposite edge).

    Parameters
    ----------
    vertices, faces : (V, 3) float, (T, 3) int
        The mesh: positions in metres, and its triangles.

    Returns
    -------
    (T, 3) float64
        Column c for the corner ``faces[:, c]``; clipped to [-1000, 1000] (degenerate
        triangles).
    """
    v = np.asarray(vertices, np.float64)
    out = np.empty((len(faces), 3))
    for c in range(3):
        a, b, o = faces[:, c], faces[:, (c + 1) % 3], faces[:, (c + 2) % 3]
        u, w = v[b] - v[a], v[o] - v[a]
        cross = np.linalg.norm(np.cross(u, w), axis=1)
        out[:, c] = 0.5 * np.einsum("ij,ij->i", u, w) / np.maximum(cross, 1e-12)
    return np.clip(out, -1e3, 1e3)


class _Solver:
    """SPD sparse solve, factorised once: cholespy where available, else SuperLU."""

    def __init__(self, a: sp.csr_matrix):
        self.n = a.shape[0]
        try:
            from cholespy import CholeskySolverD, MatrixType

            coo = a.tocoo()
            self._chol = CholeskySolverD(
                self.n, coo.row.astype(np.int32), coo.col.astype(np.int32), coo.data.astype(np.float64), MatrixType.COO
            )
            self.backend = "cholespy"
        except ImportError:
            from scipy.sparse.linalg import splu

            self._lu = splu(a.tocsc())
            self.backend = "scipy-superlu"

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self.backend == "cholespy":
            x = np.zeros_like(b, dtype=np.float64)
            self._chol.solve(np.ascontiguousarray(b, dtype=np.float64), x)
            return x
        return self._lu.solve(b)


class NonlinearBlender:
    """Blends of meshes that share ``faces``, with everything per connectivity precomputed.

    Parameters
    ----------
    reference : (V, 3) float
        The rest mesh the gradients are measured against (and whose cotangent Laplacian is
        factorised), metres.
    faces : (T, 3) int
        The shared triangles.
    regularisation : float
        Weight of the pull of every vertex towards the inputs' weighted centroid, relative to
        the Laplacian's mean diagonal: it fixes the Poisson system's free translation (keeps
        the system definite) and leaves the shape alone.

    Attributes
    ----------
    backend : str
        The sparse solver: ``"cholespy"`` or ``"scipy-superlu"``.
    closed : bool
        Whether ``faces`` form a closed, consistently oriented surface (every edge in two
        triangles, turning opposite ways): only then is the signed volume the enclosed one, and
        only then does a blend keep the inputs' weighted mean volume (:meth:`keep_volume`).

    Notes
    -----
    :meth:`blend` keeps the decompositions of the meshes it was given, keyed by their
    content, so a blender reused on the same meshes (new weights, or the same call again)
    skips the decomposition; :meth:`decompose` itself never caches.
    """

    #: Default ``regularisation``. It shrinks the shape's smoothest modes by about
    #: ``regularisation / lambda_2`` (the Laplacian's first non-zero eigenvalue over its mean
    #: diagonal): a blend of a studio walk frame with itself was 5.0e-5 m off at 1e-8, 5.0e-7 m
    #: at 1e-10 (samba: 8.3e-5 and 8.3e-7 m); the factorisation stays definite there, and the
    #: translation, the one mode it leaves to round-off, is set exactly after the solve.
    REGULARISATION = 1e-10

    def __init__(self, reference: np.ndarray, faces: np.ndarray, *, regularisation: float = REGULARISATION):
        self.faces = np.asarray(faces, np.int64)
        self.reference = np.asarray(reference, np.float64)
        nv, nt = len(self.reference), len(self.faces)
        frames = _frames(self.reference, self.faces)
        self._ref_inv = _robust_inverse(frames)
        # Weights of the rigid fit: the reference's triangle areas (|e1 x e2| is the normal
        # column's squared length), so a sliver counts for what it covers.
        self._area = np.einsum("tc,tc->t", frames[:, :, 2], frames[:, :, 2]) / 2
        cot = cotangent_weights(self.reference, self.faces)
        # Edge c of a triangle joins corners (c+1, c+2), opposite corner c, weight cot[:, c].
        ea = self.faces[:, [1, 2, 0]]
        eb = self.faces[:, [2, 0, 1]]
        w = cot.reshape(-1)
        a, b = ea.reshape(-1), eb.reshape(-1)
        lap = sp.coo_matrix(
            (np.concatenate([w, w, -w, -w]), (np.concatenate([a, b, a, b]), np.concatenate([a, b, b, a]))),
            shape=(nv, nv),
        ).tocsr()
        self._eps = regularisation * float(np.abs(lap.diagonal()).mean())
        self._solver = _Solver((lap + self._eps * sp.identity(nv)).tocsr())
        # b = M @ E: each (triangle, edge) vector scattered to its two vertices with +-w.
        idx = np.arange(3 * nt)
        self._scatter = sp.coo_matrix(
            (np.concatenate([w, -w]), (np.concatenate([a, b]), np.concatenate([idx, idx]))), shape=(nv, 3 * nt)
        ).tocsr()
        self._ref_edges = (self.reference[ea] - self.reference[eb]).reshape(nt, 3, 3)  # (T, edge, xyz)
        self.backend = self._solver.backend
        self.closed = closed_surface(self.faces, nv)
        # Connected pieces of the mesh (a triangle soup: one per triangle): the Laplacian leaves
        # each piece's translation free, so the regulariser must pin each piece, not the whole.
        from scipy.sparse.csgraph import connected_components

        self._n_pieces, self._piece = connected_components(lap, directed=False)
        self._piece_size = np.bincount(self._piece, minlength=self._n_pieces).astype(np.float64)
        self._cache: ByteBudgetLRU[tuple[np.ndarray, np.ndarray]] = ByteBudgetLRU(BLEND_CACHE_BYTES)

    def decompose(
        self, meshes: np.ndarray, *, method: Literal["quaternion", "svd"] = "quaternion"
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-triangle rotations and stretches of each mesh relative to the reference.

        Parameters
        ----------
        meshes : (N, V, 3) float
            Meshes with the reference's connectivity, metres.
        method : {"quaternion", "svd"}
            The polar decomposition, as :func:`polar`.

        Returns
        -------
        quats : (N, T, 4) float64
            Rotations as unit quaternions (w, x, y, z).
        stretch : (N, T, 3, 3) float64
            Symmetric stretches.

        Raises
        ------
        TopologyMismatchError
            ``meshes`` is not ``(N, V, 3)`` with the reference's V.
        """
        meshes = np.asarray(meshes, np.float64)
        if meshes.ndim != 3 or meshes.shape[1:] != self.reference.shape:
            raise TopologyMismatchError(
                f"meshes of shape {meshes.shape[1:]} cannot be blended on a connectivity of {self.reference.shape[0]} vertices"
            )
        from surfanim.blend._polar import gradients_kernel

        j = np.empty((len(meshes), len(self.faces), 3, 3))
        gradients_kernel(np.ascontiguousarray(meshes), self.faces, self._ref_inv, j)
        return polar_quat(j, method=method)

    def _decomposition(self, meshes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`decompose`, remembered by the meshes' content (blake2b of their float64
        bytes and shape), so a key can never name other meshes; least recently used entries
        go first once :data:`surfanim.tolerances.BLEND_CACHE_BYTES` is exceeded. The arrays
        are read-only: they are shared by every later blend of the same meshes."""
        meshes = np.ascontiguousarray(meshes, np.float64)
        h = hashlib.blake2b(repr(meshes.shape).encode(), digest_size=16)
        h.update(meshes.reshape(-1).view(np.uint8).data)
        key = h.digest()
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        quats, stretch = self.decompose(meshes)
        quats.setflags(write=False)
        stretch.setflags(write=False)
        self._cache.put(key, (quats, stretch), quats.nbytes + stretch.nbytes)
        return quats, stretch

    def volumes(self, meshes: np.ndarray) -> np.ndarray | None:
        """Signed enclosed volumes of meshes with this connectivity, for :meth:`blend_decomposed`.

        Parameters
        ----------
        meshes : (N, V, 3) float
            Meshes with the reference's connectivity, metres.

        Returns
        -------
        (N,) float64 or None
            Cubic metres (positive for outward-facing triangles); None where the connectivity
            is not closed (:attr:`closed`), as an open surface encloses no volume.
        """
        if not self.closed:
            return None
        from surfanim.blend._volume import signed_volumes_kernel

        meshes = np.ascontiguousarray(meshes, np.float64)
        if meshes.ndim != 3 or meshes.shape[1:] != self.reference.shape:
            raise TopologyMismatchError(
                f"meshes of shape {meshes.shape[1:]} cannot be blended on a connectivity of {self.reference.shape[0]} vertices"
            )
        out = np.empty(len(meshes))
        signed_volumes_kernel(meshes, self.faces, out)
        return out

    def keep_volume(self, x: np.ndarray, target: float) -> np.ndarray:
        """``x`` moved to the signed volume ``target`` by the least change of the Poisson energy.

        The blend minimises ``E(x) = sum_t area_t |grad x - G_t|^2`` (``x^T L x`` less the
        gradient terms, L the factorised cotangent Laplacian); with the constraint
        ``volume(x) = target`` added, the first-order Lagrange condition moves ``x`` along
        ``u = L^-1 grad volume(x)``: the volume gradient (a third of the area-weighted vertex
        normals) smoothed by the Laplacian, so it goes where it bends the blended gradients
        least — broad surfaces more than thin limbs, whose opposite normals cancel — and costs
        one back-substitution with the factorisation the blend already has. The volume of
        ``x + l u`` is a cubic in ``l``, solved exactly by Newton from 0 (a few steps; its slope
        there, ``grad^T L^-1 grad``, is positive).

        Parameters
        ----------
        x : (V, 3) float64
            Positions on this connectivity, metres (a blend before its centroid is set).
        target : float
            The signed volume to reach, cubic metres.

        Returns
        -------
        (V, 3) float64
            ``x + l u`` with ``u``'s translation removed (the volume ignores it, so the
            centroid stays ``x``'s). ``x`` itself where the connectivity is open, ``target``
            not finite, or Newton finds no root within 30 steps.
        """
        from surfanim.blend._volume import centre_columns_kernel, volume_cubic_kernel, volume_gradient_kernel

        if not self.closed or not np.isfinite(target):
            return x
        x = np.ascontiguousarray(x, np.float64)
        grad = np.empty_like(x)
        volume_gradient_kernel(x, self.faces, grad)
        centre_columns_kernel(grad)  # zero on a closed mesh up to round-off, which 1/eps would amplify
        u = np.ascontiguousarray(self._solver.solve(grad), np.float64)
        centre_columns_kernel(u)
        c = np.empty(4)
        volume_cubic_kernel(x, u, self.faces, c)
        lam = _cubic_root_from_zero(c[0] - target, c[1], c[2], c[3], tol=1e-12 * max(abs(target), abs(c[0])))
        return x if lam is None else x + lam * u

    def blend_decomposed(
        self,
        quats: np.ndarray,
        stretch: np.ndarray,
        weights: np.ndarray,
        linear: np.ndarray,
        volumes: np.ndarray | None = None,
    ) -> np.ndarray:
        """Blend from :meth:`decompose` output.

        Each mesh's rigid rotation (:func:`rigid_rotations`) is taken out of its triangle
        rotations before they are averaged, and the weighted interpolation of those rigid
        rotations (:func:`average_rotation`) is put back into the average, so the blend's
        shape does not depend on the inputs' headings and its orientation is their weighted
        interpolation; its centroid is ``linear``'s (the inputs' weighted centroid).

        Parameters
        ----------
        quats : (N, T, 4) float
            Rotations from :meth:`decompose`.
        stretch : (N, T, 3, 3) float
            Stretches from :meth:`decompose`.
        weights : (N,) float
            Non-negative, summing to 1 (not checked here).
        linear : (V, 3) float
            The linear blend of the same meshes and weights: its centroid (the inputs'
            weighted centroid) is the result's.
        volumes : (N,) float, optional
            The inputs' signed volumes (:meth:`volumes`). Given, on a closed connectivity, the
            blend's volume is their weighted mean (:meth:`keep_volume`); None leaves the
            Poisson solution's (which can differ by several per cent between different poses:
            samba's skirt, +6.1 %).

        Returns
        -------
        (V, 3) float32
            The blended mesh, metres.
        """
        w = np.asarray(weights, np.float64)
        lead = int(np.argmax(w))
        poses = rigid_rotations(quats, stretch, self._area)
        # q'_nt = pose_n^-1 q_nt: every triangle's rotation relative to its mesh's rigid pose,
        # as one batched (N, T, 4) @ (N, 4, 4) product.
        inverse = poses * np.array([1.0, -1.0, -1.0, -1.0])
        local = np.asarray(quats, np.float64) @ np.swapaxes(_left_product_matrix(inverse), -1, -2)
        sign = np.sign(np.einsum("ntk,tk->nt", local, local[lead]))
        sign[sign == 0] = 1.0
        q = np.einsum("n,nt,ntk->tk", w, sign, local)
        q /= np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
        q = q @ _left_product_matrix(average_rotation(poses, w)).T
        g = quat_to_matrix(q) @ np.einsum("n,ntij->tij", w, stretch)
        # edges[t, e] = g[t] @ ref_edges[t, e], as a batched product (einsum took 7 ms at 20k
        # triangles, matmul 1).
        edges = (self._ref_edges @ np.swapaxes(g, -1, -2)).reshape(-1, 3)
        # The regularisation pulls every vertex towards its piece's centroid in the linear
        # blend: since the Laplacian's rows sum to zero over each connected piece it only fixes
        # each piece's free translation, so the shape is the Poisson solution's alone (a pull
        # towards the linear blend itself, as before, bent it towards that blend's collapse,
        # ~1e-5 m). One piece: the weighted centroid, set exactly below (the solve keeps it
        # only to its round-off at eps ~1e-8); a triangle soup's pieces stay where the inputs
        # put them (pulled to the one centroid they collapsed onto it).
        lin = np.asarray(linear, np.float64)
        centroid = lin.mean(0)
        if self._n_pieces == 1:
            target = centroid
        else:
            sums = np.stack([np.bincount(self._piece, lin[:, k], self._n_pieces) for k in range(3)], axis=1)
            target = (sums / self._piece_size[:, None])[self._piece]
        x = self._solver.solve(self._scatter @ edges + self._eps * target)
        if volumes is not None:
            x = self.keep_volume(x, float(np.dot(w, np.asarray(volumes, np.float64))))
        x += centroid - x.mean(0)
        return x.astype(np.float32)

    def blend(self, meshes: np.ndarray, weights) -> np.ndarray:
        """Non-linear blend of meshes with weights.

        The meshes' decomposition is cached by their content (a small LRU, at most
        :data:`surfanim.tolerances.BLEND_CACHE_BYTES`), so blending the same meshes again,
        at any weights, costs :meth:`blend_decomposed` and a hash. On a closed connectivity
        the blend keeps the inputs' weighted mean volume (:meth:`keep_volume`).

        Parameters
        ----------
        meshes : (N, V, 3) float
            Meshes with the reference's connectivity, metres.
        weights : (N,) float
            Non-negative, not all zero; normalised to sum to 1.

        Returns
        -------
        (V, 3) float32
            The blended mesh, metres.

        Raises
        ------
        ParameterError
            ``weights`` not one per mesh, negative, non-finite or all zero.
        TopologyMismatchError
            The meshes do not have the reference's vertex count.
        """
        weights = _check_weights(weights, len(meshes))
        quats, stretch = self._decomposition(meshes)
        return self.blend_decomposed(
            quats, stretch, weights, linear_blend(meshes, weights), volumes=self.volumes(meshes)
        )


def _cubic_root_from_zero(c0: float, c1: float, c2: float, c3: float, *, tol: float) -> float | None:
    """The root of ``c0 + c1 l + c2 l^2 + c3 l^3`` that Newton reaches from ``l = 0`` (within
    ``tol`` of zero in value), or None if it does not within 30 steps."""
    lam = 0.0
    for _ in range(30):
        f = c0 + lam * (c1 + lam * (c2 + lam * c3))
        if abs(f) <= tol:
            return lam
        slope = c1 + lam * (2.0 * c2 + 3.0 * lam * c3)
        if not slope or not np.isfinite(slope):
            return None
        lam -= f / slope
    return None


def _check_weights(weights, n: int) -> np.ndarray:
    w = np.asarray(weights, np.float64).reshape(-1)
    if w.size != n:
        raise ParameterError(f"{n} meshes need {n} weights, got {w.size}", "weights")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ParameterError(f"weights must be non-negative and not all zero, got {w.tolist()}", "weights")
    return w / w.sum()


class HybridBlender:
    """Real-time blending: non-linear blends precomputed at sampled weights, linearly
    interpolated at run time (the chapter's piece-wise linear hybrid blending).

    For two meshes the samples are ``samples`` evenly spaced weights in [0, 1]; a request
    w interpolates the two nearest samples, so its cost is one vertex lerp.

    Parameters
    ----------
    blender : NonlinearBlender
        Computes the sampled blends (the meshes' connectivity).
    meshes : (2, V, 3) float
        The two meshes, metres.
    samples : int
        Number of sampled weights, at least 2.

    Attributes
    ----------
    alphas : (S,) float64
        The sampled weights of the second mesh, evenly spaced in [0, 1].
    samples : (S, V, 3) float32
        The non-linear blend at each of ``alphas``.

    Raises
    ------
    InputError
        Not two meshes.
    ParameterError
        ``samples`` below 2.
    TopologyMismatchError
        The meshes do not have the blender's vertex count.
    """

    def __init__(self, blender: NonlinearBlender, meshes: np.ndarray, *, samples: int = 5):
        if len(meshes) != 2:
            raise InputError("the hybrid blender samples the weight line between two meshes")
        if samples < 2:
            raise ParameterError("samples must be at least 2", "samples")
        self.alphas = np.linspace(0.0, 1.0, samples)
        quats, stretch = blender.decompose(meshes)
        volumes = blender.volumes(meshes)
        self.samples = np.stack(
            [
                blender.blend_decomposed(
                    quats, stretch, np.array([1 - a, a]), linear_blend(meshes, [1 - a, a]), volumes=volumes
                )
                for a in self.alphas
            ]
        )

    def blend(self, alpha: float) -> np.ndarray:
        """The blend at weight ``alpha`` of the second mesh (weights ``(1 - alpha, alpha)``).

        Parameters
        ----------
        alpha : float
            Clipped to [0, 1].

        Returns
        -------
        (V, 3) float32
            Linear interpolation of the two nearest sampled blends, metres.
        """
        a = float(np.clip(alpha, 0.0, 1.0))
        k = min(int(a * (len(self.alphas) - 1)), len(self.alphas) - 2)
        t = (a - self.alphas[k]) / (self.alphas[k + 1] - self.alphas[k])
        return ((1 - t) * self.samples[k] + t * self.samples[k + 1]).astype(np.float32)
