"""Blending speed and quality: non-linear blend time at ~10k and ~40k vertices (inputs
decomposed once, as in a time-warped sequence; and from scratch), factorisation time, hybrid
blends per second, and the hybrid's error against the full blend by sample count.

Run: python benchmarks/bench_blend.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import header  # noqa: E402

from surfanim.blend.nonlinear import HybridBlender, NonlinearBlender, linear_blend  # noqa: E402
from surfanim.studio import build_studio  # noqa: E402


def bench(n_vertices: int):
    db = build_studio(n_vertices=n_vertices, motions=["walk", "jog"])
    a, b = db["walk"].vertices[10], db["jog"].vertices[7]
    faces = db["walk"].faces
    t = time.perf_counter()
    blender = NonlinearBlender(db["walk"].vertices[0], faces)
    t_factor = time.perf_counter() - t
    meshes = np.stack([a, b])
    quats, stretch = blender.decompose(meshes)
    lin = linear_blend(meshes, [0.5, 0.5])
    blender.blend_decomposed(quats, stretch, [0.5, 0.5], lin)
    reps = 20
    t = time.perf_counter()
    for k in range(reps):
        w = k / (reps - 1)
        blender.blend_decomposed(quats, stretch, np.array([1 - w, w]), linear_blend(meshes, [1 - w, w]))
    t_blend = (time.perf_counter() - t) / reps
    t = time.perf_counter()
    for _ in range(5):
        blender.blend(meshes, [0.3, 0.7])
    t_full = (time.perf_counter() - t) / 5
    hybrid = HybridBlender(blender, meshes, samples=9)
    t = time.perf_counter()
    n = 2000
    for k in range(n):
        hybrid.blend((k % 100) / 99)
    rate = n / (time.perf_counter() - t)
    print(f"{len(a)} vertices, {len(faces)} faces ({blender.backend}): factorise {t_factor * 1000:.0f} ms | "
          f"non-linear blend {t_blend * 1000:.1f} ms (inputs decomposed), {t_full * 1000:.1f} ms from scratch | "
          f"hybrid {rate:.0f} blends/s")
    probes = np.linspace(0.05, 0.95, 10)
    exact = [blender.blend_decomposed(quats, stretch, np.array([1 - w, w]), linear_blend(meshes, [1 - w, w])) for w in probes]
    errs = []
    for k in (2, 3, 5, 9, 17):
        h = HybridBlender(blender, meshes, samples=k)
        errs.append((k, max(float(np.abs(h.blend(w) - x).max()) for w, x in zip(probes, exact))))
    print("  hybrid max vertex error vs full non-linear blend (mm): " + ", ".join(f"{k} samples {e * 1000:.2f}" for k, e in errs))


if __name__ == "__main__":
    header("blending")
    bench(10000)
    bench(40000)
