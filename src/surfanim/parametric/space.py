"""Parametric motion spaces (chapter Eq. 16.14, Casas et al. 2012, 2013).

A space holds N >= 1 related motions ordered along one high-level parameter (walks from slow
to fast, turns from right to left, jumps from short to long): each resampled to K samples of
one cycle (locomotion) or of the whole clip (a jump), in local coordinates, time-warped onto
the first so that corresponding poses coincide. Its weight space is the chain u in [0, N - 1]:
u = i + a blends motions i and i + 1 with weights (1 - a, a). Blending is the chapter's hybrid
real-time scheme: non-linear blends (``surfanim.blend.nonlinear``) precomputed per sample at
``hybrid`` evenly spaced weights of every neighbouring pair, linearly interpolated at run time
(in weight and in time), so a pose costs a few vertex lerps.

High-level parameters are measured on the blended motion itself, from its root steps and
centroid heights (both linear in the hybrid samples, so the measurement is exact for what the
controller plays): ``speed`` (m/s over a cycle), ``direction`` (heading change, deg/s), jump
``length`` (m) and ``height`` (m, peak centroid rise). The map u -> p is sampled densely; its
inverse is the piecewise-linear interpolation of the samples (Ahmed et al. 2001), clamped to
the sampled range with a flag saying so.

Annotated parameters. A space may instead give the value of its parameter per source
(``SpaceSpec.values``): any user-named parameter (``"reach_height"``, ``"style"``), mapped
linearly between neighbouring sources, or one of the measured four, which then says what the
character does: an annotated ``speed``, ``direction`` or ``length`` sets each source's root
motion to it (a moving clip's root is scaled to the value; an in-place clip, the usual game
clip, is driven along its ``forward`` axis), and the map is measured on that root as above.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from surfanim.errors import InputError

PARAMETERS = ("speed", "direction", "length", "height")
PARAMETER_UNITS = {"speed": " m/s", "direction": " deg/s", "length": " m", "height": " m"}
#: The largest annotated value taken (``parameters`` in a spaces file), by parameter; None: any
#: other name. Past these a value is a typo or a unit slip (12.4 m/s is the fastest human
#: sprint, 8.95 m the long-jump record): before, speeds up to 1e308 were accepted and the
#: space's range came out as 0-4 m/s.
PLAUSIBLE_VALUE: dict[str | None, float] = {
    "speed": 30.0,
    "direction": 720.0,
    "length": 30.0,
    "height": 10.0,
    None: 1e6,
}


#: Annotated parameters that set the root motion (the others are labels).
ROOT_PARAMETERS = ("speed", "direction", "length")
#: The axis a character faces in its local frame, by name (glTF and most game rigs: +z).
FORWARD = {"+z": (0.0, 1.0), "-z": (0.0, -1.0), "+x": (1.0, 0.0), "-x": (-1.0, 0.0)}


@dataclass
class SpaceSpec:
    """What a space is made of: its motions in parameter order, the parameter, cyclic or not.

    Attributes
    ----------
    name : str
        The space's name (a node of the parametric graph).
    sources : list of str
        Sequence names, in increasing order of the parameter.
    parameter : str or None
        The high-level parameter: one of ``PARAMETERS`` (measured unless ``values`` are
        given) or any name with ``values``; None for a single motion (stand).
    cyclic : bool
        Locomotion (one cycle is sampled) or a clip (a jump: the whole sequence).
    values : list of float or None
        The parameter's value per source, annotated by the user (see the module docstring);
        None: measured.
    forward : {"+z", "-z", "+x", "-x"}
        The axis the character faces in its local frame: where an annotated ``speed`` or
        ``length`` drives an in-place clip.

    Raises
    ------
    InputError
        No sources, a parameter that is neither measured nor annotated, several sources
        without a parameter, values that are not one finite number per source in increasing
        order, or an unknown ``forward``.
    """

    name: str
    sources: list[str]
    parameter: str | None = None  # one of PARAMETERS or annotated; None for a single motion (stand)
    cyclic: bool = True
    values: list[float] | None = None
    forward: str = "+z"
    axes: tuple[str, str] | None = None
    grid: tuple[int, int] | None = None

    def __post_init__(self):
        where = f"space {self.name!r}"
        if not self.sources:
            raise InputError(f"{where}: no source sequences")
        if self.grid is not None or self.axes is not None:
            self._check_grid(where)
            return
        if self.values is not None:
            if self.parameter is None:
                raise InputError(f"{where}: values without a parameter to name them")
            v = np.asarray(self.values, np.float64)
            if v.shape != (len(self.sources),) or not np.isfinite(v).all():
                raise InputError(
                    f"{where}: parameters.{self.parameter} needs one number per source "
                    f"({len(self.sources)}), got {self.values!r}"
                )
            bound = PLAUSIBLE_VALUE.get(self.parameter, PLAUSIBLE_VALUE[None])
            if np.abs(v).max() > bound:
                unit = PARAMETER_UNITS.get(self.parameter, "")
                raise InputError(
                    f"{where}: parameters.{self.parameter} reaches {np.abs(v).max():.6g}{unit}, beyond the "
                    f"{bound:g}{unit} any {'motion' if self.parameter in PARAMETERS else 'parameter'} reaches here; "
                    f"got {self.values!r}"
                )
            if len(v) > 1 and not (np.diff(v) > 0).all():
                raise InputError(
                    f"{where}: parameters.{self.parameter} must increase along the sources (order the sources "
                    f"by it), got {self.values!r}"
                )
            self.values = [float(x) for x in v]
        elif self.parameter is not None and self.parameter not in PARAMETERS:
            raise InputError(
                f"{where}: parameter {self.parameter!r} is not measured (measured: {', '.join(PARAMETERS)}): "
                f'give its value per source, e.g. "parameters": {{"{self.parameter}": [...]}}'
            )
        if len(self.sources) > 1 and self.parameter is None:
            raise InputError(f"{where}: {len(self.sources)} motions need a parameter to order them by")
        if self.forward not in FORWARD:
            raise InputError(f"{where}: forward must be one of {', '.join(FORWARD)}, got {self.forward!r}")

    def _check_grid(self, where: str) -> None:
        if self.grid is None or self.axes is None or len(self.axes) != 2:
            raise InputError(f'{where}: a grid of sources needs two parameters, e.g. ["speed", "direction"]')
        rows, cols = self.grid
        if rows < 2 or cols < 2 or rows * cols != len(self.sources):
            raise InputError(f"{where}: a grid needs at least 2 x 2 sources in equal rows, got {rows} x {cols}")
        unknown = [a for a in self.axes if a not in PARAMETERS]
        if unknown or self.axes[0] == self.axes[1]:
            raise InputError(
                f"{where}: a grid's two parameters are measured ones, distinct ({', '.join(PARAMETERS)}), "
                f"got {list(self.axes)}"
            )
        if self.values is not None or self.parameter is not None:
            raise InputError(f"{where}: a grid takes its two parameters as a list in parameter, not values")

    @property
    def names(self) -> tuple[str, ...]:
        """The space's parameter names: one for a chain, two for a grid, none for one motion."""
        if self.axes is not None:
            return tuple(self.axes)
        return (self.parameter,) if self.parameter else ()

    @property
    def measured(self) -> bool:
        """Whether the parameter map is measured on the blends' root (not a label's lerp)."""
        return self.parameter in PARAMETERS and (self.values is None or self.parameter in ROOT_PARAMETERS)


@dataclass
class ParameterMap:
    """Samples of u -> p and their piecewise-linear inverse.

    Attributes
    ----------
    u : (M,) float
        Weights, increasing over [0, N - 1].
    p : (M,) float
        The parameter measured at each, in its units (m/s, deg/s or m).
    """

    u: np.ndarray
    p: np.ndarray

    @property
    def range(self) -> tuple[float, float]:
        """The smallest and largest sampled parameter value."""
        return float(self.p.min()), float(self.p.max())

    def range_of(self, name: str) -> tuple[float, float]:
        """:attr:`range` (the map has one parameter, whatever ``name``)."""
        return self.range

    def forward(self, u) -> float:
        """The parameter of the blend at weight ``u`` (linear between the samples)."""
        return float(np.interp(float(u), self.u, self.p))

    def inverse(self, value: float, near: float | None = None) -> tuple[float, bool]:
        """The weight whose blend has parameter ``value``.

        Parameters
        ----------
        value : float
            The parameter, in its units (m/s, deg/s or m).
        near : float, optional
            Where several weights give ``value`` (a non-monotone map), the one nearest this
            weight is taken; default the first.

        Returns
        -------
        u : float
            The weight, in [0, N - 1] (0 for a map of one sample: a space of one source).
        clamped : bool
            Whether ``value`` was outside the sampled range (``u`` is then the nearest end's).
        """
        lo, hi = self.range
        clamped = not lo - 1e-9 <= value <= hi + 1e-9
        if len(self.p) == 1:  # one source: its one value (a speed space of one clip walks at its speed)
            return float(self.u[0]), clamped
        value = float(np.clip(value, lo, hi))
        p0, p1 = self.p[:-1], self.p[1:]
        inside = (np.minimum(p0, p1) <= value + 1e-12) & (value - 1e-12 <= np.maximum(p0, p1))
        seg = np.flatnonzero(inside)
        den = np.where(p1[seg] != p0[seg], p1[seg] - p0[seg], 1.0)
        a = np.clip((value - p0[seg]) / den, 0.0, 1.0)
        cand = self.u[seg] + a * (self.u[seg + 1] - self.u[seg])
        if near is None:
            return float(cand[0]), clamped
        return float(cand[np.argmin(np.abs(cand - near))]), clamped


@dataclass
class GridMap:
    """Samples of u -> (p1, p2) over a 2-D weight space and their scattered-data inverse.

    The forward map is sampled on a regular lattice of weights (bilinear between samples).
    The inverse is a triangulation of the *measured* parameter points (Delaunay, each
    parameter scaled by its range): a target falls in one triangle, and its weights are the
    barycentric blend of that triangle's three sampled weights. A triangulation rather than
    radial basis functions because it is exact at every sample, never overshoots (the weights
    stay inside the sampled ones), needs no shape parameter, and its piecewise-linear inverse
    is the 1-D map's in two dimensions. A target outside the sampled region is moved to the
    nearest point of its boundary (and flagged clamped).

    Attributes
    ----------
    u1, u2 : (A,), (B,) float
        The lattice of weights along each axis, increasing over [0, N1 - 1] and [0, N2 - 1].
    p : (A, B, 2) float
        The two parameters measured at each lattice point, in their units.
    names : (str, str)
        The parameters.
    """

    u1: np.ndarray
    u2: np.ndarray
    p: np.ndarray
    names: tuple[str, str]

    @property
    def range(self) -> tuple[float, float]:
        """The first parameter's sampled range."""
        return self.range_of(self.names[0])

    def range_of(self, name: str) -> tuple[float, float]:
        """The smallest and largest sampled value of parameter ``name``.

        Parameters
        ----------
        name : str
            One of :attr:`names`.

        Returns
        -------
        (float, float)
        """
        q = self.p[..., self.names.index(name)]
        return float(q.min()), float(q.max())

    def forward(self, u) -> np.ndarray:
        """The two parameters of the blend at weights ``u`` (bilinear on the lattice).

        Parameters
        ----------
        u : (2,) float
            Weights, clipped to the lattice.

        Returns
        -------
        (2,) float
        """
        u = np.asarray(u, np.float64)
        out = np.empty(2)
        i = int(np.clip(np.searchsorted(self.u1, u[0]) - 1, 0, len(self.u1) - 2))
        j = int(np.clip(np.searchsorted(self.u2, u[1]) - 1, 0, len(self.u2) - 2))
        a = float(np.clip((u[0] - self.u1[i]) / (self.u1[i + 1] - self.u1[i]), 0, 1))
        b = float(np.clip((u[1] - self.u2[j]) / (self.u2[j + 1] - self.u2[j]), 0, 1))
        q = self.p
        out[:] = (1 - a) * ((1 - b) * q[i, j] + b * q[i, j + 1]) + a * ((1 - b) * q[i + 1, j] + b * q[i + 1, j + 1])
        return out

    @cached_property
    def _triangulation(self):
        from scipy.spatial import Delaunay

        pts = self.p.reshape(-1, 2)
        scale = np.maximum(np.ptp(pts, axis=0), 1e-12)
        uu = np.stack(np.meshgrid(self.u1, self.u2, indexing="ij"), -1).reshape(-1, 2)
        return Delaunay(pts / scale), scale, uu

    def inverse(self, value, near=None) -> tuple[np.ndarray, bool]:
        """The weights whose blend has parameters ``value``.

        Parameters
        ----------
        value : (2,) float
            The two parameters, in :attr:`names` order and their units.
        near : ignored
            For the 1-D map's signature (a triangulation has one answer).

        Returns
        -------
        u : (2,) float
            The weights.
        clamped : bool
            Whether ``value`` lay outside the sampled region (moved to its boundary).
        """
        tri, scale, uu = self._triangulation
        q = np.asarray(value, np.float64) / scale
        s = int(tri.find_simplex(q))
        clamped = s < 0
        if clamped:
            q = _nearest_on_hull(tri, q)
            s = int(tri.find_simplex(q))
            if s < 0:  # on the boundary to rounding: the nearest sample
                k = int(np.argmin(((tri.points - q) ** 2).sum(1)))
                return uu[k].copy(), True
        T = tri.transform[s]
        b = T[:2] @ (q - T[2])
        bary = np.append(b, 1 - b.sum())
        return bary @ uu[tri.simplices[s]], clamped


def _nearest_on_hull(tri, q: np.ndarray) -> np.ndarray:
    """The point of the triangulation's convex hull nearest ``q``, nudged inside it."""
    edges = tri.convex_hull  # (E, 2) point indices of the hull's segments
    a, b = tri.points[edges[:, 0]], tri.points[edges[:, 1]]
    d = b - a
    t = np.clip(((q - a) * d).sum(1) / np.maximum((d * d).sum(1), 1e-300), 0, 1)
    near = a + t[:, None] * d
    best = near[int(np.argmin(((near - q) ** 2).sum(1)))]
    centre = tri.points.mean(0)
    return best + 1e-9 * (centre - best)


@dataclass
class Space:
    """A parametric motion space: N time-warped motions and their hybrid blends.

    Attributes
    ----------
    spec : SpaceSpec
        Its name, sources, parameter and whether it is cyclic.
    fps : float
        Frame rate of the sources, frames per second.
    poses : (N, K, V, 3) float32
        Local poses (root removed) at K samples, time-warped onto the first motion.
    steps : (N, K, 3) float
        Root step from sample k to k + 1: dx, dz (metres, in sample k's local frame) and
        dheading (radians).
    heights : (N, K) float
        Centroid height of each local pose, metres.
    frames : (N,) float
        Frames of one cycle (or of the clip) in each source.
    mids : (N - 1, S - 2, K, V, 3) float32, or (C, S, S, K, V, 3) for a grid
        Non-linear blends of each neighbouring pair at the S - 2 interior weights
        a = j / (S - 1) (S = ``hybrid`` of :func:`build_space`); for a grid of sources, of
        each of its C cells on the S x S lattice of bilinear weights (corners included: the
        sources themselves).
    map : ParameterMap, GridMap or None
        u -> parameter(s); None without a parameter.
    velocities : (N, K, V, 3) float32 or None
        Per-frame local vertex velocity, metres per frame (:func:`local_velocities`).
    source_frames : (N, K) float or None
        The fractional source frame each sample shows.
    """

    spec: SpaceSpec
    fps: float
    poses: np.ndarray  # (N, K, V, 3) float32 local poses, time-warped onto the first motion
    steps: np.ndarray  # (N, K, 3) root steps (dx, dz local; dheading) from sample k to k + 1
    heights: np.ndarray  # (N, K) centroid height
    frames: np.ndarray  # (N,) frames of one cycle / of the clip in each source
    mids: np.ndarray  # (N - 1, S - 2, K, V, 3) float32 non-linear blends at interior weights (grid: lattices)
    map: ParameterMap | GridMap | None = None
    velocities: np.ndarray | None = field(default=None, repr=False)  # (N, K, V, 3) per-frame local vertex velocity
    source_frames: np.ndarray | None = None  # (N, K) the (fractional) source frame each sample shows

    @property
    def name(self) -> str:
        """The space's name (``spec.name``)."""
        return self.spec.name

    @property
    def n(self) -> int:
        """N, the number of motions."""
        return len(self.poses)

    @property
    def samples(self) -> int:
        """K, the samples per motion."""
        return self.poses.shape[1]

    @property
    def cyclic(self) -> bool:
        """Whether the motions are cycles (``spec.cyclic``)."""
        return self.spec.cyclic

    @property
    def u_max(self):
        """The largest weight: N - 1, or per axis ``(N1 - 1, N2 - 1)`` for a grid."""
        if self.spec.grid is not None:
            return np.array(self.spec.grid, np.float64) - 1
        return float(self.n - 1)

    @property
    def origin(self):
        """The weight of the first source: 0.0, or ``(0, 0)`` for a grid."""
        return np.zeros(2) if self.spec.grid is not None else 0.0

    def corners(self, u) -> tuple[np.ndarray, np.ndarray]:
        """The sources weights ``u`` blend and their weights, for many weights at once.

        Parameters
        ----------
        u : (M,) float, or (M, 2) for a grid
            Weights (clipped to the space).

        Returns
        -------
        weights, index : (M, C) float, (M, C) int
            C = 2 for a chain (one motion: the second weight is 0), 4 for a grid's cell.
        """
        if self.spec.grid is None:
            u = np.asarray(u, np.float64).reshape(-1)
            if self.n == 1:
                return np.stack([np.ones(len(u)), np.zeros(len(u))], 1), np.zeros((len(u), 2), int)
            u = np.clip(u, 0.0, self.u_max)
            i = np.minimum(np.floor(u).astype(int), self.n - 2)
            a = u - i
            return np.stack([1 - a, a], 1), np.stack([i, i + 1], 1)
        rows, cols = self.spec.grid
        u = np.clip(np.asarray(u, np.float64).reshape(-1, 2), 0.0, self.u_max)
        r = np.minimum(np.floor(u[:, 0]).astype(int), rows - 2)
        c = np.minimum(np.floor(u[:, 1]).astype(int), cols - 2)
        a, b = u[:, 0] - r, u[:, 1] - c
        w = np.stack([(1 - a) * (1 - b), (1 - a) * b, a * (1 - b), a * b], 1)
        idx = np.stack([r * cols + c, r * cols + c + 1, (r + 1) * cols + c, (r + 1) * cols + c + 1], 1)
        return w, idx

    def _cell(self, u) -> tuple[int, float, float]:
        """A grid's cell of ``u`` (row-major index) and the fractions within it."""
        assert self.spec.grid is not None  # only grids have cells
        rows, cols = self.spec.grid
        u = np.clip(np.asarray(u, np.float64), 0.0, self.u_max)
        r, c = min(int(u[0]), rows - 2), min(int(u[1]), cols - 2)
        return r * (cols - 1) + c, float(u[0] - r), float(u[1] - c)

    def pair(self, u: float) -> tuple[int, float]:
        """The two motions weight ``u`` blends.

        Parameters
        ----------
        u : float
            Weight, clipped to [0, N - 1].

        Returns
        -------
        i : int
            The first of the two motions, i and i + 1 (0 for a single motion).
        a : float
            The weight of motion i + 1, in [0, 1]; motion i has 1 - a.
        """
        if self.n == 1:
            return 0, 0.0
        u = float(np.clip(u, 0.0, self.u_max))
        i = min(int(u), self.n - 2)
        return i, u - i

    def weights(self, u: float) -> np.ndarray:
        """The weight of each motion at ``u``.

        Parameters
        ----------
        u : float
            Weight in [0, N - 1] (clipped).

        Returns
        -------
        (N,) float64
            At most two non-zero, summing to 1.
        """
        w = np.zeros(self.n)
        if self.spec.grid is not None:
            cw, ci = self.corners(u)
            np.add.at(w, ci[0], cw[0])
            return w
        i, a = self.pair(u)
        w[i] += 1 - a
        if self.n > 1:
            w[i + 1] += a
        return w

    def duration(self, u: float) -> float:
        """Frames of one cycle (or of the clip) of the blend at weight ``u`` (as :meth:`weights`): the
        weighted mean of the motions' ``frames``, so timing follows the weights."""
        return float(self.weights(u) @ self.frames)

    def _hybrid(self, ends: np.ndarray, mids: np.ndarray, i: int, a: float) -> np.ndarray:
        """The hybrid blend of motions i, i + 1 at weight a of any per-sample quantity:
        ``ends (N, ...)`` the motions' own values, ``mids (N - 1, S - 2, ...)`` the non-linear
        blends' at the S - 2 interior weights (evenly spaced: sample j is a = j / (S - 1));
        a lerp of the two samples around a."""
        if self.n == 1:
            return ends[0]
        S = mids.shape[1] + 2
        j = min(int(a * (S - 1)), S - 2)
        t = a * (S - 1) - j
        lo = ends[i] if j == 0 else mids[i, j - 1]
        hi = ends[i + 1] if j == S - 2 else mids[i, j]
        return (1 - t) * lo + t * hi

    def _sample(self, k: int, i: int, a: float) -> np.ndarray:
        """Hybrid blend of motions i, i + 1 at sample k (integer)."""
        return self._hybrid(self.poses[:, k], self.mids[:, :, k], i, a)

    def _lattice(self, values: np.ndarray, cell: int, a: float, b: float) -> np.ndarray:
        """The bilinear lerp of a grid cell's S x S lattice ``values (C, S, S, ...)`` at (a, b)."""
        S = values.shape[1]
        ja, jb = min(int(a * (S - 1)), S - 2), min(int(b * (S - 1)), S - 2)
        ta, tb = a * (S - 1) - ja, b * (S - 1) - jb
        v = values[cell]
        return (1 - ta) * ((1 - tb) * v[ja, jb] + tb * v[ja, jb + 1]) + ta * (
            (1 - tb) * v[ja + 1, jb] + tb * v[ja + 1, jb + 1]
        )

    def _time(self, k: float) -> tuple[int, int, float]:
        K = self.samples
        if self.cyclic:
            k = k % K
            k0 = int(k)
            return k0, (k0 + 1) % K, k - k0
        k = float(np.clip(k, 0.0, K - 1))
        k0 = min(int(k), K - 2) if K > 1 else 0
        return k0, min(k0 + 1, K - 1), k - k0

    def advance(self, k: float, dk: float) -> float:
        """Sample ``k`` moved on by ``dk``: around the cycle, or along the clip up to its end.

        Parameters
        ----------
        k, dk : float
            Fractional sample and samples to advance.

        Returns
        -------
        float
            The new sample, in [0, K) for a cycle, at most K - 1 for a clip.
        """
        return (k + dk) % self.samples if self.cyclic else min(k + dk, self.samples - 1)

    def pose(self, k: float, u: float) -> np.ndarray:
        """The hybrid blend's local pose at fractional sample ``k`` and weight ``u``.

        Parameters
        ----------
        k : float
            Fractional sample (wrapped for a cycle, clipped to [0, K - 1] for a clip).
        u : float
            Weight in [0, N - 1].

        Returns
        -------
        (V, 3) float32
            Metres, root removed (:func:`surfanim.parametric.motion.place` puts it on a root).
        """
        k0, k1, b = self._time(k)
        if self.spec.grid is not None:
            cell, ga, gb = self._cell(u)
            p = self._lattice(self.mids[:, :, :, k0], cell, ga, gb)
            if b > 1e-6:
                p = (1 - b) * p + b * self._lattice(self.mids[:, :, :, k1], cell, ga, gb)
            return p.astype(np.float32, copy=False)
        i, a = self.pair(u)
        p = self._sample(k0, i, a)
        if b > 1e-6:
            p = (1 - b) * p + b * self._sample(k1, i, a)
        return p.astype(np.float32, copy=False)

    def frames_at(self, k: float) -> np.ndarray:
        """The fractional source frame each motion shows at sample ``k``.

        Parameters
        ----------
        k : float
            Fractional sample.

        Returns
        -------
        (N,) float
            Frames of ``spec.sources``, in order.
        """
        k0, k1, b = self._time(k)
        assert self.source_frames is not None
        return (1 - b) * self.source_frames[:, k0] + b * self.source_frames[:, k1]

    def step(self, k: float, u: float) -> np.ndarray:
        """The blend's root step per sample at fractional sample ``k`` and weight ``u``.

        Parameters
        ----------
        k : float
            Fractional sample.
        u : float
            As :meth:`weights`.

        Returns
        -------
        (3,) float
            dx, dz (metres, in the sample's local frame) and dheading (radians).
        """
        w = self.weights(u)
        k0, k1, b = self._time(k)
        return w @ ((1 - b) * self.steps[:, k0] + b * self.steps[:, k1])

    # -- parameters -------------------------------------------------------------------------

    def measure(self, u) -> dict:
        """High-level parameters of the blend at ``u``, measured on its root and centroid.

        Parameters
        ----------
        u : float
            As :meth:`weights`.

        Returns
        -------
        dict
            ``speed`` (m/s over a cycle), ``direction`` (heading change, deg/s), ``length``
            (net ground displacement over a cycle or the clip, m) and ``height`` (peak centroid rise
            above the first sample, m); speed and direction are NaN for a clip.
        """
        w = self.weights(u)
        steps = w @ self.steps.transpose(1, 0, 2)  # (K, 3)
        metres, turned = root_travel(steps)
        seconds = self.duration(u) / self.fps
        heights = self._heights(u)
        return {
            "speed": metres / seconds if self.cyclic else float("nan"),
            "direction": float(np.degrees(turned) / seconds) if self.cyclic else float("nan"),
            "length": metres,
            "height": float(heights.max() - heights[0]),
        }

    @cached_property
    def _mid_heights(self) -> np.ndarray:
        """``(N - 1, S - 2, K)`` (grid: ``(C, S, S, K)``) centroid heights of the non-linear
        hybrid samples."""
        return self.mids[..., 1].mean(-1)

    def _heights(self, u) -> np.ndarray:
        """Centroid height per sample of the hybrid blend (the lerp of its samples' heights)."""
        if self.spec.grid is not None:
            return self._lattice(self._mid_heights, *self._cell(u))
        i, a = self.pair(u)
        return self._hybrid(self.heights, self._mid_heights, i, a)

    def parameter_map(self, per_pair: int = 16) -> ParameterMap | GridMap | None:
        """The map u -> parameter, sampled densely.

        Parameters
        ----------
        per_pair : int
            Samples per neighbouring pair of motions (``per_pair (N - 1) + 1`` in all).

        Returns
        -------
        ParameterMap or None
            None when the space has no parameter.
        """
        if self.spec.grid is not None:
            assert self.spec.axes is not None  # checked with the grid
            rows, cols = self.spec.grid
            u1 = np.linspace(0.0, rows - 1, per_pair // 2 * (rows - 1) + 1)
            u2 = np.linspace(0.0, cols - 1, per_pair // 2 * (cols - 1) + 1)
            p = np.array([[[self.measure(np.array([x, y]))[a] for a in self.spec.axes] for y in u2] for x in u1])
            _check_spans_area(p.reshape(-1, 2), self.spec)
            return GridMap(u1, u2, p, (self.spec.axes[0], self.spec.axes[1]))
        if self.spec.parameter is None:
            return None
        if not self.spec.measured:  # a label: linear between the sources' values
            assert self.spec.values is not None
            return ParameterMap(np.arange(self.n, dtype=np.float64), np.asarray(self.spec.values, np.float64))
        u = np.linspace(0.0, self.u_max, per_pair * (self.n - 1) + 1)
        p = np.array([self.measure(x)[self.spec.parameter] for x in u])
        return ParameterMap(u, p)


def _check_space_memory(spec: SpaceSpec, n: int, samples: int, vertices: int, hybrid: int) -> None:
    """Refuse a space whose arrays will not fit, before they are made (each space of a spaces
    file is checked in turn, against what the ones built before it left free)."""
    from surfanim.memory import check_memory

    if spec.grid is not None:
        blends = (spec.grid[0] - 1) * (spec.grid[1] - 1) * hybrid * hybrid
    else:
        blends = max(n - 1, 0) * max(hybrid - 2, 0)
    # float32 poses and velocities, the blends, and the float64 resampled poses and their warp.
    need = 12.0 * vertices * samples * (2 * n + blends) + 2 * 24.0 * vertices * samples * n
    check_memory(
        need,
        f"space {spec.name!r} ({n} motions x {samples} samples of {vertices} vertices, {blends} blends per sample)",
        "give the space fewer sources, or the character fewer vertices",
    )


def _check_spans_area(points: np.ndarray, spec: SpaceSpec) -> None:
    """Refuse a grid whose sources measure two parameters that do not vary independently
    (one motion four times, or sources lined up): no triangulation inverts it."""
    span = np.ptp(points, axis=0)
    scaled = (points - points.mean(axis=0)) / np.maximum(span, 1e-12)
    sv = np.linalg.svd(scaled, compute_uv=False) if len(points) >= 2 else np.zeros(2)
    if not (span > 1e-9).all() or sv[-1] < 1e-3 * max(sv[0], 1e-12):
        assert spec.axes is not None  # a grid's two parameters
        ranges = ", ".join(f"{a} {points[:, i].min():.3g}-{points[:, i].max():.3g}" for i, a in enumerate(spec.axes))
        raise InputError(
            f"space {spec.name!r}: its grid of sources measures {ranges}, which do not span an area: a grid needs "
            f"motions that differ in both {spec.axes[0]} and {spec.axes[1]} (sources {', '.join(dict.fromkeys(spec.sources))})"
        )


def build_space(
    spec: SpaceSpec,
    sequences: dict,
    canonical: np.ndarray,
    faces: np.ndarray,
    *,
    samples: int | None = None,
    hybrid: int = 3,
    progress=None,
) -> Space:
    """Build a space from its source sequences: root removed, resampled, time-warped, blended.

    Parameters
    ----------
    spec : SpaceSpec
        The space's sources, in parameter order.
    sequences : dict of str to MeshSequence
        Holds every source (4D video, one connectivity, V vertices).
    canonical : (V, 3) float
        The reference pose headings are measured against (metres).
    faces : (T, 3) int
        The shared connectivity (for the non-linear blender).
    samples : int, optional
        K, samples per motion (default: the first motion's frames per cycle, or its clip's
        frames; at least 8).
    hybrid : int
        S, weights sampled per neighbouring pair, ends included (>= 2; 2 is a linear blend).
    progress : callable, optional
        ``progress(done, total)`` per sample of the non-linear blends.

    Returns
    -------
    Space
        With its ``velocities`` and parameter ``map``.

    Raises
    ------
    InputError
        ``hybrid`` is below 2, a source is missing, has one frame, has no vertex correspondence
        (3D video) or another vertex count than ``canonical``, or a cyclic source is too short to hold
        two cycles.
    """
    if hybrid < 2:
        raise InputError("hybrid must be at least 2 weights per pair (the two motions themselves)")
    seqs = _space_sources(spec, sequences, canonical)
    fps = float(seqs[0].fps)
    cycles = _source_cycles(spec, seqs, canonical, fps)
    if samples is None:
        samples = max(8, int(round(cycles.periods[0])))
    _check_space_memory(spec, len(seqs), samples, len(canonical), hybrid)
    cycles.starts = _cycle_starts(spec, cycles)
    raw = _resampled(spec, cycles, canonical, samples, fps)
    poses, steps, heights, source_frames = _warped(spec, seqs, cycles, raw, samples, fps)
    if spec.grid is not None:
        mids = _grid_lattices(spec.grid, poses, canonical, faces, hybrid, progress)
    else:
        mids = _pair_lattices(poses, canonical, faces, hybrid, progress)
    space = Space(spec, fps, poses, steps, heights, np.asarray(cycles.periods), mids, source_frames=source_frames)
    space.velocities = local_velocities(space)
    space.map = space.parameter_map()
    return space


def _space_sources(spec: SpaceSpec, sequences: dict, canonical: np.ndarray) -> list:
    """The space's source sequences, in parameter order, each checked to be blendable."""
    seqs = []
    for name in spec.sources:
        if name not in sequences:
            raise InputError(f"space {spec.name!r}: no sequence {name!r} in the database")
        seq = sequences[name]
        if not seq.consistent_topology:
            raise InputError(
                f"space {spec.name!r}: {name!r} has no vertex correspondence (3D video); parametric "
                "blending needs 4D video"
            )
        if seq.n_frames < 2:
            raise InputError(
                f"space {spec.name!r}: {name!r} is one frame (a pose, no motion); a space's motions need two "
                "frames or more"
            )
        if seq.n_vertices != len(canonical):
            raise InputError(
                f"space {spec.name!r}: {name!r} has {seq.n_vertices} vertices, the others {len(canonical)}: "
                "motions without correspondence cannot be blended"
            )
        seqs.append(seq)
    return seqs


@dataclass
class _Cycles:
    """Per source: its period in frames (a clip: its length), root-free poses (F, V, 3), the
    frames they came from (a single loop played twice) and where its cycle starts."""

    periods: list[float]
    locals_: list[np.ndarray]
    frames_of: list[np.ndarray]
    starts: list[float] = field(default_factory=list)


def _source_cycles(spec: SpaceSpec, seqs: list, canonical: np.ndarray, fps: float) -> _Cycles:
    """Each source's root removed and, for a cyclic space, its cycle found."""
    from surfanim.parametric.motion import find_cycle, local_poses, root_motion, unroll_cycle

    periods, locals_, frames_of = [], [], []
    for seq in seqs:
        verts = seq.vertices
        ground, heading = root_motion(verts, canonical)
        local = local_poses(verts, ground, heading)
        if spec.cyclic:
            try:
                period = find_cycle(local, fps)
            except ValueError as exc:
                raise InputError(f"space {spec.name!r}: {seq.name}: {exc}") from None
            if period >= seq.n_frames - 1 - 1e-9:  # one cycle (a game or mocap loop): play it twice
                verts = unroll_cycle(verts, period)
                ground, heading = root_motion(verts, canonical)
                local = local_poses(verts, ground, heading)
            periods.append(period)
        else:
            periods.append(float(seq.n_frames - 1))
        locals_.append(local)
        frames_of.append(verts)
    return _Cycles(periods, locals_, frames_of)


def _cycle_starts(spec: SpaceSpec, cycles: _Cycles) -> list[float]:
    """Where each source's cycle starts (frames; 0 for a clip)."""
    # Cycles start at the pose that best matches the first motion's first frame, so that
    # phases agree before the warp refines them.
    starts = []
    periods, locals_ = cycles.periods, cycles.locals_
    for i, local in enumerate(locals_):
        if not spec.cyclic or i == 0:
            starts.append(0.0)
            continue
        span = min(int(np.ceil(periods[i])), len(local) - int(np.ceil(periods[i])) - 1)
        d = pose_rms(locals_[0][0], local[: max(span, 1)])
        starts.append(float(np.argmin(d)))
    return starts


def _resampled(spec: SpaceSpec, cycles: _Cycles, canonical: np.ndarray, samples: int, fps: float) -> list[tuple]:
    """Each source resampled at K samples over its cycle (or clip): local poses, root steps
    and heights (an annotated root parameter matched)."""
    from surfanim.parametric.motion import resample

    raw = []
    periods, starts = cycles.periods, cycles.starts
    for i, verts in enumerate(cycles.frames_of):
        local, st, h = resample(verts, canonical, samples, start=starts[i], period=periods[i] if spec.cyclic else None)
        if spec.values is not None and spec.parameter in ROOT_PARAMETERS:
            st = annotated_root(st, spec, spec.values[i], periods[i] / samples / fps)
        raw.append((local, st, h))
    return raw


def _warped(spec: SpaceSpec, seqs: list, cycles: _Cycles, raw: list[tuple], samples: int, fps: float):
    """Poses (M, K, V, 3) float32, root steps (M, K, 3), heights (M, K) and source frames
    (M, K) of the sources time-warped onto the first."""
    from surfanim.blend.timewarp import time_warp
    from surfanim.parametric.motion import interp_frames

    periods, starts = cycles.periods, cycles.starts
    # Time-warp every motion onto the first (over the K samples), then re-sample at the warp.
    warps = (
        time_warp([r[0] for r in raw], reference=0, samples=samples)
        if len(raw) > 1
        else np.arange(samples)[None].astype(float)
    )
    poses = np.empty((len(raw), samples) + raw[0][0].shape[1:], np.float32)
    steps = np.empty((len(raw), samples, 3))
    heights = np.empty((len(raw), samples))
    source_frames = np.empty((len(raw), samples))
    for i, (local, st, h) in enumerate(raw):
        t = warps[i]
        poses[i] = interp_frames(local, t)
        # Sample k of the raw resampling shows frame start + period k / K (a clip: evenly spread).
        frame_of_raw = (
            starts[i] + periods[i] * np.arange(samples) / samples
            if spec.cyclic
            else np.linspace(0.0, seqs[i].n_frames - 1, samples)
        )
        source_frames[i] = np.interp(t, np.arange(samples), frame_of_raw)
        # Steps per warped sample: the root's motion between warped samples (a cycle's steps sum to the same total).
        cum = np.concatenate([np.zeros((1, 3)), np.cumsum(st, 0)])
        t_next = np.append(t[1:], samples if spec.cyclic else t[-1])
        steps[i] = interp_frames(cum, t_next) - interp_frames(cum, t)
        if spec.values is not None and spec.parameter in ROOT_PARAMETERS:  # the warp moved steps: re-match
            steps[i] = match_annotation(steps[i], spec, spec.values[i], periods[i] / samples / fps)
        heights[i] = interp_frames(h, t)
    return poses, steps, heights, source_frames


def _pair_lattices(poses: np.ndarray, canonical, faces, hybrid: int, progress=None) -> np.ndarray:
    """Non-linear blends between neighbouring sources at the S - 2 inner weights of each pair:
    ``(M - 1, S - 2, K, V, 3) float32`` (zeros where S is 2: a linear blend)."""
    from surfanim.blend.nonlinear import NonlinearBlender

    n_pairs = len(poses) - 1
    samples = poses.shape[1]
    mids = np.zeros((max(n_pairs, 0), hybrid - 2, samples) + poses.shape[2:], np.float32)
    if n_pairs and hybrid > 2:
        blender = NonlinearBlender(canonical_local(canonical), faces)
        alphas = np.linspace(0.0, 1.0, hybrid)[1:-1]
        total, done = n_pairs * samples, 0
        for k in range(samples):
            q, s = blender.decompose(poses[:, k])
            vol = blender.volumes(poses[:, k])
            for i in range(n_pairs):
                for j, a in enumerate(alphas):
                    w = np.zeros(len(poses))
                    w[i], w[i + 1] = 1 - a, a
                    mids[i, j, k] = blender.blend_decomposed(
                        q, s, w, (w[:, None, None] * poses[:, k]).sum(0), volumes=vol
                    )
                done += 1
                if progress is not None:
                    progress(done, total)
    return mids


def _grid_lattices(grid, poses: np.ndarray, canonical, faces, hybrid: int, progress=None) -> np.ndarray:
    """Non-linear blends on each cell's S x S lattice of bilinear weights (the hybrid scheme of
    a grid of sources): ``(C, S, S, K, V, 3) float32``, corners the sources' own poses."""
    from surfanim.blend.nonlinear import NonlinearBlender

    rows, cols = grid
    n, samples = poses.shape[:2]
    S = hybrid
    cells = [(r, c) for r in range(rows - 1) for c in range(cols - 1)]
    out = np.empty((len(cells), S, S) + poses.shape[1:], np.float32)
    blender = NonlinearBlender(canonical_local(canonical), faces)
    t = np.linspace(0.0, 1.0, S)
    for k in range(samples):
        q, st = blender.decompose(poses[:, k])
        vol = blender.volumes(poses[:, k])
        for ci, (r, c) in enumerate(cells):
            corner = [r * cols + c, r * cols + c + 1, (r + 1) * cols + c, (r + 1) * cols + c + 1]
            for ja, a in enumerate(t):
                for jb, b in enumerate(t):
                    w = np.zeros(n)
                    w[corner] = [(1 - a) * (1 - b), (1 - a) * b, a * (1 - b), a * b]
                    if np.isclose(w.max(), 1.0):  # a corner: the source itself
                        out[ci, ja, jb, k] = poses[int(np.argmax(w)), k]
                    else:
                        out[ci, ja, jb, k] = blender.blend_decomposed(
                            q, st, w, (w[:, None, None] * poses[:, k]).sum(0), volumes=vol
                        )
        if progress is not None:
            progress(k + 1, samples)
    return out


def annotated_root(steps: np.ndarray, spec: SpaceSpec, value: float, sample_s: float) -> np.ndarray:
    """A source's root steps made to do what its annotated parameter says.

    ``speed`` (m/s) and ``length`` (m, over the clip) scale the ground steps of a moving source
    to the value, and drive an in-place one (slower than ``IN_PLACE_SPEED``) along its
    ``forward`` axis; ``direction`` (deg/s) scales the heading steps of a turning source (over
    1 deg/s) and sets a steady turn otherwise.

    Parameters
    ----------
    steps : (K, 3) float
        dx, dz (metres, local) and dheading (radians) per sample, as :func:`resample` gives.
    spec : SpaceSpec
        Its ``parameter`` (one of ``ROOT_PARAMETERS``), ``cyclic`` and ``forward``.
    value : float
        The annotated value of this source.
    sample_s : float
        Seconds per sample.

    Returns
    -------
    (K, 3) float64
        New steps (a clip's last step stays zero).
    """
    from surfanim.tolerances import IN_PLACE_SPEED

    out = np.array(steps, np.float64)
    K = len(out)
    moving = slice(None) if spec.cyclic else slice(0, K - 1)  # a clip's last sample has no step
    n_steps = K if spec.cyclic else K - 1
    seconds = n_steps * sample_s
    if spec.parameter == "direction":
        turned = float(np.degrees(out[moving, 2].sum())) / seconds
        if abs(turned) > 1.0:
            out[moving, 2] *= value / turned
        else:
            out[moving, 2] = np.radians(value) * sample_s
        return out
    # speed or length: metres over the cycle or the clip (the ground steps summed in the world)
    metres = root_travel(out[moving])[0]
    want = value * seconds if spec.parameter == "speed" else value
    if metres / seconds < IN_PLACE_SPEED:
        out[moving, :2] = np.asarray(FORWARD[spec.forward]) * (want / n_steps)
    return match_annotation(out, spec, value, sample_s)


def match_annotation(steps: np.ndarray, spec: SpaceSpec, value: float, sample_s: float) -> np.ndarray:
    """Root steps scaled so that what :meth:`Space.measure` reads on them is ``value`` exactly.

    The net displacement of a path whose heading sways (an in-place clip driven forward keeps
    its torso's sway) is shorter than its steps' lengths; the time warp redistributes steps.
    One scale of the ground steps (``speed``, ``length``) or of the heading steps
    (``direction``) puts the measurement on the annotation, so the playable range is the
    annotated one.

    Parameters
    ----------
    steps : (K, 3) float
        dx, dz (metres, local) and dheading (radians) per sample.
    spec : SpaceSpec
        Its ``parameter`` (one of ``ROOT_PARAMETERS``) and ``cyclic``.
    value : float
        The annotated value.
    sample_s : float
        Seconds per sample.

    Returns
    -------
    (K, 3) float64
        Scaled steps (unchanged where they do not move, or do not turn, at all).
    """
    out = np.array(steps, np.float64)
    K = len(out)
    moving = slice(None) if spec.cyclic else slice(0, K - 1)
    seconds = (K if spec.cyclic else K - 1) * sample_s
    metres, turned = root_travel(out[moving])
    if spec.parameter == "direction":
        have = float(np.degrees(turned)) / seconds
        if abs(have) > 1e-9:
            out[moving, 2] *= value / have
        return out
    want = value * seconds if spec.parameter == "speed" else value
    if metres > 1e-12:
        out[moving, :2] *= want / metres
    return out


def root_travel(steps: np.ndarray) -> tuple[float, float]:
    """Net ground displacement and heading change of a root path.

    Parameters
    ----------
    steps : (K, 3) float
        dx, dz (metres, in each step's local frame) and dheading (radians) per step; step k is
        taken at the heading the steps before it reached.

    Returns
    -------
    metres : float
        Length of the net displacement, metres.
    turned : float
        Total heading change, radians.
    """
    heading = np.concatenate([[0.0], np.cumsum(steps[:, 2])])
    c, s = np.cos(heading[:-1]), np.sin(heading[:-1])
    world = np.stack([c * steps[:, 0] + s * steps[:, 1], -s * steps[:, 0] + c * steps[:, 1]], 1)
    return float(np.linalg.norm(world.sum(0))), float(heading[-1])


def canonical_local(canonical: np.ndarray) -> np.ndarray:
    """The canonical pose with its root removed (the blender's reference).

    Parameters
    ----------
    canonical : (V, 3) float
        Metres.

    Returns
    -------
    (V, 3) float32
    """
    from surfanim.parametric.motion import local_poses, root_motion

    g, h = root_motion(canonical[None], canonical)
    return local_poses(canonical[None], g, h)[0]


def pose_rms(a: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """RMS vertex distance of one pose to each of several.

    Parameters
    ----------
    a : (V, 3) float
        The pose, metres.
    frames : (F, V, 3) float
        The poses compared with it.

    Returns
    -------
    (F,) float
        Metres.
    """
    return np.sqrt(((frames - a[None]) ** 2).sum(-1).mean(-1))


def local_velocities(space: Space) -> np.ndarray:
    """Per-frame vertex velocity of each motion's samples, in the local frame.

    Parameters
    ----------
    space : Space
        Its ``poses``, ``frames`` and ``cyclic`` are read (a clip's last sample is at rest).

    Returns
    -------
    (N, K, V, 3) float32
        Metres per frame.
    """
    p = space.poses
    if space.cyclic:
        nxt = np.roll(p, -1, axis=1)
    else:
        nxt = np.concatenate([p[:, 1:], p[:, -1:]], axis=1)
    per_sample = space.frames[:, None, None, None] / space.samples  # frames per sample
    return ((nxt - p) / per_sample).astype(np.float32)
