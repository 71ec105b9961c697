"""``surfanim demo``: the whole pipeline on the built-in studio.

For now: studio -> store -> a contact sheet (PNG) and one MP4 per motion. Later stages add
the motion graph, synthesis, parametric control and video textures.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np


def _label(img: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im)
    draw.rectangle([0, 0, im.width, 16], fill=(255, 255, 255))
    draw.text((4, 2), text, fill=(20, 20, 20))
    return np.asarray(im)


def truth_summary(truth: dict) -> str:
    parts = [truth.get("motion", "")]
    if truth.get("speed"):
        parts.append(f"{truth['speed']:.1f} m/s")
    if truth.get("turn_rate_deg_s"):
        parts.append(f"turn {truth['turn_rate_deg_s']:+.0f} deg/s")
    if "jump_length" in truth:
        parts.append(f"length {truth['jump_length']:.2f} m, height {truth['jump_height']:.2f} m")
    return ", ".join(p for p in parts if p)


def contact_sheet(db, renderer, *, columns: int = 6) -> np.ndarray:
    """One row per sequence, ``columns`` frames evenly spread over it."""
    from surfanim.render.video import render_stills

    rows = []
    for seq in db:
        frames = np.linspace(0, seq.n_frames - 1, columns).round().astype(int)
        tiles = render_stills(seq, [int(f) for f in frames], renderer)
        truth = seq.metadata.get("ground_truth", {})
        tiles[0] = _label(tiles[0], f"{seq.name}: {truth_summary(truth)}")
        for k, f in enumerate(frames[1:], 1):
            tiles[k] = _label(tiles[k], f"frame {f}")
        rows.append(np.concatenate(tiles, axis=1))
    return np.concatenate(rows, axis=0)


def run_demo(out: Path, *, vertices: int = 10000, width: int = 640, height: int = 480) -> dict:
    from PIL import Image

    from surfanim.data.store import save_database
    from surfanim.progress import bar
    from surfanim.render.gl import OffscreenRenderer
    from surfanim.render.video import render_sequence
    from surfanim.studio import build_studio

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    from surfanim.studio.motions import motion_library

    with bar(len(motion_library()), "studio", unit="motion") as step:
        db = build_studio(n_vertices=vertices, progress=step)
    store_path = out / "studio"
    save_database(db, store_path)
    t_studio = time.perf_counter() - t0
    print(f"[1/3] studio: {len(db)} motions, {db.n_frames} frames, {db.metadata['studio']['vertices']} vertices "
          f"-> {store_path} ({t_studio:.1f} s)")

    thumbs = OffscreenRenderer(256, 192)
    sheet = contact_sheet(db, thumbs)
    thumbs.release()
    Image.fromarray(sheet).save(out / "contact_sheet.png")
    print(f"[2/3] contact sheet -> {out / 'contact_sheet.png'}")

    renderer = OffscreenRenderer(width, height)
    videos = out / "videos"
    stats = {}
    with bar(db.n_frames, "render") as step:
        done = 0
        for seq in db:
            s = render_sequence(seq, videos / f"{seq.name}.mp4", renderer=renderer,
                                progress=lambda i, n, base=done: step(base + i))
            done += seq.n_frames
            stats[seq.name] = s
    total = sum(s["seconds"] for s in stats.values())
    print(f"[3/3] {len(stats)} videos -> {videos}/ ({db.n_frames / total:.1f} frames/s on {renderer.renderer_name})")
    renderer.release()
    summary = {
        "store": str(store_path), "contact_sheet": str(out / "contact_sheet.png"),
        "videos": {n: str(videos / f"{n}.mp4") for n in stats},
        "render_fps": db.n_frames / total, "studio_seconds": t_studio,
        "ground_truth": {n: truth_summary(t) for n, t in db.metadata["ground_truth"].items()},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"done in {time.perf_counter() - t0:.0f} s: open {out / 'contact_sheet.png'} and {videos / 'walk.mp4'}")
    return summary
