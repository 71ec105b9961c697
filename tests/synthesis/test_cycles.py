"""Clips that hold exactly one cycle: end-to-start loops with windows that wrap around.

Game and mocap clips are usually one cycle whose last frame leads back to the first. Their
loop runs from the last frame to the first (``wrap_loop``), and its blend window spans the
seam (``concatenate`` stands the frames beyond either end in from the other side). The figure
of the issue: a 10-times repeat through ``synthesize`` has no per-frame vertex jump larger than
1.1x the clip's own largest (measured before: 1.4x, from the half-cycle loops the graph had to
use instead).
"""

import json

import numpy as np
import pytest

from conftest import shared
from surfanim.cli import main
from surfanim.data.database import Database
from surfanim.data.sequence import MeshSequence
from surfanim.data.store import Store, save_database
from surfanim.graph.build import build_graph
from surfanim.graph.records import Segment, Transition
from surfanim.graph.transitions import TransitionParams, wrap_loop
from surfanim.synthesis.concat import concatenate
from surfanim.synthesis.sources import frame_sources


def _largest_jump(vertices) -> float:
    """The largest distance any vertex moves from one frame to the next, metres."""
    v = np.asarray(vertices, np.float64)
    return float(np.linalg.norm(np.diff(v, axis=0), axis=-1).max())


def _repeat(db_path, name: str, frames: int, period: int, out, times: int = 10):
    """``synthesize`` from frame 0 to the last frame of ``name`` in ``times`` cycles: the
    report and the synthesized sequence."""
    keys = ["--key", f"{name}:0", "--frames", str(times * period + frames - period), "--key", f"{name}:{frames - 1}"]
    assert main(["-q", "synthesize", str(db_path), *keys, "--no-video", "-o", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    store = Store.open(out / "store")
    return report, store.load_sequence(store.sequence_names[0])


def test_wrap_loop_from_the_seam():
    params = TransitionParams()
    F = 24
    t = np.arange(F)
    phase = 2 * np.pi * t / (F - 1)  # frame F - 1 repeats frame 0: a loop baked with both ends
    baked = np.abs(np.sin(phase[:, None] / 2 - phase[None, :] / 2))
    assert wrap_loop(baked, params) == (F - 1, pytest.approx(0.0, abs=1e-12))
    phase = 2 * np.pi * t / F  # frame F - 1 is one step before frame 0
    stepped = np.abs(np.sin(phase[:, None] / 2 - phase[None, :] / 2))
    period, cost = wrap_loop(stepped, params)
    assert period == F and cost == pytest.approx(0.0, abs=1e-9)  # the seam is one ordinary step
    # A clip that goes somewhere else (a line): no loop, unless declared; then it costs its seam.
    line = np.abs(t[:, None] - t[None, :]).astype(float)
    assert wrap_loop(line, params) is None
    period, cost = wrap_loop(line, params, declared=True)
    assert period == F and cost == pytest.approx(F - 2)  # seam F - 1 steps, less the one it stands for
    assert wrap_loop(baked, params, declared=False) is None
    assert wrap_loop(baked[:8, :8], params) is None  # shorter than min_gap: no trivial loop


@pytest.mark.parametrize(
    ("parts", "scale", "cycles"),
    [
        # 25 frames, the last repeats the first; lying on the floor does not lead back to standing.
        (("robot_expressive", "RobotExpressive.glb"), "0.38", {"Walking": 24, "Running": 24, "Death": None}),
        (("fox", "Fox.glb"), "0.01", {"Walk": 18, "Run": 29}),
    ],
)
def test_game_one_cycle_clips_repeat_without_a_pop(tmp_path, parts, scale, cycles):
    db = tmp_path / "db"
    assert main(["-q", "ingest", str(shared(*parts)), "--scale", scale, "-o", str(db)]) == 0
    store = Store.open(db)
    graph, _, _ = build_graph(store, scheduler="local", bar=None)
    found = {s["name"]: s.get("cycle") for s in graph.sequences}
    assert {n: found[n] for n in cycles} == cycles
    for name, period in cycles.items():
        if period is None:
            continue
        clip = store.load_sequence(name)
        report, out = _repeat(db, name, clip.n_frames, period, tmp_path / name)
        assert out.n_frames == 10 * period + 1
        assert [(t["m"], t["n"]) for t in report["transitions"]] == [(period, 0)] * 9
        assert _largest_jump(out.vertices) <= 1.1 * _largest_jump(clip.vertices)


@pytest.mark.parametrize(("frames", "period"), [(19, 19), (27, 26)])
def test_studio_one_cycle_clip_repeats_and_travels(studio_db, tmp_path, frames, period):
    """A moving one-cycle clip cut from the studio (its true period is not a whole number of
    frames, so the seam does not quite close): 10 cycles, no pop, 10 cycles' distance."""
    name = "jog" if frames == 19 else "walk"
    src = studio_db[name]
    clip = MeshSequence("cycle", src.vertices[10 : 10 + frames].copy(), src.faces, fps=src.fps)
    db = save_database(Database([clip]), tmp_path / "db").path
    graph, _, _ = build_graph(Store.open(db), scheduler="local", bar=None)
    assert graph.sequences[0]["cycle"] == period
    report, out = _repeat(db, "cycle", frames, period, tmp_path / "out")
    assert all(t["method"] == "nonlinear blend" and t["L_blend"] >= 4 for t in report["transitions"])
    assert _largest_jump(out.vertices) <= 1.1 * _largest_jump(clip.vertices)
    # The root goes on: ten cycles cover ten times the clip's displacement per cycle.
    c = out.centroids()[:, [0, 2]]
    per_cycle = np.linalg.norm(clip.centroids()[-1, [0, 2]] - clip.centroids()[0, [0, 2]]) * period / (frames - 1)
    assert np.linalg.norm(c[-1] - c[0]) == pytest.approx(10 * per_cycle, rel=0.05)


def test_declared_cycles_reach_the_graph(studio_db, tmp_path, capsys):
    walk = studio_db["walk"]
    for n, (a, b) in {"half": (0, 13), "whole": (0, 27)}.items():
        d = tmp_path / n
        d.mkdir()
        for f in range(a, b):
            (d / f"frame_{f:03d}.obj").write_text(
                "".join(f"v {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in walk.vertices[f])
                + "".join(f"f {i + 1} {j + 1} {k + 1}\n" for i, j, k in walk.faces)
            )
    db = tmp_path / "db"
    # Half a cycle does not lead back to its start; declared, it loops anyway (and pays its seam).
    assert (
        main(["-q", "ingest", str(tmp_path / "half"), str(tmp_path / "whole"), "--cyclic", "half", "-o", str(db)]) == 0
    )
    store = Store.open(db)
    assert [s["cyclic"] for s in store.describe()["sequences"]] == [True, None]
    graph, _, _ = build_graph(store, scheduler="local", bar=None)
    wraps = {
        t.source: t for t in graph.transitions if t.is_loop and t.n <= 0 and t.m == 12 + 14 * (t.source == "whole")
    }
    assert set(wraps) == {"half", "whole"}
    assert wraps["half"].cost > 10 * wraps["whole"].cost
    # --acyclic: no end-to-start loop even though the seam closes.
    assert main(["-q", "ingest", str(tmp_path / "whole"), "--acyclic", "all", "--replace", "-o", str(db)]) == 0
    graph, _, _ = build_graph(Store.open(db), scheduler="local", bar=None)
    assert not [t for t in graph.edges("whole", "whole") if t.m == 26]
    assert main(["-q", "ingest", str(tmp_path / "whole"), "--cyclic", "nope", "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--cyclic" in err[0] and "'nope'" in err[0]
    assert not (tmp_path / "x").exists()


def test_a_window_beyond_the_clip_is_stood_in_for(studio_db):
    """A transition a few frames before its source ends keeps its whole window: the frames
    beyond the end are the target's, carried by the residual at the centre, which the blend
    fades out. The output never jumps by more than the clips' own steps."""
    from surfanim.blend.align import align_rigid_y, apply_rigid_y

    walk, jog = studio_db["walk"], studio_db["jog"]
    last = walk.n_frames - 1
    here = walk.vertices[last - 2]

    def gap(n):  # RMS metres between walk's frame and jog's frame n, aligned
        return np.sqrt(
            ((apply_rigid_y(jog.vertices[n], *align_rigid_y(jog.vertices[n], here)) - here) ** 2).sum(-1).mean()
        )

    n = min(range(6, 60), key=gap)  # the jog frame a graph would join (the poses match)
    plan = type("P", (), {})()
    plan.segments = [Segment("walk", 0, last - 2), Segment("jog", n + 1, n + 40)]
    plan.transitions = [Transition("walk", last - 2, "jog", n, L=6, cost=0.0, angle=0.0)]
    out, [detail] = concatenate(plan, {"walk": walk, "jog": jog})
    assert detail.L_blend == 6  # was 2: the frames left in walk
    own = max(_largest_jump(walk.vertices), _largest_jump(jog.vertices))
    assert _largest_jump(out.vertices) <= 1.1 * own
    sources = frame_sources(plan.segments, [detail], {"walk": walk.n_frames, "jog": jog.n_frames})
    for per in sources:
        for s in per:
            frames = walk.n_frames if s.sequence == "walk" else jog.n_frames
            assert 0 <= s.frame < frames  # 4D Video Textures get only frames that exist


def test_three_d_video_one_cycle_clip_cuts_end_to_start(studio_db):
    """Per-frame meshes have no correspondence to blend: the wrap is a cut, placed so that the
    root goes on."""
    jog = studio_db["jog"]
    frames = [jog.vertices[f] for f in range(10, 29)]
    clip = MeshSequence.from_frames("cycle", frames, [jog.faces] * len(frames), fps=jog.fps)
    plan = type("P", (), {})()
    plan.segments = [Segment("cycle", 0, 18), Segment("cycle", 0, 18), Segment("cycle", 0, 18)]
    plan.transitions = [Transition("cycle", 18, "cycle", -1, L=4, cost=0.0, angle=0.0)] * 2
    out, details = concatenate(plan, {"cycle": clip})
    assert [d.method for d in details] == ["cut", "cut"] and out.n_frames == 57
    c = out.centroids()[:, [0, 2]]
    steps = np.linalg.norm(np.diff(c, axis=0), axis=1)
    own = np.linalg.norm(np.diff(clip.centroids()[:, [0, 2]], axis=0), axis=1)
    assert steps.max() <= 1.1 * own.max()
