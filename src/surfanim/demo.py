"""``surfanim demo``: the whole pipeline on the built-in studio.

Studio -> store -> a contact sheet (PNG) -> the Surface Motion Graph (similarity matrix and
graph pictures, graph.json) -> a time-warped non-linear blend of the slow and fast walks ->
one MP4 per motion and for the blend -> a concatenative synthesis (stand to hit) -> a scripted
run of the 4D Parametric Motion Graph with 4D Video Textures.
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
    """One line of a studio motion's ground truth, such as ``"walk, 1.2 m/s, turn +20 deg/s"``.

    Parameters
    ----------
    truth : dict
        A sequence's ``metadata["ground_truth"]``: ``motion``, and where they apply ``speed``
        (m/s), ``turn_rate_deg_s`` (degrees per second), ``jump_length`` and ``jump_height``
        (metres).

    Returns
    -------
    str
        The parts present, comma-separated (empty for an empty dict).
    """
    parts = [truth.get("motion", "")]
    if truth.get("speed"):
        parts.append(f"{truth['speed']:.1f} m/s")
    if truth.get("turn_rate_deg_s"):
        parts.append(f"turn {truth['turn_rate_deg_s']:+.0f} deg/s")
    if "jump_length" in truth:
        parts.append(f"length {truth['jump_length']:.2f} m, height {truth['jump_height']:.2f} m")
    return ", ".join(p for p in parts if p)


def contact_sheet(db, renderer, *, columns: int = 6) -> np.ndarray:
    """A contact sheet: one row per sequence, ``columns`` frames evenly spread over it.

    Each row's first tile is labelled with the sequence's name and ground truth
    (:func:`truth_summary`), the others with their frame.

    Parameters
    ----------
    db : Database
        The sequences, in order.
    renderer : OffscreenRenderer
        Draws the tiles (H x W, its size) along each sequence's follow camera path.
    columns : int
        Tiles per row.

    Returns
    -------
    (S * H, columns * W, 3) uint8
        The sheet, S the number of sequences.
    """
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
    """Run the whole pipeline on the built-in studio, printing one line per stage.

    Writes into ``out``: ``studio/`` (the store), ``contact_sheet.png``, ``graph/``,
    ``videos/``, ``stand_to_hit/`` and ``interactive/`` (result folders, replaced when there)
    and ``summary.json``.

    Parameters
    ----------
    out : Path
        The demo's folder, made if needed.
    vertices : int
        Approximate vertex count of the studio character (2,000 to 60,000).
    width, height : int
        Video size, pixels (even).

    Returns
    -------
    dict
        The summary written to ``summary.json``: paths of what was written, render speed
        (frames/s), the synthesis's achieved figures and cost, ground truth per motion, the
        scripted run's transitions and messages.

    Raises
    ------
    RenderError
        No OpenGL context or video writer; an image size out of range.
    InputError
        An odd video size.
    """
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    db, store_path, t_studio = _studio(out, vertices)
    _contact_sheet(db, out)
    store, graph, graph_dir = _graph(store_path, out)
    blended = _blend(db)
    videos, render_fps = _videos(db, blended, out, width, height)
    syn_dir, synthesis = _synthesis(store, graph, out, width, height)
    play_dir, play = _play(store, out, width, height)
    plan = synthesis.plan
    summary = {
        "store": str(store_path),
        "contact_sheet": str(out / "contact_sheet.png"),
        "graph": {
            "json": str(graph_dir / "graph.json"),
            "similarity": str(graph_dir / "similarity.png"),
            "diagram": str(graph_dir / "graph.png"),
            "transitions": len(graph.transitions),
        },
        "videos": {seq.name: str(videos / f"{seq.name}.mp4") for seq in [*db, blended]},
        "render_fps": render_fps,
        "studio_seconds": t_studio,
        "synthesis": {
            "folder": str(syn_dir),
            "achieved": synthesis.to_json()["achieved"],
            "cost": plan.cost,
            "segments": [seg.to_dict() for seg in plan.segments],
        },
        "ground_truth": {n: truth_summary(t) for n, t in db.metadata["ground_truth"].items()},
        "interactive": {"folder": str(play_dir), "transitions": play["transitions"], "messages": play["messages"]},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(
        f"done in {time.perf_counter() - t0:.0f} s: open {out / 'contact_sheet.png'}, {videos / 'walk.mp4'} and "
        f"{syn_dir / 'animation.mp4'}, {play_dir / 'animation.mp4'}, {play_dir / 'animation_4dvt.mp4'}"
    )
    return summary


def _studio(out: Path, vertices: int):
    """[1/6] The studio's motions, saved as the store ``out/studio``."""
    from surfanim.data.store import save_database
    from surfanim.progress import bar
    from surfanim.studio import build_studio
    from surfanim.studio.motions import motion_library

    t0 = time.perf_counter()
    with bar(len(motion_library()), "studio", unit="motion") as step:
        db = build_studio(n_vertices=vertices, progress=step)
    store_path = out / "studio"
    save_database(db, store_path)
    t_studio = time.perf_counter() - t0
    print(
        f"[1/6] studio: {len(db)} motions, {db.n_frames} frames, {db.metadata['studio']['vertices']} vertices "
        f"-> {store_path} ({t_studio:.1f} s)"
    )
    return db, store_path, t_studio


def _contact_sheet(db, out: Path) -> None:
    """[2/6] ``contact_sheet.png``: a row of frames per motion."""
    from PIL import Image

    from surfanim.render.gl import OffscreenRenderer

    thumbs = OffscreenRenderer(256, 192)
    sheet = contact_sheet(db, thumbs)
    thumbs.release()
    Image.fromarray(sheet).save(out / "contact_sheet.png")
    print(f"[2/6] contact sheet -> {out / 'contact_sheet.png'}")


def _graph(store_path: Path, out: Path):
    """[3/6] The Surface Motion Graph of the store, its pictures and ``graph.json``."""
    from surfanim.data.store import Store
    from surfanim.graph.build import build_graph
    from surfanim.graph.plots import plot_graph, plot_similarity

    t_graph = time.perf_counter()
    store = Store.open(store_path)
    graph, sim, _ = build_graph(store)
    graph_dir = out / "graph"
    plot_similarity(sim["dist"], graph, graph_dir)
    plot_graph(graph, graph_dir)
    (graph_dir / "graph.json").write_text(graph.to_json())
    loops = [t for t in graph.transitions if t.source == t.target == "walk"]
    loop_note = f"; the walk loops every {abs(loops[0].n - loops[0].m)} frames" if loops else ""
    print(
        f"[3/6] Surface Motion Graph: {len(graph.transitions)} transitions -> {graph_dir}/ "
        f"(similarity.png, graph.png, graph.json; {time.perf_counter() - t_graph:.1f} s){loop_note}"
    )
    return store, graph, graph_dir


def _blend(db):
    """[3b] A time-warped non-linear blend of the slow and fast walks, half and half."""
    from surfanim.blend.timewarp import blend_sequences
    from surfanim.data.sequence import MeshSequence
    from surfanim.progress import bar

    t_blend = time.perf_counter()
    slow, fast = db["walk_slow"], db["walk_fast"]
    with bar(None, "blend") as step:
        verts = blend_sequences([slow.vertices, fast.vertices], slow.faces, [0.5, 0.5], progress=step)
    blended = MeshSequence(
        "blend_walk_slow_fast",
        verts,
        slow.faces,
        fps=slow.fps,
        uv=slow.uv,
        uv_faces=slow.uv_faces,
        texture=slow.texture,
        metadata={"blend": {"sequences": ["walk_slow", "walk_fast"], "weights": [0.5, 0.5]}},
    )
    speed = blended.distance_travelled() / blended.duration
    print(
        f"[3b] time-warped non-linear blend of walk_slow and walk_fast (0.5, 0.5): {blended.n_frames} frames, "
        f"{speed:.2f} m/s ({time.perf_counter() - t_blend:.1f} s)"
    )
    return blended


def _videos(db, blended, out: Path, width: int, height: int):
    """[4/6] One MP4 per motion and for the blend, in ``out/videos``; the render rate."""
    from surfanim.progress import bar
    from surfanim.render.gl import OffscreenRenderer
    from surfanim.render.video import render_sequence

    renderer = OffscreenRenderer(width, height)
    videos = out / "videos"
    seconds = 0.0
    frames = db.n_frames + blended.n_frames
    with bar(frames, "render") as step:
        done = 0
        for seq in [*db, blended]:
            s = render_sequence(
                seq, videos / f"{seq.name}.mp4", renderer=renderer, progress=lambda i, n, base=done: step(base + i)
            )
            done += seq.n_frames
            seconds += s["seconds"]
    print(f"[4/6] {len(db) + 1} videos -> {videos}/ ({frames / seconds:.1f} frames/s on {renderer.renderer_name})")
    renderer.release()
    return videos, frames / seconds


def _synthesis(store, graph, out: Path, width: int, height: int):
    """[5/6] The chapter's example (Sec. 16.2.4): stand frame 0 to hit frame 45, 10 m in 250 frames."""
    from surfanim.app.synthesize import SynthesisRequest, run_synthesis
    from surfanim.synthesis.plan import Interval

    t_syn = time.perf_counter()
    syn_dir = out / "stand_to_hit"
    request = SynthesisRequest(
        (("stand", 0), ("hit", 45)),
        (Interval(distance=10.0, frames=250),),
        syn_dir,
        name="stand_to_hit",
        width=width,
        height=height,
        replace=True,
    )
    synthesis = run_synthesis(store, request, graph=graph, log=lambda m: None)
    plan = synthesis.plan
    route = " -> ".join(f"{s.sequence}[{s.start}..{s.end}]" for s in plan.segments)
    print(
        f"[5/6] synthesis stand:0 -> hit:45, target 10 m in 250 frames: {plan.distance:.2f} m in {plan.frames} "
        f"frames, {len(synthesis.blends)} transitions, cost {plan.cost['total']:.4f} "
        f"(solved in {synthesis.timings['solve']:.2f} s): {route} -> {syn_dir}/ "
        f"({time.perf_counter() - t_syn:.1f} s)"
    )
    return syn_dir, synthesis


def _play(store, out: Path, width: int, height: int):
    """[6/6] The interactive character, scripted: stand -> walk -> speed up -> turn left ->
    jump -> stop, with 4D Video Textures."""
    from surfanim.app.play import PlayRequest, run_play
    from surfanim.studio.scripts import DEMO_SCRIPT

    t_play = time.perf_counter()
    play_dir = out / "interactive"
    request = PlayRequest(
        DEMO_SCRIPT,
        play_dir,
        name="interactive",
        width=width,
        height=height,
        replace=True,
        four_dvt=True,
        view_size=384,
    )
    play = run_play(store, request, log=lambda m: None).to_json()
    route = " -> ".join([t["from"] for t in play["transitions"][:1]] + [t["to"] for t in play["transitions"]])
    print(
        f"[6/6] 4D Parametric Motion Graph, scripted run: {play['frames']} frames, {len(play['transitions'])} "
        f"transitions ({route}), query {max(t['query_ms'] for t in play['transitions']):.1f} ms at most, tick "
        f"{play['tick_ms']['mean']:.2f} ms mean; 4D Video Textures from a moving viewpoint "
        f"({play['4dvt']['frames_per_s']:.1f} frames/s at 384x384, sources {', '.join(play['4dvt']['sources'])}) "
        f"-> {play_dir}/ ({time.perf_counter() - t_play:.1f} s)"
    )
    return play_dir, play
