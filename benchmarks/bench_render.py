"""Render throughput at 640x480: frames/s of the offscreen renderer alone, and of the full
MP4 path (render + H.264 encode), on the studio walk and on the samba capture.

Run: python benchmarks/bench_render.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _machine import header  # noqa: E402
from surfanim.io.ingest import read_source  # noqa: E402
from surfanim.render.camera import camera_path  # noqa: E402
from surfanim.render.gl import OffscreenRenderer  # noqa: E402
from surfanim.render.video import render_frame, render_sequence  # noqa: E402
from surfanim.studio import build_studio  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def bench(label, seq, renderer):
    renderer.set_texture(seq.texture)
    eyes, targets = camera_path(seq.centroids(), seq.bounds(), aspect=renderer.width / renderer.height, fps=seq.fps)
    renderer.render(seq.frame_vertices(0), seq.frame_faces(0), eyes[0], targets[0])
    t = time.perf_counter()
    for i in range(seq.n_frames):
        render_frame(renderer, seq, i, eyes[i], targets[i])
    only = seq.n_frames / (time.perf_counter() - t)
    with tempfile.TemporaryDirectory() as tmp:
        stats = render_sequence(seq, Path(tmp) / "v.mp4", renderer=renderer)
    print(
        f"{label}: {seq.n_frames} frames, {seq.n_vertices} vertices | render {only:.1f} frames/s | "
        f"render + H.264 {stats['fps']:.1f} frames/s"
    )


if __name__ == "__main__":
    header("render 640x480")
    r = OffscreenRenderer(640, 480)
    print(f"OpenGL: {r.renderer_name}")
    bench("studio walk (textured)", build_studio(motions=["walk"])["walk"], r)
    samba = DATA / "vlasic_samba"
    if samba.exists():
        bench("samba capture (untextured)", read_source(samba)[0], r)
    r.release()
