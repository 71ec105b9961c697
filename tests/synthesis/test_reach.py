"""A distance that cannot be met: the plan and the output count travel on the same root (an
in-place clip's is held still), the warning gives the distance the path then covers, and the
path does not grow to chase it (no longer than the time target, or without one than the
key-to-key path).

The issue's figures: Fox (every clip in place) asked for 10 m built 8,159 frames with 98
transitions looping `Survey`'s residual sway (0.03 m/s), "10.00 m planned (8.51 m measured)"
for 6 mm of net travel; RobotExpressive's 6 m in 100 frames "cannot be met (about 4.73 m)",
then 5.97 m in 154 frames.
"""

import json

import numpy as np
import pytest

from conftest import shared
from surfanim.cli import main
from surfanim.data.database import Database
from surfanim.data.geometry import root_steps
from surfanim.data.store import save_database
from surfanim.graph.motion_graph import SurfaceMotionGraph
from surfanim.graph.path import optimal_path
from surfanim.graph.records import Transition
from surfanim.io.ingest import read_source
from surfanim.synthesis.plan import Interval, ground_steps, miss_warnings, plan_path, reach_warnings
from surfanim.tolerances import IN_PLACE_SPEED


def test_an_in_place_clip_travels_nothing():
    # A sway of 5 cm over 3 s (slower than the root's window, so some of it remains) and a walk.
    t = np.arange(100) / 25.0
    sway = np.stack([0.05 * np.sin(2 * np.pi * t / 3.0), np.zeros_like(t), np.zeros_like(t)], 1)
    walk = np.stack([1.2 * t, np.zeros_like(t), 0.02 * np.sin(2 * np.pi * t)], 1)
    raw = root_steps(sway, 25.0)
    assert 0 < raw.sum() * 25.0 / len(raw) < IN_PLACE_SPEED  # what the plan used to count
    assert not ground_steps(sway, 25.0).any()
    np.testing.assert_array_equal(ground_steps(walk, 25.0), root_steps(walk, 25.0))


def test_the_output_root_is_held_on_in_place_segments():
    from surfanim.graph.records import Segment
    from surfanim.synthesis.quality import output_root_steps

    # 80 frames of a straight line at 4 cm a frame, played as walk 30, idle 20, walk 30.
    c = np.stack([0.04 * np.arange(80.0), np.zeros(80), np.zeros(80)], 1)
    segs = [Segment("walk", 0, 29), Segment("idle", 0, 19), Segment("walk", 30, 59)]
    got = output_root_steps(c, 25.0, segs, {"idle"})
    # Each walk segment's steps, the step into the second one included; none in idle's.
    np.testing.assert_allclose(got[:29], 0.04)
    assert not got[29:49].any()
    np.testing.assert_allclose(got[49:79], 0.04)
    assert got[79] == 0.0
    np.testing.assert_allclose(output_root_steps(c, 25.0, segs), root_steps(c, 25.0))


def _graph():
    """walk: 50 frames at 5 cm a frame with a loop 45 -> 4; idle: in place, with a loop."""
    seqs = [{"name": "walk", "frames": 50}, {"name": "idle", "frames": 50}]
    trans = [
        Transition("walk", 45, "walk", 4, L=3, cost=0.01, angle=0.0),
        Transition("idle", 44, "idle", 4, L=3, cost=0.01, angle=0.0),
        Transition("walk", 20, "idle", 10, L=3, cost=0.02, angle=0.0),
        Transition("idle", 30, "walk", 10, L=3, cost=0.02, angle=0.0),
    ]
    steps = {"walk": np.r_[np.full(49, 0.05), 0.0], "idle": np.zeros(50)}
    return SurfaceMotionGraph(seqs, trans), steps


def test_a_distance_out_of_reach_in_time_keeps_the_time():
    graph, steps = _graph()
    keys = [("walk", 0), ("walk", 49)]
    # 10 m needs ~200 frames at 5 cm: in 100 the best covers 99 steps at most.
    plan = plan_path(graph, steps, keys, [Interval(distance=10.0, frames=100)])
    iv = plan.intervals[0]
    assert plan.frames <= 100 and iv["unreachable"] == {"frames": 100, "capped_by": "time target"}
    assert 0.9 * 99 * 0.05 <= plan.distance <= 99 * 0.05 + 1e-9
    [line] = reach_warnings(plan, steps)
    assert "cannot be met in 100 frames" in line and f"covers {plan.distance:.2f} m" in line
    assert "1 of 2 sequences are in place" in line
    assert miss_warnings(plan) == []  # the distance is said once
    # The integer program's capped optimum is the same.
    other = plan_path(graph, steps, keys, [Interval(distance=10.0, frames=100)], solver="milp")
    assert other.frames <= 100 and other.cost["total"] == pytest.approx(plan.cost["total"])
    # The uncapped optimum trades 33 frames for a metre: it runs to ~200 frames (the old plan).
    fr = {s["name"]: s["frames"] for s in graph.sequences}
    assert optimal_path(fr, steps, graph.transitions, *keys, distance=10.0, time=100).frames > 150
    # Within reach in the time: nothing changes and nothing is said.
    plan = plan_path(graph, steps, keys, [Interval(distance=4.5, frames=100)])  # one loop: 91 frames
    assert "unreachable" not in plan.intervals[0] and reach_warnings(plan, steps) == []
    assert abs(plan.distance - 4.5) < 0.1


def test_a_distance_out_of_reach_in_place_keeps_the_key_to_key_path():
    graph, steps = _graph()
    keys = [("idle", 0), ("idle", 49)]
    still = SurfaceMotionGraph(graph.sequences, [t for t in graph.transitions if t.source == t.target == "idle"])
    plain = plan_path(still, steps, keys, [Interval()])
    plan = plan_path(still, steps, keys, [Interval(distance=10.0)])
    assert plan.frames == plain.frames and plan.distance == 0.0
    assert plan.intervals[0]["unreachable"]["capped_by"] == "key-to-key path"
    [line] = reach_warnings(plan, {"idle": steps["idle"]})
    assert "covers 0.00 m" in line and "all 1 sequences are in place" in line


def _synthesize(db, tmp_path, *args):
    out = tmp_path / "out"
    assert main(["-q", "synthesize", str(db), *args, "--no-video", "-o", str(out)]) == 0
    return json.loads((out / "report.json").read_text())


def _clips(tmp_path, parts, scale, names=None):
    seqs = [s for s in read_source(shared(*parts), scale=scale, fps=25) if names is None or s.name in names]
    return save_database(Database(seqs), tmp_path / "db").path


def test_fox_in_place_asked_for_ten_metres(tmp_path, capsys):
    db = _clips(tmp_path, ("fox", "Fox.glb"), 0.01)
    plain = _synthesize(db, tmp_path / "a", "--key", "Walk:0", "--key", "Run:10")
    capsys.readouterr()
    report = _synthesize(db, tmp_path / "b", "--key", "Walk:0", "--distance", "10", "--key", "Run:10")
    err = capsys.readouterr().err
    a = report["achieved"]
    # Before: 8,159 frames, 98 transitions, 10.00 m planned and 8.51 m measured for 6 mm net.
    assert a["frames"] == plain["achieved"]["frames"] and len(report["transitions"]) == len(plain["transitions"])
    assert a["distance_planned"] == 0.0 and a["distance_measured"] == 0.0
    [line] = [w for w in report["warnings"] if "cannot be met" in w]
    assert "covers 0.00 m" in line and "all 3 sequences are in place" in line
    assert not any("root covers" in w or "misses" in w for w in report["warnings"])
    assert "cannot be met" in err and "0.00 m planned (0.00 m measured)" not in err  # -q: no summary


def test_robot_distance_in_too_few_frames(tmp_path):
    db = _clips(tmp_path, ("robot_expressive", "RobotExpressive.glb"), 0.38, {"Walking", "Death", "Idle", "Running"})
    report = _synthesize(
        db, tmp_path, "--key", "Walking:0", "--distance", "6", "--frames", "100", "--key", "Walking:24"
    )
    a = report["achieved"]
    # Before: "cannot be met (about 4.73 m)" from Death's average speed, then 5.97 m in 154 frames.
    assert a["frames"] <= 100
    [line] = [w for w in report["warnings"] if "cannot be met" in w]
    assert "in 100 frames" in line and f"covers {a['distance']:.2f} m" in line


def test_studio_distance_in_too_few_frames(studio_db, tmp_path):
    db = save_database(studio_db, tmp_path / "db").path
    report = _synthesize(db, tmp_path, "--key", "stand:0", "--distance", "25", "--frames", "120", "--key", "hit:45")
    a = report["achieved"]
    assert a["frames"] <= 120 and a["distance"] < 0.9 * 25
    [line] = [w for w in report["warnings"] if "cannot be met" in w]
    assert f"covers {a['distance']:.2f} m" in line
    # The measured root and the planned one count the same travel: the studio's moving clips.
    assert 0.8 * a["distance"] < a["distance_measured"] < 1.2 * a["distance"]
    # Held still where an in-place clip plays: the output root is never more than the raw one.
    assert a["distance_measured"] <= report["quality"]["distance_on_surface"] + 1e-9
