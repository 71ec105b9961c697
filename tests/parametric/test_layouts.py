"""4D Parametric Motion Graphs for any user's database: the spaces file (written by
``surfanim spaces``, checked against its JSON Schema), annotated parameters, one-cycle clips,
optional roles and the graph's own commands."""

import json

import numpy as np
import pytest

from conftest import shared
from surfanim.cli import main
from surfanim.data.sequence import MeshSequence
from surfanim.errors import InputError
from surfanim.parametric.build import build_parametric_graph, layout_roles, space_specs, validate_layout
from surfanim.parametric.controller import Controller, run_script
from surfanim.parametric.motion import local_poses, root_motion
from surfanim.parametric.suggest import measure_sequence, suggest_layout


@pytest.mark.parametrize(
    ("layout", "key"),
    [
        ({"spaces": {"walk": {"parameter": "speed"}}}, "spaces.walk"),
        ({"spaces": {"walk": {"sources": []}}}, "spaces.walk.sources"),
        ({"spaces": {"walk": {"sources": ["a"], "cyclic": "yes"}}}, "spaces.walk.cyclic"),
        ({"spaces": {"w": {"sources": ["a", "b"], "parameters": {"speed": [1.0]}}}}, "spaces.w.parameters.speed"),
        ({"spaces": {"w": {"sources": ["a"]}}, "links": [["w", "x"]]}, "links.0"),
        ({"spaces": {"w": {"sources": ["a"]}}, "roles": {"idle": "x"}}, "roles.idle"),
        ({"spaces": {"w": {"sources": ["a"]}}, "start": "x"}, "start"),
        ({"spaces": {"w": {"sources": ["a"]}}, "extra": 1}, "(top level)"),
        ({"spaces": {"w": {"sources": ["a"], "forward": "up"}}}, "spaces.w.forward"),
    ],
)
def test_a_bad_spaces_file_is_one_line_naming_the_key(layout, key):
    with pytest.raises(InputError) as err:
        validate_layout(layout, "s.json")
    line = str(err.value)
    assert "\n" not in line and line.startswith(f"s.json: {key}")


def test_play_refuses_a_bad_spaces_file_in_one_line(parametric_studio, tmp_path, capsys):
    from surfanim.data.database import Database
    from surfanim.data.store import save_database

    db = save_database(Database([parametric_studio["stand"]]), tmp_path / "db").path
    (tmp_path / "s.json").write_text(json.dumps({"spaces": {"idle": {"sources": ["stand"], "parameter": 3}}}))
    (tmp_path / "run.json").write_text(json.dumps([{"t": 1, "speed": 1.0}]))
    code = main(
        [
            "play",
            str(db),
            "--spaces",
            str(tmp_path / "s.json"),
            "--script",
            str(tmp_path / "run.json"),
            "-o",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "spaces.idle.parameter" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "o").exists()


def test_roles_are_optional_and_found_by_parameter():
    layout = {
        "spaces": {
            "run": {"sources": ["a", "b"], "parameter": "speed"},
            "rest": {"sources": ["c"]},
            "leap": {"sources": ["d", "e"], "parameter": "length", "cyclic": False},
            "punch": {"sources": ["f", "g"], "parameters": {"strength": [0.2, 0.9]}, "cyclic": False},
        }
    }
    roles = layout_roles(layout, space_specs(layout))
    assert (roles.idle, roles.locomotion, roles.turn, roles.jump_length, roles.jump_height) == (
        "rest",
        "run",
        None,
        "leap",
        None,
    )
    assert layout_roles({**layout, "start": "run"}, space_specs(layout)).idle == "run"


def test_suggested_layout_of_the_studio_finds_its_spaces(parametric_studio):
    """The measured layout of the studio's motions is the one its authors wrote (STUDIO_LAYOUT)."""
    measured = {n: measure_sequence(s) for n, s in parametric_studio.items()}
    for n, m in measured.items():
        truth = parametric_studio[n].metadata["ground_truth"]
        if truth.get("speed"):  # the root speed, and the feet say the same within 5 %
            assert m["speed"] == pytest.approx(truth["speed"], rel=0.02)
            assert m["foot_speed"] == pytest.approx(truth["speed"], rel=0.05)
    layout = suggest_layout(measured)
    validate_layout(layout)
    spaces = layout["spaces"]
    assert spaces["idle"]["sources"] == ["stand"] and layout["start"] == "idle"
    assert spaces["locomotion"] == {"sources": ["walk_slow", "walk", "jog"], "parameter": "speed"}
    assert spaces["turn"] == {"sources": ["walk_turn_right", "walk", "walk_turn_left"], "parameter": "direction"}
    clips = {n: d for n, d in spaces.items() if d.get("cyclic") is False}
    assert sorted(d["sources"][0] for d in clips.values()) == ["jump_long", "jump_short"]
    assert ["idle", "locomotion"] in layout["links"] and ["locomotion", "turn"] in layout["links"]


def _in_place(seq: MeshSequence, name: str) -> MeshSequence:
    """``seq`` with its root removed: the in-place clip a game engine would ship."""
    v = np.asarray(seq.vertices, np.float64)
    ground, heading = root_motion(v, v[0])
    local = local_poses(v, ground, np.zeros_like(heading))
    return MeshSequence(name, local, seq.faces, fps=seq.fps)


def test_annotated_speeds_drive_in_place_clips(parametric_studio):
    """In-place walk and jog with annotated speeds: the character travels at the commanded speed,
    the feet estimate that speed, and the speed map is exact at the sources."""
    clips = {n: _in_place(parametric_studio[n], n + "_ip") for n in ("walk", "jog")}
    clips["stand"] = parametric_studio["stand"]
    for n in ("walk", "jog"):
        m = measure_sequence(clips[n])
        assert m["in_place"] and m["foot_speed"] == pytest.approx(
            parametric_studio[n].metadata["ground_truth"]["speed"], rel=0.05
        )
    layout = {
        "spaces": {
            "stand": {"sources": ["stand"]},
            "go": {"sources": ["walk", "jog"], "parameters": {"speed": [1.3, 2.5]}},
        },
        "links": [["stand", "go"]],
    }
    graph, roles = build_parametric_graph(clips, layout, log=None)
    assert roles.idle == "stand" and roles.locomotion == "go"
    m = graph.spaces["go"].map
    # What the root does is the annotation (within the time warp's redistribution of the steps).
    assert m.p[0] == pytest.approx(1.3, rel=0.01) and m.p[-1] == pytest.approx(2.5, rel=0.01)
    c = Controller(graph, roles, fps=25.0)
    run = run_script(c, [{"t": 0.5, "speed": 1.9}], 8.0)
    cen = run["vertices"][-51:].mean(1)[:, [0, 2]]
    assert np.linalg.norm(cen[-1] - cen[0]) / 2.0 == pytest.approx(1.9, rel=0.05)
    assert not c.messages


def test_a_user_named_parameter_and_the_space_command(parametric_studio):
    seqs = dict(parametric_studio)
    layout = {
        "spaces": {
            "stand": {"sources": ["stand"]},
            "gait": {"sources": ["walk", "jog"], "parameters": {"style": [0.0, 1.0]}},
            "hop": {"sources": ["jump_short"], "cyclic": False},
        },
        "links": [["stand", "gait"], ["stand", "hop"]],
    }
    graph, roles = build_parametric_graph(seqs, layout, log=None)
    assert roles.locomotion is None
    c = Controller(graph, roles, fps=25.0)
    assert "style" in c.commands and "space" in c.commands
    run = run_script(c, [{"t": 0.5, "style": 0.25}, {"t": 5, "space": "hop"}, {"t": 4, "speed": 2}], 9.0)
    at4 = run["status"][int(4.5 * 25)]
    assert at4.node == "gait" and at4.weights == pytest.approx([0.75, 0.25], abs=0.02)
    nodes = [s.node for s in run["status"]]
    assert "hop" in nodes and nodes[-1] == "gait"  # the clip played once, then back to what was asked
    assert any("no locomotion space" in m["message"] for m in c.messages)
    c.command({"space": "gait", "speed": 1})
    assert "not its parameter" in c.messages[-1]["message"]


def test_routes_cross_any_number_of_links(parametric_graph):
    graph, roles = parametric_graph
    c = Controller(graph, roles, fps=25.0)
    assert c._route("stand", "turn") == "locomotion"  # stand - locomotion - turn
    assert c._route("turn", "jump_length") == "locomotion"


def test_robot_expressive_spaces_to_a_scripted_run(tmp_path, capsys):
    """The issue's user: RobotExpressive ingested, `surfanim spaces`, one edit (Running's speed:
    its feet touch the floor for single frames), then a scripted run whose commanded speeds are
    reached within 5 % and whose punch plays once."""
    glb = shared("robot_expressive", "RobotExpressive.glb")
    db, spaces = tmp_path / "robot", tmp_path / "s.json"
    assert main(["-q", "ingest", str(glb), "--scale", "0.38", "-o", str(db)]) == 0
    assert main(["-q", "spaces", str(db), "-o", str(spaces)]) == 0
    err = capsys.readouterr().err
    assert "Running is named like a gait" in err
    layout = json.loads(spaces.read_text())
    assert layout["spaces"]["idle"]["sources"] == ["Idle"]
    assert layout["spaces"]["locomotion"]["sources"] == ["Walking"]  # in place: an annotated speed
    walking = layout["spaces"]["locomotion"]["parameters"]["speed"][0]
    assert 1.2 < walking < 1.9
    assert layout["measured"]["Walking"]["one_cycle"] and layout["spaces"]["punch"]["cyclic"] is False
    # The edit the note asks for.
    layout["spaces"]["locomotion"] = {"sources": ["Walking", "Running"], "parameters": {"speed": [walking, 3.5]}}
    del layout["spaces"]["running"]
    layout["links"] = [k for k in layout["links"] if "running" not in k]
    spaces.write_text(json.dumps(layout))
    script = tmp_path / "run.json"
    cmds = [{"t": 1, "speed": 1.6}, {"t": 5, "speed": 3.0}, {"t": 9, "stop": True}, {"t": 12, "space": "punch"}]
    script.write_text(json.dumps({"seconds": 15, "commands": cmds}))
    out = tmp_path / "out"
    assert (
        main(["-q", "play", str(db), "--spaces", str(spaces), "--script", str(script), "-o", str(out), "--no-video"])
        == 0
    )
    report = json.loads((out / "report.json").read_text())
    reached = {r["value"]: r for r in report["commands_reached"] if r["parameter"] == "speed"}
    assert set(reached) == {1.6, 3.0}
    assert all(r["error_pct"] <= 5.0 for r in reached.values())
    assert [(t["from"], t["to"]) for t in report["transitions"]] == [
        ("idle", "locomotion"),
        ("locomotion", "idle"),
        ("idle", "punch"),
        ("punch", "idle"),
    ]
    assert not report["messages"]


def test_robot_expressive_is_served_in_the_browser_from_its_spaces_file(tmp_path):
    """`surfanim play robot --spaces s.json` (the file `surfanim spaces` wrote, unedited): the
    viewer starts, coloured with the robot's vertex colours, and its page lists the robot's own
    commands."""
    import signal

    browser = pytest.importorskip("browser")
    pytest.importorskip("viser")
    if browser.chromium() is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    import asyncio

    glb = shared("robot_expressive", "RobotExpressive.glb")
    db, spaces = tmp_path / "robot", tmp_path / "s.json"
    assert main(["-q", "ingest", str(glb), "--scale", "0.38", "-o", str(db)]) == 0
    assert main(["-q", "spaces", str(db), "-o", str(spaces)]) == 0
    args = ["play", str(db), "--spaces", str(spaces), "--port", "0"]
    with browser.served(args, "viewer on") as (proc, url, startup):
        assert url is not None, startup
        assert "(colors surface" in startup, startup  # the robot's vertex colours

        async def scenario(page):
            await asyncio.sleep(3.0)
            return await page.js("document.body.innerText")

        text = asyncio.run(browser.drive(url, scenario))
        assert "commands" in text and "punch" in text and "speed (m/s)" in text
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 0


def test_one_take_spaces_file_plays_and_says_what_it_cannot(tmp_path, capsys):
    """A plausible spaces file for one capture (the samba take): plays; a speed command becomes
    a message, not a crash (before: AttributeError on the missing locomotion space)."""
    db = tmp_path / "samba"
    assert main(["-q", "ingest", str(shared("vlasic_samba")), "--fps", "25", "-o", str(db)]) == 0
    from surfanim.data.store import Store

    name = Store.open(db).sequence_names[0]
    (tmp_path / "s.json").write_text(json.dumps({"spaces": {"take": {"sources": [name]}}}))
    (tmp_path / "run.json").write_text(json.dumps([{"t": 1, "speed": 1.0}, {"t": 2, "space": "take"}]))
    out = tmp_path / "out"
    args = ["-q", "play", str(db), "--spaces", str(tmp_path / "s.json"), "--script", str(tmp_path / "run.json")]
    assert main([*args, "-o", str(out), "--no-video"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert [m["message"] for m in report["messages"]] == [
        "speed: this graph has no locomotion space (a cyclic space with a speed parameter); ignored"
    ]
