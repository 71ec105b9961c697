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

import numba as nb
import numpy as np

from surfanim.errors import ParameterError
from surfanim.graph.records import Transition

# Kernels are module-level numba functions, compiled on first use and cached on disk. This
# module is imported only when transitions are computed, so `import surfanim` stays light.


@nb.njit(cache=True, nogil=True)
def _diagonal(c, d, l_min, l_max, mean, tolerance, best, best_l):
    """Best windows along the diagonal n - m = d of ``c`` (written into best, best_l)."""
    ni, nj = c.shape
    m0 = max(0, -d)
    length = min(ni - m0, nj - (m0 + d))
    if length < 2 * l_min + 1:
        return
    p = np.zeros(length + 1)
    for t in range(length):
        p[t + 1] = p[t] + c[m0 + t, m0 + t + d]
    q = np.zeros(length + 2)
    for t in range(length + 1):
        q[t + 1] = q[t] + p[t]
    inv = np.empty(l_max + 1)  # 1 / sum(alpha') * 1 / (2L) folded into one factor per L
    for L in range(1, l_max + 1):
        inv[L] = 1.0 / (L * L) if mean else 1.0 / (2.0 * L)
    vals = np.empty(l_max + 1)
    for t in range(l_min, length - l_min):
        top = min(l_max, t, length - 1 - t)
        b = np.inf
        bl = 0
        base = 2.0 * q[t + 1]
        for L in range(l_min, top + 1):
            tri = q[t + L + 1] - base + q[t - L + 1]  # sum (L - |k|) c(t + k)
            val = tri * inv[L]
            vals[L] = val
            if val < b:
                b = val
                bl = L
        if mean and tolerance > 0:
            limit = b * (1.0 + tolerance)
            for L in range(top, bl, -1):  # the longest window nearly as good
                if vals[L] <= limit:
                    b = vals[L]
                    bl = L
                    break
        best[m0 + t, m0 + t + d] = b
        best_l[m0 + t, m0 + t + d] = bl


@nb.njit(cache=True, parallel=True)
def _windows_parallel(c, l_min, l_max, mean, tolerance):
    ni, nj = c.shape
    best = np.full((ni, nj), np.inf, np.float32)
    best_l = np.zeros((ni, nj), np.int16)
    for dd in nb.prange(ni + nj - 1):
        _diagonal(c, dd - (ni - 1), l_min, l_max, mean, tolerance, best, best_l)
    return best, best_l


@nb.njit(cache=True, nogil=True)
def _block_transitions(c, is_self, l_min, l_max, mean, tolerance, min_gap, radius, top, out_m, out_n, out_l, out_c):
    """One block of C: best windows, 3x3 local minima, greedy non-maximum suppression."""
    ni, nj = c.shape
    cost = np.full((ni, nj), np.inf, np.float32)
    lens = np.zeros((ni, nj), np.int16)
    for dd in range(ni + nj - 1):
        _diagonal(c, dd - (ni - 1), l_min, l_max, mean, tolerance, cost, lens)
    if is_self:
        for m in range(ni):
            for n in range(max(0, m - min_gap + 1), min(nj, m + min_gap)):
                cost[m, n] = np.inf
    cand_v = np.empty(ni * nj, np.float64)
    cand_i = np.empty(ni * nj, np.int64)
    k = 0
    for m in range(ni):
        for n in range(nj):
            v = cost[m, n]
            if not np.isfinite(v):
                continue
            ok = True
            for dm in range(-1, 2):
                for dn in range(-1, 2):
                    mm = m + dm
                    nn = n + dn
                    if (dm != 0 or dn != 0) and 0 <= mm < ni and 0 <= nn < nj and cost[mm, nn] < v:
                        ok = False
            if ok:
                cand_v[k] = v
                cand_i[k] = m * nj + n
                k += 1
    order = np.argsort(cand_v[:k], kind="mergesort")
    got = 0
    for idx in order:
        m = cand_i[idx] // nj
        n = cand_i[idx] % nj
        far = True
        for a in range(got):
            if max(abs(m - out_m[a]), abs(n - out_n[a])) <= radius:
                far = False
                break
        if far:
            out_m[got] = m
            out_n[got] = n
            out_l[got] = lens[m, n]
            out_c[got] = cand_v[idx]
            got += 1
            if got == top:
                break


@nb.njit(cache=True, parallel=True)
def _band_transitions(band, col_offsets, self_block, l_min, l_max, mean, tolerance, min_gap, radius, top):
    """Every column block of one row band at once (blocks in parallel); ``top`` slots per
    block, cost inf for empty slots."""
    n_blocks = col_offsets.shape[0] - 1
    out_m = np.full((n_blocks, top), -1, np.int64)
    out_n = np.full((n_blocks, top), -1, np.int64)
    out_l = np.zeros((n_blocks, top), np.int64)
    out_c = np.full((n_blocks, top), np.inf)
    for b in nb.prange(n_blocks):
        c = band[:, col_offsets[b] : col_offsets[b + 1]]  # float32 view; prefix sums are float64
        _block_transitions(
            c,
            b == self_block,
            l_min,
            l_max,
            mean,
            tolerance,
            min_gap,
            radius,
            top,
            out_m[b],
            out_n[b],
            out_l[b],
            out_c[b],
        )
    return out_m, out_n, out_l, out_c


@dataclass(frozen=True)
class TransitionParams:
    """Parameters of the transition search (Eq. 16.8-16.10 and the adaptive filter above).

    Attributes
    ----------
    L_min, L_max : int
        Shortest and longest blend half-length L tried, in frames (the window is 2L + 1).
    top : int
        Transitions kept per ordered pair of sequences, cheapest first.
    min_gap : int
        Within a sequence, ``|m - n|`` must be at least this many frames (no trivial loops).
    radius : int or None
        Non-maximum suppression radius in (m, n), frames (Chebyshev); None: ``max(L_max, 5)``.
    normalise : {"mean", "sum"}
        D as a weighted mean over the window (with the adaptive choice of L) or the
        chapter's raw sum.
    tolerance : float
        With ``"mean"``: the longest L whose mean is within this fraction of the best is
        taken, in [0, 1).
    floor : int
        Transitions kept out of each sequence at least (its pairs' next-cheapest join the
        ``top`` of each pair until there are this many): a database of one long capture gets
        more than ``top`` loops.
    max_cost : float or None
        No transition costs more than this (in the units of the similarity matrix).
    max_relative : float or None
        No transition costs more than this many times the median cost of the loops (the
        transitions within one sequence), a cut that follows the data's own scale.
    across_characters : bool
        Allow transitions between sequences of different characters (see
        :func:`surfanim.graph.build.characters`); off by default: one performer never
        turns into another.

    Raises
    ------
    ParameterError
        ``L_min``, ``L_max`` or ``top`` is not a positive integer, ``min_gap`` is below 1,
        ``L_min > L_max``, ``radius`` is negative, ``normalise`` is unknown or ``tolerance``
        is outside [0, 1).
    """

    L_min: int = 2
    L_max: int = 10
    top: int = 4  # transitions kept per ordered pair of sequences
    min_gap: int = 10  # within a sequence, |m - n| must be at least this (no trivial loops)
    radius: int | None = None  # non-maximum suppression radius in (m, n); default max(L_max, 5)
    normalise: Literal["mean", "sum"] = "mean"
    tolerance: float = 0.15  # with "mean": the longest L within this fraction of the best mean
    floor: int = 10  # transitions out of each sequence at least
    max_cost: float | None = None
    max_relative: float | None = None  # x the median loop cost
    across_characters: bool = False

    def __post_init__(self) -> None:
        for name in ("L_min", "L_max", "top"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value <= 0:
                raise ParameterError(f"{name} must be a positive integer, got {value!r}", name)
        if self.min_gap < 1:
            raise ParameterError(
                f"min_gap must be at least 1 frame (0 would report every frame as a loop onto "
                f"itself), got {self.min_gap}",
                "min_gap",
            )
        if self.L_min > self.L_max:
            raise ParameterError(f"L_min ({self.L_min}) is larger than L_max ({self.L_max})", "L_min", "L_max")
        if self.radius is not None and self.radius < 0:
            raise ParameterError(f"radius must not be negative, got {self.radius}", "radius")
        if self.normalise not in ("mean", "sum"):
            raise ParameterError(f"normalise must be 'mean' or 'sum', got {self.normalise!r}", "normalise")
        if not 0 <= self.tolerance < 1:
            raise ParameterError(f"tolerance must be in [0, 1), got {self.tolerance}", "tolerance")
        if not isinstance(self.floor, (int, np.integer)) or self.floor < 0:
            raise ParameterError(f"floor must be a non-negative integer, got {self.floor!r}", "floor")
        for name in ("max_cost", "max_relative"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be a positive number, got {value}", name)

    def to_dict(self) -> dict:
        """The fields as a JSON dict."""
        return asdict(self)

    @property
    def nms_radius(self) -> int:
        """The non-maximum suppression radius in frames: ``radius``, or ``max(L_max, 5)``."""
        return self.radius if self.radius is not None else max(self.L_max, 5)


def window_costs(c: np.ndarray, params: TransitionParams) -> tuple[np.ndarray, np.ndarray]:
    """Best distortion over L of every cell of one block of C, and the L achieving it.

    Parameters
    ----------
    c : (Ni, Nj) array
        A block of the similarity matrix (converted to float64).
    params : TransitionParams
        ``L_min``, ``L_max``, ``normalise`` and ``tolerance`` are used (no ``min_gap``, no
        suppression).

    Returns
    -------
    cost : (Ni, Nj) float32
        D of the chosen window; inf where no window of ``L_min`` fits along the diagonal.
    L : (Ni, Nj) int16
        The chosen half-length in frames; 0 where none fits.
    """
    c = np.ascontiguousarray(c, dtype=np.float64)
    return _windows_parallel(c, params.L_min, params.L_max, params.normalise == "mean", float(params.tolerance))


def distortion(c: np.ndarray, m: int, n: int, L: int, *, normalise: str = "mean") -> float:
    """D(m, n, L) by its definition (a reference for tests and reports).

    Parameters
    ----------
    c : (N, M) array
        The similarity matrix (or a block of it).
    m, n : int
        Row and column of the window's centre; the window ``m - L .. m + L``,
        ``n - L .. n + L`` must lie inside ``c`` (negative indices would wrap).
    L : int
        Blend half-length, frames (at least 1).
    normalise : {"mean", "sum"}
        Divide by the sum of the weights alpha' (``"mean"``), or not.

    Returns
    -------
    float
        The distortion, in the units of ``c``.
    """
    k = np.arange(-L, L + 1)
    alpha = (k + L) / (2 * L)
    w = np.minimum(alpha, 1 - alpha)
    total = float(np.sum(w * c[m + k, n + k]))
    return total / w.sum() if normalise == "mean" else total


#: A sequence is cyclic (its last frame leads back to its first) when the distance from its
#: last frame to its first is at most this many adjacent-frame distances (their median); the
#: figure of ``surfanim.parametric.motion.find_cycle``'s wrap test, on histograms.
WRAP_FACTOR = 1.5
#: ... and when neither its first nor its last step is at rest: each moves at least this fraction
#: of its median step (the studio's jumps and punch start still, 0.0x; RobotExpressive's Running
#: eases in at about 0.1x). A clip from rest to rest is an action, not a cycle; declare it with
#: ``ingest --cyclic`` to loop it anyway.
SEAM_MOTION = 0.05


def wrap_loop(block: np.ndarray, params: TransitionParams, declared: bool | None = None) -> tuple[int, float] | None:
    """The end-to-start loop of one sequence: its period and its cost, or None.

    A clip that holds exactly one cycle (most game and mocap loops) has no loop inside it: its
    loop runs from the last frame back to the first. The clip is cyclic when its last frame
    leads back to its first (the distance between them at most ``WRAP_FACTOR`` adjacent-frame
    distances) and it moves at its seam (its first and last steps at least ``SEAM_MOTION`` of
    its median step: a jump from rest to rest is not a cycle), or when ``declared``. Its period P is F - 1 frames when the last frame repeats
    the first (the distance at most half a step: a loop baked with both ends) and F when the
    last frame is one step before the first. The loop is the transition (F - 1) -> (F - 1 - P):
    play on at frame 1 (P = F - 1) or frame 0 (P = F, written n = -1). Its cost is what the
    seam adds to the clip's own motion: the distance last -> first, less one adjacent-frame
    distance when the seam is itself a step (P = F), clipped at 0; a loop baked with equal
    ends costs 0.

    Parameters
    ----------
    block : (F, F) float array
        The sequence's own block of the similarity matrix.
    params : TransitionParams
        ``min_gap`` is the shortest period accepted (as for any loop).
    declared : bool or None
        True: cyclic whatever the seam (declared by the user); False: never; None: detect.

    Returns
    -------
    (period, cost) or None
        The period in frames and the loop's cost in the units of ``block``.
    """
    F = len(block)
    if F < 3 or declared is False:
        return None
    steps = np.diagonal(block, 1)
    step = float(np.median(steps))
    seam = float(block[F - 1, 0])
    if declared is None and not seam <= WRAP_FACTOR * step:
        return None
    # A clip that starts and ends at rest (a jump, a punch from a standing pose) also leads
    # back to its first frame, but it is an action, not a cycle: its "loop" would be a free
    # repeat from rest to rest (and many such loops swamp the path search). A cycle moves at
    # its seam as it moves elsewhere.
    if declared is None and float(min(steps[0], steps[-1])) < SEAM_MOTION * step:
        return None
    period = F - 1 if seam <= 0.5 * step else F
    if period < params.min_gap:
        return None
    return period, max(0.0, seam - (period - (F - 1)) * step)


def find_transitions(
    dist,
    shift,
    offsets: np.ndarray,
    names: list[str],
    params: TransitionParams,
    fine: int,
    *,
    allowed: np.ndarray | None = None,
    headings=None,
    cyclic: dict[str, bool | None] | None = None,
    progress=None,
) -> list[Transition]:
    """Transitions for every ordered pair of sequences, ``i == j`` included.

    Parameters
    ----------
    dist : (N, N) float32 array-like
        The similarity matrix (numpy or zarr; each sequence's row band is read once).
    shift : (N, N) int16 array-like
        The best rotation of each pair, in fine histogram bins.
    offsets : (S + 1,) int
        Global index of each sequence's first frame (and N last).
    names : list of S str
        The sequences, in the order of ``offsets``.
    params : TransitionParams
    fine : int
        Fine bins per turn of ``shift``.
    allowed : (S, S) bool, optional
        Which ordered pairs of sequences may be joined (default all): the per-sequence floor
        counts only those.
    headings : (N,) float, optional
        Canonical headings of the frames, radians (the histograms stage's): a pair's angle is
        its shift plus the difference of headings (:func:`~surfanim.shape.similarity.pair_angle`);
        zeros by default.
    cyclic : dict of str to bool or None, optional
        Per sequence, whether it is declared cyclic (True), declared not cyclic (False) or to
        be detected (None, the default for every sequence): see :func:`wrap_loop`.
    progress : callable, optional
        ``progress(done, total)`` after each row band, in ordered pairs.

    Returns
    -------
    list of Transition
        Per ordered pair (source-major) up to ``params.top`` transitions, cheapest first, and
        out of each sequence at least ``params.floor`` where there are candidates; then the
        sequence's end-to-start loop when it is cyclic (:func:`wrap_loop`). Angle in radians
        (the rotation about y that aligns the incoming sequence's frame n to frame m). The
        cost cuts (``max_cost``, ``max_relative``) are applied.
    """
    out = []
    S = len(names)
    offsets = np.asarray(offsets, np.int64)
    # Enough candidates per pair for the floor; which of them are kept is decided per source.
    slots = max(params.top, params.floor)
    head = np.zeros(int(offsets[-1])) if headings is None else np.asarray(headings, np.float64)
    for i in range(S):
        a0, a1 = int(offsets[i]), int(offsets[i + 1])
        band = _Band(
            i,
            a0,
            a1,
            np.ascontiguousarray(np.asarray(dist[a0:a1]), dtype=np.float32),  # sequence i's rows, read once
            np.asarray(shift[a0:a1]),
        )
        candidates = _band_candidates(band, offsets, params, slots, allowed)
        out += _kept_transitions(band, candidates, offsets, names, fine, head)
        loop = _loop_transition(band, names[i], params, fine, head, (cyclic or {}).get(names[i]))
        if loop is not None:
            out.append(loop)
        if progress is not None:
            progress((i + 1) * S, S * S)
    return _cost_cuts(out, params)


@dataclass(frozen=True)
class _Band:
    """Sequence ``i``'s rows ``a0 .. a1`` of the similarity matrix (float32) and of the shifts."""

    i: int
    a0: int
    a1: int
    dist: np.ndarray
    shift: np.ndarray


def _band_candidates(band: _Band, offsets: np.ndarray, params: TransitionParams, slots: int, allowed):
    """Per target sequence up to ``slots`` candidate transitions out of ``band``'s sequence
    (frames m, n, windows L and costs, per j) and the (j, slot) pairs kept: the cheapest
    ``params.top`` per pair, then more, cheapest first, up to ``params.floor`` in all."""
    i = band.i
    ms, ns, ls, cs = _band_transitions(
        band.dist,
        offsets,
        i,
        params.L_min,
        params.L_max,
        params.normalise == "mean",
        float(params.tolerance),
        params.min_gap,
        params.nms_radius,
        slots,
    )
    rank = [
        (j, r)
        for j in range(len(offsets) - 1)
        for r in range(slots)
        if np.isfinite(cs[j][r]) and (allowed is None or allowed[i, j])
    ]
    chosen = {(j, r) for j, r in rank if r < params.top}  # the per-pair rule: cheapest first
    for j, r in sorted(rank, key=lambda jr: cs[jr[0]][jr[1]]):  # then the floor, cheapest first
        if len(chosen) >= params.floor:
            break
        chosen.add((j, r))
    return ms, ns, ls, cs, chosen


def _kept_transitions(band: _Band, candidates, offsets: np.ndarray, names: list[str], fine: int, head) -> list:
    """The chosen candidates as transitions, target-major, each with its angle."""
    from surfanim.shape.similarity import pair_angle

    ms, ns, ls, cs, chosen = candidates
    out = []
    for j in range(len(names)):
        for r, (m, n, L, cost) in enumerate(zip(ms[j], ns[j], ls[j], cs[j], strict=False)):
            if (j, r) not in chosen:
                continue
            out.append(
                Transition(
                    names[band.i],
                    int(m),
                    names[j],
                    int(n),
                    int(L),
                    float(cost),
                    float(pair_angle(band.shift[m, offsets[j] + n], fine, head[band.a0 + m], head[offsets[j] + n])),
                )
            )
    return out


def _loop_transition(band: _Band, name: str, params: TransitionParams, fine: int, head, declared) -> Transition | None:
    """The sequence's end-to-start loop when it is cyclic (:func:`wrap_loop`), else None."""
    from surfanim.shape.similarity import pair_angle

    a0, a1 = band.a0, band.a1
    wrap = wrap_loop(band.dist[:, a0:a1], params, declared)
    if wrap is None:
        return None
    period, cost = wrap
    last = a1 - a0 - 1
    # The window's own L: the seam's residual is spread over about half a cycle.
    L = max(params.L_min, min(params.L_max, period // 4))
    angle = pair_angle(band.shift[last, a0], fine, head[a1 - 1], head[a0])  # frame 0 onto the last
    return Transition(name, last, name, last - period, L, cost, float(angle))


def _cost_cuts(found: list[Transition], params: TransitionParams) -> list[Transition]:
    """``found`` without the transitions above ``max_cost`` or ``max_relative`` x the median
    loop cost (no loops: the median of all)."""
    limit = np.inf if params.max_cost is None else params.max_cost
    if params.max_relative is not None and found:
        loops = [t.cost for t in found if t.source == t.target] or [t.cost for t in found]
        limit = min(limit, params.max_relative * float(np.median(loops)))
    return [t for t in found if t.cost <= limit]


def database_transitions(db, histogram, params: TransitionParams, block: int = 1024) -> list[Transition]:
    """Transitions between and within the sequences of an in-memory database (chapter Eq.
    16.8-16.10): :func:`~surfanim.shape.similarity.database_similarity`, then
    :func:`find_transitions`, one performer never turning into another unless
    ``params.across_characters``.

    Parameters
    ----------
    db : Database
        The sequences, in memory.
    histogram : HistogramParams
        Shape histogram bins and the rotation search step.
    params : TransitionParams
        Blend window lengths, transitions kept per pair, shortest loop.
    block : int
        Frames per block of the matrix product.

    Returns
    -------
    list of Transition

    Raises
    ------
    InputError, ParameterError
        As :func:`~surfanim.shape.similarity.database_similarity` and the histogram's
        parameters.
    """
    from surfanim.data.store import characters, topology_hash
    from surfanim.shape.similarity import database_similarity

    dist, shift, fine, headings = database_similarity(db, histogram, block)
    allowed = None
    if not params.across_characters:  # as the store pipeline
        from types import SimpleNamespace

        # What characters() reads of each sequence: its name, connectivity and height.
        entries = [
            SimpleNamespace(name=s.name, topology=topology_hash(s), height=float(np.ptp(s.bounds()[:, 1]))) for s in db
        ]
        of = characters(entries)
        who = [of[s.name] for s in db]
        allowed = np.equal.outer(who, who)
    return find_transitions(dist, shift, db.frame_offsets, db.names, params, fine, allowed=allowed, headings=headings)
