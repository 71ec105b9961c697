"""The controller's typed messages (issue 26.3): command records decoded once at the edge, and
the frozen Status every tick returns, against the dicts they replaced."""

import dataclasses
import json

import numpy as np
import pytest

from surfanim.errors import InputError
from surfanim.parametric.commands import (
    Direction,
    EnterSpace,
    Ignored,
    Jump,
    Scheduled,
    SetParameter,
    Speed,
    Stop,
    decode_command,
    schedule,
)
from surfanim.parametric.controller import COMMANDS, Controller, Status, run_script

#: The names of the conftest's parametric graph (its jump space's parameter is ``length``).
NAMES = (*COMMANDS, "speed", "direction", "length")

# -- the decoder --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("given", "records"),
    [
        ({"speed": 1.3}, (Speed(1.3),)),
        ({"direction": -25}, (Direction(-25.0),)),
        ({"jump": {"length": 0.8}}, (Jump(length=0.8),)),
        ({"jump": {"height": 0.3}}, (Jump(height=0.3),)),
        ({"stop": True}, (Stop(),)),
        ({"space": "turn"}, (EnterSpace("turn"),)),
        ({"space": "locomotion", "speed": 2}, (EnterSpace("locomotion", {"speed": 2.0}),)),
        ({"length": 0.5}, (SetParameter("length", 0.5),)),
        # Several in one object: in its key order, its time left out.
        ({"t": 3, "direction": 25, "speed": 1.3}, (Direction(25.0), Speed(1.3))),
    ],
)
def test_every_kind_of_command_decodes_to_its_record(given, records):
    assert decode_command(given, NAMES) == records
    assert decode_command(given, NAMES, strict=False) == records  # a valid command reads the same live
    assert all(isinstance(v, float) for r in records for v in vars(r).values() if isinstance(v, (int, float)))


@pytest.mark.parametrize(
    "record",
    [
        Speed(1.3),
        Direction(-12.5),
        Jump(length=0.8),
        Jump(height=0.25),
        Stop(),
        EnterSpace("jump_length", {"length": 0.7}),
        EnterSpace("stand"),
        SetParameter("length", 0.6),
    ],
)
def test_a_record_round_trips_through_its_json(record):
    text = json.dumps(record.to_json())
    assert decode_command(json.loads(text), NAMES, "round trip") == (record,)


@pytest.mark.parametrize(
    ("given", "says"),
    [
        (
            {"sped": 1.0},
            "run.json: command 2: unknown key 'sped' (known: t, speed, direction, jump, stop, space, length)",
        ),
        ({"jump": {"lenght": 1}}, "run.json: command 2: jump: unknown key 'lenght' (known: length, height)"),
        ({"stop": "yes"}, 'run.json: command 2: stop must be true or false, got "yes"'),
        ({"space": 3}, "run.json: command 2: space must be a space's name, got 3"),
        ({"jump": {"length": "far"}}, 'run.json: command 2: jump must be an object such as {"length": 0.8}, got'),
        ({"jump": {}}, "run.json: command 2: jump must be an object such as"),
        ({"jump": 0.8}, "run.json: command 2: jump must be an object such as"),
        ({"speed": True}, "run.json: command 2: speed must be a number, got true"),
        ({"speed": "1.3"}, 'run.json: command 2: speed must be a number, got "1.3"'),
        ({"direction": None}, "run.json: command 2: direction must be a number, got null"),
        ({"t": "soon", "speed": 1}, 'run.json: command 2: t must be a number, got "soon"'),
        ({"space": "locomotion", "speed": [1]}, "run.json: command 2: speed must be a number, got [1]"),
        ([1, 2], "run.json: command 2 is not an object: [1, 2]"),
    ],
)
def test_a_bad_script_command_is_one_error_naming_it(given, says):
    with pytest.raises(InputError) as err:
        decode_command(given, NAMES, "run.json: command 2")
    assert str(err.value).startswith(says), str(err.value)


@pytest.mark.parametrize(
    ("given", "message"),
    [
        ({"fly": 1}, "unknown command 'fly' (known: speed, direction, jump, stop, space, length); ignored"),
        ({"speed": "fast"}, "speed 'fast' is not a number; ignored"),
        ({"direction": float("nan")}, "direction nan is not a number; ignored"),
        ({"jump": {"length": 1, "height": 1}}, "jump {'length': 1, 'height': 1}: give exactly one of"),
        ({"jump": 3}, 'jump 3: give exactly one of {"length": m} or {"height": m}; ignored'),
        ({"jump": {"length": "far"}}, "jump length 'far' is not a number; ignored"),
        ({"length": []}, "length [] is not a number; ignored"),
        ({"space": "locomotion", "speed": "x"}, "speed 'x' is not a number; ignored"),
        ({}, 'ignored command {}: expected an object such as {"speed": 1.2}'),
        ("walk", "ignored command 'walk': expected an object such as"),
    ],
)
def test_a_bad_live_command_decodes_to_its_message(given, message):
    (record,) = decode_command(given, tuple(dict.fromkeys(NAMES)), strict=False)
    assert isinstance(record, Ignored) and record.message.startswith(message), record


def test_a_strict_decode_leaves_the_controllers_judgements_to_it():
    """What the old script check let through and the controller refused with a message still
    is: a jump with both keys, an empty command (the controller's wording)."""
    (both,) = decode_command({"jump": {"length": 1, "height": 1}}, NAMES, "s")
    assert isinstance(both, Ignored) and "give exactly one" in both.message
    (empty,) = decode_command({}, NAMES, "s")
    assert isinstance(empty, Ignored) and empty.message.startswith("ignored command {}")
    assert decode_command({"t": 1}, NAMES, "s") == ()
    assert schedule({"t": 2.5, "stop": True}, NAMES) == Scheduled(2.5, (Stop(),))


def test_the_records_are_frozen_and_check_themselves():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Speed(1.0).value = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="exactly one"):
        Jump(length=1.0, height=1.0)
    with pytest.raises(ValueError, match="exactly one"):
        Jump()
    given = {"length": 0.5}
    enter = EnterSpace("jump_length", given)
    given["length"] = 9.0  # the caller's dict changed later does not change the record
    assert enter.parameters["length"] == 0.5
    with pytest.raises(TypeError):
        enter.parameters["length"] = 1.0  # type: ignore[index]


# -- the controller takes records and dicts alike ------------------------------------------------


SCRIPT = [
    {"t": 0.5, "speed": 1.3},
    {"t": 3.0, "speed": 2.0, "direction": 10},
    {"t": 4.0, "direction": 0},
    {"t": 5.0, "jump": {"length": 0.8}},
    {"t": 6.5, "fly": 1},
    {"t": 6.6, "speed": 9.0},
    {"t": 7.0, "space": "turn", "direction": 20},
    {"t": 8.5, "stop": True},
]


def test_records_and_dicts_drive_the_controller_alike(parametric_graph):
    graph, roles = parametric_graph
    by_dict = Controller(graph, roles)
    from_dicts = run_script(by_dict, SCRIPT, 10.0)
    by_record = Controller(graph, roles)
    records = [schedule(c, by_record.commands, strict=False) for c in SCRIPT]
    assert records[1].commands == (Speed(2.0), Direction(10.0))
    from_records = run_script(by_record, records, 10.0)
    np.testing.assert_array_equal(from_dicts["vertices"], from_records["vertices"])
    assert [m["message"] for m in by_dict.messages] == [m["message"] for m in by_record.messages]
    assert any("unknown command 'fly'" in m["message"] for m in by_record.messages)
    assert from_dicts["requested"] == from_records["requested"]


def test_a_record_from_the_page_that_is_not_finite_is_a_message(parametric_graph):
    """The viewer builds records from its widgets' values; a page's NaN is the controller's
    message, as it was for the dict."""
    c = Controller(*parametric_graph)
    c.command(Speed(float("nan")))
    c.command(SetParameter("style", 0.5))  # no space has it
    assert [m["message"] for m in c.messages] == [
        "speed nan is not a number; ignored",
        "unknown command 'style' (known: speed, direction, jump, stop, space, length); ignored",
    ]
    assert c.stopped and c.speed == 0.0


# -- Status ---------------------------------------------------------------------------------------


def old_status(c: Controller, seconds: float) -> dict:
    """The dict ``Controller.status`` returned before Status (issue 26.3), as it built it."""
    s = c.state
    sp = c.graph.spaces[s.node]
    return {
        "frame": c.frame,
        "node": s.node,
        "k": s.k,
        "u": s.u.tolist() if isinstance(s.u, np.ndarray) else s.u,
        "weights": sp.weights(s.u).round(3).tolist(),
        "sources": sp.spec.sources,
        "x": s.x,
        "z": s.z,
        "heading_deg": float(np.degrees(s.heading)),
        "in_transition": bool(c.plan) or c.fade is not None,
        "tick_ms": 1000 * seconds,
    }


def test_status_to_json_is_the_old_dict_on_a_studio_run(parametric_graph):
    graph, roles = parametric_graph
    c = Controller(graph, roles)
    entries = sorted(SCRIPT, key=lambda e: e["t"])
    seen_nodes, seen_transition = set(), False
    for f in range(int(10.0 * c.fps)):
        for e in [e for e in entries if f / c.fps - 1 / c.fps < e["t"] <= f / c.fps]:
            c.command(e)
        _, status = c.tick(1 / c.fps)
        assert isinstance(status, Status)
        got, want = status.to_json(), old_status(c, status.tick_ms / 1000)
        assert list(got) == list(want)  # the same keys, in the same order
        assert got == want
        assert json.dumps(got) == json.dumps(want)
        seen_nodes.add(status.node)
        seen_transition |= status.in_transition
    assert {"stand", "locomotion", "jump_length", "turn"} <= seen_nodes and seen_transition


def test_status_weights_are_the_spaces_weights_at_its_pose(parametric_graph):
    """The weights a Status carries (read by the reports, the page and the 4D Video Textures)
    are the space's at the status's own weight ``u``, a partition of unity."""
    graph, roles = parametric_graph
    run = run_script(Controller(graph, roles), SCRIPT, 10.0)
    blends = 0
    for st in run["status"]:
        sp = graph.spaces[st.node]
        np.testing.assert_allclose(st.weights, sp.weights(st.u), atol=1e-12)
        assert st.sources == tuple(sp.spec.sources) and st.weights.shape == (len(st.sources),)
        assert st.weights.min() >= 0 and st.weights.sum() == pytest.approx(1.0)
        blends += int((st.weights > 0).sum() == 2)
    assert blends > 0


def test_status_is_frozen_and_keeps_its_tick(parametric_graph):
    c = Controller(*parametric_graph)
    c.command({"speed": 1.3})
    for _ in range(40):
        _, status = c.tick(1 / c.fps)
    with pytest.raises(dataclasses.FrozenInstanceError):
        status.node = "stand"  # type: ignore[misc]
    c.tick(1.0)  # the controller moves on; the status it returned stays that tick's
    assert status.frame == 40 and c.frame > 40
