"""Volumetric shape histograms (chapter Eq. 16.11).

The volume a mesh encloses is voxelised (filled, robust to holes and interpenetration, see
:mod:`surfanim.shape.voxel`) and its occupied voxels are binned in spherical coordinates
(r, theta, phi) about their centre of mass, after turning the frame to a canonical heading
(:func:`frame_heading`): ``shells`` radial shells of equal width out to a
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
from surfanim.shape.voxel import voxelize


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


def frame_heading(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Canonical heading of a mesh: the principal axis of its area-weighted horizontal second
    moments about its area centroid.

    It turns exactly with the mesh (a copy turned by ``a`` about y has heading ``+ a``, mod
    pi), so turning every frame by minus its heading before voxelising makes a turned copy
    voxelise like the original, instead of being resampled by the lattice. The axis has no
    sign (heading mod pi), and on a near-round footprint it is unstable: the rotation search
    over every shift still runs and covers both.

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
    v = np.asarray(vertices, np.float64)
    v = np.ascontiguousarray(v - v.mean(axis=0))  # small coordinates: the moments cancel less
    total, cx, cz, cxx, cxz, czz = _moments_kernel()(v, np.ascontiguousarray(faces, dtype=np.int64))
    if not total > 0:
        return 0.0
    # Central moments by the parallel axis theorem.
    cx, cz = cx / total, cz / total
    cxx, cxz, czz = cxx - total * cx * cx, cxz - total * cx * cz, czz - total * cz * cz
    # Variance along (sin h, cos h) is const + (czz - cxx)/2 cos 2h + cxz sin 2h.
    return float(0.5 * np.arctan2(2.0 * cxz, czz - cxx) % np.pi)


_MOMENTS: dict[str, Any] = {}


def _moments_kernel():
    """Area and horizontal first and second moments of a surface (numba, one pass over the
    triangles): per triangle, the integral of p p^T is A/12 (sum_i p_i p_i^T + s s^T), s the
    sum of its corners."""
    if _MOMENTS:
        return _MOMENTS["k"]
    import numba as nb

    @nb.njit(cache=True, nogil=True)
    def moments(v, f):
        total = cx = cz = cxx = cxz = czz = 0.0
        for t in range(f.shape[0]):
            a, b, c = f[t, 0], f[t, 1], f[t, 2]
            ux, uy, uz = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1], v[b, 2] - v[a, 2]
            wx, wy, wz = v[c, 0] - v[a, 0], v[c, 1] - v[a, 1], v[c, 2] - v[a, 2]
            nx, ny, nz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
            area = 0.5 * np.sqrt(nx * nx + ny * ny + nz * nz)
            sx = v[a, 0] + v[b, 0] + v[c, 0]
            sz = v[a, 2] + v[b, 2] + v[c, 2]
            qxx = v[a, 0] * v[a, 0] + v[b, 0] * v[b, 0] + v[c, 0] * v[c, 0] + sx * sx
            qzz = v[a, 2] * v[a, 2] + v[b, 2] * v[b, 2] + v[c, 2] * v[c, 2] + sz * sz
            qxz = v[a, 0] * v[a, 2] + v[b, 0] * v[b, 2] + v[c, 0] * v[c, 2] + sx * sz
            total += area
            cx += area * sx / 3.0
            cz += area * sz / 3.0
            cxx += area * qxx / 12.0
            cxz += area * qxz / 12.0
            czz += area * qzz / 12.0
        return total, cx, cz, cxx, cxz, czz

    _MOMENTS["k"] = moments
    return moments


def frame_histogram(
    vertices: np.ndarray, faces: np.ndarray, *, radius: float, voxel: float, shells: int, theta: int, phi_fine: int
) -> tuple[np.ndarray, float, float]:
    """Raw histogram of the volume one mesh encloses, in its canonical heading.

    The mesh is turned about y by minus its :func:`frame_heading` about its vertex mean,
    voxelised on a grid with a voxel corner on that mean, and every occupied voxel, split in
    2 x 2 x 2 samples, is binned about the voxels' centre of mass: shell by radius (beyond
    ``radius`` counts in the last shell), polar bin by angle from +y, azimuth sub-bin by angle
    about y. A copy turned by any angle about y and moved anywhere gives the same voxels (up
    to the pi ambiguity of the heading, a symmetry of the lattice), so rotation invariance no
    longer depends on the search step. The centre of mass is safe to bin about because the
    voxels a turned copy could decide differently (crossings on a voxel centre, axes that
    disagree) are settled by the exact winding number (:func:`~surfanim.shape.voxel.voxelize`):
    one flipped voxel would move the centre and send many samples across bin edges.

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
        Occupied volume per bin, m^3, of the frame turned to its canonical heading.
    volume : float
        Total occupied volume, m^3.
    heading : float
        The canonical heading, radians (:func:`frame_heading`): the histogram is of the frame
        turned by ``-heading``.
    """
    v = np.asarray(vertices, np.float64)
    heading = frame_heading(v, faces)
    anchor = v.mean(axis=0)  # any point that moves with the body
    local = (v - anchor) @ rotation_y(-heading).T  # canonical pose, anchor at the origin
    occupied, origin = voxelize(local, faces, voxel, anchor=np.zeros(3))
    cos_edges = np.cos(np.arange(1, theta) * np.pi / theta)  # decreasing
    h = _bin_kernel()(occupied, origin, float(voxel), float(radius), shells, theta, phi_fine, _SUBSAMPLES, cos_edges)
    vol = voxel**3
    return h * (vol / len(_SUBSAMPLES)), float(occupied.sum()) * vol, heading


_BIN: dict[str, Any] = {}  # the compiled kernel, built on first use


def _bin_kernel():
    """Spherical binning of the occupied voxels (numba): each voxel is split into 2x2x2
    samples, so one straddling a bin boundary counts partly on each side (far less sampling
    noise); phi sub-bin k is centred on -pi + k * step, which keeps bin edges half a step off
    the voxel grid's axes and diagonals."""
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

    @nb.njit(cache=True, nogil=True)
    def bin_voxels(occ, origin, voxel, radius, shells, theta, phi_fine, subs, cos_edges):
        nx, ny, nz = occ.shape
        n = 0
        cx = cy = cz = 0.0
        for i in range(nx):
            for j in range(ny):
                for k in range(nz):
                    if occ[i, j, k]:
                        n += 1
                        cx += i
                        cy += j
                        cz += k
        h = np.zeros((shells, theta, phi_fine))
        if n == 0:
            return h
        cx = origin[0] + (cx / n + 0.5) * voxel
        cy = origin[1] + (cy / n + 0.5) * voxel
        cz = origin[2] + (cz / n + 0.5) * voxel
        two_pi = 2.0 * np.pi
        for i in range(nx):
            for j in range(ny):
                for k in range(nz):
                    if not occ[i, j, k]:
                        continue
                    x0 = origin[0] + (i + 0.5) * voxel - cx
                    y0 = origin[1] + (j + 0.5) * voxel - cy
                    z0 = origin[2] + (k + 0.5) * voxel - cz
                    for s in range(subs.shape[0]):
                        dx = x0 + subs[s, 0] * voxel
                        dy = y0 + subs[s, 1] * voxel
                        dz = z0 + subs[s, 2] * voxel
                        r = np.sqrt(dx * dx + dy * dy + dz * dz)
                        sh = min(int(r / radius * shells), shells - 1)
                        ct = dy / r if r > 0 else 1.0
                        th = 0
                        while th < theta - 1 and ct < cos_edges[th]:
                            th += 1
                        ph = int(np.floor((fast_atan2(dx, dz) + np.pi) / two_pi * phi_fine + 0.5)) % phi_fine
                        h[sh, th, ph] += 1.0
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
    n = db.n_frames
    fine = p.phi * p.sub
    raw = np.zeros((n, p.shells, p.theta, fine), np.float64)
    volumes = np.zeros(n)
    headings = np.zeros(n)
    g = 0
    for seq in db:
        for i in range(seq.n_frames):
            raw[g], volumes[g], headings[g] = frame_histogram(
                seq.frame_vertices(i),
                seq.frame_faces(i),
                radius=p.radius,
                voxel=p.voxel,
                shells=p.shells,
                theta=p.theta,
                phi_fine=fine,
            )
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
