"""The documented path is a test: every command README.md shows runs as written, and every
synopsis of docs/guide.md is one the parser accepts.

The README's shell block is read from the file itself and run line by line in one scratch
folder, in order, through ``bash`` with the virtual environment's ``bin/`` first on ``PATH``
(what ``source .venv/bin/activate`` does). The only changes are the ones listed in
:data:`ADAPTATIONS` (a smaller studio, the servers on a free port, the placeholders for a user's
own files pointed at ../shared/data); each must still match the README, so the list cannot go
stale. A command added to the README runs here without any edit of this file.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from conftest import REPO, SHARED_DATA

README = REPO / "README.md"
GUIDE = REPO / "docs" / "guide.md"

#: Lines of the README block that are set-up rather than surfanim commands: the test runs in
#: the environment they make (``make test`` has built it before the suite starts).
SETUP = ("source .venv/bin/activate",)

#: (what the README says, what the test runs instead, why). Applied to every command in turn.
ADAPTATIONS: tuple[tuple[str, str, str], ...] = (
    (
        "surfanim studio -o studio",
        "surfanim studio -o studio --vertices 3000",
        "size: 3,000 vertices instead of 10,000 keeps the whole block within a few minutes",
    ),
    ("path/to/frames/", str(SHARED_DATA / "vlasic_samba") + "/", "a real folder of per-frame OBJ meshes"),
    (
        "RobotExpressive.glb",
        str(SHARED_DATA / "robot_expressive" / "RobotExpressive.glb"),
        "a real rigged character with 14 clips",
    ),
)

#: Commands that serve the browser viewer until Ctrl-C: started on a free port, checked to
#: serve the page, then stopped.
SERVERS = re.compile(r"^surfanim (play|view) (?!.*--script)")


def shell_block(path: Path, first_line: str) -> list[str]:
    """The commands of the fenced ``bash`` block of ``path`` that starts with ``first_line``:
    comments and blank lines dropped, one string per command."""
    blocks = re.findall(r"```bash\n(.*?)```", path.read_text(), flags=re.S)
    block = next(b for b in blocks if b.lstrip().startswith(first_line))
    commands = []
    for line in block.splitlines():
        line = re.sub(r"\s+#\s.*$", "", line).strip()  # a trailing comment (no '#' in the commands)
        if line and not line.startswith("#"):
            commands.append(line)
    return commands


def adapt(command: str) -> str:
    for said, run, _why in ADAPTATIONS:
        command = command.replace(said, run)
    if SERVERS.match(command):
        command += " --port 0"
    return command


def test_every_adaptation_matches_the_readme():
    """An adaptation the README no longer needs is a stale one: each must match a command."""
    commands = shell_block(README, "source .venv/bin/activate")
    for said, _run, why in ADAPTATIONS:
        assert any(said in c for c in commands), f"adaptation {said!r} ({why}) matches no README command"
    assert any(SERVERS.match(c) for c in commands)


def _env(tmp: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(Path(sys.executable).parent.parent)
    env.pop("PYTHONPATH", None)
    env["PYTHONPATH"] = str(REPO / "src")  # the checkout under test, whatever venv runs it
    return env


def _serve(command: str, cwd: Path, env: dict[str, str], *, timeout: float = 300) -> str:
    """Start a server command, wait for its address, fetch the page, stop it: its output."""
    import queue
    import threading

    proc = subprocess.Popen(
        ["bash", "-c", f"exec {command}"], cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True)  # type: ignore[union-attr]
    reader.start()
    seen: list[str] = []
    try:
        url = None
        deadline = time.perf_counter() + timeout
        while url is None and time.perf_counter() < deadline:
            try:
                line = lines.get(timeout=1)
            except queue.Empty:
                if proc.poll() is not None and not reader.is_alive():
                    break
                continue
            seen.append(line)
            found = re.search(r"surfanim view(?:er)? on (http://\S+)", line)
            if found:
                url = found.group(1)
        assert url is not None, f"{command!r} served nothing:\n{''.join(seen)}"
        assert url.startswith("http://127.0.0.1:"), url  # bound to this machine unless asked
        with urllib.request.urlopen(url, timeout=30) as page:
            assert page.status == 200 and b"<html" in page.read().lower()
        assert proc.poll() is None, f"{command!r} stopped after serving:\n{''.join(seen)}"
    finally:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        reader.join(5)
        proc.stdout.close()  # type: ignore[union-attr]
    while not lines.empty():
        seen.append(lines.get())
    return "".join(seen)


def _needs_shared(command: str) -> bool:
    return str(SHARED_DATA) in command


@pytest.mark.slow
def test_the_readme_quick_start_runs_as_written(tmp_path):
    """Every line of the README's quick start, in order, in one folder, each exit 0 with no
    traceback; then what the lines promise is there."""
    env = _env(tmp_path)
    commands = shell_block(README, "source .venv/bin/activate")
    ran = []
    for command in commands:
        if command in SETUP:
            continue
        actual = adapt(command)
        if _needs_shared(actual) and not SHARED_DATA.exists():
            break  # the rest of the block is about the user's own files: ../shared/data stands in
        if SERVERS.match(actual):
            output = _serve(actual, tmp_path, env)
        else:
            proc = subprocess.run(
                ["bash", "-o", "pipefail", "-c", actual],
                cwd=tmp_path,
                env=env,
                capture_output=True,
                text=True,
                timeout=900,
            )
            output = proc.stdout + proc.stderr
            assert proc.returncode == 0, f"README command {command!r} failed ({proc.returncode}):\n{output[-3000:]}"
            ran.append((command, proc.stdout))
        assert "Traceback" not in output, f"README command {command!r}:\n{output[-3000:]}"

    # What the block promises, beyond exit 0.
    assert (tmp_path / "walk.mp4").stat().st_size > 10_000
    assert sorted(p.name for p in (tmp_path / "graph").glob("*.png")) >= ["graph.png", "similarity.png"]
    report = json.loads((tmp_path / "stand_to_hit" / "report.json").read_text())
    assert report["achieved"]["distance_planned"] == pytest.approx(10, abs=0.5)
    cost = next(out for c, out in ran if "| jq .cost" in c)
    assert json.loads(cost)["total"] > 0  # jq printed the report's cost: C(P) and its terms
    run = json.loads((tmp_path / "run" / "report.json").read_text())
    assert run["outputs"] and all((tmp_path / "run" / name).exists() for name in run["outputs"])
    assert (tmp_path / "walk_fvv.mp4").stat().st_size > 10_000
    assert (tmp_path / "run_4dvt" / "animation_4dvt.mp4").exists()
    if SHARED_DATA.exists():
        assert (tmp_path / "walking.glb").exists() and (tmp_path / "walking.pc2").exists()
        assert (tmp_path / "walking.obj").exists()
        spaces = json.loads((tmp_path / "spaces.json").read_text())  # strict JSON: no NaN
        assert "locomotion" in spaces["spaces"]
        myrun = json.loads((tmp_path / "myrun" / "report.json").read_text())
        assert myrun["outputs"] and all((tmp_path / "myrun" / n).exists() for n in myrun["outputs"])


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    from surfanim.cli import build_parser

    parser = build_parser()
    assert parser._subparsers is not None
    (action,) = parser._subparsers._group_actions
    assert isinstance(action, argparse._SubParsersAction)
    return dict(action.choices)


def _synopses() -> list[str]:
    return re.findall(r"^### `(surfanim [^`]+)`", GUIDE.read_text(), flags=re.M)


def test_every_command_has_a_synopsis_in_the_guide():
    documented = {s.split()[1] for s in _synopses()}
    missing = sorted(set(_subcommands()) - documented)
    assert not missing, f"docs/guide.md has no section for: {missing}"


@pytest.mark.parametrize("synopsis", _synopses(), ids=lambda s: s.split()[1])
def test_every_synopsis_names_real_options(synopsis):
    """The options a guide synopsis shows exist on that command, and it shows every option the
    parser requires."""
    name = synopsis.split()[1]
    sub = _subcommands()[name]
    known = {o for a in sub._actions for o in a.option_strings}
    shown = set(re.findall(r"(?<![\w-])(--?[A-Za-z][\w-]*)", synopsis))
    unknown = sorted(shown - known)
    assert not unknown, f"`{synopsis}` shows options surfanim {name} does not have: {unknown}"
    required = {max(a.option_strings, key=len) for a in sub._actions if a.required and a.option_strings}
    assert all(any(o in shown for o in a.option_strings) for a in sub._actions if a.required and a.option_strings), (
        f"`{synopsis}` leaves out options surfanim {name} requires: {sorted(required - shown)}"
    )


def test_readme_block_is_what_runs():
    """The block is read from the file: a quick check that the extraction sees it whole."""
    commands = shell_block(README, "source .venv/bin/activate")
    assert commands[0] == "source .venv/bin/activate"
    assert all(shlex.split(c)[0] in {"surfanim", "echo", "source"} for c in commands), commands


@pytest.mark.slow
def test_the_readme_python_runs_as_written(tmp_path, monkeypatch, capsys):
    """The README's Python block, executed as it stands (a 3,000-vertex studio; the user's
    folder of frames is the samba capture)."""
    (block,) = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    samba = SHARED_DATA / "vlasic_samba"
    for said, run in (("n_vertices=10000", "n_vertices=3000"), ('"frames/"', repr(str(samba)))):
        assert said in block, f"the README's Python no longer says {said}"
        block = block.replace(said, run)
    if not samba.exists():
        block = block[: block.index("# your own capture")]
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(block, str(README), "exec"), namespace)
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == "1.3"  # the walk's ground-truth speed, as the comment says
    assert namespace["mesh"].shape == namespace["walk"].vertices.shape[1:]  # one blended frame
    assert namespace["result"].plan.distance == pytest.approx(10.0, abs=0.5)
    if samba.exists():
        assert namespace["db"].names == [s.name for s in namespace["seqs"]]
