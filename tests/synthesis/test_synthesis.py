"""Concatenative synthesis against the studio's ground truth and direct frame accounting."""

import json

import numpy as np
import pytest

from conftest import segment_accounting, shared
from surfanim.cli import main
from surfanim.data.geometry import rotation_y
from surfanim.data.sequence import MeshSequence
from surfanim.data.store import Store, save_database
from surfanim.errors import InputError
from surfanim.graph.build import build_graph
from surfanim.graph.motion_graph import SurfaceMotionGraph
from surfanim.graph.records import Segment, Transition
from surfanim.synthesis.concat import blend_windows, concatenate
from surfanim.synthesis.database import database_steps
from surfanim.synthesis.plan import (
    Interval,
    Plan,
    ground_steps,
    miss_warnings,
    misses_distance,
    plan_path,
    reach_warnings,
)


@pytest.fixture(scope="module")
def studio_store(studio_db, tmp_path_factory):
    store = save_database(studio_db, tmp_path_factory.mktemp("syn") / "db")
    graph, _, _ = build_graph(store, scheduler="local")
    return store, graph


def test_walk_loops_continue_position_and_heading(studio_store, studio_db):
    store, graph = studio_store
    steps = database_steps(store)
    walk = studio_db["walk"]
    # Only the walk's own loops: the path must repeat its cycle to cover 12 m.
    loops = SurfaceMotionGraph(graph.sequences, [t for t in graph.transitions if t.source == t.target == "walk"])
    plan = plan_path(loops, steps, [("walk", 0), ("walk", walk.n_frames - 1)], [Interval(distance=12.0)])
    assert len(plan.transitions) >= 2 and abs(plan.distance - 12.0) < 0.3
    seq, details = concatenate(plan, {"walk": walk})
    assert seq.n_frames == plan.frames
    c = seq.centroids()
    step = np.linalg.norm(np.diff(c[:, [0, 2]], axis=0), axis=1)
    src = np.linalg.norm(np.diff(walk.centroids()[:, [0, 2]], axis=0), axis=1)
    # No jump in the root: every output step is one the walk itself makes (within 1 cm).
    assert step.max() < src.max() + 0.01
    # The distance on the surface matches the plan's accounting.
    assert np.linalg.norm(c[-1, [0, 2]] - c[0, [0, 2]]) > 10.0  # 12 m walked, nearly straight
    assert np.sum(step) == pytest.approx(plan.distance, rel=0.03)
    # The walk goes straight on: the ground path stays on one line (heading carried over).
    u = c[-1, [0, 2]] - c[0, [0, 2]]
    u = u / np.linalg.norm(u)
    rel = c[:, [0, 2]] - c[0, [0, 2]]
    lateral = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0])
    assert lateral.max() < 0.15
    for d in details:
        assert d.method == "nonlinear blend" and d.L_blend >= 1
        assert d.pose_gap_mm < 40


def test_blend_window_ends_are_the_placed_sources(studio_store, studio_db):
    store, graph = studio_store
    steps = database_steps(store)
    plan = plan_path(graph, steps, [("stand", 0), ("walk", 60)], [Interval()])
    seqs = {s.sequence: studio_db[s.sequence] for s in plan.segments}
    seq, details = concatenate(plan, seqs)
    # Outside every window the output is the source frame, placed rigidly: edge lengths equal.
    faces = seq.faces
    for k, s in enumerate(plan.segments):
        src = seqs[s.sequence].vertices[s.start + (1 if k else 0)]
        out_f = sum(x.end - x.start + 1 for x in plan.segments[:k]) + (1 if k else 0)
        inside = any(abs(out_f - d.output_frame) <= d.L_blend for d in details)
        if inside:
            continue
        e_src = np.linalg.norm(src[faces[:, 0]] - src[faces[:, 1]], axis=1)
        e_out = np.linalg.norm(seq.vertices[out_f][faces[:, 0]] - seq.vertices[out_f][faces[:, 1]], axis=1)
        np.testing.assert_allclose(e_out, e_src, atol=1e-5)


def test_synthesis_is_rotation_and_translation_covariant(studio_db):
    # Turning and moving the start sequence turns and moves the whole synthesized motion.
    stand, walk = studio_db["stand"], studio_db["walk"]
    plan = type("P", (), {})()
    plan.segments = [Segment("stand", 0, 30), Segment("walk", 4, 50)]
    plan.transitions = [Transition("stand", 30, "walk", 3, L=3, cost=0.0, angle=0.0)]
    a, _ = concatenate(plan, {"stand": stand, "walk": walk})
    r, t = rotation_y(0.7), np.array([2.0, 0.0, -1.0])
    moved = MeshSequence("stand", (stand.vertices.astype(np.float64) @ r.T + t).astype(np.float32), stand.faces)
    b, _ = concatenate(plan, {"stand": moved, "walk": walk})
    np.testing.assert_allclose(b.vertices, (a.vertices.astype(np.float64) @ r.T + t), atol=2e-3)


def test_short_segments_shorten_the_blend():
    plan = type("P", (), {})()
    plan.segments = [Segment("a", 0, 20), Segment("b", 5, 8), Segment("a", 3, 30)]
    plan.transitions = [
        Transition("a", 20, "b", 4, L=6, cost=0.0, angle=0.0),
        Transition("b", 8, "a", 2, L=6, cost=0.0, angle=0.0),
    ]
    seqs = {"a": type("S", (), {"n_frames": 40})(), "b": type("S", (), {"n_frames": 40})()}
    # b plays 4 frames (5..8): the first window takes 5 and 6 (unblended), the second 6..8 (6
    # unblended, shared): half each, L = 2, where the path search would have refused L = 6.
    assert blend_windows(plan, seqs) == [2, 2]


def test_three_d_video_cuts_instead_of_blending(studio_db):
    walk = studio_db["walk"]
    frames = [walk.vertices[f] for f in range(walk.n_frames)]
    seq3d = MeshSequence("walk", frames, [walk.faces] * walk.n_frames, fps=walk.fps)
    plan = type("P", (), {})()
    plan.segments = [Segment("walk", 0, 40), Segment("walk", 15, 60)]
    plan.transitions = [Transition("walk", 40, "walk", 14, L=3, cost=0.01, angle=0.0)]
    out, details = concatenate(plan, {"walk": seq3d})
    assert not out.consistent_topology and out.n_frames == 41 + 46
    assert details[0].method == "cut"
    # The cut still continues the root: frame 41 is frame 15 placed where frame 14 would follow 40.
    c = out.centroids()
    step = np.linalg.norm(np.diff(c[:, [0, 2]], axis=0), axis=1)
    assert step[40] < 3 * np.median(step)


def test_key_frames_share_their_frame(studio_store):
    store, graph = studio_store
    steps = database_steps(store)
    keys = [("stand", 0), ("walk", 40), ("hit", 45)]
    plan = plan_path(graph, steps, keys, [Interval(frames=80), Interval(frames=90)])
    assert plan.frames == sum(i["achieved"]["frames"] for i in plan.intervals) - 1
    assert plan.frames == sum(s.end - s.start + 1 for s in plan.segments)
    # The middle key-frame is on the path.
    assert any(s.sequence == "walk" and s.start <= 40 <= s.end for s in plan.segments)


def test_synthesize_cli_outputs_and_report(studio_store, tmp_path, capsys):
    store, _ = studio_store
    out = tmp_path / "syn"
    assert (
        main(
            [
                "synthesize",
                str(store.path),
                "--key",
                "stand:0",
                "--distance",
                "4",
                "--frames",
                "120",
                "--key",
                "hit:45",
                "-o",
                str(out),
                "--width",
                "160",
                "--height",
                "120",
                "--quiet",
            ]
        )
        == 0
    )
    assert "frames" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert {"synthesis.glb", "synthesis.usdc", "animation.mp4", "store", "report.json"} <= {
        p.name for p in out.iterdir()
    }
    assert (out / "animation.mp4").stat().st_size > 1000
    synth = Store.open(out / "store").load_sequence("synthesis")
    assert synth.n_frames == report["achieved"]["frames"]
    # The report's figures are what summing its own segments gives (an independent accounting).
    steps = database_steps(store)
    cost, n, dist = segment_accounting(report["segments"], report["transitions"], steps, distance=4.0, time=120)
    assert report["cost"]["total"] == pytest.approx(cost)
    a = report["achieved"]
    assert {k: a[k] for k in ("distance", "frames")} == {"distance": pytest.approx(dist), "frames": n}
    assert a["distance_planned"] == a["distance"]
    q = report["quality"]
    # Measured on the output: its root (what the plan sums, after placement and blends) and its net displacement.
    assert a["distance_measured"] == q["distance_root"] and a["net_displacement"] == q["net_displacement"]
    assert 0.8 * a["distance"] < a["distance_measured"] < 1.2 * a["distance"]
    # Every window whole (no cut): the optimum reaches 4 m in 133 frames, but a distance out of
    # reach in the time target does not lengthen the path, so 3.01 m in 119 frames and a
    # warning with that figure (before the window rule: 4.0 m in 120 frames through a 1-frame
    # segment, a cut).
    assert a["frames"] <= 120 and abs(a["frames"] - 120) <= 12 and a["distance"] > 0.7 * 4.0
    assert all(t["L_blend"] == t["L"] and t["method"] == "nonlinear blend" for t in report["transitions"])
    said = f"cannot be met in 120 frames: the best path within them covers {a['distance']:.2f} m"
    assert misses_distance(a["distance"], 4.0) == any(said in w for w in report["warnings"])
    assert q["foot_sliding"]["all"]["mean"] < 0.2
    assert len(q["velocity_jump"]["transitions"]) == len(report["transitions"])


@pytest.mark.parametrize(
    "args, message",
    [
        (["--key", "nope:0", "--key", "hit:45"], "no sequence 'nope'"),
        (["--key", "stand:0", "--key", "hit:999"], "hit:999 is outside hit"),
        (["--key", "stand:0"], "at least two key-frames"),
        (["--distance", "3", "--key", "stand:0", "--key", "hit:45"], "before the first --key"),
        (["--key", "stand:0", "--key", "hit:45", "--frames", "30"], "after the last --key"),
        (["--key", "stand:0", "--frames", "30", "--frames", "40", "--key", "hit:45"], "--frames given twice"),
        (["--key", "stand", "--key", "hit:45"], "expected SEQUENCE:FRAME"),
        (["--key", "stand:x", "--key", "hit:45"], "not an integer"),
    ],
)
def test_synthesize_bad_input(studio_store, tmp_path, capsys, args, message):
    store, _ = studio_store
    out = tmp_path / "bad"
    assert main(["synthesize", str(store.path), *args, "-o", str(out), "--no-video"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_synthesize_refuses_negative_targets_and_a_used_folder(studio_store, tmp_path, capsys):
    store, _ = studio_store
    with pytest.raises(SystemExit) as e:
        main(
            [
                "synthesize",
                str(store.path),
                "--key",
                "stand:0",
                "--distance",
                "-2",
                "--key",
                "hit:45",
                "-o",
                str(tmp_path / "x"),
            ]
        )
    assert e.value.code == 2 and "non-negative" in capsys.readouterr().err
    used = tmp_path / "used"
    used.mkdir()
    (used / "keep.txt").write_text("mine")
    assert (
        main(["synthesize", str(store.path), "--key", "stand:0", "--key", "hit:45", "-o", str(used), "--no-video"]) == 2
    )
    assert "not an empty folder" in capsys.readouterr().err
    assert [p.name for p in used.iterdir()] == ["keep.txt"]


def test_ground_steps_are_the_root_path():
    c = np.array([[0, 1, 0], [3, 1, 4], [3, 5, 4]], float)
    # Shorter than the root's window: the net displacement spread over the steps.
    np.testing.assert_allclose(ground_steps(c, 25.0), [2.5, 2.5, 0.0])
    np.testing.assert_allclose(ground_steps(c, 1.0), [5.0, 0.0, 0.0])  # a window of one frame: the raw path


def test_unreachable_and_missed_targets_warn():
    # The plan's own figures: an unreachable distance is said once, with what the path covers.
    steps = {"idle": np.zeros(50), "walk": np.full(50, 0.05)}
    unreachable = {
        "from_key": "a:0",
        "to_key": "b:1",
        "target": {"distance": 6.0, "frames": 100},
        "achieved": {"distance": 4.95, "frames": 100},
        "unreachable": {"frames": 100, "capped_by": "time target"},
    }
    plan = Plan([], [], [unreachable], 100, 4.95)
    [line] = reach_warnings(plan, steps)
    assert line.startswith("warning: --distance 6 m (a:0 -> b:1) cannot be met in 100 frames")
    assert "covers 4.95 m" in line and "1 of 2 sequences are in place" in line
    assert miss_warnings(plan) == []
    unreachable["target"]["frames"] = None
    unreachable["unreachable"] = {"frames": 40, "capped_by": "key-to-key path"}
    unreachable["achieved"] = {"distance": 0.0, "frames": 40}
    [line] = reach_warnings(plan, {"idle": steps["idle"]})
    assert "covers 0.00 m in 40 frames" in line and "all 1 sequences are in place" in line
    plan = Plan(
        [],
        [],
        [
            {
                "from_key": "a:0",
                "to_key": "b:1",
                "target": {"distance": 6.0, "frames": 250},
                "achieved": {"distance": 1.6, "frames": 250},
            }
        ],
        250,
        1.6,
    )
    [line] = miss_warnings(plan)
    assert "a:0 -> b:1" in line and "1.60 m for 6 m" in line and "frames" not in line
    plan.intervals[0]["achieved"] = {"distance": 5.7, "frames": 200}
    [line] = miss_warnings(plan)
    assert "200 frames for 250" in line and " m for " not in line


def test_in_place_database_travels_nothing(tmp_path):
    """RobotExpressive's in-place clips step 0 m in the plan (``ground_steps``); its moving
    ones keep their root (the synthesis's warnings: tests/synthesis/test_reach.py)."""
    from surfanim.data.store import Store

    glb = shared("robot_expressive", "RobotExpressive.glb")
    assert main(["-q", "ingest", str(glb), "--scale", "0.38", "-o", str(tmp_path / "robot")]) == 0
    store = Store.open(tmp_path / "robot")
    steps = database_steps(store)
    still = {n for n, st in steps.items() if not st.any()}
    assert still == {e["name"] for e in store.manifest["sequences"] if e["in_place"]} and len(still) == 11
    assert {"Walking", "Running", "Idle", "Dance"} <= still  # Walking was 0.15 m a loop raw, Dance 0.15 m root
    assert 1.1 < steps["Death"].sum() < 1.3


def test_empty_graph_is_refused(studio_store):
    store, graph = studio_store
    empty = SurfaceMotionGraph(graph.sequences, [])
    with pytest.raises(InputError, match="no transitions"):
        plan_path(empty, database_steps(store), [("stand", 0), ("hit", 45)], [Interval()])
    # Within one sequence a path needs no transition.
    plan = plan_path(empty, database_steps(store), [("walk", 3), ("walk", 40)], [Interval()])
    assert plan.segments == [Segment("walk", 3, 40)]


def test_degenerate_triangles_blend(studio_db):
    from surfanim.blend.nonlinear import NonlinearBlender

    walk = studio_db["walk"]
    ref = walk.vertices[0].copy()
    f = walk.faces[0]
    ref[f[1]] = ref[f[0]]  # one zero-area triangle, as real scans have
    out = NonlinearBlender(ref, walk.faces).blend(walk.vertices[[0, 1]], [0.5, 0.5])
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out, 0.5 * (walk.vertices[0] + walk.vertices[1]), atol=0.01)


def test_synthesize_takes_the_graph_options_and_a_subset(studio_db, tmp_path, capsys):
    """The transition options of `graph` apply to `synthesize`; --sequences restricts both."""
    import json

    from surfanim.cli import main
    from surfanim.data.store import save_database

    db = str(save_database(studio_db, tmp_path / "db").path)
    keys = ["--key", "stand:0", "--frames", "150", "--key", "walk:20", "--no-video", "-q"]
    assert main(["synthesize", db, *keys, "--top", "1", "--L-max", "6", "-o", str(tmp_path / "a")]) == 0
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert report["graph"]["params"]["transitions"]["top"] == 1
    assert report["graph"]["params"]["transitions"]["L_max"] == 6
    assert all(t["L"] <= 6 for t in report["transitions"])
    capsys.readouterr()
    assert main(["graph", db, "--top", "1", "--L-max", "6", "--json", "-q"]) == 0
    full = json.loads(capsys.readouterr().out)
    assert report["graph"]["transitions"] == len(full["transitions"])
    subset = ["stand", "walk", "jog"]
    assert main(["synthesize", db, *keys, "--sequences", ",".join(subset), "-o", str(tmp_path / "b")]) == 0
    report = json.loads((tmp_path / "b" / "report.json").read_text())
    assert report["graph"]["sequences"] == subset and {s["sequence"] for s in report["segments"]} <= set(subset)
    capsys.readouterr()
    assert main(["graph", db, "--sequences", ",".join(subset), "--json", "-q"]) == 0
    part = json.loads(capsys.readouterr().out)
    assert [s["name"] for s in part["sequences"]] == subset
    assert part["transitions"] and all(t["from"] in subset and t["to"] in subset for t in part["transitions"])
    assert main(["graph", db, "--json", "-q"]) == 0
    whole = json.loads(capsys.readouterr().out)
    among = [t for t in whole["transitions"] if t["from"] in subset and t["to"] in subset]
    assert part["transitions"] == among  # the subset's transitions are the whole graph's among them
    # A key outside the subset, or an unknown name: one line, nothing written.
    args = [
        "synthesize",
        db,
        "--key",
        "stand:0",
        "--key",
        "hit:20",
        "--sequences",
        "stand,walk",
        "-o",
        str(tmp_path / "c"),
    ]
    assert main(args) == 2
    assert "--key hit:20" in capsys.readouterr().err and not (tmp_path / "c").exists()
    assert main(["graph", db, "--sequences", "stand,nope", "-q"]) == 2
    assert "--sequences: no sequence 'nope'" in capsys.readouterr().err
