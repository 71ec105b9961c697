"""Ingest throughput: the Vlasic samba OBJ folder (frames/s) and the RobotExpressive GLB.

Run: python benchmarks/bench_ingest.py   (reads ../shared/data; skips what is absent)
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _machine import header  # noqa: E402
from surfanim.data.store import Store  # noqa: E402
from surfanim.io.ingest import read_source  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def bench(label: str, src: Path, **kwargs) -> None:
    if not src.exists():
        print(f"{label}: skipped ({src} absent)")
        return
    t = time.perf_counter()
    seqs = read_source(src, **kwargs)
    t_read = time.perf_counter() - t
    frames = sum(s.n_frames for s in seqs)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        Store.create(Path(tmp) / "db").write_sequences(seqs)
        t_store = time.perf_counter() - t
    vertices = seqs[0].n_vertices
    print(
        f"{label}: {len(seqs)} sequences, {frames} frames, {vertices} vertices | "
        f"parse {frames / t_read:.1f} frames/s ({t_read:.2f} s) | store write {frames / t_store:.1f} frames/s ({t_store:.2f} s) | "
        f"total {frames / (t_read + t_store):.1f} frames/s"
    )


if __name__ == "__main__":
    header("ingest")
    bench("samba OBJ folder", DATA / "vlasic_samba")
    bench("RobotExpressive GLB (bake at 25 fps)", DATA / "robot_expressive" / "RobotExpressive.glb", fps=25)
    bench("Fox GLB (bake at 25 fps)", DATA / "fox" / "Fox.glb", fps=25)
