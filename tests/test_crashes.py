"""Crash consistency: commands killed with SIGKILL at seeded random moments leave the store as
the previous or the new state, no half-written output, no surviving worker processes, and a
rerun that succeeds."""

import os
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

from conftest import box_mesh
from surfanim.data.store import Store
from surfanim.io.meshfile import write_obj

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc, SIGKILL")]

RNG = np.random.default_rng(20261215)


def _processes_with(marker: str) -> list[int]:
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as fh:
                    if marker.encode() in fh.read():
                        pids.append(int(entry))
            except OSError:
                pass
    return pids


def _kill_after(code: str, delay: float, marker: str) -> None:
    """Run ``code`` in a fresh interpreter and SIGKILL it ``delay`` seconds in (if still running)."""
    proc = subprocess.Popen([sys.executable, "-c", f"# {marker}\n{code}"], stderr=subprocess.DEVNULL)
    try:
        proc.wait(delay)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGKILL)
        proc.wait()


def _cli(*args) -> str:
    return f"from surfanim.cli import main\nmain({[str(a) for a in args]!r} + ['-q'])\n"


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    from surfanim.studio.run import make_studio

    path = tmp_path_factory.mktemp("crash") / "studio"
    make_studio(path, vertices=2000, log=lambda _: None)
    return path


def test_killed_ingest_leaves_the_previous_store_and_no_workers(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    v, f = box_mesh()
    for i in range(40):
        write_obj(folder / f"f_{i:03d}.obj", v + [0.01 * i, 0, 0], f)
    db = tmp_path / "db"
    assert (
        subprocess.run(
            [sys.executable, "-m", "surfanim", "ingest", str(folder), "--name", "first", "-o", str(db)]
        ).returncode
        == 0
    )
    # Parsing slowed down so that the kill lands while the worker processes read.
    slow = (
        "import time, surfanim.io.ingest as ing\n"
        "orig = ing._read_without_texture\n"
        "def slow(p):\n    time.sleep(0.05); return orig(p)\n"
        "ing._read_without_texture = slow\n"
    )
    for delay in RNG.uniform(0.3, 2.5, size=3):
        marker = f"crash-{uuid.uuid4().hex}"
        _kill_after(slow + _cli("ingest", folder, "--name", "second", "-o", db), delay, marker)
        deadline = time.perf_counter() + 10
        while _processes_with(marker) and time.perf_counter() < deadline:
            time.sleep(0.1)
        assert _processes_with(marker) == [], "worker processes outlived the killed ingest"
        names = set(Store.open(db).load().names)  # loads, hash-checked
        assert names in ({"first"}, {"first", "second"})
        if names == {"first", "second"}:
            Store.open(db).remove_sequences(["second"])
    assert (
        subprocess.run(
            [sys.executable, "-m", "surfanim", "ingest", str(folder), "--name", "second", "-o", str(db), "-q"]
        ).returncode
        == 0
    )
    assert set(Store.open(db).sequence_names) == {"first", "second"}


def test_killed_studio_never_blocks_the_rerun(tmp_path):
    out = tmp_path / "studio"
    Store.create(out)  # what a kill between creating the store and writing its motions leaves
    r = subprocess.run([sys.executable, "-m", "surfanim", "studio", "-o", str(out), "--vertices", "2000", "-q"])
    assert r.returncode == 0 and len(Store.open(out).sequence_names) == 14
    r = subprocess.run([sys.executable, "-m", "surfanim", "studio", "-o", str(out), "--vertices", "2000", "-q"])
    assert r.returncode == 2  # a store with sequences still needs --replace
    import shutil

    shutil.rmtree(out)
    for delay in RNG.uniform(0.5, 4.0, size=3):
        _kill_after(_cli("studio", "-o", out, "--vertices", 2000), delay, f"crash-{uuid.uuid4().hex}")
        if Store.exists(out):
            store = Store.open(out)
            assert len(store.sequence_names) in (0, 14)  # all motions are written in one step
            if store.sequence_names:
                break
        r = subprocess.run([sys.executable, "-m", "surfanim", "studio", "-o", str(out), "--vertices", "2000", "-q"])
        assert r.returncode == 0
        assert len(Store.open(out).load().names) == 14
        import shutil

        shutil.rmtree(out)


def test_killed_graph_leaves_a_loadable_store_and_the_rerun_gives_the_same_graph(studio, tmp_path):
    import shutil

    db = tmp_path / "db"
    shutil.copytree(studio, db)
    for delay in RNG.uniform(0.5, 7.0, size=3):
        _kill_after(_cli("graph", db), delay, f"crash-{uuid.uuid4().hex}")
        store = Store.open(db)
        assert len(store.load().names) == 14
    r = subprocess.run([sys.executable, "-m", "surfanim", "graph", str(db), "--json"], capture_output=True, text=True)
    assert r.returncode == 0 and "damaged" not in r.stderr
    clean = tmp_path / "clean"
    shutil.copytree(studio, clean)
    ref = subprocess.run(
        [sys.executable, "-m", "surfanim", "graph", str(clean), "--json"], capture_output=True, text=True
    )
    assert r.stdout == ref.stdout
    staging = db / ".staging"
    assert not staging.is_dir() or not any(staging.iterdir())


def test_killed_synthesize_leaves_no_half_result(studio, tmp_path):
    import shutil

    db = tmp_path / "db"
    shutil.copytree(studio, db)
    out = tmp_path / "out"
    args = ("synthesize", db, "--key", "stand:0", "--key", "walk:20", "--no-video", "-o", out)
    for delay in RNG.uniform(0.5, 8.0, size=3):
        _kill_after(_cli(*args), delay, f"crash-{uuid.uuid4().hex}")
        if out.exists():  # complete, or not there at all
            assert (out / "report.json").is_file() and (out / "synthesis.glb").is_file()
            shutil.rmtree(out)
        assert len(Store.open(db).load().names) == 14
    r = subprocess.run([sys.executable, "-m", "surfanim", *map(str, args), "-q"])
    assert r.returncode == 0 and (out / "report.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["db", "out"]  # no .partial-* leftovers
