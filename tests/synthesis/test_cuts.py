"""No silent cuts: the path search takes a transition only where its blend window fits, and every
hard change that remains (3D video, key-frames that force one) is a warning naming its frame.

The figures of the issue: the Khronos Fox's one-cycle Run looped to 200 frames took a 2-frame
segment whose windows could not fit, cut there (largest per-frame vertex jump 1.56x the clip's
own, warnings empty); RobotExpressive's Idle -> Walking blends over 5 frames with a velocity jump
5.1x the motion's own 95th percentile, not flagged.
"""

import json

import numpy as np
import pytest

from conftest import shared
from surfanim.cli import main
from surfanim.data.database import Database
from surfanim.data.store import Store, save_database
from surfanim.graph.motion_graph import SurfaceMotionGraph
from surfanim.graph.records import Transition
from surfanim.io.ingest import read_source
from surfanim.synthesis.concat import concatenate
from surfanim.synthesis.plan import Interval, plan_path, window_warnings
from surfanim.synthesis.quality import hard_change_warnings, quality_report
from surfanim.tolerances import JUMP_FLAG_FACTOR


def _largest_jump(vertices) -> float:
    """The largest distance any vertex moves from one frame to the next, metres."""
    v = np.asarray(vertices, np.float64)
    return float(np.linalg.norm(np.diff(v, axis=0), axis=-1).max())


def _synthesize(db, tmp_path, *args):
    out = tmp_path / "out"
    assert main(["-q", "synthesize", str(db), *args, "--no-video", "-o", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    return report, Store.open(out / "store").load_sequence("synthesis")


def _clips(tmp_path, parts, scale, names):
    """A database of the clips ``names`` of a glTF file."""
    seqs = [s for s in read_source(shared(*parts), scale=scale, fps=25) if s.name in names]
    return save_database(Database(seqs), tmp_path / "db").path


def test_a_looped_run_has_no_cut(tmp_path):
    db = _clips(tmp_path, ("fox", "Fox.glb"), 0.01, {"Run"})
    report, out = _synthesize(db, tmp_path, "--key", "Run:0", "--frames", "200", "--key", "Run:10")
    clip = Store.open(db).load_sequence("Run")
    assert {t["method"] for t in report["transitions"]} == {"nonlinear blend"}
    assert all(t["L_blend"] == t["L"] for t in report["transitions"])
    # Before: 7 cuts and a jump of 1.56x the clip's own at output frame 6.
    assert _largest_jump(out.vertices) <= 1.1 * _largest_jump(clip.vertices)
    assert report["warnings"] == []
    assert abs(report["achieved"]["frames"] - 200) <= 5


def test_idle_to_walk_blends_and_flags_its_jump(tmp_path):
    db = _clips(tmp_path, ("robot_expressive", "RobotExpressive.glb"), 0.38, {"Idle", "Walking"})
    report, _ = _synthesize(db, tmp_path, "--key", "Idle:0", "--frames", "120", "--key", "Walking:10")
    vj = report["quality"]["velocity_jump"]
    assert report["transitions"] and all(t["method"] == "nonlinear blend" for t in report["transitions"])
    assert all(t["L_blend"] == t["L"] for t in report["transitions"])
    base = vj["baseline_p95"]
    # The flag is the threshold, on every transition, and each flagged one is a warning line.
    for t in vj["transitions"]:
        assert t["flagged"] == (t["velocity_jump"] > JUMP_FLAG_FACTOR * base)
    flagged = [t for t in vj["transitions"] if t["flagged"]]
    assert len([w for w in report["warnings"] if w.startswith("output frame ")]) == len(flagged)
    for t in flagged:
        assert any(
            w.startswith(f"output frame {t['jump_frame']}: {t['from']}:{t['m']} -> ") for w in report["warnings"]
        )


def test_a_key_that_forces_a_cut_is_warned(studio_db):
    # The start key-frame is the transition's own frame m: no segment holds the window before
    # it, so the only path cuts there; the plan says so, and the synthesis names the frame.
    walk, jog = studio_db["walk"], studio_db["jog"]
    graph = SurfaceMotionGraph(
        [{"name": s.name, "frames": s.n_frames} for s in (walk, jog)],
        [Transition("walk", 30, "jog", 20, L=4, cost=0.1, angle=0.0)],
    )
    steps = {s.name: np.zeros(s.n_frames) for s in (walk, jog)}
    plan = plan_path(graph, steps, [("walk", 30), ("jog", 40)], [Interval()])
    assert plan.intervals[0]["solver"]["windows"] is False
    [line] = window_warnings(plan)
    assert "walk:30 -> jog:40" in line and "no path holds every blend window" in line
    seq, details = concatenate(plan, {"walk": walk, "jog": jog})
    assert [d.method for d in details] == ["cut"]
    report, dv = quality_report(seq, details, plan, seq.centroids())
    [warning] = hard_change_warnings(report)
    t = report["velocity_jump"]["transitions"][0]
    assert warning.startswith(f"warning: output frame {t['jump_frame']}: walk:30 -> jog:20 is a cut")
    assert "9-frame window did not fit" in warning and f"{t['velocity_jump']:.3g}" in warning
    assert t["jump_frame"] in (0, 1, 2) and dv[t["jump_frame"]] == t["velocity_jump"]
    # With room before the transition the window fits: no warning at all.
    plan = plan_path(graph, steps, [("walk", 20), ("jog", 40)], [Interval()])
    assert plan.intervals[0]["solver"]["windows"] is True and window_warnings(plan) == []
    seq, details = concatenate(plan, {"walk": walk, "jog": jog})
    assert [(d.method, d.L_blend) for d in details] == [("nonlinear blend", 4)]


def test_three_d_video_cuts_are_each_warned(studio_db):
    from surfanim.data.sequence import MeshSequence
    from surfanim.graph.records import Segment

    jog = studio_db["jog"]
    frames = [jog.vertices[f] for f in range(10, 29)]
    clip = MeshSequence.from_frames("cycle", frames, [jog.faces] * len(frames), fps=jog.fps)
    plan = type("P", (), {})()
    plan.segments = [Segment("cycle", 0, 18)] * 3
    plan.transitions = [Transition("cycle", 18, "cycle", -1, L=4, cost=0.0, angle=0.0)] * 2
    plan.intervals, plan.distance = [], 0.0
    seq, details = concatenate(plan, {"cycle": clip})
    report, _ = quality_report(seq, details, plan, seq.centroids())
    lines = hard_change_warnings(report, blendable=False)
    assert len(lines) == 2 and all("is a cut (3D video: nothing to blend)" in w for w in lines)
    assert [int(w.split()[3].rstrip(":")) for w in lines] == [
        t["jump_frame"] for t in report["velocity_jump"]["transitions"]
    ]


@pytest.mark.parametrize("n", [3, 12])
def test_many_hard_changes_are_counted(n):
    rows = [
        {"from": "a", "m": 5, "to": "a", "n": 1, "L": 3, "L_blend": 0, "method": "cut", "velocity_jump": 2.0 + k}
        | {"jump_frame": 10 * k, "flagged": True}
        for k in range(n)
    ]
    report = {
        "velocity_jump": {
            "baseline_p95": 0.5,
            "units": "m/s per frame",
            "measured_on": "vertices",
            "flag_factor": 3.0,
            "transitions": rows,
        }
    }
    lines = hard_change_warnings(report)
    assert len(lines) == min(n, 8) + (n > 8)
    if n > 8:
        assert (
            lines[-1].startswith(f"warning: and {n - 8} more hard changes")
            and f"output frame {10 * (n - 1)}" in lines[-1]
        )
