"""4D Parametric Motion Graph: controller tick at 10k vertices (blending included), run-time
transition query time, and parameter-map accuracy against the studio's ground truth; a 2-D
speed x direction grid of sources (its inverse over a grid of targets, turning at jog speed);
RobotExpressive with annotated speeds (commanded speeds reached).

Accuracy: each space's parameter measured on its source motions against the studio's ground
truth, and the inverse map's round trip on the *non-linear* blend (request p, take u from the
map, blend every sample at u with the full non-linear blender, measure p again), both as a
percentage of the parameter's range (goal <= 2 %).

Run: python benchmarks/bench_parametric.py [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import header  # noqa: E402
from surfanim.parametric.build import build_parametric_graph  # noqa: E402
from surfanim.parametric.controller import Controller, run_script  # noqa: E402
from surfanim.studio.layout import STUDIO_LAYOUT, default_layout  # noqa: E402
from surfanim.studio.scripts import DEMO_SCRIPT  # noqa: E402

TRUTH_KEY = {"speed": "speed", "direction": "turn_rate_deg_s", "length": "jump_length"}


def nonlinear_measure(space, u, canonical, faces):
    """Parameter of the blend at u built with the full non-linear blender at every sample."""
    from surfanim.blend.nonlinear import NonlinearBlender
    from surfanim.parametric.space import Space, canonical_local

    blender = NonlinearBlender(canonical_local(canonical), faces)
    w = space.weights(u)
    live = np.flatnonzero(w > 0)
    poses = np.stack([blender.blend(space.poses[live, k], w[live]) for k in range(space.samples)])
    one = Space(
        space.spec,
        space.fps,
        poses[None],
        (w @ space.steps.transpose(1, 0, 2))[None],
        poses[..., 1].mean(-1)[None],
        np.array([space.duration(u)]),
        np.zeros((0, 1) + poses.shape, np.float32),
    )
    return one.measure(0.0)[space.spec.parameter]


def main(quick: bool) -> None:
    from surfanim.studio import build_studio

    header("4D Parametric Motion Graph")
    n_vertices = 3000 if quick else 10000
    db = build_studio(n_vertices=n_vertices)
    seqs = {s.name: s for s in db}
    t = time.perf_counter()
    graph, roles = build_parametric_graph(seqs, default_layout(seqs), log=None)
    print(
        f"\nstudio {n_vertices} vertices ({seqs['walk'].n_vertices} actual): spaces built in {time.perf_counter() - t:.1f} s "
        f"(hybrid: 3 weights per pair, one non-linear blend per sample and pair)"
    )

    print("\n## parameter accuracy (% of the parameter's range)")
    print("| space | parameter | range | sources vs ground truth, max | inverse map on the non-linear blend, max |")
    print("|---|---|---|---|---|")
    canonical = seqs[STUDIO_LAYOUT["spaces"]["stand"]["sources"][0]].vertices[0]
    faces = seqs["walk"].faces
    rng = np.random.default_rng(0)
    for name, sp in graph.spaces.items():
        if sp.map is None:
            continue
        par = sp.spec.parameter
        lo, hi = sp.map.range
        span = hi - lo
        src = "-"
        if par in TRUTH_KEY:
            want = np.array([seqs[s].metadata["ground_truth"][TRUTH_KEY[par]] for s in sp.spec.sources])
            got = np.array([sp.measure(u)[par] for u in range(sp.n)])
            src = f"{100 * np.abs(got - want).max() / (want.max() - want.min()):.2f} %"
        errs = []
        for p in rng.uniform(lo, hi, 2 if quick else 4):
            u, _ = sp.map.inverse(p)
            errs.append(abs(nonlinear_measure(sp, u, canonical, faces) - p) / span)
        print(f"| {name} | {par} | {lo:.2f}..{hi:.2f} | {src} | {100 * max(errs):.2f} % |", flush=True)

    print("\n## run-time transition query (ms)")
    times = []
    for src, dst in [
        ("stand", "locomotion"),
        ("locomotion", "turn"),
        ("locomotion", "jump_length"),
        ("jump_length", "locomotion"),
    ]:
        S = graph.spaces[src]
        for k in np.linspace(0, S.samples - 12, 8):
            t = time.perf_counter()
            graph.transition(src, float(k), S.u_max / 2, dst, graph.spaces[dst].u_max / 3)
            times.append(1000 * (time.perf_counter() - t))
    print(f"{len(times)} queries (l_max 10): median {np.median(times):.2f} ms, max {max(times):.2f} ms (goal <= 5 ms)")

    print("\n## controller tick, the demo script at 25 Hz (ms, blending and transitions included)")
    c = Controller(graph, roles)
    run = run_script(c, DEMO_SCRIPT["commands"], DEMO_SCRIPT["seconds"])
    ticks = np.array([s["tick_ms"] for s in run["status"][1:]])
    print(
        f"{len(ticks)} ticks at {n_vertices} vertices: mean {ticks.mean():.2f} ms, p99 {np.percentile(ticks, 99):.2f} ms, "
        f"max {ticks.max():.2f} ms (goal <= 5 ms); {len(c.transitions)} transitions"
    )
    grid_section(n_vertices, quick)
    robot_section()


def grid_section(n_vertices: int, quick: bool) -> None:
    """A speed x direction grid: walk and jog, each straight and turning both ways."""
    from surfanim.parametric.script import achieved_parameters
    from surfanim.studio import build_studio

    print("\n## 2-D space: speed x direction (walk, jog; turning right, straight, left)")
    motions = ["stand", "walk", "jog", "walk_turn_left", "walk_turn_right", "jog_turn_left", "jog_turn_right"]
    seqs = {s.name: s for s in build_studio(n_vertices=n_vertices, motions=motions)}
    rows = [["walk_turn_right", "walk", "walk_turn_left"], ["jog_turn_right", "jog", "jog_turn_left"]]
    layout = {
        "spaces": {"stand": {"sources": ["stand"]}, "move": {"sources": rows, "parameter": ["speed", "direction"]}},
        "links": [["stand", "move"]],
    }
    t = time.perf_counter()
    graph, roles = build_parametric_graph(seqs, layout, log=None)
    sp = graph.spaces["move"]
    print(f"built in {time.perf_counter() - t:.1f} s (2 cells, 3 x 3 lattice of non-linear blends per cell and sample)")
    m = sp.map
    (s0, s1), (d0, d1) = m.range_of("speed"), m.range_of("direction")
    targets = [(a, b) for a in np.linspace(s0, s1, 5) for b in np.linspace(d0 * 0.95, d1 * 0.95, 5)]
    errs = []
    t = time.perf_counter()
    for target in targets:
        u, _ = m.inverse(np.array(target))
        got = sp.measure(u)
        errs.append((abs(got["speed"] - target[0]) / (s1 - s0), abs(got["direction"] - target[1]) / (d1 - d0)))
    per = 1000 * (time.perf_counter() - t) / len(targets)
    e = 100 * np.array(errs)
    print(
        f"inverse over {len(targets)} targets (speed {s0:.2f}..{s1:.2f} m/s x direction {d0:.1f}..{d1:.1f} deg/s), "
        f"measured on the played blend: speed max {e[:, 0].max():.2f} %, direction max {e[:, 1].max():.2f} % of range "
        f"({per:.2f} ms per inverse and measurement)"
    )
    times = []
    target = m.inverse(np.array([2.0, 10.0]))[0]  # the controller's inverse is timed above
    for k in np.linspace(0, graph.spaces["stand"].samples - 12, 8):
        t = time.perf_counter()
        graph.transition("stand", float(k), 0.0, "move", target)
        times.append(1000 * (time.perf_counter() - t))
    print(f"transition stand -> grid: median {np.median(times):.2f} ms, max {max(times):.2f} ms (goal <= 5 ms)")
    c = Controller(graph, roles, fps=25.0)
    run = run_script(c, [{"t": 0.5, "speed": 2.5}, {"t": 5, "direction": 25}, {"t": 10, "direction": 0}], 13.0)
    a = achieved_parameters(run["vertices"], 25.0)
    straight, turning = slice(75, 125), slice(200, 250)
    ticks = np.array([s["tick_ms"] for s in run["status"][1:]])
    print(
        f"jog 2.5 m/s, then turning 25 deg/s: {a['speed'][straight].mean():.2f} m/s straight, "
        f"{a['speed'][turning].mean():.2f} m/s at {a['direction'][turning].mean():.1f} deg/s turning "
        f"(measured on the output meshes); tick mean {ticks.mean():.2f} ms, p99 {np.percentile(ticks, 99):.2f} ms"
    )


def robot_section() -> None:
    """RobotExpressive: surfanim spaces, Running's speed given, a scripted run."""
    import json
    import tempfile

    from surfanim.cli import main as cli

    glb = Path(__file__).resolve().parents[2] / "shared" / "data" / "robot_expressive" / "RobotExpressive.glb"
    if not glb.exists():
        print("\n(RobotExpressive not in ../shared/data: skipped)")
        return
    print("\n## RobotExpressive: spaces measured, Running's speed given (3.5 m/s), a scripted run")
    with tempfile.TemporaryDirectory() as d:
        db, spaces = f"{d}/robot", Path(d) / "s.json"
        cli(["-q", "ingest", str(glb), "--scale", "0.38", "-o", db])
        t = time.perf_counter()
        cli(["-q", "spaces", db, "-o", str(spaces)])
        measured = time.perf_counter() - t
        layout = json.loads(spaces.read_text())
        walking = layout["spaces"]["locomotion"]["parameters"]["speed"][0]
        layout["spaces"]["locomotion"] = {"sources": ["Walking", "Running"], "parameters": {"speed": [walking, 3.5]}}
        del layout["spaces"]["running"]
        layout["links"] = [k for k in layout["links"] if "running" not in k]
        spaces.write_text(json.dumps(layout))
        script = Path(d) / "run.json"
        cmds = [{"t": 1, "speed": 1.6}, {"t": 5, "speed": 3.0}, {"t": 9, "stop": True}, {"t": 12, "space": "punch"}]
        script.write_text(json.dumps({"seconds": 15, "commands": cmds}))
        t = time.perf_counter()
        cli(["-q", "play", db, "--spaces", str(spaces), "--script", str(script), "-o", f"{d}/out", "--no-video"])
        played = time.perf_counter() - t
        report = json.loads(Path(f"{d}/out/report.json").read_text())
    print(f"spaces measured in {measured:.1f} s (Walking by its feet: {walking:.2f} m/s); play --script {played:.1f} s")
    for r in report["commands_reached"]:
        print(f"  t={r['t']:g} s {r['parameter']} {r['value']:g}: reached {r['achieved']:.3f} ({r['error_pct']:.1f} %)")


if __name__ == "__main__":
    main("--quick" in sys.argv)
