"""Surface Motion Graph synthesis: optimal-path solve time against graph size and target
length for both exact methods, and synthesis frames/s at 10k vertices.

Graphs: S sequences of 80-120 frames moving 0-0.07 m per frame (stand to run), T transitions
per ordered pair of sequences (loops included) with costs 0.002-0.03 (the studio's range), key
-frames at the start of the first and the end of the second sequence, targets d = 0.04 m per
frame of the time target. Also the studio graph itself (the demo's stand -> hit, 10 m, 250
frames) when the demo store exists.

Also the label search beside another CPU-bound program (quiet and loaded solves interleaved in
one run, the ratio) and its first solve in a fresh process, with an empty numba cache and
after ``compile_kernels`` (what ``surfanim warm`` and ``make`` run once after installing).

Run: python benchmarks/bench_synthesis.py [--quick] [--studio DIR] [--before]
(``--studio``: a demo's studio store, default out/demo/studio; ``--before``: also time the
loaded solves with numba's two threads forced, the behaviour before ``surfanim.cpu``.)
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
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
    print(
        "| sequences | transitions | target frames | target m | label s | labels | MILP s | cost "
        "| without the window rule: label s | labels | cost |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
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
        # The same search with any segment of one frame allowed (a window may not fit: a cut).
        plain = partial(optimal_path, frames, steps, trans, start, end, distance=d, time=T, windows=False)
        runs = [timed(plain) for _ in range(3)]
        t_plain, rp = float(np.median([t for t, _ in runs])), runs[0][1]
        plain_s = (
            f"{t_plain:.2f} | {rp.solver['labels']} | {rp.cost['total']:.4f}"
            if not isinstance(rp, str)
            else f"- | {rp} | -"
        )
        print(
            f"| {n_seq} | {len(trans)} | {T} | {d:.0f} | {t_label:.2f} | {labels} | {milp_s} | {cost} | {plain_s} |",
            flush=True,
        )


def studio_problem(path: Path):
    """(frames, steps, transitions) of the studio store at ``path``, or None when there is none."""
    if not path.exists():
        return None
    from surfanim.data.store import Store
    from surfanim.graph.build import build_graph
    from surfanim.synthesis.database import database_steps

    store = Store.open(path)
    graph, _, _ = build_graph(store)
    return {s["name"]: s["frames"] for s in graph.sequences}, database_steps(store), graph.transitions


#: The competitor of the loaded solves: one thread of numpy matrix products, forever.
COMPETITOR = (
    "import numpy as np\n"
    "a = np.random.default_rng(0).random((512, 512))\n"
    "while True:\n    a = a @ a\n    a /= np.abs(a).max()\n"
)


def load_table(studio, quick: bool, before: bool):
    """Quiet and loaded solve times in one run, interleaved (the shared CPU's own load drifts)."""
    import numba

    import surfanim.cpu

    cases = []
    if studio is not None:
        cases.append(("demo stand:0 -> hit:45, 10 m, 250 frames", (*studio, ("stand", 0), ("hit", 45)), 10.0, 250))
    frames, steps, trans, start, end = random_graph(20, 4)
    cases.append(("20 sequences, 1,600 transitions, 20 m, 500 frames", (frames, steps, trans, start, end), 20.0, 500))
    variants = [("library", surfanim.cpu.free_cores)]
    if before:
        variants.append(("2 threads forced", lambda: numba.config.NUMBA_NUM_THREADS))
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    times: dict[tuple[str, str, str], list[float]] = {}
    chosen: dict[tuple[str, str], list[int]] = {}
    real_free = surfanim.cpu.free_cores
    for _, args, d, T in cases:
        optimal_path(*args, distance=d, time=T)  # compile / warm caches
    for _ in range(1 if quick else 3):
        for load in ("quiet", "loaded"):
            rival = subprocess.Popen([sys.executable, "-c", COMPETITOR], env=env) if load == "loaded" else None
            try:
                if rival is not None:
                    time.sleep(0.5)  # its first products running
                for vname, pick in variants:
                    for name, args, d, T in cases:
                        picks: list[int] = []
                        surfanim.cpu.free_cores = lambda pick=pick, picks=picks: picks.append(pick()) or picks[-1]
                        try:
                            t, _ = timed(partial(optimal_path, *args, distance=d, time=T))
                        finally:
                            surfanim.cpu.free_cores = real_free
                        times.setdefault((name, vname, load), []).append(t)
                        chosen.setdefault((name, load), []).extend(picks if vname == "library" else [])
            finally:
                if rival is not None:
                    rival.kill()
                    rival.wait()
    print(
        f"\n## label search beside one CPU-bound program (numpy matmul, 1 thread; {surfanim.cpu.usable_cores()} cores, "
        f"numba {numba.config.NUMBA_NUM_THREADS} threads, layer {numba.threading_layer()}): median s (all runs)"
    )
    print("| problem | threads | quiet s | loaded s | loaded / quiet | threads chosen quiet / loaded |")
    print("|---|---|---|---|---|---|")
    for name, *_ in cases:
        for vname, _ in variants:
            q, lo = times[(name, vname, "quiet")], times.get((name, vname, "loaded"), [])
            runs = f"{np.median(q):.2f} ({' '.join(f'{x:.2f}' for x in q)})"
            runs_l = f"{np.median(lo):.2f} ({' '.join(f'{x:.2f}' for x in lo)})"
            picks = "-"
            if vname == "library":
                picks = f"{sorted(set(chosen[(name, 'quiet')]))} / {sorted(set(chosen[(name, 'loaded')]))}"
            print(
                f"| {name} | {vname} | {runs} | {runs_l} | {np.median(lo) / np.median(q):.2f} | {picks} |", flush=True
            )


#: A fresh process's first solve of the pickled problem in argv[1]; argv[2] == "warm" first
#: compiles the kernels (``compile_kernels``) in another fresh process's place.
FIRST_SOLVE = """
import pickle, sys, time
t0 = time.perf_counter()
if sys.argv[2] == "warm":
    from surfanim.warm import compile_kernels
    print(compile_kernels())
    raise SystemExit
from surfanim.graph.path import optimal_path
f, s, tr, a, b, d, T = pickle.load(open(sys.argv[1], "rb"))
t1 = time.perf_counter()
optimal_path(f, s, tr, a, b, distance=d, time=T)
print(time.perf_counter() - t1, t1 - t0)
"""


def cold_start(studio):
    """First solve in a fresh process: with an empty numba cache, and after ``compile_kernels``."""
    if studio is not None:
        name, problem = "the demo's stand -> hit", (*studio, ("stand", 0), ("hit", 45), 10.0, 250)
    else:
        frames, steps, trans, start, end = random_graph(20, 4)
        name, problem = "20 sequences, 500 frames", (frames, steps, trans, start, end, 20.0, 500)
    with tempfile.TemporaryDirectory() as tmp:
        pk = Path(tmp) / "problem.pkl"
        pk.write_bytes(pickle.dumps(problem))

        def fresh(cache: str, what: str) -> list[float]:
            # NUMBA_CACHE_DIR: an empty cache of our own, the package's __pycache__ untouched.
            env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / cache))
            out = subprocess.run(
                [sys.executable, "-c", FIRST_SOLVE, str(pk), what], env=env, capture_output=True, text=True, check=True
            )
            return [float(x) for x in out.stdout.split()]

        cold, _ = fresh("a", "solve")
        warm_s = fresh("b", "warm")[0]
        after, imp = fresh("b", "solve")
        again, _ = fresh("b", "solve")
    print(f"\n## first solve in a fresh process ({name})")
    print(f"empty numba cache: {cold:.1f} s (compiling the kernels)")
    print(f"compile_kernels (surfanim warm, run by make after installing): {warm_s:.1f} s")
    print(f"after it: {after:.2f} s, again {again:.2f} s (import {imp:.2f} s)")


def studio_case(studio):
    if studio is None:
        print("\n(studio graph: run `make demo` first for the studio row)")
        return
    frames, steps, transitions = studio
    print("\n## the studio graph (14 sequences), stand:0 -> hit:45")
    print("| targets | label s | labels | cost | frames | metres |")
    print("|---|---|---|---|---|---|")
    for kw in (dict(), dict(time=250), dict(distance=10.0, time=250), dict(distance=10.0)):
        t, r = timed(partial(optimal_path, frames, steps, transitions, ("stand", 0), ("hit", 45), **kw))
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
    from surfanim.synthesis.database import database_steps
    from surfanim.synthesis.plan import Interval, plan_path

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
    argv = sys.argv[1:]
    studio_dir = Path(argv[argv.index("--studio") + 1]) if "--studio" in argv else Path("out/demo/studio")
    header("Surface Motion Graph synthesis")
    studio = studio_problem(studio_dir)
    load_table(studio, quick, "--before" in argv)
    cold_start(studio)
    solve_table(quick)
    studio_case(studio)
    synthesis_speed()
