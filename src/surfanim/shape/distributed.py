"""The similarity matrix as dask tasks: one task per block of the upper triangle, each
reading its rows and columns of histograms from the store and writing its block (and the
mirrored one) straight into the store's chunks. Blocks are whole chunks, so concurrent
writers never share one. Runs on dask's local threaded scheduler or on a dask.distributed
cluster (``scheduler="tcp://host:port"``); the block kernel (cross-correlation over phi,
:func:`~surfanim.shape.similarity.similarity_block`) is the in-process one, so the numbers
are the same.
"""

from __future__ import annotations

import numpy as np

from surfanim.shape.similarity import block_ranges, similarity_block, spectra, write_block


def _block_task(hist_path: str, out_path: str, mean: np.ndarray, sub: int, i0: int, i1: int, j0: int, j1: int) -> int:
    import zarr

    hist = zarr.open_array(f"{hist_path}/hist", mode="r")
    out = zarr.open_group(out_path, mode="r+")
    fine = hist.shape[3]
    rows = spectra(np.asarray(hist[i0:i1]), sub, mean)
    cols = rows if i0 == j0 else spectra(np.asarray(hist[j0:j1]), sub, mean)
    d, s = similarity_block(rows, cols)
    write_block(out["dist"], out["shift"], d, s, i0, i1, j0, j1, fine)
    return (i1 - i0) * (j1 - j0)


def similarity_dask(
    hist_path: str,
    out_path: str,
    mean: np.ndarray,
    sub: int,
    n: int,
    block: int,
    scheduler: str = "threads",
    progress=None,
) -> None:
    """Fill ``out_path``'s ``dist`` and ``shift`` arrays (chunks of ``block``) with dask.

    One task per block of the upper triangle; each writes its block and the mirrored one.

    Parameters
    ----------
    hist_path : str
        Folder of the zarr group holding ``hist : (N, shells, theta, phi * sub) float32``.
    out_path : str
        Folder of the zarr group holding ``dist : (N, N) float32`` and ``shift : (N, N)
        int16``, chunked ``(block, block)``.
    mean : (1, shells, theta, 1) float64
        :func:`~surfanim.shape.similarity.rotation_invariant_mean` of all the histograms, so
        every block is centred alike.
    sub : int
        Sub-bins per azimuth bin.
    n : int
        Frame count ``N``.
    block : int
        Block size, frames: the chunk size of ``dist`` and ``shift``.
    scheduler : str
        ``"threads"``, ``"sync"`` or ``"processes"`` (dask's local schedulers) or the address
        of a dask.distributed scheduler (``"tcp://host:port"``).
    progress : callable, optional
        ``progress(done, total)`` after each finished block.
    """
    import dask

    tasks = [
        dask.delayed(_block_task, pure=False)(hist_path, out_path, mean, sub, i0, i1, j0, j1)
        for jb, (j0, j1) in enumerate(block_ranges(n, block))
        for (i0, i1) in block_ranges(n, block)[: jb + 1]
    ]
    if scheduler in ("threads", "sync", "processes"):
        from dask.callbacks import Callback

        done = [0]

        class _Progress(Callback):  # one tick per finished block task
            def _posttask(self, key, result, dsk, state, worker_id):
                if progress is not None and isinstance(result, int):
                    done[0] += 1
                    progress(done[0], len(tasks))

        with _Progress():
            dask.compute(*tasks, scheduler=scheduler)
    else:
        from distributed import Client, as_completed

        with Client(scheduler) as client:
            futures = client.compute(tasks)
            for k, _ in enumerate(as_completed(futures), 1):
                if progress is not None:
                    progress(k, len(tasks))
