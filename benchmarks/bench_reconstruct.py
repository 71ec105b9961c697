"""Reconstruction speed: frames/s of ``reconstruct_frame`` on the studio's 10k-vertex
character at 1 cm voxels (goal: well under a second a frame), with the error against the
truth at each voxel size.

Run: python benchmarks/bench_reconstruct.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import header  # noqa: E402
from surfanim.shape.reconstruct import reconstruct_frame  # noqa: E402
from surfanim.studio import build_studio  # noqa: E402

if __name__ == "__main__":
    header("reconstruct")
    walk = build_studio(n_vertices=10000, motions=["walk"])["walk"]
    faces = walk.faces
    reconstruct_frame(walk.vertices[0], faces, 0.03)  # compile the kernels
    for voxel in (0.03, 0.02, 0.01):
        frames = range(0, walk.n_frames, 10)
        t = time.perf_counter()
        made = [reconstruct_frame(walk.vertices[i], faces, voxel) for i in frames]
        dt = (time.perf_counter() - t) / len(made)
        d = np.concatenate(
            [
                np.linalg.norm(tr.points(walk.vertices[i], faces) - v, axis=1)
                for i, (v, _, tr) in zip(frames, made, strict=True)
            ]
        )
        n = np.mean([len(v) for v, _, _ in made])
        print(
            f"{walk.n_vertices} vertices at {voxel * 100:g} cm: {1 / dt:.1f} frames/s ({dt * 1000:.0f} ms, "
            f"{n:.0f} vertices made); error to the truth mean {d.mean() * 1000:.2f} mm, "
            f"95 % {np.percentile(d, 95) * 1000:.2f} mm, max {d.max() * 1000:.2f} mm"
        )
