"""The command line, run as a user runs it: exit codes, one-line errors, nothing written on bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import box_mesh, shared
from surfanim.cli import main
from surfanim.io.meshfile import write_obj


def run(*args, capsys):
    code = main([*map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def obj_folder(path, frames=4, shuffle_at=None, nan_at=None):
    path.mkdir()
    v, f = box_mesh()
    for i in range(frames):
        faces = f[::-1].copy() if shuffle_at is not None and i >= shuffle_at else f
        verts = v + [0.2 * i, 0, 0]
        if nan_at == i:
            verts[2, 1] = np.nan
        write_obj(path / f"frame_{i}.obj", verts, faces)
    return path


def test_ingest_info_export_on_a_folder(tmp_path, capsys):
    src = obj_folder(tmp_path / "capture", frames=12)  # frame_10 sorts after frame_9
    db = tmp_path / "db"
    code, out, err = run("ingest", src, "-o", db, "--fps", "30", capsys=capsys)
    assert code == 0, err
    code, out, _ = run("info", db, "--json", capsys=capsys)
    info = json.loads(out)
    assert info["shared_topology"] is True
    (s,) = info["sequences"]
    assert (s["name"], s["frames"], s["vertices"], s["faces"], s["fps"]) == ("capture", 12, 8, 12, 30.0)
    assert s["consistent_topology"] is True
    assert s["distance"] == pytest.approx(11 * 0.2, rel=1e-5)  # natural order: no back-and-forth
    for out_name in ("cap.glb", "cap.usdc", "frames"):
        code, _, err = run("export", db, "--sequence", "capture", "-o", tmp_path / out_name, capsys=capsys)
        assert code == 0, err
    assert len(list((tmp_path / "frames").glob("*.obj"))) == 12
    code, out, _ = run("info", db, capsys=capsys)
    assert "capture" in out and "shared topology: yes" in out


def test_scale_and_up_axis(tmp_path, capsys):
    src = obj_folder(tmp_path / "zup", frames=2)
    db = tmp_path / "db"
    assert run("ingest", src, "-o", db, "--up", "z", "--scale", "2", capsys=capsys)[0] == 0
    from surfanim.data.store import load_database

    seq = load_database(db)["zup"]
    v, _ = box_mesh()
    np.testing.assert_allclose(seq.vertices[0], 2 * np.stack([v[:, 0], v[:, 2], -v[:, 1]], 1), atol=1e-6)


def _assert_clean_failure(code, out, err, *must_name):
    assert code == 2
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for name in must_name:
        assert str(name) in lines[0], lines[0]


@pytest.mark.parametrize(
    "case", ["missing", "empty", "not_mesh", "nan", "truncated", "mixed", "mixed_count", "bad_glb", "bad_ply"]
)
def test_bad_input_one_line_and_nothing_written(tmp_path, capsys, case):
    db = tmp_path / "out_db"
    if case == "missing":
        src = tmp_path / "nowhere"
        named = src
    elif case == "empty":
        src = tmp_path / "empty"
        src.mkdir()
        named = src
    elif case == "not_mesh":
        src = tmp_path / "notes.txt"
        src.write_text("not a mesh")
        named = src
    elif case == "nan":
        src = obj_folder(tmp_path / "cap", nan_at=2)
        named = src / "frame_2.obj"
    elif case == "truncated":
        src = obj_folder(tmp_path / "cap")
        text = (src / "frame_3.obj").read_text()
        (src / "frame_3.obj").write_text(text[: len(text) // 2])
        named = src / "frame_3.obj"
    elif case == "mixed":
        src = obj_folder(tmp_path / "cap", shuffle_at=2)
        named = "frame_2.obj"
    elif case == "mixed_count":
        src = obj_folder(tmp_path / "cap")
        v, f = box_mesh()
        write_obj(src / "frame_2.obj", v[:7], f[f.max(1) < 7])
        named = "frame_2.obj"
    elif case == "bad_glb":
        src = tmp_path / "broken.glb"
        src.write_bytes(b"glTF\x02\x00\x00\x00\xff\xff\x00\x00")
        named = src
    elif case == "bad_ply":
        src = tmp_path / "cap"
        src.mkdir()
        (src / "a.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n0\n")
        named = src / "a.ply"
    code, out, err = run("ingest", src, "-o", db, capsys=capsys)
    _assert_clean_failure(code, out, err, named)
    assert not db.exists()


def test_mixed_topology_is_3d_video_when_asked(tmp_path, capsys):
    src = obj_folder(tmp_path / "cap", shuffle_at=2)
    db = tmp_path / "db"
    code, out, err = run("ingest", src, "-o", db, "--topology", "per-frame", capsys=capsys)
    assert code == 0, err
    info = json.loads(run("info", db, "--json", capsys=capsys)[1])
    assert info["sequences"][0]["consistent_topology"] is False and info["shared_topology"] is False


def test_existing_store_untouched_by_a_bad_ingest(tmp_path, capsys):
    db = good_store(tmp_path, capsys)
    before = (db / "surfanim.json").read_text()
    code, out, err = run("ingest", obj_folder(tmp_path / "bad", nan_at=1), "-o", db, capsys=capsys)
    _assert_clean_failure(code, out, err, "frame_1.obj")
    assert (db / "surfanim.json").read_text() == before


def good_store(tmp_path, capsys):
    """A store holding one good 4-frame capture named 'good'."""
    db = tmp_path / "db"
    assert run("ingest", obj_folder(tmp_path / "good"), "-o", db, capsys=capsys)[0] == 0
    return db


def test_half_written_store_and_unknown_sequence(tmp_path, capsys):
    db = good_store(tmp_path, capsys)
    code, out, err = run("export", db, "--sequence", "nope", "-o", tmp_path / "x.glb", capsys=capsys)
    _assert_clean_failure(code, out, err, "nope")
    assert not (tmp_path / "x.glb").exists()
    (db / "surfanim.json").unlink()  # as if the first write had died before its manifest
    code, out, err = run("info", db, capsys=capsys)
    _assert_clean_failure(code, out, err, db)


def test_bad_arguments(tmp_path, capsys):
    db = good_store(tmp_path, capsys)
    code, out, err = run("export", db, "--sequence", "good", "-o", tmp_path / "x.fbx", capsys=capsys)
    _assert_clean_failure(code, out, err, "x.fbx")
    assert not (tmp_path / "x.fbx").exists()
    with pytest.raises(SystemExit) as exc:
        main(["ingest", str(tmp_path / "good"), "-o", str(db), "--fps", "-3"])
    assert exc.value.code == 2
    assert "--fps" in capsys.readouterr().err


def test_verbose_shows_traceback(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "surfanim",
            "ingest",
            str(tmp_path / "nowhere"),
            "-o",
            str(tmp_path / "db"),
            "--verbose",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "Traceback" in proc.stderr and "no such file" in proc.stderr
    proc = subprocess.run(
        [sys.executable, "-m", "surfanim", "ingest", str(tmp_path / "nowhere"), "-o", str(tmp_path / "db")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_every_command_has_help(capsys):
    for cmd in ("studio", "ingest", "info", "export", "render", "graph", "similarity", "blend", "demo"):
        with pytest.raises(SystemExit) as exc:
            main([cmd, "--help"])
        assert exc.value.code == 0
        assert "usage" in capsys.readouterr().out


def test_samba_capture(tmp_path, capsys):
    src = shared("vlasic_samba")
    db = tmp_path / "samba"
    code, out, err = run("ingest", src, "-o", db, "--quiet", capsys=capsys)
    assert code == 0, err
    info = json.loads(run("info", db, "--json", capsys=capsys)[1])
    (s,) = info["sequences"]
    assert (s["frames"], s["vertices"], s["faces"], s["consistent_topology"]) == (175, 9971, 19938, True)
    assert 1.6 < s["bounds"][1][1] < 2.0  # a person, in metres, y up


def test_robot_expressive_shared_topology(tmp_path, capsys):
    db = tmp_path / "robot"
    code, out, err = run("ingest", shared("robot_expressive", "RobotExpressive.glb"), "-o", db, capsys=capsys)
    assert code == 0, err
    info = json.loads(run("info", db, "--json", capsys=capsys)[1])
    assert len(info["sequences"]) == 14 and info["shared_topology"] is True
    assert {s["vertices"] for s in info["sequences"]} == {7214}


def test_parallel_folder_read_equals_sequential(tmp_path):
    from surfanim.io.ingest import read_folder

    src = obj_folder(tmp_path / "many", frames=20)
    one = read_folder(src, name=None, fps=25, up="y", scale=1.0, workers=1)
    two = read_folder(src, name=None, fps=25, up="y", scale=1.0, workers=2)
    np.testing.assert_array_equal(one.vertices, two.vertices)
    np.testing.assert_array_equal(one.faces, two.faces)
    assert one.distance_travelled() == pytest.approx(19 * 0.2, rel=1e-5)


def test_parallel_read_reports_the_bad_file(tmp_path, capsys):
    src = obj_folder(tmp_path / "many", frames=20, nan_at=17)
    code, out, err = run("ingest", src, "-o", tmp_path / "db", capsys=capsys)
    _assert_clean_failure(code, out, err, "frame_17.obj")


def test_x_up_source_is_turned_upright(tmp_path, capsys):
    src = tmp_path / "xup"
    src.mkdir()
    v, f = box_mesh()
    tall = v * [1.8, 0.4, 0.3]  # a body lying along +x, 1.8 m long
    write_obj(src / "f_0.obj", tall + [0.9, 0, 0], f)
    assert run("ingest", src, "-o", tmp_path / "db", "--up", "x", capsys=capsys)[0] == 0
    from surfanim.data.store import load_database

    seq = load_database(tmp_path / "db")["xup"]
    lo, hi = seq.bounds()
    # the source's +x is now +y: standing on the ground, 1.8 m tall
    assert lo[1] == pytest.approx(0.0, abs=1e-6) and hi[1] == pytest.approx(1.8, abs=1e-6)


def test_render_refuses_an_existing_frames_folder(tmp_path, capsys):
    db = tmp_path / "db"
    assert run("ingest", obj_folder(tmp_path / "cap"), "-o", db, capsys=capsys)[0] == 0
    keep = tmp_path / "photos"
    keep.mkdir()
    (keep / "holiday.jpg").write_bytes(b"x")
    code, out, err = run(
        "render",
        db,
        "--sequence",
        "cap",
        "-o",
        tmp_path / "v.mp4",
        "--frames-dir",
        keep,
        "--width",
        "64",
        "--height",
        "48",
        capsys=capsys,
    )
    _assert_clean_failure(code, out, err, keep)
    assert [p.name for p in keep.iterdir()] == ["holiday.jpg"] and not (tmp_path / "v.mp4").exists()


def test_malformed_gltf_and_unwritable_output(tmp_path, capsys):
    bad = tmp_path / "bad.gltf"
    bad.write_text('{"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}]}')
    code, out, err = run("ingest", bad, "-o", tmp_path / "db", capsys=capsys)
    _assert_clean_failure(code, out, err, bad)
    db = tmp_path / "db2"
    assert run("ingest", obj_folder(tmp_path / "cap"), "-o", db, capsys=capsys)[0] == 0
    (tmp_path / "adir.glb").mkdir()
    code, out, err = run("export", db, "--sequence", "cap", "-o", tmp_path / "adir.glb", capsys=capsys)
    _assert_clean_failure(code, out, err)


def test_global_flags_before_and_after_the_command(tmp_path):
    for argv in (["-v", "info", str(tmp_path / "nowhere")], ["info", str(tmp_path / "nowhere"), "-v"]):
        proc = subprocess.run([sys.executable, "-m", "surfanim", *argv], capture_output=True, text=True)
        assert proc.returncode == 2 and "Traceback" in proc.stderr, argv
    proc = subprocess.run(
        [sys.executable, "-m", "surfanim", "info", str(tmp_path / "nowhere")], capture_output=True, text=True
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_library_parameter_errors_name_the_option(tmp_path, capsys):
    from surfanim.errors import ParameterError
    from surfanim.graph.transitions import TransitionParams
    from surfanim.shape.histogram import HistogramParams

    with pytest.raises(ParameterError, match="L_min"):
        TransitionParams(L_min=5, L_max=3)
    with pytest.raises(ParameterError, match="shells"):
        HistogramParams(shells=0)
    db = good_store(tmp_path, capsys)
    code, out, err = run("graph", db, "--shells", "0", capsys=capsys)
    _assert_clean_failure(code, out, err, "--shells")
    code, out, err = run("graph", db, "--phi", "200", "--sub", "200", capsys=capsys)
    _assert_clean_failure(code, out, err, "--phi", "--sub")


def _tree_state(root):
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")}


@pytest.mark.parametrize("hostile", ["../victim", "../../victim", "sub/../../victim", "ABSOLUTE", "..", ""])
def test_output_names_never_leave_the_output_folder(tmp_path, capsys, hostile):
    """Every command that takes --name: a name that is not a plain file name is refused in one
    line, and nothing outside -o is written or replaced (victim files stay as they were)."""
    from surfanim.data.database import Database
    from surfanim.data.sequence import MeshSequence
    from surfanim.data.store import save_database

    work = tmp_path / "work"
    work.mkdir()
    v, f = box_mesh()
    frames = np.stack([v + [0.1 * i, 0, 0] for i in range(12)]).astype(np.float32)
    save_database(Database([MeshSequence("a", frames, f), MeshSequence("b", frames * 1.1, f)]), work / "db")
    for victim in ("victim", "victim.glb", "victim.usdc", "victim.mp4"):
        (tmp_path / victim).write_text("keep me")
        (work / victim).write_text("keep me")
    name = str(tmp_path / "victim") if hostile == "ABSOLUTE" else hostile
    script = work / "run.json"
    script.write_text(json.dumps({"seconds": 1, "commands": [{"t": 0.5, "speed": 1.0}]}))
    folder = obj_folder(work / "frames")
    out = work / "out"
    before = _tree_state(tmp_path)
    commands = [
        ["ingest", folder, "-o", work / "db2"],
        ["blend", work / "db", "--sequences", "a,b", "--weights", "0.5,0.5", "--no-video", "-o", out],
        ["synthesize", work / "db", "--key", "a:0", "--key", "b:5", "--no-video", "-o", out],
        ["play", work / "db", "--script", script, "--no-video", "-o", out],
    ]
    for command in commands:
        code, stdout, err = run(*command, "--name", name, capsys=capsys)
        assert code == 2, (command[0], stdout, err)
        assert "--name" in err and "plain file name" in err and len(err.strip().splitlines()) == 1, err
        assert _tree_state(tmp_path) == before, command[0]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--fps", "1e308"], "--fps: must be at most 10000 frames per second"),
        (["--scale", "1e-300"], "collapsed to a point"),
        (["--scale", "1e300"], "beyond 1e+06 m"),
    ],
)
def test_absurd_rates_and_scales_are_refused(tmp_path, capsys, extra, message):
    folder = obj_folder(tmp_path / "f")
    try:
        code, _, err = run("ingest", folder, "-o", tmp_path / "db", *extra, capsys=capsys)
    except SystemExit as exc:  # argparse's own refusals exit from inside the parser
        code, err = exc.code, capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert "Warning" not in err and not (tmp_path / "db").exists()


def test_two_files_with_one_frame_number_are_ambiguous(tmp_path, capsys):
    folder = obj_folder(tmp_path / "f")
    v, f = box_mesh()
    write_obj(folder / "frame_01.obj", v, f)  # beside frame_1.obj
    code, _, err = run("ingest", folder, "-o", tmp_path / "db", capsys=capsys)
    assert code == 2 and "frame_01.obj and frame_1.obj give the same frame number" in err
    assert not (tmp_path / "db").exists()
