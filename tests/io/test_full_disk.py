"""Writers on a disk that fills up: one line, exit 2, the previous file intact, and no file the
user did not name written or replaced without saying so.

Two ways of running out of room, both real: a process file-size limit (RLIMIT_FSIZE: every
write past it fails with EFBIG, on any machine) and, where this process may mount one, a small
tmpfs (ENOSPC). Before: ``export -o F/w.usdz`` on a full tmpfs exited 0, printed its success
line and replaced the user's ``w.usdz`` with a truncated zip nothing could read.
"""

import os
import resource
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import shared
from surfanim.cli import main
from surfanim.data.database import Database
from surfanim.data.store import save_database
from surfanim.errors import OutputError
from surfanim.verify import check_written

FORMATS = ["w.glb", "w.usdz", "w.usdc", "w.usda", "w.pc2", "w.mdd"]


@pytest.fixture(scope="module")
def walk_db(tmp_path_factory, studio_db):
    """A store holding the studio's walk (its texture too: the files beside an export)."""
    path = tmp_path_factory.mktemp("full") / "db"
    return save_database(Database([studio_db["walk"]]), path).path


def _export(db, out, *extra, fsize=None):
    """``surfanim export`` in a child process, optionally under a file-size limit."""

    def limit():
        if fsize is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of a kill
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    cmd = [sys.executable, "-m", "surfanim", "export", str(db), "--sequence", "walk", "-o", str(out), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, preexec_fn=limit, timeout=300)


def _one_line_failure(proc):
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


@pytest.mark.parametrize("name", FORMATS)
def test_a_write_past_a_file_size_limit_keeps_the_previous_file(walk_db, tmp_path, name):
    if "usd" in name:
        pytest.importorskip("pxr")
    out = tmp_path / name
    assert _export(walk_db, out).returncode == 0
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    proc = _export(walk_db, out, "--replace", fsize=64_000)
    line = _one_line_failure(proc)
    assert str(out) in line and "kept" in line, line
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # untouched, no leftovers
    assert "frames ->" not in proc.stdout


def _tmpfs(path: Path, size: str) -> bool:
    if os.geteuid() != 0:
        return False
    path.mkdir()
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)]).returncode == 0


@pytest.mark.parametrize("name", ["w.usdz", "w.usdc", "w.glb"])
def test_a_full_tmpfs_keeps_the_previous_file(walk_db, tmp_path, name):
    """The issue's case: the disk fills while the file is written (the free-disk estimate is
    met, the write is not)."""
    if "usd" in name:
        pytest.importorskip("pxr")
    disk = tmp_path / "disk"
    if not _tmpfs(disk, "12m"):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        out = disk / name
        assert _export(walk_db, out).returncode == 0
        old = out.read_bytes()
        room = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
        # Leave a little more than the estimate of the GLB's disk check, less than the write.
        (disk / "filler").write_bytes(b"\0" * max(room - int(0.6 * len(old)), 0))
        proc = _export(walk_db, out, "--replace")
        if proc.returncode == 0:  # it fit after all: then it must be whole
            check_written(out)
        else:
            assert "kept" in _one_line_failure(proc) or "disk" in proc.stderr
            assert out.read_bytes() == old
        if name == "w.usdz":
            with zipfile.ZipFile(out) as z:
                assert z.testzip() is None
        assert not [p for p in disk.iterdir() if p.name.startswith(".partial-")]
    finally:
        subprocess.run(["umount", str(disk)])


@pytest.mark.parametrize(
    ("name", "beside"),
    [("a.glb", []), ("a.usdc", ["a.png"]), ("a.pc2", ["a.obj", "a.mtl", "a.png"]), ("a.mdd", ["a.obj"])],
)
def test_existing_outputs_are_refused_without_replace(walk_db, tmp_path, capsys, name, beside):
    if "usd" in name:
        pytest.importorskip("pxr")
    target = tmp_path / name
    mine = tmp_path / (beside[-1] if beside else name)
    mine.write_bytes(b"the user's own file")
    args = ["export", str(walk_db), "--sequence", "walk", "-o", str(target)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(mine) in err and "--replace" in err
    assert mine.read_bytes() == b"the user's own file"
    assert sorted(p.name for p in tmp_path.iterdir()) == [mine.name]
    # With --replace, every file written is named on the success line.
    assert main([*args, "--replace"]) == 0
    said = capsys.readouterr().out
    for other in beside:
        assert other in said and (tmp_path / other).exists()


def test_a_point_cache_names_the_rest_mesh_it_writes_beside_it(walk_db, tmp_path, capsys):
    assert main(["export", str(walk_db), "--sequence", "walk", "-o", str(tmp_path / "w"), "--format", "pc2"]) == 0
    said = capsys.readouterr().out
    assert all(name in said for name in ("w.pc2", "w.obj", "w.mtl", "w.png"))


def test_similarity_refuses_one_file_for_both_outputs(walk_db, tmp_path, capsys):
    c = tmp_path / "C.npy"
    assert main(["similarity", str(walk_db), "-o", str(c), "--angles", str(tmp_path / "." / "C.npy")]) == 2
    err = capsys.readouterr().err
    assert "--angles" in err and err.count("\n") == 1
    assert not c.exists()


@pytest.mark.parametrize("name", ["x.glb", "x.usdz", "x.pc2", "x.mdd", "x.png", "x.npy", "x.json"])
def test_check_written_finds_every_cut(tmp_path, name):
    """The read-back check against independent truth: a whole file passes, the same file cut
    at any byte fails (a cut a format cannot notice would be a gap in the guarantee)."""
    from conftest import box_mesh
    from surfanim.data.sequence import MeshSequence
    from surfanim.io.export import export_sequence
    from surfanim.io.pointcache import write_mdd, write_pc2

    v, f = box_mesh()
    seq = MeshSequence("box", np.stack([v, v * 1.1, v * 1.2]).astype(np.float32), f)
    path = tmp_path / name
    if name == "x.glb":
        export_sequence(seq, path)
    elif name == "x.usdz":
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("a.usdc", b"x" * 5000)
    elif name == "x.pc2":
        write_pc2(path, seq)
    elif name == "x.mdd":
        write_mdd(path, seq)
    elif name == "x.png":
        from PIL import Image

        Image.fromarray(np.zeros((16, 16, 3), np.uint8)).save(path)
    elif name == "x.npy":
        np.save(path, np.arange(1000.0))
    else:
        path.write_text('{"a": [1, 2, 3], "b": "text"}')
    data = path.read_bytes()
    check_written(path)
    rng = np.random.default_rng(0)
    for cut in sorted({0, 1, len(data) - 1, *rng.integers(1, len(data), 20).tolist()}):
        path.write_bytes(data[:cut])
        with pytest.raises(OutputError, match=name):
            check_written(path)


def test_check_written_reads_a_real_usd_crate(tmp_path):
    pytest.importorskip("pxr")
    from surfanim.data.sequence import MeshSequence
    from surfanim.io.meshfile import read_obj
    from surfanim.io.usd import write_usd

    mesh = read_obj(shared("vlasic_samba", "mesh_0000.obj"))
    seq = MeshSequence("samba", np.stack([mesh.vertices] * 3).astype(np.float32), mesh.faces)
    path = tmp_path / "s.usdc"
    write_usd(path, seq)
    check_written(path)
    data = path.read_bytes()
    for cut in (len(data) // 3, len(data) - 9, len(data) - 1):
        path.write_bytes(data[:cut])
        with pytest.raises(OutputError):
            check_written(path)
