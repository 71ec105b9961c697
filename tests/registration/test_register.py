"""`surfanim register` end to end (issue 27.2): 3D video of the studio and of the samba capture,
reconstructed with known truth, registered onto one template; scored against where each
template point truly is, on every frame."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import shared
from surfanim.cli import main

#: Bounds of these small runs (2,000-vertex studio at 5 fps, 3 cm voxels: five times the
#: motion between frames of a 25 fps capture; the benchmark measures the issue's sizes).
MEAN_ERROR, RESIDUAL_MEAN = 0.02, 0.004


@pytest.fixture(scope="module")
def reconstructed(tmp_path_factory):
    """A store of the studio's stand and walk reconstructed at 3 cm (3D video, truth stored),
    and the true sequences."""
    from surfanim.data.database import Database
    from surfanim.data.store import save_database
    from surfanim.shape.reconstruct import reconstruct_sequence, write_truth
    from surfanim.studio import build_studio

    true = build_studio(n_vertices=2000, motions=["stand", "walk"], fps=5)
    made = [reconstruct_sequence(s, 0.03, seed=1) for s in true]
    store = save_database(Database([r.sequence for r in made]), tmp_path_factory.mktemp("reg") / "recon")
    for r in made:
        write_truth(store, r.sequence.name, r.truth)
    return store, true


def _errors(store, registered, true, template=("stand", 0)):
    """Per sequence the error of every registered vertex (frames x vertices), metres: the
    distance to where its template point is on the true frame."""
    from surfanim.shape.reconstruct import load_truth

    truth = load_truth(store, template[0]).frame(template[1])
    out = {}
    for name in registered.sequence_names:
        r, t = registered.load_sequence(name), true[name]
        out[name] = np.stack(
            [
                np.linalg.norm(np.asarray(r.vertices[f]) - truth.points(t.vertices[f], t.faces), axis=1)
                for f in range(r.n_frames)
            ]
        )
    return out


def test_register_makes_4d_video_that_follows_the_true_surface(reconstructed, tmp_path, capsys):
    from surfanim.data.store import Store

    store, true = reconstructed
    out = tmp_path / "registered"
    assert main(["register", str(store.path), "-o", str(out), "--json", "-q"]) == 0
    report = json.loads(capsys.readouterr().out)
    reg = Store.open(out)
    assert reg.sequence_names == store.sequence_names
    seqs = [reg.load_sequence(n) for n in reg.sequence_names]
    assert all(s.consistent_topology for s in seqs)
    assert all(np.array_equal(s.faces, seqs[0].faces) for s in seqs)  # one connectivity for all
    height = np.ptp(true["stand"].vertices[0][:, 1])
    for name, e in _errors(store, reg, true).items():
        assert e.mean() < MEAN_ERROR * height, (name, e.mean() / height)
    kept = reg.manifest["metadata"]["registration"]["sequences"]
    for s, r in zip(seqs, report["sequences"], strict=True):
        meta = kept[s.name]
        assert len(meta["residual_mean"]) == s.n_frames == r["frames"]
        assert r["residual_mean"] < RESIDUAL_MEAN, r
        assert np.isclose(r["residual_mean"], np.mean(meta["residual_mean"]))
    # The source is read, never written: still 3D video.
    assert not Store.open(store.path).load_sequence("walk").consistent_topology
    assert main(["info", str(out)]) == 0
    assert "registered onto one template" in capsys.readouterr().out


def test_registered_reconstruction_blends_without_cuts(reconstructed, tmp_path, capsys):
    """What 3D video could not do: a synthesis on the registered store blends every transition."""
    store, _ = reconstructed
    out = tmp_path / "registered"
    assert main(["register", str(store.path), "-o", str(out), "-q"]) == 0
    capsys.readouterr()
    argv = ["synthesize", str(out), "--key", "stand:0", "--frames", "30", "--key", "walk:15", "--no-video", "-q"]
    assert main([*argv, "--json", "-o", str(tmp_path / "syn")]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["blending"] == "non-linear"
    assert report["transitions"] and all(t["method"] != "cut" for t in report["transitions"])


def test_a_failed_reconstruction_is_flagged_and_the_run_goes_on(reconstructed, tmp_path, capsys):
    """One walk frame whose reconstruction lost the legs (a reconstruction failure): flagged
    with its residual, named in a warning, the other frames registered."""
    import dataclasses

    from surfanim.data.database import Database
    from surfanim.data.sequence import MeshSequence
    from surfanim.data.store import Store, save_database

    store, _ = reconstructed
    walk = store.load_sequence("walk")
    frames = [walk.frame_vertices(f) for f in range(walk.n_frames)]
    faces = [walk.frame_faces(f) for f in range(walk.n_frames)]
    kept = frames[4][:, 1] > 0.8  # the body above the hips
    index = np.cumsum(kept) - 1
    faces[4] = index[faces[4][kept[faces[4]].all(axis=1)]]
    frames[4] = frames[4][kept]
    odd = MeshSequence.from_frames("walk", frames, faces, fps=walk.fps)
    stand = store.load_sequence("stand")
    bad = save_database(Database([stand, dataclasses.replace(odd, metadata=walk.metadata)]), tmp_path / "bad")
    assert main(["register", str(bad.path), "-o", str(tmp_path / "out"), "-q"]) == 0
    err = capsys.readouterr().err
    assert "walk:" in err and "4" in err.split("walk:")[1], err
    flagged = Store.open(tmp_path / "out").manifest["metadata"]["registration"]["sequences"]["walk"]["flagged"]
    assert 4 in flagged and len(flagged) <= 3


@pytest.mark.parametrize(
    ("extra", "said"),
    [
        (["--template-frame", "walk:999"], "--template-frame walk:999: outside the sequence's"),
        (["--template-frame", "nowhere"], "--template-frame 'nowhere': expected SEQUENCE:FRAME"),
        (["--template-frame", "jog:0"], "--template-frame jog:0: jog is not a sequence of the character"),
        (["--character", "c9"], "--character 'c9': not in the store"),
    ],
)
def test_bad_register_requests_say_one_line_and_write_nothing(reconstructed, tmp_path, capsys, extra, said):
    store, _ = reconstructed
    out = tmp_path / "out"
    assert main(["register", str(store.path), "-o", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0], err
    assert not out.exists()


def test_register_refuses_to_write_into_its_source(reconstructed, capsys):
    store, _ = reconstructed
    assert main(["register", str(store.path), "-o", str(store.path), "--replace"]) == 2
    assert "the output is the source store" in capsys.readouterr().err


def test_register_the_samba_capture_made_3d_video(tmp_path, capsys):
    """The real samba capture, 8 frames reconstructed at 2 cm (3D video), registered onto its
    own first frame (the tracked original): every vertex close to its tracked position."""
    from surfanim.data.database import Database
    from surfanim.data.store import Store, save_database
    from surfanim.io.ingest import read_source
    from surfanim.io.meshfile import write_obj
    from surfanim.shape.reconstruct import reconstruct_sequence

    samba = shared("vlasic_samba")
    frames = tmp_path / "samba"
    frames.mkdir()
    for f in sorted(samba.glob("*.obj"))[:8]:
        (frames / f.name).symlink_to(f)
    (true,) = read_source(frames)
    made = reconstruct_sequence(true, 0.02, seed=2)
    store = save_database(Database([made.sequence]), tmp_path / "recon")
    template = tmp_path / "template.obj"
    write_obj(template, true.vertices[0], true.faces)
    assert main(["register", str(store.path), "--template", str(template), "-o", str(tmp_path / "reg"), "-q"]) == 0
    reg = Store.open(tmp_path / "reg").load_sequence(made.sequence.name)
    assert reg.n_vertices == true.n_vertices and reg.consistent_topology
    height = np.ptp(true.vertices[0][:, 1])
    err = np.linalg.norm(np.asarray(reg.vertices) - np.asarray(true.vertices), axis=2)
    assert err.mean() < 0.01 * height, err.mean() / height
    assert np.percentile(err, 95) < 0.03 * height, np.percentile(err, 95) / height


def test_the_guides_reconstruction_commands_run_as_written(tmp_path):
    """docs/guide.md's block "From per-frame reconstructions (3D video)", line by line, on a
    smaller and sparser studio (the one adaptation, which must still match the guide)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from test_documented import GUIDE, shell_block

    said, run = "--reconstruct 0.01", "--vertices 2000 --fps 2 --reconstruct 0.04"
    commands = shell_block(GUIDE, "surfanim studio -o recon")
    assert any(said in c for c in commands)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2] / "src")
    for command in commands:
        done = subprocess.run(
            ["bash", "-c", command.replace(said, run)], cwd=tmp_path, env=env, capture_output=True, text=True
        )
        assert done.returncode == 0, (command, done.stderr[-2000:])
        if command.startswith("surfanim info"):
            assert "registered onto one template" in done.stdout, done.stdout
    assert (
        "registered onto one template" in done.stdout
        or (tmp_path / "out" / "registered_synthesis" / "report.json").exists()
    )
    report = json.loads((tmp_path / "out" / "registered_synthesis" / "report.json").read_text())
    assert report["blending"] == "non-linear"


def test_a_character_of_two_bodies_is_refused(reconstructed, tmp_path, capsys):
    """The walk of a broader performer of the same height (one character by height alone):
    refused in one line naming it, nothing written."""
    import dataclasses

    from surfanim.data.database import Database
    from surfanim.data.sequence import MeshSequence
    from surfanim.data.store import save_database

    store, _ = reconstructed
    walk = store.load_sequence("walk")
    frames = []
    for f in range(walk.n_frames):
        v = walk.frame_vertices(f).copy()
        c = v.mean(axis=0)
        v[:, [0, 2]] = c[[0, 2]] + 1.45 * (v[:, [0, 2]] - c[[0, 2]])
        frames.append(v)
    broad = MeshSequence.from_frames("walk", frames, [walk.frame_faces(f) for f in range(walk.n_frames)], fps=walk.fps)
    two = save_database(
        Database([store.load_sequence("stand"), dataclasses.replace(broad, metadata=walk.metadata)]), tmp_path / "two"
    )
    out = tmp_path / "out"
    assert main(["register", str(two.path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error: walk: its body's surface is" in err[0] and "another performer" in err[0], err
    assert not out.exists() and not (tmp_path / ".out.registering").exists()


def test_a_template_in_another_pose_and_heading_starts_at_its_most_similar_frame(reconstructed, tmp_path):
    """A scan of the performer mid-stride, turned 100 degrees and moved away: the tree starts
    at the walk frame most like it, turned by the histograms' rotation, and every frame still
    lands on the true surface (the template's vertex i is the true vertex i)."""
    from surfanim.app.register import RegisterRequest, _similarity, _template_root, run_register
    from surfanim.data.geometry import rotation_y
    from surfanim.data.store import Store
    from surfanim.io.meshfile import write_obj
    from surfanim.progress import bar

    store, true = reconstructed
    walk = true["walk"]
    turn = np.radians(100.0)
    scan = walk.vertices[6] @ rotation_y(turn).T + np.array([3.0, 0.0, -2.0])
    template = tmp_path / "scan.obj"
    write_obj(template, scan, walk.faces)
    names = store.sequence_names
    _, _, hist, idx = _similarity(store, names, bar)

    class Mesh:
        vertices, faces = scan, walk.faces

    root, angle = _template_root(hist, idx, Mesh)
    frames = [(n, f) for n in names for f in range(store.frames(n).n_frames)]
    assert frames[root][0] == "walk" and abs(frames[root][1] - 6) <= 1, frames[root]
    assert abs(np.angle(np.exp(1j * (angle + turn)))) < np.radians(10), np.degrees(angle)  # back by -100
    run_register(store, RegisterRequest(tmp_path / "reg", template=template), log=lambda _: None)
    reg = Store.open(tmp_path / "reg")
    height = np.ptp(walk.vertices[0][:, 1])
    err = np.linalg.norm(np.asarray(reg.load_sequence("walk").vertices) - np.asarray(walk.vertices), axis=2)
    assert err.mean() < MEAN_ERROR * height, err.mean() / height
