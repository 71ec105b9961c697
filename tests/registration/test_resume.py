"""`surfanim register` stopped and run again (issue 27.5): a kill -9 at any moment leaves the
output absent or complete, the rerun resumes from the frames already registered and gives
what an uninterrupted run gives; a second run for the same output is refused meanwhile."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from surfanim.cli import main

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SIGKILL")


@pytest.fixture(scope="module")
def recon(tmp_path_factory):
    """The studio's stand and walk at 5 fps reconstructed at 3 cm (3D video), 2,000 vertices."""
    from surfanim.data.database import Database
    from surfanim.data.store import save_database
    from surfanim.shape.reconstruct import reconstruct_sequence
    from surfanim.studio import build_studio

    true = build_studio(n_vertices=2000, motions=["stand", "walk"], fps=5)
    made = [reconstruct_sequence(s, 0.03, seed=1).sequence for s in true]
    return save_database(Database(made), tmp_path_factory.mktemp("resume") / "recon")


@pytest.fixture(scope="module")
def uninterrupted(recon, tmp_path_factory):
    from surfanim.data.store import Store

    out = tmp_path_factory.mktemp("whole") / "reg"
    assert main(["register", str(recon.path), "-o", str(out), "-q"]) == 0
    return Store.open(out)


def _done(work: Path) -> int:
    try:
        return (work / "done.log").read_text().count("\n")
    except OSError:
        return 0


def _vertices(store) -> dict[str, np.ndarray]:
    return {n: np.asarray(store.load_sequence(n).vertices) for n in store.sequence_names}


def test_killed_register_leaves_no_output_and_the_rerun_resumes(recon, uninterrupted, tmp_path, capsys):
    from surfanim.data.store import Store

    out = tmp_path / "reg"
    work = tmp_path / ".reg.registering"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2] / "src"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "surfanim", "register", str(recon.path), "-o", str(out), "-q"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    deadline = time.monotonic() + 300
    while _done(work) < 5 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be stopped"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    stopped_at = _done(work)
    assert 5 <= stopped_at < sum(recon.load_sequence(n).n_frames for n in recon.sequence_names)
    assert not out.exists()  # absent, not half written
    capsys.readouterr()
    assert main(["register", str(recon.path), "-o", str(out), "--json"]) == 0
    said = capsys.readouterr()
    assert f"resuming: {stopped_at} of " in said.err + said.out
    import json

    report = json.loads(said.out)
    assert report["resumed"] == stopped_at and report["fitted"] + stopped_at == sum(
        s["frames"] for s in report["sequences"]
    )
    assert not work.exists() and not (tmp_path / ".reg.registering.lock").exists()  # cleaned up
    got, want = _vertices(Store.open(out)), _vertices(uninterrupted)
    for name in want:  # the same frames, fitted from the same starts
        np.testing.assert_allclose(got[name], want[name], atol=1e-6)
    assert Store.open(out).manifest["metadata"]["registration"] == uninterrupted.manifest["metadata"]["registration"]


def test_a_second_run_for_the_same_output_is_refused(recon, tmp_path, capsys):
    from filelock import FileLock

    out = tmp_path / "reg"
    with FileLock(str(tmp_path / ".reg.registering.lock")):
        assert main(["register", str(recon.path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another register run is writing it" in err[0], err
    assert not out.exists()


def test_another_job_in_the_work_folder_is_started_over(recon, uninterrupted, tmp_path, capsys):
    """A work folder left by a run with another template is not resumed: its frames would
    not be this run's."""
    from surfanim.data.store import Store

    out = tmp_path / "reg"
    work = tmp_path / ".reg.registering"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2] / "src"))
    argv = ["register", str(recon.path), "-o", str(out), "--template-frame", "walk:3", "-q"]
    proc = subprocess.Popen([sys.executable, "-m", "surfanim", *argv], env=env, stderr=subprocess.DEVNULL)
    while _done(work) < 3 and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    capsys.readouterr()
    assert main(["register", str(recon.path), "-o", str(out)]) == 0
    said = capsys.readouterr()
    assert "resuming" not in said.err + said.out
    got, want = _vertices(Store.open(out)), _vertices(uninterrupted)
    for name in want:
        np.testing.assert_allclose(got[name], want[name], atol=1e-6)
