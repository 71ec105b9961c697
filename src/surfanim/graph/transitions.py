"""Transitions by adaptive temporal filtering of the similarity matrix (Eq. 16.8-16.10, 16.13).

A transition S_i -> S_j is (m, n, L): frames m of S_i and n of S_j centre an overlap of
2L + 1 frames blended with alpha(k) = (k + L) / (2L). Its distortion is

    D(m, n, L) = sum_{k=-L..L} alpha'(k) c(m + k, n + k),   alpha'(k) = min(alpha(k), 1 - alpha(k)),

a triangle-weighted sum along a diagonal of C. alpha'(k) = (L - |k|) / (2L), and a triangle
of half-width L is the autocorrelation of a box of width L, so with double prefix sums Q of
each diagonal, sum_k (L - |k|) c(t + k) = Q[t + L + 1] - 2 Q[t + 1] + Q[t - L + 1]: every
window length costs O(1) per cell. The kernel walks each diagonal once, tries every L in
[L_min, L_max] and keeps the best.

Choosing L. The raw sum favours short windows (fewer terms), so by default D is divided by
sum_k alpha'(k) = L / 2, a weighted mean of c over the overlap (``normalise="mean"``). A mean
centred on a local minimum of c is smallest for the shortest window, though, so minimising
it alone would always pick L_min. The adaptive filter therefore takes the *longest* window
whose mean distortion is within ``tolerance`` (relative) of the best window's: long blends
where two motions stay alike for a while (walk and jog in phase), short ones where they meet
only briefly. ``normalise="sum"`` keeps the chapter's raw sum and its minimiser.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

_K: dict = {}


@dataclass(frozen=True)
class TransitionParams:
    L_min: int = 2
    L_max: int = 10
    top: int = 4  # transitions kept per ordered pair of sequences
    min_gap: int = 10  # within a sequence, |m - n| must be at least this (no trivial loops)
    radius: int | None = None  # non-maximum suppression radius in (m, n); default max(L_max, 5)
    normalise: Literal["mean", "sum"] = "mean"
    tolerance: float = 0.15  # with "mean": the longest L within this fraction of the best mean

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def nms_radius(self) -> int:
        return self.radius if self.radius is not None else max(self.L_max, 5)


def _kernel():
    if _K:
        return _K["k"]
    import numba as nb

    @nb.njit(cache=True, parallel=True)
    def best_windows(c, l_min, l_max, mean, tolerance):
        """Best D and L for every (m, n) of one block ``c : (Ni, Nj)``; inf where no window fits."""
        ni, nj = c.shape
        best = np.full((ni, nj), np.inf, np.float32)
        best_l = np.zeros((ni, nj), np.int16)
        n_diag = ni + nj - 1
        for dd in nb.prange(n_diag):
            d = dd - (ni - 1)  # n - m
            m0 = max(0, -d)
            length = min(ni - m0, nj - (m0 + d))
            if length < 2 * l_min + 1:
                continue
            p = np.zeros(length + 1)
            for t in range(length):
                p[t + 1] = p[t] + c[m0 + t, m0 + t + d]
            q = np.zeros(length + 2)
            for t in range(length + 1):
                q[t + 1] = q[t] + p[t]
            for t in range(l_min, length - l_min):
                m = m0 + t
                top = min(l_max, t, length - 1 - t)
                b = np.inf
                bl = 0
                for L in range(l_min, top + 1):
                    tri = q[t + L + 1] - 2.0 * q[t + 1] + q[t - L + 1]  # sum (L - |k|) c(t + k)
                    val = tri / (L * L) if mean else tri / (2.0 * L)
                    if val < b:
                        b = val
                        bl = L
                if mean and tolerance > 0:
                    limit = b * (1.0 + tolerance)
                    for L in range(top, bl, -1):  # the longest window nearly as good
                        tri = q[t + L + 1] - 2.0 * q[t + 1] + q[t - L + 1]
                        val = tri / (L * L)
                        if val <= limit:
                            b = val
                            bl = L
                            break
                best[m, m + d] = b
                best_l[m, m + d] = bl
        return best, best_l

    _K["k"] = best_windows
    return best_windows


def window_costs(c: np.ndarray, params: TransitionParams) -> tuple[np.ndarray, np.ndarray]:
    """``(Ni, Nj)`` best distortion over L and the L achieving it, for one block of C."""
    c = np.ascontiguousarray(c, dtype=np.float64)
    return _kernel()(c, params.L_min, params.L_max, params.normalise == "mean", float(params.tolerance))


def distortion(c: np.ndarray, m: int, n: int, L: int, *, normalise: str = "mean") -> float:
    """D(m, n, L) by its definition (a reference for tests and reports)."""
    k = np.arange(-L, L + 1)
    alpha = (k + L) / (2 * L)
    w = np.minimum(alpha, 1 - alpha)
    total = float(np.sum(w * c[m + k, n + k]))
    return total / w.sum() if normalise == "mean" else total


def local_minima(cost: np.ndarray, radius: int, top: int) -> list[tuple[int, int]]:
    """Up to ``top`` distinct local minima of ``cost`` (finite cells), best first, no two
    within ``radius`` of each other in (m, n) (Chebyshev distance)."""
    from scipy.ndimage import minimum_filter

    finite = np.isfinite(cost)
    if not finite.any():
        return []
    filled = np.where(finite, cost, np.inf)
    # Candidates are the 3x3 local minima; the greedy pass below enforces the radius.
    is_min = (filled == minimum_filter(filled, size=3, mode="constant", cval=np.inf)) & finite
    cand = np.argwhere(is_min)
    order = np.argsort(filled[is_min], kind="stable")
    chosen: list[tuple[int, int]] = []
    for m, n in cand[order]:
        if all(max(abs(m - a), abs(n - b)) > radius for a, b in chosen):
            chosen.append((int(m), int(n)))
            if len(chosen) == top:
                break
    return chosen


def find_transitions(dist, shift, offsets: np.ndarray, names: list[str], params: TransitionParams,
                     fine: int, *, progress=None) -> list[dict]:
    """Transitions for every ordered pair of sequences, ``i == j`` included.

    dist, shift : (N, N) the similarity matrix and its best rotations (array-likes: numpy or
        zarr; each pair's block is read once)
    offsets : (S + 1,) global index of each sequence's first frame
    Returns a list of dicts ``{from, m, to, n, L, cost, angle}`` with angle in radians (the
    rotation about y that aligns the incoming sequence's frame n to frame m).
    """
    from surfanim.shape.similarity import shift_to_angle

    out = []
    S = len(names)
    for i in range(S):
        a0, a1 = int(offsets[i]), int(offsets[i + 1])
        band = np.asarray(dist[a0:a1])  # one read of sequence i's rows (store chunks decoded once)
        band_shift = np.asarray(shift[a0:a1])
        for j in range(S):
            b0, b1 = int(offsets[j]), int(offsets[j + 1])
            block = band[:, b0:b1]
            cost, best_l = window_costs(block, params)
            if i == j:
                m_idx, n_idx = np.indices(cost.shape)
                cost[np.abs(m_idx - n_idx) < params.min_gap] = np.inf
            for m, n in local_minima(cost, params.nms_radius, params.top):
                out.append({
                    "from": names[i], "m": m, "to": names[j], "n": n, "L": int(best_l[m, n]),
                    "cost": float(cost[m, n]),
                    "angle": float(shift_to_angle(band_shift[m, b0 + n], fine)),
                })
            if progress is not None:
                progress(i * S + j + 1, S * S)
    return out
