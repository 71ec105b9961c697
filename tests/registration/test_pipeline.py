"""The whole pipeline on registered reconstructions (issue 27.4): the studio's motions made 3D
video, registered onto the performer's textured scan, then every method of the chapter on the
result, checked as on the studio's own 4D video: `graph`, `synthesize` with every transition
blended (its velocity jumps against the 4D studio's same synthesis), `blend`, `spaces` + `play
--script`, `capture` + `render --4dvt` and `play --4dvt`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from surfanim.cli import main

pytestmark = pytest.mark.slow

MOTIONS = ["stand", "walk", "jog", "jump_long"]


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """``(registered, studio)``: the reconstruction registered onto the textured template,
    and the studio's own 4D video of the same motions."""
    from surfanim.data.database import Database
    from surfanim.data.store import Store, save_database
    from surfanim.io.meshfile import write_obj
    from surfanim.shape.reconstruct import reconstruct_sequence
    from surfanim.studio import build_studio

    root = tmp_path_factory.mktemp("pipeline")
    true = build_studio(n_vertices=2000, motions=MOTIONS, fps=10)
    studio = save_database(true, root / "studio")
    recon = save_database(Database([reconstruct_sequence(s, 0.03, seed=1).sequence for s in true]), root / "recon")
    stand = true["stand"]
    template = root / "scan" / "performer.obj"  # the performer's textured scan
    template.parent.mkdir()
    write_obj(template, stand.vertices[0], stand.faces, uv=stand.uv, uv_faces=stand.uv_faces, texture=stand.texture)
    out = root / "registered"
    assert main(["register", str(recon.path), "--template", str(template), "-o", str(out), "-q"]) == 0
    return Store.open(out), studio


def test_registered_store_is_textured_4d_video_of_one_character(stores):
    registered, studio = stores
    assert registered.sequence_names == studio.sequence_names
    seq = registered.load_sequence("walk")
    assert seq.consistent_topology and seq.texture is not None and seq.uv is not None
    assert len({e.topology for e in registered.entries}) == 1


def _synthesis(store, out, capsys) -> dict:
    argv = ["synthesize", str(store.path), "--key", "stand:0", "--frames", "60", "--key", "jog:20"]
    assert main([*argv, "--no-video", "--json", "-q", "-o", str(out)]) == 0
    return json.loads(capsys.readouterr().out)


def test_graph_and_synthesis_blend_every_transition_as_on_the_studio(stores, tmp_path, capsys):
    registered, studio = stores
    assert main(["graph", str(registered.path), "--json"]) == 0
    graph = json.loads(capsys.readouterr().out)
    assert graph["transitions"], "no transitions between the registered motions"
    got, want = _synthesis(registered, tmp_path / "reg", capsys), _synthesis(studio, tmp_path / "studio", capsys)
    for report in (got, want):
        assert report["blending"] == "non-linear"
        methods = [(t["from"], t["m"], t["to"], t["n"], t["method"]) for t in report["transitions"]]
        assert methods and all(m[-1] != "cut" for m in methods), methods
        assert not any(t["flagged"] for t in report["quality"]["velocity_jump"]["transitions"])
    # The velocity jumps of the transitions (the quality report's, m/s per frame): the
    # registered reconstruction's as smooth as the studio's own 4D video (measured 1.51 and
    # 1.60 m/s per frame at the worst transition: docs/benchmarks.md, registration).
    reg_jump, studio_jump = (
        max(t["velocity_jump"] for t in r["quality"]["velocity_jump"]["transitions"]) for r in (got, want)
    )
    print(f"worst transition velocity jump: registered {reg_jump:.3g}, studio {studio_jump:.3g} m/s per frame")
    assert reg_jump <= 1.5 * studio_jump, (reg_jump, studio_jump)
    assert not got["warnings"] and not want["warnings"]


def test_blend_of_registered_motions(stores, tmp_path, capsys):
    registered, _ = stores
    argv = ["blend", str(registered.path), "--sequences", "walk,jog", "--weights", "0.5,0.5"]
    assert main([*argv, "-o", str(tmp_path / "blend"), "--no-video", "--json", "-q"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["method"] == "nonlinear" and not report.get("warnings"), report


def test_spaces_and_a_scripted_run_on_the_registered_store(stores, tmp_path, capsys):
    registered, _ = stores
    spaces = tmp_path / "spaces.json"
    assert main(["spaces", str(registered.path), "-o", str(spaces), "-q"]) == 0
    script = tmp_path / "run.json"
    script.write_text(json.dumps([{"t": 0.5, "speed": 1.5}, {"t": 3, "jump": {"length": 0.8}}, {"t": 5, "stop": True}]))
    out = tmp_path / "run"
    argv = ["play", str(registered.path), "--spaces", str(spaces), "--script", str(script), "-o", str(out)]
    assert main([*argv, "--no-video", "--json", "-q"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["frames"] > 0
    assert (out / "play.glb").exists()


def test_capture_4dvt_render_and_play_on_the_registered_store(stores, tmp_path, capsys):
    from conftest import decode_mp4

    registered, _ = stores
    db = str(registered.path)
    assert main(["capture", db, "--sequences", "walk,stand", "--cameras", "4", "--size", "128", "-q"]) == 0
    video = tmp_path / "walk_fvv.mp4"
    assert (
        main(
            ["render", db, "--sequence", "walk", "--4dvt", "-o", str(video), "--width", "160", "--height", "120", "-q"]
        )
        == 0
    )
    frames, _ = decode_mp4(video, 160, 160)  # a square view: the rig's images are square
    assert len(frames) == registered.load_sequence("walk").n_frames
    assert np.mean([f.std() for f in frames]) > 5  # an image, not a blank
    spaces = tmp_path / "spaces.json"
    assert main(["spaces", db, "-o", str(spaces), "-q"]) == 0
    script = tmp_path / "run.json"
    script.write_text(json.dumps([{"t": 0.5, "speed": 1.2}, {"t": 2.5, "stop": True}]))
    out = tmp_path / "run4dvt"
    argv = ["play", db, "--spaces", str(spaces), "--script", str(script), "-o", str(out), "--4dvt", "-q"]
    assert main(argv) == 0
    assert (out / "animation_4dvt.mp4").stat().st_size > 10_000
