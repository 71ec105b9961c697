"""The rotation-invariant shape similarity matrix (chapter Eq. 16.12).

c(r, s) = min over rotations about y of || H(M_r) - H(M_s rotated) ||, for every pair of the
N frames of a database, with the minimising rotation. Rotations are searched in steps of one
histogram sub-bin: a shift by ``q * sub + o`` sub-bins is the coarse histogram at sub-offset
``o`` rolled by ``q`` bins. With ||a - b||^2 = ||a||^2 + ||b||^2 - 2 a.b, the cross terms of
one sub-offset for every roll ``q`` are a circular cross-correlation over the ``phi`` bins, so
they come from the real DFT over phi (:func:`spectra`): for each of the ``phi`` real Fourier
features (cosine and sine parts) one matrix product sums over ``shells * theta * 2`` values for
all pairs of a block, and a small inverse DFT per pair (one more product, ``phi x phi``) gives
the ``phi`` cross terms. Per pair that is about ``sub * phi * (4 * shells * theta + 2 * phi)``
flops (9,600 at the defaults) instead of the ``2 * bins * phi * sub`` (80,000) of one product
per rotation, all in BLAS, in blocks that bound memory and map onto store chunks; a fused pass
takes the minimum over shifts. The same block kernel runs in process
(:func:`similarity_matrix`) and as dask tasks (:mod:`surfanim.shape.distributed`);
:func:`similarity_matrix_direct` keeps the one-product-per-rotation kernel as the reference.

Numerical note: products are float32 (the machine's fast path). Histograms are centred on a
rotation-invariant mean first, which keeps the cancellation in the expansion small; squared
distances below ``1e-6`` of the squared norms are float32 noise and are reported as 0. The
Fourier features are computed in float64 and rounded once; the correlation's cross terms then
agree with the direct products to float32 rounding (about ``1e-6`` of ``||a|| ||b||``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from surfanim.shape.histogram import coarse

NOISE = 1e-6

# Rows of a block per pass of the correlation kernel: its two temporaries are
# phi * ROW_CHUNK * sub * nJ float32 each (21 MB at the defaults and nJ = 1024), large enough
# for the products to thread well and small enough to stay in the cache between the three
# steps. 64-256 measured alike on the 2-core machine (within its +-30 % noise); 128 in between.
ROW_CHUNK = 128


def rotation_invariant_mean(hist_fine: np.ndarray) -> np.ndarray:
    """The mean sub-bin over frames and over phi: unchanged by any rotation about y.

    Parameters
    ----------
    hist_fine : (N, shells, theta, phi * sub) array_like
        Fine histograms.

    Returns
    -------
    (1, shells, theta, 1) float64
    """
    # Accumulated in float64 without a float64 copy of the histograms (800 MB at N = 50,000).
    return np.asarray(hist_fine).mean(axis=(0, 3), keepdims=True, dtype=np.float64)


def prepare(hist_fine: np.ndarray, sub: int, mean: np.ndarray | None = None) -> np.ndarray:
    """Centred coarse histograms at every sub-offset.

    phi is the major axis of each flattened vector, so a rotation (a roll along phi) moves
    contiguous runs of ``shells * theta`` values.

    Parameters
    ----------
    hist_fine : (N, shells, theta, phi * sub) array_like
        Fine histograms.
    sub : int
        Sub-bins per azimuth bin.
    mean : (1, shells, theta, 1) ndarray, optional
        Subtracted first; by default :func:`rotation_invariant_mean` of these histograms
        (pass the database's when preparing a block). It is the same for every rotation, so
        distances are unchanged.

    Returns
    -------
    (sub, N, phi, shells * theta) float32
        Entry ``o`` holds the coarse histograms at sub-offset ``o``.
    """
    n, s, t, _ = hist_fine.shape
    if mean is None:
        mean = rotation_invariant_mean(hist_fine)
    centred = np.asarray(hist_fine, np.float32) - mean.astype(np.float32)  # float32: no N x bins float64 copy
    return np.stack(
        [np.ascontiguousarray(np.moveaxis(coarse(centred, sub, o).reshape(n, s * t, -1), 2, 1)) for o in range(sub)]
    )


@dataclass(frozen=True)
class Spectra:
    """Real Fourier features over phi of a block of frames' centred coarse histograms.

    For each of the ``phi`` real features (the cosine parts of frequencies ``0 .. phi // 2``,
    then the sine parts of ``1 .. (phi - 1) // 2``) the cross terms of every pair of a block
    are one matrix product ``rows[f] @ cols[f]`` (the sine products take ``rows[f]`` of their
    frequency). Built by :func:`spectra`.

    Attributes
    ----------
    rows : (phi // 2 + 1, n, 2 * shells * theta) float32
        Per frequency, the cosine and sine parts of the frames at sub-offset 0 (the rows of a
        block are the reference).
    cols : (phi, 2 * shells * theta, sub * n) float32 or None
        Per feature, what a row vector is multiplied by for the real part of the correlation's
        spectrum (cosine features) or its imaginary part (sine features), at every sub-offset
        ``o`` (column ``o * n + j``); None where only the rows are kept.
    norms : (sub, n) float64
        Squared norms of the coarse histograms at each sub-offset.
    """

    rows: np.ndarray
    cols: np.ndarray | None
    norms: np.ndarray

    def rows_only(self) -> Spectra:
        """The same frames without ``cols`` (half the memory), to be used as rows only."""
        return replace(self, cols=None)


@lru_cache(maxsize=8)
def _real_dft(phi: int) -> np.ndarray:
    """``(phi, phi)`` float64: ``x @ D`` gives the features of :class:`Spectra` of a length-phi
    signal x, ``sum_p x[p] cos(2 pi f p / phi)`` then ``-sum_p x[p] sin(...)`` (numpy's rfft)."""
    p = np.arange(phi)[:, None]
    angle = 2 * np.pi * p * np.arange(phi // 2 + 1)[None, :] / phi
    return np.concatenate([np.cos(angle), -np.sin(angle[:, 1 : 1 + (phi - 1) // 2])], axis=1)


@lru_cache(maxsize=8)
def _inverse_dft(phi: int) -> np.ndarray:
    """``(phi, phi)`` float32: times the features of a correlation's spectrum, ``-2`` times the
    correlation at every roll ``q`` (the ``-2 a.b`` of the expanded squared distance).

    A real correlation c has spectrum C with ``C[phi - f] = conj(C[f])``, so
    ``c[q] = sum_f w_f (Re C_f cos(2 pi f q / phi) - Im C_f sin(2 pi f q / phi)) / phi`` over
    ``f = 0 .. phi // 2``, with ``w_f = 2`` except at 0 and at phi / 2 (1).
    """
    n_cos = phi // 2 + 1
    q = np.arange(phi)[:, None]
    angle = 2 * np.pi * q * np.arange(n_cos)[None, :] / phi
    w = np.full(n_cos, 2.0)
    w[0] = 1.0
    if phi % 2 == 0:
        w[-1] = 1.0
    inv = np.concatenate([w * np.cos(angle), -2.0 * np.sin(angle[:, 1 : 1 + (phi - 1) // 2])], axis=1)
    return np.ascontiguousarray(-2.0 * inv / phi, np.float32)


def spectra(hist_fine: np.ndarray, sub: int, mean: np.ndarray | None = None) -> Spectra:
    """The Fourier features of a block of frames, for :func:`similarity_block`.

    The coarse histograms are :func:`prepare`'s (the same float32 values the direct kernel
    compares); their real DFT over phi is taken in float64 and rounded once to float32.

    Parameters
    ----------
    hist_fine : (n, shells, theta, phi * sub) array_like
        Fine histograms.
    sub : int
        Sub-bins per azimuth bin.
    mean : (1, shells, theta, 1) ndarray, optional
        Subtracted first, as in :func:`prepare` (pass the database's for a block).

    Returns
    -------
    Spectra
    """
    x = prepare(hist_fine, sub, mean).astype(np.float64)  # (sub, n, phi, st)
    sub_, n, phi, st = x.shape
    n_cos, n_sin = phi // 2 + 1, (phi - 1) // 2
    norms = np.einsum("onpk,onpk->on", x, x)
    spec = _real_dft(phi).T @ x  # (sub, n, phi features, st), the DFT along phi
    re = spec[:, :, :n_cos]
    im = np.zeros_like(re)  # sine parts of every frequency, zero at 0 and phi / 2
    im[:, :, 1 : 1 + n_sin] = spec[:, :, n_cos:]
    rows = np.concatenate([re[0], im[0]], axis=2).transpose(1, 0, 2)  # (n_cos, n, 2st)
    # A row [Ar, Ai] times a column [Br, Bi] sums Re(A conj(B)); times [-Bi, Br], Im(A conj(B)).
    real_part = np.concatenate([re, im], axis=3)
    imag_part = np.concatenate([-im[:, :, 1 : 1 + n_sin], re[:, :, 1 : 1 + n_sin]], axis=3)
    cols = np.concatenate([real_part, imag_part], axis=2).transpose(2, 3, 0, 1).reshape(phi, 2 * st, sub_ * n)
    return Spectra(np.ascontiguousarray(rows, np.float32), np.ascontiguousarray(cols, np.float32), norms)


def similarity_block(rows: Spectra, cols: Spectra):
    """Distances and best shifts between two blocks of frames, by cross-correlation over phi.

    For each chunk of rows: ``phi`` products give every pair's correlation spectrum at every
    sub-offset, one product with the inverse DFT (:func:`_inverse_dft`) gives ``-2 a.b`` at
    every roll, and a fused pass (:func:`_reduce_kernel`) adds the norms and takes the
    minimum. Equal to :func:`similarity_block_direct` to float32 rounding.

    Parameters
    ----------
    rows : Spectra
        The reference frames (:func:`spectra`; ``cols`` may be None).
    cols : Spectra
        The frames searched over every rotation, with ``cols``.

    Returns
    -------
    dist : (nI, nJ) float32
        Smallest Euclidean distance over rotations (histogram units); float32 noise is 0.
    shift : (nI, nJ) int16
        The rotation of the column frame, in sub-bins (``0 <= shift < phi * sub``), that
        best matches the row frame.

    Raises
    ------
    ValueError
        ``cols`` was built without its column features.
    """
    if cols.cols is None:
        raise ValueError("cols: a Spectra with its column features (spectra(...), not rows_only())")
    n_i, n_j = rows.norms.shape[1], cols.norms.shape[1]
    dist = np.empty((n_i, n_j), np.float32)
    shift = np.empty((n_i, n_j), np.int16)
    starts = iter(range(0, n_i, ROW_CHUNK))  # shared by the workers: next() is atomic under the GIL

    def work() -> None:
        _correlate_rows(rows, cols, starts, dist, shift)

    pool, cores = _blas_pool()
    workers = min(cores, -(-n_i // ROW_CHUNK))
    if pool is None or workers < 2:
        work()
    else:
        for future in [pool.submit(work) for _ in range(workers)]:
            future.result()
    return dist, shift


def _correlate_rows(rows: Spectra, cols: Spectra, starts, dist: np.ndarray, shift: np.ndarray) -> None:
    """The rows of :func:`similarity_block` from each start that ``starts`` yields, in chunks of
    ``ROW_CHUNK``, into ``dist`` and ``shift``; temporaries of one chunk, reused."""
    assert cols.cols is not None
    n_cos = rows.rows.shape[0]
    n_i = rows.norms.shape[1]
    phi = cols.cols.shape[0]
    sub, n_j = cols.norms.shape
    inv = _inverse_dft(phi)
    reduce_shifts = _reduce_kernel()
    chunk = min(ROW_CHUNK, n_i)
    spectrum = np.empty(phi * chunk * sub * n_j, np.float32)
    cross = np.empty(phi * chunk * sub * n_j, np.float32)
    for i0 in starts:
        k = min(chunk, n_i - i0)
        x = spectrum[: phi * k * sub * n_j].reshape(phi, k, sub * n_j)
        np.matmul(rows.rows[:, i0 : i0 + k], cols.cols[:n_cos], out=x[:n_cos])
        np.matmul(rows.rows[1 : phi - n_cos + 1, i0 : i0 + k], cols.cols[n_cos:], out=x[n_cos:])
        g = cross[: phi * k * sub * n_j].reshape(phi, k * sub * n_j)
        np.matmul(inv, x.reshape(phi, k * sub * n_j), out=g)
        reduce_shifts(
            g.reshape(phi, k, sub, n_j),
            rows.norms[0, i0 : i0 + k],
            cols.norms,
            NOISE,
            dist[i0 : i0 + k],
            shift[i0 : i0 + k],
        )


_POOL: list = []
if hasattr(os, "register_at_fork"):  # a forked child has the pool object but not its threads
    os.register_at_fork(after_in_child=_POOL.clear)


def _blas_pool():
    """``(pool, cores)``: a pool of one thread per core, each running numpy's OpenBLAS
    single-threaded; the pool is None where that cannot be arranged (another BLAS, an OpenBLAS
    before 0.3.27, or one core), and the kernel runs in the calling thread.

    Why: the kernel's products are small (``ROW_CHUNK x 2 * shells * theta`` times
    ``2 * shells * theta x sub * nJ``, ~0.2 ms each), and OpenBLAS's own threads meet at a
    barrier after every call; on a shared machine a descheduled BLAS thread stalls the other
    for a time slice. Measured on the 2-core machine under load: N = 3,072 in 1.05 s against
    1.43 s with BLAS's threads (interleaved runs, medians), and single runs under heavier load
    2-5x slower than the flops. Workers that each run whole chunks, the numba pass included,
    never wait for one another, and ``openblas_set_num_threads_local`` changes only the
    calling thread's BLAS. Concurrent blocks (dask's threads) share the one pool, so threads
    stay one per core.
    """
    if _POOL:
        return _POOL[0]
    pool = None
    setter = _openblas_local_threads()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    if setter is not None and cores > 1:
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(cores, thread_name_prefix="surfanim-similarity", initializer=setter, initargs=(1,))
    _POOL.append((pool, cores))
    return _POOL[0]


def _openblas_local_threads():
    """numpy's bundled OpenBLAS's ``openblas_set_num_threads_local``, or None."""
    import ctypes
    import glob

    # numpy's wheels ship their OpenBLAS in numpy.libs next to the package; loading it again
    # returns the handle numpy already uses.
    for path in sorted(glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "*openblas*"))):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        if hasattr(lib, "openblas_set_num_threads_local"):
            setter = lib.openblas_set_num_threads_local
            setter.argtypes = [ctypes.c_int]
            setter.restype = ctypes.c_int
            return setter
    return None


def _stack_shifts(cols: np.ndarray) -> np.ndarray:
    """``cols : (sub, n, phi, st)`` -> ``(sub * phi * n, phi * st)``: every roll of every offset."""
    sub, n, phi, st = cols.shape
    out = np.empty((sub, phi, n, phi, st), np.float32)
    for o in range(sub):
        for q in range(phi):  # np.roll(cols[o], q, axis=1), as two slice copies
            out[o, q, :, q:] = cols[o, :, : phi - q]
            out[o, q, :, :q] = cols[o, :, phi - q :]
    return out.reshape(sub * phi * n, phi * st)


def similarity_block_direct(rows: np.ndarray, cols: np.ndarray, stacked: np.ndarray | None = None):
    """:func:`similarity_block` by one product per rotation: the reference kernel.

    Every roll of every sub-offset of the column block is stacked (:func:`_stack_shifts`) so
    that one matrix product gives every cross term: ``2 * bins * phi * sub`` flops per pair.

    Parameters
    ----------
    rows : (sub, nI, phi, st) float32
        Prepared histograms (:func:`prepare`); only offset 0 is used (the rows are the
        reference).
    cols : (sub, nJ, phi, st) float32
        Prepared histograms, searched over every rotation.
    stacked : (sub * phi * nJ, phi * st) float32, optional
        Precomputed ``_stack_shifts(cols)``, reused across row blocks.

    Returns
    -------
    dist : (nI, nJ) float32
        Smallest Euclidean distance over rotations (histogram units); float32 noise is 0.
    shift : (nI, nJ) int16
        The rotation of the column frame, in sub-bins (``0 <= shift < phi * sub``), that
        best matches the row frame.
    """
    sub, n_i, phi, st = rows.shape
    n_j = cols.shape[1]
    if stacked is None:
        stacked = _stack_shifts(cols)
    a = rows[0].reshape(n_i, phi * st)
    na = np.einsum("ij,ij->i", a, a, dtype=np.float64)
    nb = np.einsum("onk,onk->on", cols.reshape(sub, n_j, -1), cols.reshape(sub, n_j, -1), dtype=np.float64)
    g = -2.0 * (a @ stacked.T)  # (nI, sub * phi * nJ): one BLAS call for every shift
    dist = np.empty((n_i, n_j), np.float32)
    shift = np.empty((n_i, n_j), np.int16)
    _reduce_kernel()(g.reshape(n_i, sub, phi, n_j).transpose(2, 0, 1, 3), na, nb, NOISE, dist, shift)
    return dist, shift


_REDUCE: dict = {}


def _reduce_kernel():
    """The minimum over shifts, fused in one pass (numba): for each (row i, column j),
    ``D^2 = ||a_i||^2 + ||b_oj||^2 + g[q, i, o, j]`` in float64 (g is ``-2 a.b`` at roll q of
    sub-offset o), smallest over (o, q), written into ``dist`` and ``shift`` (``q * sub + o``)."""
    if _REDUCE:
        return _REDUCE["k"]
    import numba as nb

    # Serial on purpose: numba's worker threads would compete with the BLAS threads that are
    # still spinning after the products. nogil: dask's threads run it side by side.
    @nb.njit(cache=True, nogil=True)
    def reduce_shifts(g, na, nb_, noise, dist, shift):
        phi, n_i, sub, n_j = g.shape
        for i in range(n_i):
            best = np.full(n_j, np.inf)
            arg = np.zeros(n_j, np.int64)
            for o in range(sub):  # o then q, as the direct kernel stacks them: ties resolve alike
                for q in range(phi):
                    row = g[q, i, o]
                    for j in range(n_j):
                        d2 = na[i] + nb_[o, j] + row[j]
                        if d2 < best[j]:
                            best[j] = d2
                            arg[j] = q * sub + o  # shift in sub-bins
            for j in range(n_j):
                floor = noise * (na[i] + nb_[0, j])
                dist[i, j] = np.sqrt(best[j]) if best[j] > floor else 0.0
                shift[i, j] = arg[j]

    _REDUCE["k"] = reduce_shifts
    return reduce_shifts


def block_ranges(n: int, block: int) -> list[tuple[int, int]]:
    """Half-open ``(start, stop)`` ranges of at most ``block`` frames covering ``range(n)``.

    Parameters
    ----------
    n : int
        Frame count.
    block : int
        Block size, frames, positive.

    Returns
    -------
    list of (int, int)
    """
    return [(s, min(s + block, n)) for s in range(0, n, block)]


def similarity_matrix(
    hist_fine: np.ndarray, sub: int, *, block: int = 1024, out_dist=None, out_shift=None, progress=None
):
    """The full symmetric matrix, computed in blocks (upper triangle, mirrored).

    Each block is :func:`similarity_block` (cross-correlation over phi). The row features of
    every block are kept for the later column blocks (``(phi // 2 + 1) * 2 * shells * theta``
    float32 per frame, about half the histograms' size at the defaults), the column features
    for one block at a time (``sub * phi * 2 * shells * theta`` per frame), so memory is the
    histograms, about half their size again, and a block's temporaries (about 60 MB for
    blocks of 1,024 at the defaults).

    Parameters
    ----------
    hist_fine : (N, shells, theta, phi * sub) float32
        Fine histograms of every frame (:func:`~surfanim.shape.histogram.database_histograms`).
    sub : int
        Sub-bins per azimuth bin.
    block : int
        Block size, frames (best a multiple of the chunks of ``out_dist``/``out_shift``).
    out_dist, out_shift : (N, N) array_like, optional
        Float32 and int16 arrays to write into (e.g. zarr arrays of the store, for databases
        that do not fit in memory); numpy arrays by default.
    progress : callable, optional
        ``progress(done, total)`` after each block.

    Returns
    -------
    dist : (N, N) float32
        ``dist[r, s]`` is c(r, s), in histogram units (fractions of the mean frame volume);
        zero on the diagonal.
    shift : (N, N) int16
        ``shift[r, s]`` is the rotation of frame s, in sub-bins of ``360 / (phi * sub)``
        degrees, that best matches frame r (``shift[s, r] = -shift[r, s]`` mod phi*sub).
    """
    return _upper_triangle(
        hist_fine, sub, block, out_dist, out_shift, progress, spectra, Spectra.rows_only, similarity_block
    )


def similarity_matrix_direct(
    hist_fine: np.ndarray, sub: int, *, block: int = 1024, out_dist=None, out_shift=None, progress=None
):
    """:func:`similarity_matrix` by one product per rotation (:func:`similarity_block_direct`).

    The reference for the correlation kernel, and the benchmarks' measure of what it saves;
    about seven times the flops. Same parameters and results (to float32 rounding; ties
    between shifts may resolve differently).
    """

    def direct(rows: np.ndarray, cols: tuple[np.ndarray, np.ndarray]):
        return similarity_block_direct(rows, cols[0], cols[1])

    def prepare_block(h: np.ndarray, sub_: int, mean: np.ndarray):
        p = prepare(h, sub_, mean)
        return p, _stack_shifts(p)

    return _upper_triangle(hist_fine, sub, block, out_dist, out_shift, progress, prepare_block, lambda c: c[0], direct)


def _upper_triangle(
    hist_fine,
    sub: int,
    block: int,
    out_dist,
    out_shift,
    progress,
    features: Callable,
    as_rows: Callable,
    kernel: Callable,
):
    """The block loop shared by both kernels: ``features(h, sub, mean)`` of each column block,
    ``as_rows`` of it kept for the later column blocks, ``kernel(rows, cols) -> (d, s)``."""
    n, _, _, fine = hist_fine.shape
    mean = rotation_invariant_mean(hist_fine)
    dist = out_dist if out_dist is not None else np.zeros((n, n), np.float32)
    shift = out_shift if out_shift is not None else np.zeros((n, n), np.int16)
    ranges = block_ranges(n, block)
    done, total = 0, len(ranges) * (len(ranges) + 1) // 2
    rows: list = []
    for jb, (j0, j1) in enumerate(ranges):
        cols = features(hist_fine[j0:j1], sub, mean)
        rows.append(as_rows(cols))
        for ib, (i0, i1) in enumerate(ranges[: jb + 1]):
            d, s = kernel(rows[ib], cols)
            write_block(dist, shift, d, s, i0, i1, j0, j1, fine)
            done += 1
            if progress is not None:
                progress(done, total)
    return dist, shift


def write_block(dist, shift, d, s, i0, i1, j0, j1, fine: int) -> None:
    """Write block (I, J) and its mirror (J, I); the diagonal is exactly zero.

    A diagonal block (``i0 == j0``) is first made symmetric in place, its upper triangle the
    reference.

    Parameters
    ----------
    dist, shift : (N, N) array_like
        The float32 and int16 matrices written into (numpy or zarr).
    d, s : (nI, nJ) ndarray
        The block's distances and shifts (:func:`similarity_block`).
    i0, i1, j0, j1 : int
        Row and column ranges of the block, half-open.
    fine : int
        Sub-bins per full turn, ``phi * sub``: a mirrored shift is ``-s mod fine``.
    """
    if i0 == j0:
        np.fill_diagonal(d, 0.0)
        np.fill_diagonal(s, 0)
        # Keep the block symmetric: the upper triangle is the reference.
        iu = np.triu_indices(i1 - i0, 1)
        d[iu[1], iu[0]] = d[iu]
        s[iu[1], iu[0]] = (-s[iu]) % fine
        dist[i0:i1, j0:j1] = d
        shift[i0:i1, j0:j1] = s
        return
    dist[i0:i1, j0:j1] = d
    shift[i0:i1, j0:j1] = s
    dist[j0:j1, i0:i1] = d.T
    shift[j0:j1, i0:i1] = ((-s) % fine).T


def shift_to_angle(shift: np.ndarray, fine: int) -> np.ndarray:
    """Sub-bin shifts to rotation angles about y.

    Parameters
    ----------
    shift : array_like of int
        Shifts in sub-bins, ``0 <= shift < fine``.
    fine : int
        Sub-bins per full turn, ``phi * sub``.

    Returns
    -------
    ndarray of float64
        Radians in (-pi, pi], same shape as ``shift``.
    """
    a = np.asarray(shift, np.float64) * (2 * np.pi / fine)
    return np.where(a > np.pi, a - 2 * np.pi, a)


def pair_angle(shift, fine: int, heading_row, heading_col) -> np.ndarray:
    """Rotations about y that best align column frames with row frames.

    The histograms are of frames turned to their canonical headings
    (:func:`~surfanim.shape.histogram.frame_heading`), so the rotation that takes column
    frame s onto row frame r is the searched shift plus ``heading[r] - heading[s]``.

    Parameters
    ----------
    shift : array_like of int
        Best shifts in sub-bins (:func:`similarity_matrix`), ``0 <= shift < fine``.
    fine : int
        Sub-bins per full turn, ``phi * sub``.
    heading_row, heading_col : array_like of float
        Canonical headings of the row and column frames, radians, broadcast against
        ``shift`` (e.g. ``h[:, None]`` and ``h[None, :]`` for a whole matrix).

    Returns
    -------
    ndarray of float64
        Radians in (-pi, pi], the broadcast shape.
    """
    a = shift_to_angle(shift, fine) + np.asarray(heading_row, np.float64) - np.asarray(heading_col, np.float64)
    return np.pi - np.mod(np.pi - a, 2 * np.pi)  # wrapped to (-pi, pi]


def database_similarity(db, histogram, block: int = 1024):
    """The similarity of every pair of frames of an in-memory database, from its histograms
    (what the front door's :func:`surfanim.similarity` and the in-memory graph both use).

    Parameters
    ----------
    db : Database
        The sequences, in memory, of one frame rate.
    histogram : HistogramParams
        Shape histogram bins and the rotation search step.
    block : int
        Frames per block of the matrix product.

    Returns
    -------
    dist : (N, N) float32
    shift : (N, N) int
        The best coarse shift of each pair.
    fine : int
        Fine azimuth bins (``hist.shape[3]``), for :func:`pair_angle`.
    headings : (N,) float64
        Each frame's canonical heading, radians.

    Raises
    ------
    InputError
        The database is empty, or its sequences differ in frame rate.
    """
    from surfanim.data.timing import common_rate
    from surfanim.errors import InputError
    from surfanim.shape.histogram import database_histograms

    if not len(db):
        raise InputError("the database has no sequences")
    common_rate({s.name: s.fps for s in db})
    hist, _, _, headings = database_histograms(db, histogram)
    dist, shift = similarity_matrix(hist, histogram.sub, block=block)
    return dist, shift, hist.shape[3], headings
