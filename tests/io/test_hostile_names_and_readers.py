"""Hostile input, round two (issue 25.6): names with control characters, two files for one
frame, PLY headers that lie, non-finite coordinates. Each is one line naming the file or
argument, exit 2, nothing written, no traceback or warning."""

import resource
import struct
import subprocess
import sys
import warnings

import numpy as np
import pytest

from conftest import box_mesh
from surfanim.cli import main
from surfanim.data.sequence import MeshSequence
from surfanim.io.meshfile import write_obj, write_ply


@pytest.fixture
def studio_db_path(studio_db, tmp_path):
    from surfanim.data.database import Database
    from surfanim.data.store import save_database

    return save_database(Database([studio_db["walk"]]), tmp_path / "walkdb").path


def _one_line(capsys, code):
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_two_files_for_one_frame_are_refused(tmp_path, capsys):
    v, f = box_mesh()
    (tmp_path / "frames").mkdir()
    for i in range(3):
        write_obj(tmp_path / "frames" / f"frame_{i}.obj", v * (1 + 0.01 * i), f)
    write_ply(tmp_path / "frames" / "frame_1.ply", v, f)
    err = _one_line(capsys, main(["ingest", str(tmp_path / "frames"), "-o", str(tmp_path / "db")]))
    assert "frame_1.obj and frame_1.ply give the same frame number" in err
    assert not (tmp_path / "db").exists()


@pytest.mark.parametrize("name", ["walk\tfast", "walk\nfast", "a\x1b[31mred", "zero\u200bwidth"])
def test_names_with_control_characters_are_refused(tmp_path, capsys, name):
    v, f = box_mesh()
    write_obj(tmp_path / "box.obj", v, f)
    err = _one_line(capsys, main(["ingest", str(tmp_path / "box.obj"), "--name", name, "-o", str(tmp_path / "db")]))
    assert "--name" in err and "control character" in err
    assert not (tmp_path / "db").exists()


def test_blend_and_synthesize_refuse_a_name_with_a_newline(studio_db_path, tmp_path, capsys):
    blend = ["blend", str(studio_db_path), "--sequences", "walk,walk", "--weights", "0.5,0.5", "--no-video"]
    err = _one_line(capsys, main([*blend, "--name", "a\nb", "-o", str(tmp_path / "b")]))
    assert "--name" in err
    syn = ["synthesize", str(studio_db_path), "--key", "walk:0", "--key", "walk:20", "--no-video"]
    err = _one_line(capsys, main([*syn, "--name", "a\tb", "-o", str(tmp_path / "s")]))
    assert "--name" in err
    assert not (tmp_path / "b").exists() and not (tmp_path / "s").exists()


def test_a_ply_without_faces_is_one_line(tmp_path, capsys):
    path = tmp_path / "empty.ply"
    path.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 0\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n"
    )
    err = _one_line(capsys, main(["ingest", str(path), "-o", str(tmp_path / "db")]))
    assert str(path) in err and "no faces" in err


def test_a_binary_ply_claiming_a_billion_faces_is_refused_from_its_header(tmp_path):
    """Under a 1.5 GB address-space limit (the faces it claims would take 13 GB): refused at
    once, one line, not a MemoryError."""
    v, f = box_mesh()
    path = tmp_path / "liar.ply"
    write_ply(path, v, f)
    data = path.read_bytes().replace(b"element face 12", b"element face 1000000000")
    path.write_bytes(data)

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))

    cmd = [sys.executable, "-m", "surfanim", "ingest", str(path), "-o", str(tmp_path / "db")]
    proc = subprocess.run(cmd, capture_output=True, text=True, preexec_fn=limit, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "1000000000 faces" in proc.stderr, proc.stderr
    assert not (tmp_path / "db").exists()


def test_a_glb_with_non_finite_coordinates_says_so(tmp_path, capsys):
    """Not "coordinates reach nan m ... give a --scale" and a RuntimeWarning: the file's values
    are not finite, and no --scale helps."""
    from surfanim.io.export import export_sequence

    v, f = box_mesh()
    v = v.astype(np.float32)
    v[3] = [1234.5, 1234.5, 1234.5]
    seq = MeshSequence("box", np.stack([v, v]), f)
    path = tmp_path / "box.glb"
    export_sequence(seq, path, compress="none")
    data = path.read_bytes()
    mark = struct.pack("<3f", 1234.5, 1234.5, 1234.5)
    assert mark in data
    path.write_bytes(data.replace(mark, struct.pack("<3f", np.nan, np.inf, 0.0)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a leaked RuntimeWarning fails the test
        err = _one_line(capsys, main(["ingest", str(path), "-o", str(tmp_path / "db"), "--scale", "0.001"]))
    assert "holds values that are not finite" in err and "--scale" not in err
    assert not (tmp_path / "db").exists()


def test_a_scale_that_overflows_is_one_line_without_a_warning(tmp_path, capsys):
    """The reach is the file's times the scale, known before the product: a --scale that
    takes finite coordinates past float64 says so (inf m), with no 'overflow in matmul'."""
    v, f = box_mesh(size=200.0)
    write_obj(tmp_path / "big.obj", v, f)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a leaked RuntimeWarning fails the test
        err = _one_line(
            capsys, main(["ingest", str(tmp_path / "big.obj"), "-o", str(tmp_path / "db"), "--scale", "1e307"])
        )
    assert "coordinates reach inf m after --scale 1e+307" in err
    assert not (tmp_path / "db").exists()
