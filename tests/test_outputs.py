"""Output files: written under a temporary name and renamed, so a failure or a kill leaves
the target as it was, and the leftovers of dead writers go on the next run."""

import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import box_mesh
from surfanim.cli import main
from surfanim.errors import InputError
from surfanim.files import atomic_file, clean_partials, partial_path


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_atomic_file_is_all_or_nothing(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_file(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed while writing")
    assert target.read_text() == "old" and sorted(tmp_path.iterdir()) == [target]
    with atomic_file(target) as tmp:
        tmp.write_text("new")
        assert target.read_text() == "old"  # not visible until complete
    assert target.read_text() == "new" and sorted(tmp_path.iterdir()) == [target]
    with pytest.raises(InputError, match="no such folder"):
        with atomic_file(tmp_path / "nodir" / "x.npy"):
            pass
    with pytest.raises(InputError, match="is a folder"):
        with atomic_file(tmp_path):
            pass


def test_leftovers_of_dead_writers_are_cleaned_and_live_ones_kept(tmp_path):
    dead = tmp_path / f".partial-{_dead_pid()}-0123abcd-C.npy"
    dead.write_bytes(b"\0" * 100)
    dead_dir = tmp_path / f".partial-{_dead_pid()}-89abcdef-frames"
    dead_dir.mkdir()
    (dead_dir / "frame_0.obj").write_text("v 0 0 0\n")
    live = partial_path(tmp_path / "other.glb")  # this process's: alive
    live.write_bytes(b"x")
    user = tmp_path / ".partial-notes.txt"  # not one of ours
    user.write_text("mine")
    assert sorted(clean_partials(tmp_path)) == sorted([dead, dead_dir])
    assert live.exists() and user.exists() and not dead.exists() and not dead_dir.exists()


def _db(path):
    from surfanim.data.database import Database
    from surfanim.data.sequence import MeshSequence
    from surfanim.data.store import save_database

    v, f = box_mesh()
    frames = np.stack([v * (1 + 0.05 * i) for i in range(8)]).astype(np.float32)
    save_database(Database([MeshSequence("a", frames, f)]), path)
    return path


def test_similarity_export_leaves_nothing_when_one_output_fails(tmp_path, capsys):
    db = _db(tmp_path / "db")
    out = tmp_path / "C.npy"
    code = main(["similarity", str(db), "-o", str(out), "--angles", str(tmp_path / "nodir" / "A.npy")])
    err = capsys.readouterr().err
    assert code == 2 and "nodir" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["db"]
    from surfanim.data.store import Store
    from surfanim.graph.build import build_graph, export_similarity

    _, sim, _ = build_graph(Store.open(db))  # past the command's early check: the writer itself
    with pytest.raises(InputError, match="no such folder"):
        export_similarity(sim, out, angles=tmp_path / "nodir" / "A.npy")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["db"]
    stale = tmp_path / f".partial-{_dead_pid()}-0badf00d-C.npy"  # a writer killed mid-write
    stale.write_bytes(b"")
    assert main(["similarity", str(db), "-o", str(out), "--angles", str(tmp_path / "A.npy")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["A.npy", "C.npy", "db"]
    c, a = np.load(out), np.load(tmp_path / "A.npy")
    assert c.shape == a.shape == (8, 8) and np.allclose(np.diag(c), 0)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_kill_while_exporting_leaves_no_target_and_the_rerun_cleans_up(tmp_path):
    import signal
    import time

    db = _db(tmp_path / "db")
    out = tmp_path / "frames"
    # A slow writer: every frame file sleeps, so the kill lands mid-export.
    code = (
        "import time, surfanim.io.export as e\n"
        "orig = e.write_obj\n"
        "def slow(*a, **k):\n    time.sleep(0.2); return orig(*a, **k)\n"
        "e.write_obj = slow\n"
        "from surfanim.cli import main\n"
        f"main(['export', {str(db)!r}, '--sequence', 'a', '-o', {str(out)!r}])\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
    t = time.perf_counter()
    while not any(p.name.startswith(".partial-") for p in tmp_path.iterdir()) and time.perf_counter() - t < 60:
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists() and any(p.name.startswith(".partial-") for p in tmp_path.iterdir())
    assert main(["export", str(db), "--sequence", "a", "-o", str(out)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["db", "frames"] and len(list(out.iterdir())) == 8
