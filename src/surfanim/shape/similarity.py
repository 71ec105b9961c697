"""The rotation-invariant shape similarity matrix (chapter Eq. 16.12).

c(r, s) = min over rotations about y of || H(M_r) - H(M_s rotated) ||, for every pair of the
N frames of a database, with the minimising rotation. Rotations are searched in steps of one
histogram sub-bin: a shift by ``q * sub + o`` sub-bins is the coarse histogram at sub-offset
``o`` rolled by ``q`` bins. With ||a - b||^2 = ||a||^2 + ||b||^2 - 2 a.b, every shift of a
column block is one slice of a single matrix product against the stacked, rolled column
block, so the whole matrix costs about ``N^2 * bins * shifts`` flops of BLAS (the symmetric
half), in blocks that bound memory and map onto store chunks. The same block kernel runs in
process (:func:`similarity_matrix`) and as dask tasks (:mod:`surfanim.shape.distributed`).

Numerical note: products are float32 (the machine's fast path). Histograms are centred on a
rotation-invariant mean first, which keeps the cancellation in the expansion small; squared
distances below ``1e-6`` of the squared norms are float32 noise and are reported as 0.
"""

from __future__ import annotations

import numpy as np

from surfanim.shape.histogram import coarse

NOISE = 1e-6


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
    return np.asarray(hist_fine, np.float64).mean(axis=(0, 3), keepdims=True)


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


def _stack_shifts(cols: np.ndarray) -> np.ndarray:
    """``cols : (sub, n, phi, st)`` -> ``(sub * phi * n, phi * st)``: every roll of every offset."""
    sub, n, phi, st = cols.shape
    out = np.empty((sub, phi, n, phi, st), np.float32)
    for o in range(sub):
        for q in range(phi):  # np.roll(cols[o], q, axis=1), as two slice copies
            out[o, q, :, q:] = cols[o, :, : phi - q]
            out[o, q, :, :q] = cols[o, :, phi - q :]
    return out.reshape(sub * phi * n, phi * st)


def similarity_block(rows: np.ndarray, cols: np.ndarray, stacked: np.ndarray | None = None):
    """Distances and best shifts between two blocks of prepared histograms.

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
    g = a @ stacked.T  # (nI, sub * phi * nJ): one BLAS call for every shift
    return _reduce_kernel()(g.reshape(n_i, sub, phi, n_j), na, nb, NOISE)


_REDUCE: dict = {}


def _reduce_kernel():
    """The minimum over shifts, fused in one pass over the products (numba): for each
    (row, column), D^2 = ||a||^2 + ||b_o||^2 - 2 g[o, q] in float64, smallest over (o, q)."""
    if _REDUCE:
        return _REDUCE["k"]
    import numba as nb

    # Serial on purpose: it is ~2 % of the block's time, and numba's worker threads would
    # compete with the BLAS threads that are still spinning after the product.
    @nb.njit(cache=True)
    def reduce_shifts(g, na, nb_, noise):
        n_i, sub, phi, n_j = g.shape
        dist = np.empty((n_i, n_j), np.float32)
        shift = np.empty((n_i, n_j), np.int16)
        for i in range(n_i):
            best = np.full(n_j, np.inf)
            arg = np.zeros(n_j, np.int64)
            for o in range(sub):
                for q in range(phi):
                    row = g[i, o, q]
                    for j in range(n_j):
                        d2 = na[i] + nb_[o, j] - 2.0 * row[j]
                        if d2 < best[j]:
                            best[j] = d2
                            arg[j] = q * sub + o  # shift in sub-bins
            for j in range(n_j):
                floor = noise * (na[i] + nb_[0, j])
                dist[i, j] = np.sqrt(best[j]) if best[j] > floor else 0.0
                shift[i, j] = arg[j]
        return dist, shift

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
    prepared = prepare(hist_fine, sub)
    n = prepared.shape[1]
    fine = prepared.shape[2] * sub
    dist = out_dist if out_dist is not None else np.zeros((n, n), np.float32)
    shift = out_shift if out_shift is not None else np.zeros((n, n), np.int16)
    ranges = block_ranges(n, block)
    done, total = 0, len(ranges) * (len(ranges) + 1) // 2
    for jb, (j0, j1) in enumerate(ranges):
        cols = prepared[:, j0:j1]
        stacked = _stack_shifts(cols)
        for i0, i1 in ranges[: jb + 1]:
            d, s = similarity_block(prepared[:, i0:i1], cols, stacked)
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
