"""Files that ask for unbounded work (issue 25.3): spaces files and scripts nested 100,000
deep, integers of thousands of digits, NaN, 20,000 spaces, 40,000 repeated links. Each is one
line naming the file, exit 2, before any work; repeated links count once, in linear time."""

import json
import time

import pytest

from surfanim.cli import main
from surfanim.errors import InputError
from surfanim.io.jsonfile import read_json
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
    from surfanim.parametric.run import check_commands, check_script

    with pytest.raises(InputError, match=says):
        checked = check_script(script, "run.json")
        check_commands(checked["commands"], COMMANDS, "run.json")


def test_a_well_formed_script_passes():
    from surfanim.parametric.controller import COMMANDS
    from surfanim.parametric.run import check_commands, check_script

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
