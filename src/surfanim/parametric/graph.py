"""4D Parametric Motion Graphs (chapter Eq. 16.15, Casas et al. 2013).

Nodes are parametric spaces, edges the links a user allows. For every link the shape and motion
dissimilarity of every pair of source samples is precomputed (one matrix product per pair of
motions): D[i, j, k, k'] = RMS distance of the local poses + ``motion_weight`` x RMS distance of
their vertex velocities (metres per frame). At run time the dissimilarity of two parametric
poses (k, u) and (k', u') is interpolated from these by the weights, bilinearly:
E_S = sum_ij w_i(u) w_j(u') D[i, j, k, k'] (nearest samples in time) - no mesh is compared online.

A transition from the current pose (k_s, u_s) towards the target (k_d, u_d) is found on two
trellises: forward in the source, depth a = 0..l_max frames, the weight moving by up to
``du`` per frame; backward from the target in the destination, depth b = 0..l_max, likewise.
Every (forward node, backward node) pair is a candidate switch; the chosen one minimises
E_S + lam * E_L, E_L = a + b frames of latency. For a cyclic destination every phase k_d is a
target (the one with the least cost is taken); for a clip (a jump) the target is its sample
``entry`` and the backward trellis reaches back towards its start. (With a free phase the
backward nodes deeper than their weight offset land on the same poses later, so only depth |j|
is kept: the same optimum from far fewer candidates.)
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from surfanim.errors import InputError
from surfanim.parametric.space import Space

#: Defaults of the transition search (documented in docs/parametric.md).
L_MAX, DU_PER_FRAME, LATENCY_WEIGHT, MOTION_WEIGHT = 10, 0.1, 0.002, 5.0


def pair_dissimilarity(a: Space, b: Space, motion_weight: float = MOTION_WEIGHT) -> np.ndarray:
    """Shape and motion dissimilarity of every pair of source samples of two spaces.

    D[i, j, k, k'] = RMS vertex distance of the local poses + ``motion_weight`` x RMS
    distance of their vertex velocities.

    Parameters
    ----------
    a, b : Space
        Spaces with the same vertex count and their ``velocities`` set.
    motion_weight : float
        Weight of the velocity term, frames (it turns metres per frame into metres).

    Returns
    -------
    (N_a, N_b, K_a, K_b) float32
        Metres.
    """

    def rms_matrix(x, y):  # (K, V, 3), (K', V, 3) -> (K, K')
        xf, yf = x.reshape(len(x), -1).astype(np.float64), y.reshape(len(y), -1).astype(np.float64)
        d2 = (xf * xf).sum(1)[:, None] + (yf * yf).sum(1)[None] - 2 * xf @ yf.T
        return np.sqrt(np.maximum(d2, 0) / x.shape[1])

    assert a.velocities is not None and b.velocities is not None
    out = np.empty((a.n, b.n, a.samples, b.samples), np.float32)
    for i in range(a.n):
        for j in range(b.n):
            out[i, j] = rms_matrix(a.poses[i], b.poses[j]) + motion_weight * rms_matrix(
                a.velocities[i], b.velocities[j]
            )
    return out


@dataclass
class SpaceTransition:
    """A switch between two parametric spaces, as found by :meth:`ParametricGraph.transition`.

    Attributes
    ----------
    source, destination : str
        The spaces left and entered.
    forward : list of (float, float)
        ``(k, u)`` per frame in the source, from the current pose; the switch follows the
        last.
    backward : list of (float, float)
        ``(k, u)`` per frame in the destination, from the landing pose to the target.
    cost : float
        E_S + lam E_L of the switch.
    shape : float
        E_S at the switch (metres, as :func:`pair_dissimilarity`).
    latency : int
        E_L, frames: ``len(forward) - 1 + len(backward) - 1``.
    seconds : float
        Wall time of the query.
    """

    source: str
    destination: str
    forward: list  # [(k, u)] per frame in the source, the switch after the last
    backward: list  # [(k, u)] per frame in the destination from the landing pose to the target
    cost: float
    shape: float  # E_S at the switch
    latency: int  # E_L frames
    seconds: float  # query time


class ParametricGraph:
    """Spaces by name and the allowed links (both directions), with their precomputed
    dissimilarities.

    Parameters
    ----------
    spaces : dict of str to Space
        The nodes.
    links : list of (str, str)
        The allowed switches, each usable both ways.
    motion_weight : float
        As for :func:`pair_dissimilarity`.

    Attributes
    ----------
    spaces : dict of str to Space
    links : dict of (str, str) to ndarray
        Per ordered pair (a, b), the ``(N_a, N_b, K_a, K_b) float32`` table of
        :func:`pair_dissimilarity`.

    Raises
    ------
    InputError
        A link names an unknown space, or joins spaces of different vertex counts.
    """

    def __init__(self, spaces: dict[str, Space], links: list[tuple[str, str]], *, motion_weight: float = MOTION_WEIGHT):
        self.spaces = spaces
        self.links: dict[tuple[str, str], np.ndarray] = {}
        for a, b in links:
            for x in (a, b):
                if x not in spaces:
                    raise InputError(f"link {a}-{b}: no space {x!r} (spaces: {', '.join(spaces)})")
            sa, sb = spaces[a], spaces[b]
            if sa.poses.shape[2] != sb.poses.shape[2]:
                raise InputError(
                    f"link {a}-{b}: {sa.poses.shape[2]} and {sb.poses.shape[2]} vertices, no correspondence"
                )
            self.links[(a, b)] = pair_dissimilarity(sa, sb, motion_weight)
            self.links[(b, a)] = np.ascontiguousarray(self.links[(a, b)].transpose(1, 0, 3, 2))

    def linked(self, a: str, b: str) -> bool:
        """Whether a switch from space ``a`` to space ``b`` is allowed.

        Parameters
        ----------
        a, b : str
            Space names (unknown ones are not linked).

        Returns
        -------
        bool
        """
        return (a, b) in self.links

    def transition(
        self,
        source: str,
        k_s: float,
        u_s: float,
        destination: str,
        u_d: float,
        *,
        k_d: float | None = None,
        l_max: int = L_MAX,
        du: float = DU_PER_FRAME,
        lam: float = LATENCY_WEIGHT,
        entry: int | None = None,
    ) -> SpaceTransition:
        """The least E_S + lam E_L switch from the current pose to a target in ``destination``.

        Parameters
        ----------
        source : str
            The current space.
        k_s, u_s : float
            The current fractional sample and weight in ``source``.
        destination : str
            The space to switch to.
        u_d : float
            The target weight in ``destination``.
        k_d : float, optional
            The target sample; default any phase for a cyclic destination, ``entry`` for a
            clip.
        l_max : int
            Depth of each trellis, frames.
        du : float
            The most the weight moves per frame along a trellis.
        lam : float
            Cost per frame of latency E_L, in the units of E_S (metres).
        entry : int, optional
            A clip destination's target sample (default ``min(l_max, K - 1)``).

        Returns
        -------
        SpaceTransition

        Raises
        ------
        InputError
            No link from ``source`` to ``destination``.
        """
        t0 = time.perf_counter()
        if not self.linked(source, destination):
            raise InputError(f"no link from space {source!r} to {destination!r}")
        S, D = self.spaces[source], self.spaces[destination]
        table = self.links[(source, destination)]
        # The weight moves along a line: a chain's own axis, or in a grid of sources the
        # straight line from the current weights towards the target's (a trellis over every
        # direction would grow with the dimension; this one stays the chain's).
        e_s, e_d = _direction(S, u_s, u_d if destination == source else None), _direction(D, u_d, None)
        fa, fu, fk, rate_s = _forward_trellis(S, k_s, u_s, e_s, l_max, du)
        ba_flat, bu_flat, bk_flat, rate_d = _backward_trellis(D, u_d, e_d, k_d, entry, l_max, du)
        es = _pair_smoothness(S, D, table, (fu, fk), (bu_flat, bk_flat))
        cost = es + lam * (fa[:, None] + ba_flat[None, :])
        f, b = np.unravel_index(int(np.argmin(cost)), cost.shape)
        a_f, a_b = int(fa[f]), int(ba_flat[b])
        # The frames the transition plays: weights move linearly along the trellis paths.
        forward = [(k_s + n * rate_s, u_s + (fu[f] - u_s) * n / max(a_f, 1)) for n in range(a_f + 1)]
        backward = [
            (bk_flat[b] + n * rate_d, bu_flat[b] + (u_d - bu_flat[b]) * n / max(a_b, 1)) for n in range(a_b + 1)
        ]
        if D.cyclic:
            backward = [(k % D.samples, u) for k, u in backward]
        return SpaceTransition(
            source,
            destination,
            forward,
            backward,
            float(cost[f, b]),
            float(es[f, b]),
            a_f + a_b,
            time.perf_counter() - t0,
        )


def _forward_trellis(S, k_s: float, u_s: float, e_s, l_max: int, du: float):
    """The forward trellis from the current pose: each node's depth (frames), weight and
    fractional sample, and the source's samples per frame."""
    # Forward trellis: depth a, weight offset j (|j| <= a), frames advance at the blend's rate.
    fa, fj = _trellis(l_max)
    fu = _along(S, u_s, fj * du, e_s)
    rate_s = S.samples / S.duration(u_s)
    fk = k_s + fa * rate_s
    if not S.cyclic:
        keep = fk <= S.samples - 1
        fa, fu, fk = fa[keep], fu[keep], fk[keep]
    return fa, fu, fk, rate_s


def _backward_trellis(D, u_d: float, e_d, k_d: float | None, entry: int | None, l_max: int, du: float):
    """The backward trellis from the target: each node's depth (frames), weight and
    fractional sample, and the destination's samples per frame."""
    # Backward trellis from the target. With a free phase (cyclic destination, k_d None)
    # every sample is a target, so the landing poses are all phases at weight offsets j,
    # reached at best with depth b = |j| (deeper nodes land on the same poses, later).
    rate_d = D.samples / D.duration(u_d)
    if D.cyclic and k_d is None:
        j = np.arange(-l_max, l_max + 1, dtype=float)
        ba_flat = np.tile(np.abs(j), D.samples)
        bu_flat = _along(D, u_d, np.tile(j, D.samples) * du, e_d)
        bk_flat = np.repeat(np.arange(D.samples, dtype=float), len(j))
    else:
        target = float(k_d) if k_d is not None else float(min(l_max, D.samples - 1) if entry is None else entry)
        ba_flat, bj = _trellis(l_max)
        bu_flat = _along(D, u_d, bj * du, e_d)
        bk_flat = target - ba_flat * rate_d
        if not D.cyclic:
            ok = bk_flat >= 0
            ba_flat, bu_flat, bk_flat = ba_flat[ok], bu_flat[ok], bk_flat[ok]
    return ba_flat, bu_flat, bk_flat, rate_d


def _pair_smoothness(S, D, table: np.ndarray, forward, backward) -> np.ndarray:
    """E_S (F, B) of every pair of a forward node (weight, sample) and a backward one."""
    (fu, fk), (bu_flat, bk_flat) = forward, backward
    # E_S of every pair: sum over the two weights' non-zero motions (bilinear).
    wi, ii = S.corners(fu)  # (F, C) weights and motion indices
    wj, jj = D.corners(bu_flat)  # (B, C')
    ks = np.rint(fk).astype(int) % S.samples
    kd = np.rint(bk_flat).astype(int) % D.samples
    es = np.zeros((len(fu), len(bu_flat)))
    live_x = [x for x in range(wi.shape[1]) if wi[:, x].any()]  # a single motion's second corner is 0
    live_y = [y for y in range(wj.shape[1]) if wj[:, y].any()]
    for x in live_x:
        for y in live_y:
            es += (wi[:, x, None] * wj[None, :, y]) * table[ii[:, x, None], jj[None, :, y], ks[:, None], kd[None, :]]
    return es


def _trellis(l_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes (depth a, weight offset j) with |j| <= a <= l_max."""
    a = np.concatenate([np.full(2 * d + 1, d) for d in range(l_max + 1)])
    j = np.concatenate([np.arange(-d, d + 1) for d in range(l_max + 1)])
    return a.astype(float), j.astype(float)


def _direction(space: Space, u, toward):
    """The unit direction a trellis moves the weight in: 1 on a chain; in a grid towards
    ``toward`` (when given and different), else along the first axis."""
    if space.spec.grid is None:
        return 1.0
    d = np.zeros(2) if toward is None else np.asarray(toward, np.float64) - np.asarray(u, np.float64)
    n = float(np.linalg.norm(d))
    return d / n if n > 1e-9 else np.array([1.0, 0.0])


def _along(space: Space, u, offsets: np.ndarray, e) -> np.ndarray:
    """Weights ``u + offset * e`` for each offset, clipped to the space: ``(M,)`` on a chain,
    ``(M, 2)`` on a grid."""
    if space.spec.grid is None:
        return np.clip(u + offsets, 0.0, space.u_max)
    return np.clip(np.asarray(u, np.float64)[None] + offsets[:, None] * np.asarray(e)[None], 0.0, space.u_max)
