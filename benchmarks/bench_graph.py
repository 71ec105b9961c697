"""Surface Motion Graph construction speed.

- histograms: frames/s on 10k-vertex meshes (one core);
- similarity matrix for N = 5,000 and 20,000 frames (cross-correlation over phi) against the
  direct kernel's 40 shifted products alone at the machine's own float32 matrix-product rate
  (measured just before and after, in the same run) and as one timed GEMM at their shapes,
  and against what a user would write instead (scipy's cdist once per rotation, timed on a
  sample);
- transitions for N = 20,000;
- time and peak memory of the out-of-core path (store, zarr) for N = 50,000 (``--big``, in a
  fresh process so the peak is its own; several minutes), or ``--big N``.

Run: python benchmarks/bench_graph.py [--big [N]]
"""

from __future__ import annotations

import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import header, matmul_gflops  # noqa: E402
from surfanim.graph.transitions import TransitionParams, find_transitions  # noqa: E402
from surfanim.shape.histogram import frame_histogram  # noqa: E402
from surfanim.shape.similarity import _stack_shifts, prepare, similarity_matrix, similarity_matrix_direct  # noqa: E402
from surfanim.studio import build_studio  # noqa: E402

SHELLS, THETA, PHI, SUB = 5, 10, 20, 2
BINS = SHELLS * THETA * PHI


def synthetic_histograms(n: int, seed: int = 0) -> np.ndarray:
    """Smoothly varying random histograms (a random walk through pose space), float32."""
    rng = np.random.default_rng(seed)
    base = rng.random((SHELLS, THETA, PHI * SUB)).astype(np.float32)
    out = np.empty((n, SHELLS, THETA, PHI * SUB), np.float32)
    out[0] = base
    for i in range(1, n):
        step = rng.normal(0, 0.02, base.shape).astype(np.float32)
        out[i] = np.abs(0.98 * out[i - 1] + 0.02 * base + step)
    return out


def bench_histograms():
    seq = build_studio(n_vertices=10000, motions=["walk"])["walk"]
    frame_histogram(seq.vertices[0], seq.faces, radius=1.0, voxel=0.0245, shells=5, theta=10, phi_fine=40)
    t = time.perf_counter()
    for v in seq.vertices:
        frame_histogram(v, seq.faces, radius=1.0, voxel=0.0245, shells=5, theta=10, phi_fine=40)
    dt = time.perf_counter() - t
    print(
        f"histograms: {seq.n_vertices} vertices, voxel 2.45 cm: {seq.n_frames / dt:.0f} frames/s on one core "
        f"({dt / seq.n_frames * 1000:.1f} ms/frame)"
    )


def matmul_time(n: int, flops_rate: float) -> float:
    """Seconds the BLAS needs for the direct kernel's products alone: the symmetric half of
    N x N x bins x shifts multiply-adds."""
    return (n * n / 2) * BINS * PHI * SUB * 2 / (flops_rate * 1e9)


def correlation_flops(n: int) -> float:
    """Flops of the cross-correlation kernel's products (symmetric half): per pair and
    sub-offset, phi products over 2 * shells * theta values and a phi x phi inverse DFT."""
    return (n * n / 2) * SUB * PHI * (4 * SHELLS * THETA + 2 * PHI)


def bench_similarity(n: int, direct_in_full: bool = False):
    """The similarity matrix against the direct kernel's products, timed in the same run.

    The machine is shared, so its speed drifts during a run: one block of the direct kernel's
    products is timed every ~1/20 of the run (excluded from the similarity's time), and their
    median times the blocks is the direct products' own time under the same conditions.
    """
    h = synthetic_histograms(n)
    similarity_matrix(h[:64], SUB)  # compile the numba pass outside the timing
    p = prepare(h[:1024], SUB)
    st = _stack_shifts(p)
    a = p[0].reshape(1024, -1)
    a @ st.T
    samples: list[float] = []

    def sample(done: int, total: int) -> None:
        if done % max(1, total // 20) == 0:
            t = time.perf_counter()
            a @ st.T
            samples.append(time.perf_counter() - t)

    rate0 = matmul_gflops()
    t = time.perf_counter()
    similarity_matrix(h, SUB, block=1024, progress=sample)
    dt = time.perf_counter() - t - sum(samples)
    rate1 = matmul_gflops()
    rate = (rate0 + rate1) / 2
    blocks = (n / 1024) ** 2 / 2
    direct = float(np.median(samples)) * blocks
    ideal = matmul_time(n, rate)
    print(
        f"similarity N={n}: {dt:.1f} s | direct kernel's 40 shifted products alone, timed at their shapes "
        f"during the run ({len(samples)} blocks, median x {blocks:.0f}): {direct:.1f} s (ratio {dt / direct:.2f}) "
        f"| the same at the 2048^2 rate {rate:.0f} GFLOP/s ({rate0:.0f} before, {rate1:.0f} after): {ideal:.1f} s "
        f"(ratio {dt / ideal:.2f}) | correlation kernel's own products {correlation_flops(n) / 1e9:.0f} GFLOP "
        f"({correlation_flops(n) / (rate * 1e9):.1f} s at that rate)"
    )
    if direct_in_full:
        t = time.perf_counter()
        similarity_matrix_direct(h, SUB, block=1024)
        dd = time.perf_counter() - t
        print(f"  the direct kernel in full, same N: {dd:.1f} s (correlation / direct {dt / dd:.2f})")
    return h


def bench_cdist(h: np.ndarray, n_full: int):
    from scipy.spatial.distance import cdist

    from surfanim.shape.histogram import coarse

    sample = 1000
    x = coarse(h[:sample], SUB).reshape(sample, -1)
    t = time.perf_counter()
    best = np.full((sample, sample), np.inf)
    for s in range(PHI * SUB):
        rolled = coarse(np.roll(h[:sample], s, axis=-1), SUB).reshape(sample, -1)
        np.minimum(best, cdist(x, rolled), out=best)
    dt = time.perf_counter() - t
    print(
        f"  cdist once per rotation (what a user would write), {sample}^2 sample: {dt:.1f} s "
        f"-> {dt * (n_full / sample) ** 2:.0f} s at N={n_full}"
    )


def bench_transitions(n: int, sequences: int, kind: str = "smooth"):
    """C from a random walk through an 8-D pose space (smooth along diagonals, as real
    similarity matrices are), or white noise (the worst case: a local minimum every few cells)."""
    from scipy.spatial.distance import cdist

    rng = np.random.default_rng(1)
    if kind == "smooth":
        walk = np.cumsum(rng.normal(0, 0.05, (n, 8)), axis=0) % 1.0
        feats = np.concatenate([np.sin(2 * np.pi * walk), np.cos(2 * np.pi * walk)], axis=1)
        dist = cdist(feats, feats).astype(np.float32)
    else:
        dist = rng.random((n, n), dtype=np.float32)
        dist = (dist + dist.T) / 2
    shift = np.zeros((n, n), np.int16)
    per = n // sequences
    offsets = np.arange(0, n + 1, per)
    names = [f"s{i}" for i in range(sequences)]
    t = time.perf_counter()
    trans = find_transitions(dist, shift, offsets, names, TransitionParams(), PHI * SUB)
    dt = time.perf_counter() - t
    print(f"transitions N={n} ({sequences} sequences, L 2..10, top 4, {kind} C): {dt:.1f} s, {len(trans)} transitions")


def bench_big(n: int):
    """Out-of-core similarity through the store at N frames; peak memory of this process."""
    import zarr

    h = synthetic_histograms(n)
    with tempfile.TemporaryDirectory() as tmp:
        g = zarr.open_group(tmp, mode="w")
        dist = g.create_array("dist", shape=(n, n), dtype="float32", chunks=(1024, 1024))
        shift = g.create_array("shift", shape=(n, n), dtype="int16", chunks=(1024, 1024))
        t = time.perf_counter()
        similarity_matrix(h, SUB, block=1024, out_dist=dist, out_shift=shift)
        dt = time.perf_counter() - t
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
    rate = matmul_gflops()
    print(
        f"similarity N={n} out of core (zarr, 1024 blocks): {dt:.0f} s, peak memory {peak:.2f} GB "
        f"(direct kernel's products alone at {rate:.0f} GFLOP/s, measured after: {matmul_time(n, rate):.0f} s)"
    )


def _big_n() -> int:
    flag = "--big-only" if "--big-only" in sys.argv else "--big"
    rest = sys.argv[sys.argv.index(flag) + 1 :]
    return int(rest[0]) if rest and rest[0].isdigit() else 50000


if __name__ == "__main__":
    if "--big-only" in sys.argv:
        header(f"similarity N = {_big_n():,} out of core")
        bench_big(_big_n())
        sys.exit()
    header("Surface Motion Graph construction")
    bench_histograms()
    h5 = bench_similarity(5000, direct_in_full=True)
    bench_cdist(h5, 5000)
    bench_similarity(20000)
    bench_transitions(20000, 40, "smooth")
    bench_transitions(20000, 40, "noise")
    if "--big" in sys.argv:  # a fresh process: the peak memory is the out-of-core path's own
        subprocess.run([sys.executable, __file__, "--big-only", str(_big_n())], check=True)
