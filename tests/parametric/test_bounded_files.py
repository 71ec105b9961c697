"""Files that ask for unbounded work (issue 25.3): spaces files and scripts nested 100,000
deep, integers of thousands of digits, NaN, 20,000 spaces, 40,000 repeated links. Each is one
line naming the file, exit 2, before any work; repeated links count once, in linear time."""

import json
import time

import pytest

from surfanim.cli import main
from surfanim.errors import InputError
from surfanim.jsonfile import read_json
from surfanim.parametric.build import build_parametric_graph, read_layout


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("[" * 100_000 + "]" * 100_000, "nested too deep"),
        ('{"seconds": ' + "9" * 5000 + "}", "digits"),
        ('{"seconds": NaN}', "NaN is not a JSON number"),
        ('{"seconds": -Infinity}', "Infinity is not a JSON number"),
    ],
)
def test_hostile_json_is_one_line(tmp_path, text, says):
    path = tmp_path / "x.json"
    path.write_text(text)
    with pytest.raises(InputError, match=says) as info:
        read_json(path, "script")
    assert str(path) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("what", ["--spaces", "--script"])
def test_play_refuses_hostile_json_in_one_line(tmp_path, capsys, what):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    args = ["play", str(tmp_path / "no-db"), what, str(deep)]
    if what == "--script":
        args += ["-o", str(tmp_path / "out")]
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err


def test_twenty_thousand_spaces_are_refused_before_any_work(tmp_path):
    layout = {"spaces": {f"s{i}": {"sources": ["walk"]} for i in range(20_000)}}
    path = tmp_path / "spaces.json"
    path.write_text(json.dumps(layout))
    t = time.perf_counter()
    with pytest.raises(InputError, match="spaces"):
        read_layout(path)
    assert time.perf_counter() - t < 10


def test_repeated_links_count_once_in_linear_time(parametric_studio):
    """40,000 copies of one link (1.3 MB) build the graph of one link: before, 10,000 took 39 s
    and 40,000 ran past 120 s."""
    layout = {
        "spaces": {"stand": {"sources": ["stand"]}, "locomotion": {"sources": ["walk"], "parameter": "speed"}},
        "links": [["stand", "locomotion"]] * 40_000 + [["locomotion", "stand"]],
    }
    graph, _ = build_parametric_graph(parametric_studio, layout, log=None)
    assert list(graph.links) == [("stand", "locomotion"), ("locomotion", "stand")]


@pytest.mark.parametrize(
    ("script", "says"),
    [
        ({"commands": [{"t": 1, "speed": True}]}, "speed must be a number, got true"),
        (
            {"seconds": "10", "commands": [{"t": 1, "speed": 1.2}]},
            'seconds must be a duration in \\(0, 3600\\], got "10"',
        ),
        ({"commands": [{"t": 1, "stop": "yes"}]}, 'stop must be true or false, got "yes"'),
        ({"commands": [{"t": "1", "speed": 1.2}]}, 'non-numeric time t="1"'),
        ({"commands": [{"t": 1, "jump": {"length": "far"}}]}, "jump must be an object"),
        ({"commands": [{"t": 1, "space": 3}]}, "space must be a space's name"),
        ({"commands": [{"t": 100000, "speed": 1.2}]}, "last command is at t=100000 s"),
    ],
)
def test_script_values_are_checked_strictly(script, says):
    """Before: ``"speed": true``, ``"seconds": "10"`` and ``"stop": "yes"`` were accepted
    silently, and ``t: 100000`` said "got None"."""
    from surfanim.parametric.controller import COMMANDS
    from surfanim.parametric.script import check_commands, check_script

    with pytest.raises(InputError, match=says):
        checked = check_script(script, "run.json")
        check_commands(checked["commands"], COMMANDS, "run.json")


def test_a_well_formed_script_passes():
    from surfanim.parametric.controller import COMMANDS
    from surfanim.parametric.script import check_commands, check_script

    script = {
        "seconds": 12,
        "commands": [{"t": 1, "speed": 1.3}, {"t": 4, "direction": 25}, {"t": 7, "jump": {"length": 0.8}}],
    }
    checked = check_script(script)
    check_commands(checked["commands"], COMMANDS)
    assert checked["seconds"] == 12.0
    check_commands(check_script([{"t": 10, "stop": True}, {"t": 2, "space": "walk", "speed": 1}])["commands"], COMMANDS)


def test_a_role_given_a_space_that_cannot_play_it_is_one_line(parametric_studio):
    """Before: ``roles: {"locomotion": "hit"}`` (a clip) gave an AssertionError."""
    layout = {
        "spaces": {"stand": {"sources": ["stand"]}, "hop": {"sources": ["jump_short"], "cyclic": False}},
        "links": [["stand", "hop"]],
        "roles": {"locomotion": "hop"},
    }
    with pytest.raises(InputError, match=r"roles\.locomotion: 'hop' cannot steer it: locomotion needs a cyclic space"):
        build_parametric_graph(parametric_studio, layout, log=None)


@pytest.mark.parametrize(
    ("space", "says"),
    [
        # Before: "cannot convert float NaN to integer".
        (
            {"sources": ["walk_slow", "walk", "jog"], "parameters": {"speed": [-1e308, 0, 1e308]}},
            r"parameters.speed.\d: -?1e\+308 is (less than the minimum of -|greater than the maximum of )1000000 ",
        ),
        # Before: accepted, the space's range came out 0-4 m/s and a commanded 1.3 m/s played 0.89.
        (
            {"sources": ["walk_slow", "walk", "jog"], "parameters": {"speed": [1, 2, 1e308]}},
            "parameters.speed.2: 1e\\+308 is greater than the maximum of 1000000",
        ),
        (
            {"sources": ["walk_slow", "walk", "jog"], "parameters": {"speed": [1, 2, 50]}},
            "parameters.speed reaches 50 m/s, beyond the 30 m/s any motion reaches",
        ),
        (
            {"sources": ["walk_slow", "walk", "jog"], "parameter": "speed", "keys": {"KeyQ": 1e308}},
            "keys.KeyQ: 1e\\+308 is greater than the maximum of 1000",
        ),
        (
            {"sources": ["walk_slow", "walk", "jog"], "parameter": "speed", "keys": {"KeyQ": -1e308}},
            "keys.KeyQ: -1e\\+308 is less than the minimum of -1000",
        ),
    ],
)
def test_annotated_values_and_key_rates_are_bounded(tmp_path, capsys, space, says):
    """Each is one line naming the key, exit 2, before any space is built (spaces -> play,
    with the file as a user would write it)."""
    path = tmp_path / "spaces.json"
    path.write_text(json.dumps({"spaces": {"stand": {"sources": ["stand"]}, "go": space}, "links": [["stand", "go"]]}))
    with pytest.raises(InputError, match=says):
        from surfanim.parametric.build import space_specs

        space_specs(read_layout(path))
    code = main(
        ["play", str(tmp_path / "no-db"), "--spaces", str(path), "--script", str(path), "-o", str(tmp_path / "o")]
    )
    assert code == 2 and capsys.readouterr().err.count("\n") == 1 and not (tmp_path / "o").exists()


def test_key_rates_from_a_layout_dict_are_bounded():
    """The viewer's own check, for layouts given as dicts (the library's path): NaN and inf too."""
    from surfanim.viewer.server import key_bindings

    for rate in (float("nan"), float("-inf"), 1e308, True):
        layout = {"spaces": {"go": {"sources": ["walk"], "parameter": "speed", "keys": {"KeyQ": rate}}}}
        with pytest.raises(InputError, match="the rate must be a number within"):
            key_bindings(layout)
    assert key_bindings({"spaces": {"go": {"sources": ["walk"], "keys": {"KeyQ": 0.5}}}}) == {"KeyQ": ("go", 0.5)}


def test_a_grid_of_one_motion_is_one_line(parametric_studio):
    """Before: an 87-line QhullError traceback (the four measured points coincide)."""
    layout = {
        "spaces": {
            "stand": {"sources": ["stand"]},
            "grid": {"sources": [["walk", "walk"], ["walk", "walk"]], "parameter": ["speed", "direction"]},
        },
        "links": [["stand", "grid"]],
    }
    with pytest.raises(
        InputError, match=r"space 'grid': its grid of sources measures speed .* do not span an area"
    ) as info:
        build_parametric_graph(parametric_studio, layout, log=None)
    assert "\n" not in str(info.value) and "sources walk)" in str(info.value)
