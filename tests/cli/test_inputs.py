"""Issue 24 point 6 from the command line: frames that are not a motion are noted at ingest,
one frame rate per database (resampled or refused in one line), normalised blend weights are
said, and an unknown key in a spaces file or a script is one line, exit 2, nothing written."""

import json
import os

import numpy as np
import pytest

from conftest import PARAMETRIC_MOTIONS, shared
from surfanim.cli import main
from surfanim.data.database import Database
from surfanim.data.sequence import MeshSequence
from surfanim.data.store import Store, save_database


def run(*args, capsys):
    code = main([*map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def obj_folder(path, seq):
    """``seq`` written as one OBJ per frame."""
    from surfanim.io.meshfile import write_obj

    path.mkdir()
    for i in range(seq.n_frames):
        write_obj(path / f"frame_{i:03d}.obj", seq.frame_vertices(i), seq.frame_faces(i))
    return path


def one_error_line(err):
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("surfanim"), err
    return lines[0]


@pytest.fixture(scope="module")
def studio():
    from surfanim.studio import build_studio

    return {s.name: s for s in build_studio(n_vertices=2000, motions=["stand", "walk", "jog"])}


# -- frames that are not a motion --------------------------------------------------------------


def test_ingest_notes_unrelated_studio_poses_and_not_the_motion(studio, tmp_path, capsys):
    rng = np.random.default_rng(0)
    clips = list(studio.values())
    poses = np.stack([clips[k].vertices[rng.integers(clips[k].n_frames)] for k in rng.integers(3, size=12)])
    folder = obj_folder(tmp_path / "poses", MeshSequence("poses", poses, clips[0].faces))
    code, _, err = run("ingest", folder, "-o", tmp_path / "db", capsys=capsys)
    assert code == 0 and "poses: its frames jump like unrelated poses" in err and "docs/formats.md" in err, err
    code, _, err = run("ingest", obj_folder(tmp_path / "jog", studio["jog"]), "-o", tmp_path / "db", capsys=capsys)
    assert code == 0 and "unrelated" not in err, err


def test_ingest_notes_shuffled_samba_frames_and_not_the_samba(tmp_path, capsys):
    """The issue's folder of ten unrelated shapes, made of real frames: ten samba frames far
    apart in a shuffled order."""
    samba = shared("vlasic_samba")
    folder = tmp_path / "shapes"
    folder.mkdir()
    for k, i in enumerate(np.random.default_rng(3).permutation(175)[:10]):
        os.symlink(samba / f"mesh_{i:04d}.obj", folder / f"shape_{k:02d}.obj")
    code, out, err = run("ingest", folder, "-o", tmp_path / "db", "--json", capsys=capsys)
    assert code == 0, err
    warned = [w for w in json.loads(out)["warnings"] if "unrelated poses" in w]
    assert len(warned) == 1 and warned[0].startswith("shapes:") and "m a frame" in warned[0], warned
    code, out, err = run("ingest", samba, "-o", tmp_path / "db", "--json", capsys=capsys)
    assert code == 0 and not [w for w in json.loads(out)["warnings"] if "unrelated" in w], out


# -- one frame rate ------------------------------------------------------------------------------


def test_a_5_fps_capture_joins_a_25_fps_studio_resampled_3d_video_refused(studio, tmp_path, capsys):
    from surfanim.studio import build_studio

    db = save_database(Database([studio["walk"], studio["jog"]]), tmp_path / "db")
    slow = next(iter(build_studio(n_vertices=2000, motions=["jog"], fps=5)))
    code, out, err = run(
        "ingest", obj_folder(tmp_path / "jog5", slow), "--fps", "5", "-o", db.path, "--json", capsys=capsys
    )
    assert code == 0, err
    (entry,) = json.loads(out)["sequences"]
    assert entry["fps"] == 25.0 and entry["frames"] == 71
    assert "resampled from 5 fps (15 frames) to the database's 25 fps (71)" in entry["notes"]
    stored = Store.open(db.path).load_sequence("jog5")
    true_speed = studio["jog"].distance_travelled() / studio["jog"].duration
    assert stored.fps == 25.0 and stored.distance_travelled() / stored.duration == pytest.approx(true_speed, rel=0.03)

    remeshed = next(iter(build_studio(n_vertices=2000, motions=["jog"], fps=5, remesh=True)))
    before = Store.open(db.path).sequence_names
    code, _, err = run(
        "ingest", obj_folder(tmp_path / "jog3d", remeshed), "--fps", "5", "--topology", "per-frame", "-o", db.path,
        capsys=capsys,
    )  # fmt: skip
    line = one_error_line(err)
    assert code == 2 and "jog3d" in line and "5 fps" in line and "25 fps" in line and "--fps 25" in line, line
    assert Store.open(db.path).sequence_names == before


def test_samba_joins_a_10_fps_store_resampled_and_gltf_is_baked_at_its_rate(studio, tmp_path, capsys):
    from surfanim.studio import build_studio

    stand = next(iter(build_studio(n_vertices=2000, motions=["stand"], fps=10)))
    db = save_database(Database([stand]), tmp_path / "db")
    code, out, err = run("ingest", shared("vlasic_samba"), "--fps", "25", "-o", db.path, "--json", capsys=capsys)
    assert code == 0, err
    (entry,) = json.loads(out)["sequences"]
    assert entry["fps"] == 10.0 and entry["frames"] == 70 and any("resampled" in n for n in entry["notes"])
    # Without --fps a glTF is baked at the store's rate: no resampling, no note.
    code, out, err = run("ingest", shared("fox", "Fox.glb"), "--scale", "0.01", "-o", db.path, "--json", capsys=capsys)
    assert code == 0, err
    clips = json.loads(out)["sequences"]
    assert {c["fps"] for c in clips} == {10.0} and not any("resampled" in n for c in clips for n in c["notes"])


@pytest.fixture
def mixed_store(tmp_path, studio):
    """A store written around ingest (as older versions allowed): walk at 25 fps, jog at 5 fps."""
    import dataclasses

    jog5 = dataclasses.replace(studio["jog"], vertices=studio["jog"].vertices[::5].copy(), fps=5.0)
    return save_database(Database([studio["walk"], jog5]), tmp_path / "mixed")


def test_graph_play_and_blend_refuse_a_store_of_mixed_rates(mixed_store, tmp_path, capsys):
    path = mixed_store.path
    code, _, err = run("graph", path, capsys=capsys)
    line = one_error_line(err)
    assert code == 2 and "'walk' at 25 fps" in line and "'jog' at 5 fps" in line, line
    spaces = tmp_path / "s.json"
    spaces.write_text(json.dumps({"spaces": {"walk": {"sources": ["walk"]}, "jog": {"sources": ["jog"]}}}))
    script = tmp_path / "run.json"
    script.write_text(json.dumps({"seconds": 2, "commands": [{"t": 0, "space": "jog"}]}))
    code, _, err = run("play", path, "--spaces", spaces, "--script", script, "-o", tmp_path / "p", capsys=capsys)
    line = one_error_line(err)
    assert code == 2 and "5 fps" in line and "25 fps" in line and not (tmp_path / "p").exists(), line
    argv = ["blend", path, "--sequences", "walk,jog", "--weights", "0.5,0.5", "--no-video", "-o", tmp_path / "b"]
    code, _, err = run(*argv, capsys=capsys)
    assert code == 2 and "5 fps" in one_error_line(err) and not (tmp_path / "b").exists()


# -- normalised weights --------------------------------------------------------------------------


def test_blend_says_when_its_weights_are_normalised(studio, tmp_path, capsys):
    db = save_database(Database([studio["walk"], studio["jog"]]), tmp_path / "db")
    argv = ["blend", db.path, "--sequences", "walk,jog", "--method", "linear", "--no-video"]
    code, out, err = run(*argv, "--weights", "0.5,0.6", "-o", tmp_path / "b1", "--json", capsys=capsys)
    assert code == 0, err
    report = json.loads(out)
    assert report["weights"] == pytest.approx([5 / 11, 6 / 11]) and report["weights_given"] == [0.5, 0.6]
    assert "note: weights 0.5, 0.6 sum to 1.1; normalised to 0.455, 0.545" in err, err
    code, out, err = run(*argv, "--weights", "0.4,0.6", "-o", tmp_path / "b2", capsys=capsys)
    assert code == 0 and "normalised" not in err, err


def test_blend_weights_note_on_the_fox(tmp_path, capsys):
    db = tmp_path / "fox"
    assert main(["-q", "ingest", str(shared("fox", "Fox.glb")), "--scale", "0.01", "-o", str(db)]) == 0
    argv = ["blend", db, "--sequences", "Walk,Run", "--method", "linear", "--no-video", "-o", tmp_path / "b"]
    code, out, err = run(*argv, "--weights", "2,1", capsys=capsys)
    assert code == 0 and "note: weights 2, 1 sum to 3; normalised to 0.667, 0.333" in err, err


# -- unknown keys --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def parametric_store(tmp_path_factory, parametric_studio):
    return save_database(Database(list(parametric_studio.values())), tmp_path_factory.mktemp("pdb") / "db")


@pytest.mark.parametrize(
    ("script", "named"),
    [
        ({"seconds": 2, "commands": [{"t": 0, "sped": 1.0}]}, "command 0: unknown key 'sped' (known: t, speed,"),
        ({"second": 2, "commands": [{"t": 0, "speed": 1.0}]}, "unknown key 'second' (a script has seconds and"),
        ([{"t": 0, "speed": 1.0}, {"t": 1, "jump": {"lenght": 1}}], "command 1: jump: unknown key 'lenght'"),
    ],
)
def test_an_unknown_script_key_is_one_line_and_nothing_is_written(parametric_store, script, named, tmp_path, capsys):
    path = tmp_path / "run.json"
    path.write_text(json.dumps(script))
    before = sorted(os.listdir(parametric_store.path))
    code, _, err = run("play", parametric_store.path, "--script", path, "-o", tmp_path / "out", capsys=capsys)
    line = one_error_line(err)
    assert code == 2 and str(path) in line and named in line, line
    assert not (tmp_path / "out").exists() and sorted(os.listdir(parametric_store.path)) == before


def test_a_space_parameter_is_a_known_command_key(parametric_store, tmp_path, capsys):
    """The graph's own parameters (here a space annotated "style") are keys a script may use."""
    spaces = {"spaces": {"stand": {"sources": ["stand"]}, "walks": {"sources": PARAMETRIC_MOTIONS[1:3]}}}
    spaces["spaces"]["walks"]["parameters"] = {"style": [0.0, 1.0]}
    (tmp_path / "s.json").write_text(json.dumps(spaces))
    (tmp_path / "run.json").write_text(json.dumps({"seconds": 1, "commands": [{"t": 0, "style": 0.5}]}))
    argv = ["play", parametric_store.path, "--spaces", tmp_path / "s.json", "--script", tmp_path / "run.json"]
    code, _, err = run(*argv, "-o", tmp_path / "out", "--no-video", "-q", capsys=capsys)
    assert code == 0, err


@pytest.fixture(scope="module")
def samba_store(tmp_path_factory):
    db = tmp_path_factory.mktemp("samba") / "db"
    assert main(["-q", "ingest", str(shared("vlasic_samba")), "-o", str(db)]) == 0
    return db


@pytest.mark.parametrize(
    ("edit", "named"),
    [
        (lambda s: s["spaces"]["take"].update(cyclc=True), "spaces.take: unknown key 'cyclc' (known: sources,"),
        (lambda s: s.update(link=[]), "(top level): unknown key 'link' (known: $schema, spaces, links,"),
        (lambda s: s.update(roles={"idel": "take"}), "roles: unknown key 'idel' (known: idle, locomotion,"),
    ],
)
def test_an_unknown_spaces_key_is_one_line_on_the_samba(edit, named, samba_store, tmp_path, capsys):
    db = samba_store
    spaces = {"spaces": {"take": {"sources": ["vlasic_samba"]}}}
    edit(spaces)
    (tmp_path / "s.json").write_text(json.dumps(spaces))
    (tmp_path / "run.json").write_text(json.dumps([{"t": 1, "space": "take"}]))
    argv = ["play", db, "--spaces", tmp_path / "s.json", "--script", tmp_path / "run.json", "-o", tmp_path / "out"]
    code, _, err = run(*argv, capsys=capsys)
    line = one_error_line(err)
    assert code == 2 and named in line and not (tmp_path / "out").exists(), line
