"""4D Parametric Motion Graph: controller tick at 10k vertices (blending included), run-time
transition query time, and parameter-map accuracy against the studio's ground truth.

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


if __name__ == "__main__":
    main("--quick" in sys.argv)
