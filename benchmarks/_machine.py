"""The machine's own reference speed, measured in the same run as each benchmark."""

from __future__ import annotations

import os
import platform
import time

import numpy as np


def matmul_gflops(n: int = 2048, repeats: int = 5) -> float:
    """Best-of float32 matrix-product rate (GFLOP/s) with this numpy's BLAS."""
    rng = np.random.default_rng(0)
    a = rng.random((n, n), dtype=np.float32)
    b = rng.random((n, n), dtype=np.float32)
    a @ b
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t)
    return 2 * n**3 / best / 1e9


def describe() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"


def header(title: str) -> None:
    print(f"# {title}")
    print(f"machine: {describe()}")
    print(f"reference: float32 matmul {matmul_gflops():.1f} GFLOP/s")
