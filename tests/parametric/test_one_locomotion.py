"""`surfanim spaces` then `surfanim play` on every database `spaces` accepts: one locomotion
clip (the usual game character: an idle and a walk), a one-frame pose, in-place clips with
annotated speeds, RobotExpressive and the Khronos Fox end to end through the CLI."""

import json

import numpy as np
import pytest

from conftest import decode_mp4, shared
from surfanim.cli import main
from surfanim.data.sequence import MeshSequence
from surfanim.parametric.space import ParameterMap


def strict_json(path):
    """The file parsed as strict JSON: NaN and Infinity are refused (as other languages do)."""

    def refuse(name):
        raise ValueError(f"{path}: {name} is not JSON")

    return json.loads(path.read_text(), parse_constant=refuse)


@pytest.fixture(scope="module")
def robot_clips():
    from surfanim.io.ingest import read_source

    glb = shared("robot_expressive", "RobotExpressive.glb")
    return {s.name: s for s in read_source(glb, scale=0.38, fps=25)}


@pytest.fixture(scope="module")
def idle_walk_db(robot_clips, tmp_path_factory):
    """The usual game character: Idle, Walking (in place) and a one-frame T-pose (the GLB's
    rest pose), as a store."""
    from surfanim.data.database import Database
    from surfanim.data.store import save_database
    from surfanim.io.gltf import load_gltf

    walk = robot_clips["Walking"]
    rest = load_gltf(shared("robot_expressive", "RobotExpressive.glb"), fps=25, clips=[]).rest
    assert rest is not None and rest.shape == walk.vertices.shape[1:]
    tpose = MeshSequence("TPose", rest[None] * 0.38, walk.faces, fps=25.0, colors=walk.colors)
    db = Database([robot_clips["Idle"], walk, tpose])
    return save_database(db, tmp_path_factory.mktemp("idlewalk") / "db").path


def test_a_map_of_one_source_inverts_to_it():
    """A speed space of one clip has one speed: every value maps to its source, flagged when
    it is not that speed (before: numpy's argmin of an empty sequence)."""
    m = ParameterMap(np.array([0.0]), np.array([1.51]))
    assert m.inverse(1.51) == (0.0, False)
    assert m.inverse(3.0) == (0.0, True) and m.inverse(0.2, near=0.0) == (0.0, True)


def test_one_frame_pose_is_measured_without_warnings_and_left_out(robot_clips):
    import warnings

    from surfanim.parametric.suggest import layout_notes, measure_sequence, suggest_layout

    walk = robot_clips["Walking"]
    pose = MeshSequence("TPose", walk.vertices[:1], walk.faces, fps=25.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # before: "Mean of empty slice", "invalid value" RuntimeWarnings
        m = measure_sequence(pose)
    assert m["frames"] == 1 and m["body_motion"] is None and m["cycle_frames"] is None
    layout = suggest_layout({"TPose": m, "Walking": measure_sequence(walk)})
    assert layout["spaces"] == {"locomotion": {"sources": ["Walking"], "parameters": {"speed": [1.51]}}}
    assert layout["measured"]["TPose"]["role"] == "left out: one frame"
    assert any(n.startswith("TPose is one frame") for n in layout_notes(layout))
    json.dumps(layout, allow_nan=False)  # strict JSON
    from surfanim.errors import InputError

    with pytest.raises(InputError, match="one frame each"):
        suggest_layout({"TPose": m})


def test_annotated_speeds_are_the_playable_range(robot_clips):
    """In-place Walking and Running annotated 1.51 and 3.5 m/s: the speed map spans exactly
    1.51..3.5 (before: 1.508..3.390, the swaying path of an in-place clip driven forward is
    shorter than its steps), and the character's centroid goes at the commanded speeds."""
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.parametric.controller import Controller, run_script
    from surfanim.parametric.script import achieved_parameters

    layout = {
        "spaces": {
            "idle": {"sources": ["Idle"]},
            "locomotion": {"sources": ["Walking", "Running"], "parameters": {"speed": [1.51, 3.5]}},
        },
        "links": [["idle", "locomotion"]],
    }
    graph, roles = build_parametric_graph(robot_clips, layout, log=None)
    lo, hi = graph.spaces["locomotion"].map.range
    assert lo == pytest.approx(1.51, abs=1e-9) and hi == pytest.approx(3.5, abs=1e-9)
    c = Controller(graph, roles, fps=25.0)
    cmds = [{"t": 0.5, "speed": 1.51}, {"t": 5, "speed": 3.5}]
    run = run_script(c, cmds, 10.0)
    assert not c.messages  # both ends are inside the range
    got = achieved_parameters(run["vertices"], 25.0)["speed"]
    assert np.mean(got[100:125]) == pytest.approx(1.51, rel=0.05)
    assert np.mean(got[225:250]) == pytest.approx(3.5, rel=0.05)


def _play(db, spaces, cmds, out, seconds, *extra):
    script = out.parent / f"{out.name}.json"
    script.write_text(json.dumps({"seconds": seconds, "commands": cmds}))
    args = ["-q", "play", str(db), "--spaces", str(spaces), "--script", str(script), "-o", str(out), *extra]
    return main(args)


def test_idle_and_one_walk_spaces_then_play(idle_walk_db, tmp_path, capsys):
    """Idle + Walking + a T-pose: `spaces` writes a speed space of one clip (strict JSON, the
    pose left out with a note); `play --script` with W-style speed commands exits 0 (before:
    argmin of an empty sequence, exit 1), walks at the clip's one speed, says so for another
    speed and for a turn, and keeps the robot's vertex colours in the GLB and the video."""
    spaces = tmp_path / "s.json"
    assert main(["-q", "spaces", str(idle_walk_db), "-o", str(spaces)]) == 0
    assert "TPose is one frame" in capsys.readouterr().err
    layout = strict_json(spaces)
    assert layout["spaces"]["locomotion"] == {"sources": ["Walking"], "parameters": {"speed": [1.51]}}
    assert layout["measured"]["TPose"]["body_motion"] is None
    cmds = [
        {"t": 0.5, "speed": 0.05},  # the first W press: the slider's first step
        {"t": 1.0, "speed": 1.51},
        {"t": 4.0, "speed": 3.0},
        {"t": 6.0, "direction": 25},
        {"t": 8.0, "stop": True},
    ]
    out = tmp_path / "run"
    assert _play(idle_walk_db, spaces, cmds, out, 10.0, "--width", "160", "--height", "120") == 0
    report = strict_json(out / "report.json")
    messages = [m["message"] for m in report["messages"]]
    assert messages == [
        "speed 0.05: locomotion has one source (Walking), whose speed is 1.51 only: using 1.51",
        "speed 3: locomotion has one source (Walking), whose speed is 1.51 only: using 1.51",
        "direction 25: this graph has no turn space (a cyclic space with a direction parameter): the "
        "character goes straight",
    ]
    reached = {r["value"]: r for r in report["commands_reached"] if r["parameter"] == "speed"}
    assert reached[1.51]["error_pct"] < 5.0  # measured on the output meshes
    assert reached[3.0]["achieved"] == pytest.approx(1.51, rel=0.05)  # honest: not the command
    assert [(t["from"], t["to"]) for t in report["transitions"]] == [("idle", "locomotion"), ("locomotion", "idle")]
    # Vertex colours: in the stored run, the GLB (COLOR_0) and the video (yellow, not grey).
    from surfanim.data.store import Store
    from surfanim.io.gltf import GltfFile

    walk = Store.open(idle_walk_db).load_sequence("Walking")
    run = Store.open(out / "store").load_sequence("play")
    assert run.colors is not None and np.array_equal(run.colors, walk.colors)
    doc = GltfFile(out / "play.glb").doc
    assert all("COLOR_0" in p["attributes"] for m in doc["meshes"] for p in m["primitives"])
    frames, _ = decode_mp4(out / "animation.mp4", 160, 120)
    px = frames[len(frames) // 2].reshape(-1, 3).astype(int)
    yellow = (px[:, 0] > px[:, 2] + 60) & (px[:, 1] > px[:, 2] + 40)  # the grey robot and floor have none
    assert yellow.mean() > 0.03, yellow.mean()


def test_a_one_frame_source_in_a_spaces_file_is_one_line(idle_walk_db, tmp_path, capsys):
    spaces = tmp_path / "s.json"
    spaces.write_text(json.dumps({"spaces": {"idle": {"sources": ["Idle"]}, "t": {"sources": ["TPose"]}}}))
    assert _play(idle_walk_db, spaces, [{"t": 0.5, "space": "t"}], tmp_path / "o", 2.0, "--no-video") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'TPose' is one frame" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "o").exists()


def test_the_viewers_control_thread_walks_one_clip_on_w(idle_walk_db):
    """The browser's W and A on the Idle + Walking graph, through the control thread: it walks
    (before: the thread died on the first W while the page said "Connected"), and A says there
    is no turn space."""
    import time

    pytest.importorskip("viser")
    from surfanim.data.store import Store
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.viewer.server import Viewer

    store = Store.open(idle_walk_db)
    seqs = {n: store.load_sequence(n) for n in ("Idle", "Walking")}
    layout = {
        "spaces": {
            "idle": {"sources": ["Idle"]},
            "locomotion": {"sources": ["Walking"], "parameters": {"speed": [1.51]}},
        },
        "links": [["idle", "locomotion"]],
    }
    graph, roles = build_parametric_graph(seqs, layout, log=None)
    v = Viewer(graph, roles, seqs["Idle"].faces, port=0).start()
    try:
        v.held = {"KeyW"}
        deadline = time.time() + 20
        while v.controller.state.node != "locomotion" and time.time() < deadline and v._thread.is_alive():
            time.sleep(0.1)
        v.held = {"KeyW", "KeyA"}
        time.sleep(1.0)
        assert v._thread.is_alive() and v.controller.state.node == "locomotion"
        said = [m["message"] for m in v.controller.messages]
        assert sum(m.startswith("direction 25: this graph has no turn space") for m in said) == 1, said
    finally:
        v.stop()


@pytest.mark.parametrize(
    ("glb", "scale", "cmds", "speeds"),
    [
        (
            ("robot_expressive", "RobotExpressive.glb"),
            "0.38",
            [{"t": 0.5, "speed": 1.51}, {"t": 4, "stop": True}, {"t": 6, "space": "punch"}],
            [1.51],
        ),
        (
            ("fox", "Fox.glb"),
            "0.01",
            [{"t": 0.5, "speed": 1.24}, {"t": 4, "speed": 2.13}, {"t": 8, "stop": True}],
            [1.24, 2.13],
        ),
    ],
    ids=["RobotExpressive", "Fox"],
)
def test_ingest_spaces_play_end_to_end(glb, scale, cmds, speeds, tmp_path):
    """The README's workflow on real characters, through the CLI, the spaces file exactly as
    `spaces` wrote it: every output is there, exit 0, and the report says the commanded
    speeds were reached (measured on the output meshes) with nothing to say."""
    db, spaces, out = tmp_path / "db", tmp_path / "spaces.json", tmp_path / "run"
    assert main(["-q", "ingest", str(shared(*glb)), "--scale", scale, "-o", str(db)]) == 0
    assert main(["-q", "spaces", str(db), "-o", str(spaces)]) == 0
    layout = strict_json(spaces)
    assert _play(db, spaces, cmds, out, 11.0, "--width", "160", "--height", "120") == 0
    report = strict_json(out / "report.json")
    for name in ("play.glb", "animation.mp4", "parameters.png", "report.json", "store"):
        assert (out / name).exists(), name
    reached = [r for r in report["commands_reached"] if r["parameter"] == "speed"]
    assert [r["value"] for r in reached] == speeds
    assert all(r["error_pct"] < 5.0 for r in reached), reached
    assert report["messages"] == []
    lo, hi = report["spaces"]["locomotion"]["range"]
    annotated = layout["spaces"]["locomotion"]["parameters"]["speed"]
    assert (lo, hi) == pytest.approx((annotated[0], annotated[-1]), abs=1e-9)  # the playable range is the file's
    if any("space" in c for c in cmds):
        assert ("idle", "punch") in [(t["from"], t["to"]) for t in report["transitions"]]


def test_a_turn_at_another_speed_than_the_turn_spaces_says_so(parametric_graph):
    """The studio's turn space is made of walks: A/D at a jog's 2.5 m/s turn at the walk's
    speed, measured on the output meshes, and the controller says so (before: silently); at the
    walk's own speed it says nothing."""
    from surfanim.parametric.controller import Controller, run_script
    from surfanim.parametric.script import achieved_parameters

    graph, roles = parametric_graph
    turn = graph.spaces["turn"]
    walk_speed = turn.measure(turn.map.inverse(25.0)[0])["speed"]
    c = Controller(graph, roles, fps=25.0)
    run = run_script(c, [{"t": 0.5, "speed": 2.5}, {"t": 4, "direction": 25}], 8.0)
    said = [m["message"] for m in c.messages]
    assert said == [f"direction 25 at speed 2.5: turn turns at {walk_speed:.2f} m/s (its sources' speed)"]
    got = achieved_parameters(run["vertices"], 25.0)["speed"]
    assert np.mean(got[150:190]) == pytest.approx(walk_speed, rel=0.05)
    quiet = Controller(graph, roles, fps=25.0)
    run_script(quiet, [{"t": 0.5, "speed": round(walk_speed, 2)}, {"t": 4, "direction": 25}], 5.0)
    assert not quiet.messages
