"""Surface Motion Graph synthesis: optimal-path solve time against graph size and target
length for both exact methods, and synthesis frames/s at 10k vertices.

Graphs: S sequences of 80-120 frames moving 0-0.07 m per frame (stand to run), T transitions
per ordered pair of sequences (loops included) with costs 0.002-0.03 (the studio's range), key
-frames at the start of the first and the end of the second sequence, targets d = 0.04 m per
frame of the time target. Also the studio graph itself (the demo's stand -> hit, 10 m, 250
frames) when the demo store exists.

Run: python benchmarks/bench_synthesis.py [--quick]
"""

from __future__ import annotations

import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import header  # noqa: E402
from surfanim.errors import SurfanimError  # noqa: E402
from surfanim.graph.path import optimal_path  # noqa: E402
from surfanim.graph.records import Transition  # noqa: E402


def random_graph(n_seq: int, per_pair: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    names = [f"s{i}" for i in range(n_seq)]
    frames = {s: int(rng.integers(80, 121)) for s in names}
    steps = {s: np.full(frames[s], rng.uniform(0.0, 0.07)) * rng.uniform(0.8, 1.2, frames[s]) for s in names}
    trans = []
    for a in names:
        for b in names:
            for _ in range(per_pair):
                trans.append(
                    Transition(
                        a,
                        int(rng.integers(10, frames[a] - 10)),
                        b,
                        int(rng.integers(10, frames[b] - 10)),
                        L=2,
                        cost=float(rng.uniform(0.002, 0.03)),
                        angle=0.0,
                    )
                )
    return frames, steps, trans, ("s0", 0), ("s1", frames["s1"] - 1)


def timed(fn):
    t = time.perf_counter()
    try:
        r = fn()
    except SurfanimError as exc:
        return time.perf_counter() - t, f"({exc})"
    return time.perf_counter() - t, r


def solve_table(quick: bool):
    print("\n## optimal path solve time (s, label search: median of 3); cost of the optimum; labels created")
    print("| sequences | transitions | target frames | target m | label s | labels | MILP s | cost |")
    print("|---|---|---|---|---|---|---|---|")
    cases = [(5, 4, 250), (10, 4, 250), (14, 4, 250), (20, 4, 250), (20, 4, 500)]
    if quick:
        cases = cases[:2]
    for n_seq, per_pair, T in cases:
        frames, steps, trans, start, end = random_graph(n_seq, per_pair)
        d = 0.04 * T
        optimal_path(frames, steps, trans, start, end, distance=d, time=T)  # compile / warm caches
        # The median of three solves: this shared CPU's speed varies by tens of percent run to run.
        runs = [timed(partial(optimal_path, frames, steps, trans, start, end, distance=d, time=T)) for _ in range(3)]
        t_label, r = float(np.median([t for t, _ in runs])), runs[0][1]
        milp_s = "-"
        if n_seq <= 5:
            t_milp, rm = timed(
                partial(optimal_path, frames, steps, trans, start, end, distance=d, time=T, solver="milp")
            )
            milp_s = f"{t_milp:.1f}" if not isinstance(rm, str) else f"{t_milp:.0f} {rm}"
            if not isinstance(rm, str) and not isinstance(r, str):
                assert abs(rm.cost["total"] - r.cost["total"]) < 1e-6, (rm.cost, r.cost)
        labels = r.solver.get("labels", "-") if not isinstance(r, str) else r
        cost = f"{r.cost['total']:.4f}" if not isinstance(r, str) else "-"
        print(f"| {n_seq} | {len(trans)} | {T} | {d:.0f} | {t_label:.2f} | {labels} | {milp_s} | {cost} |", flush=True)


def studio_case():
    path = Path("out/demo/studio")
    if not path.exists():
        print("\n(studio graph: run `make demo` first for the studio row)")
        return
    from surfanim.data.store import Store
    from surfanim.graph.build import build_graph
    from surfanim.synthesis.run import database_steps

    store = Store.open(path)
    graph, _, _ = build_graph(store)
    frames = {s["name"]: s["frames"] for s in graph.sequences}
    steps = database_steps(store)
    print("\n## the studio graph (14 sequences), stand:0 -> hit:45")
    print("| targets | label s | labels | cost | frames | metres |")
    print("|---|---|---|---|---|---|")
    for kw in (dict(), dict(time=250), dict(distance=10.0, time=250), dict(distance=10.0)):
        t, r = timed(partial(optimal_path, frames, steps, graph.transitions, ("stand", 0), ("hit", 45), **kw))
        if isinstance(r, str):
            print(f"| {kw} | {t:.2f} | {r} | | | |")
        else:
            print(
                f"| {kw or 'none'} | {t:.2f} | {r.solver['labels']} | {r.cost['total']:.4f} | {r.frames} | {r.distance:.2f} |",
                flush=True,
            )


def synthesis_speed():
    import tempfile

    from surfanim.data.store import save_database
    from surfanim.graph.build import build_graph
    from surfanim.studio import build_studio
    from surfanim.synthesis.concat import concatenate
    from surfanim.synthesis.plan import Interval, plan_path
    from surfanim.synthesis.run import database_steps

    db = build_studio(n_vertices=10000, motions=["stand", "walk", "jog", "hit"])
    with tempfile.TemporaryDirectory() as tmp:
        store = save_database(db, Path(tmp) / "db")
        graph, _, _ = build_graph(store, scheduler="local")
        steps = database_steps(store)
        plan = plan_path(graph, steps, [("stand", 0), ("hit", 45)], [Interval(distance=8.0, frames=250)])
        seqs = {s: db[s] for s in {x.sequence for x in plan.segments}}
        concatenate(plan, seqs)  # warm
        t = time.perf_counter()
        seq, details = concatenate(plan, seqs)
        dt = time.perf_counter() - t
    blended = sum(2 * d.L_blend - 1 for d in details if d.L_blend > 0)
    print(f"\n## synthesis at {db['walk'].vertices.shape[1]} vertices")
    print(
        f"{seq.n_frames} frames with {len(details)} transitions ({blended} blended frames) in {dt:.2f} s: "
        f"{seq.n_frames / dt:.0f} frames/s overall, {blended / dt:.1f} blended frames/s"
    )


if __name__ == "__main__":
    quick = "--quick" in sys.argv
    header("Surface Motion Graph synthesis")
    solve_table(quick)
    studio_case()
    synthesis_speed()
