"""Studio generation time (goal: under a minute) at several vertex counts.

Run: python benchmarks/bench_studio.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _machine import header  # noqa: E402
from surfanim.studio import build_studio  # noqa: E402

if __name__ == "__main__":
    header("studio")
    for n in (5000, 10000, 20000):
        t = time.perf_counter()
        db = build_studio(n_vertices=n)
        dt = time.perf_counter() - t
        print(
            f"{db.metadata['studio']['vertices']} vertices: {len(db)} motions, {db.n_frames} frames in {dt:.1f} s "
            f"({db.n_frames / dt:.0f} frames/s)"
        )
    t = time.perf_counter()
    db = build_studio(n_vertices=10000, remesh=True)
    print(f"--remesh at 10k: {time.perf_counter() - t:.1f} s")
