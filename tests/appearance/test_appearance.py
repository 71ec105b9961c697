"""Calibrated cameras, rendering from them, free-viewpoint rendering (leave one camera out)."""

import json

import numpy as np
import pytest

from surfanim.appearance.cameras import camera_ring, look_at_camera, read_calibration, write_calibration
from surfanim.errors import InputError

pytestmark = pytest.mark.render


@pytest.fixture(scope="module")
def renderer():
    from surfanim.appearance.views import ViewRenderer

    r = ViewRenderer()
    yield r
    r.release()


@pytest.fixture(scope="module")
def stand():
    from surfanim.studio import build_studio

    return build_studio(n_vertices=3000, motions=["stand"])["stand"]


def test_projection_matches_the_rendered_positions(renderer, stand):
    cam = camera_ring(8, width=200, image_height=160)[3]
    v = stand.vertices[10]
    pos, depth = renderer.positions(v, stand.faces, cam)
    ys, xs = np.nonzero(np.isfinite(depth))
    uv, z = cam.project(pos[ys, xs])
    assert len(ys) > 1000
    assert np.abs(uv[:, 0] - xs).max() < 0.05 and np.abs(uv[:, 1] - ys).max() < 0.05
    np.testing.assert_allclose(z, depth[ys, xs], rtol=1e-5)
    tri, bary = renderer.barycentric(v, stand.faces, cam)
    assert ((tri >= 0) == np.isfinite(depth)).all()
    m = tri >= 0
    points = np.einsum("nk,nkj->nj", bary[m], v[stand.faces[tri[m]]])
    np.testing.assert_allclose(points, pos[m], atol=1e-4)


def test_look_at_camera_conventions():
    cam = look_at_camera("c", (0.0, 1.0, 5.0), (0.0, 1.0, 0.0), width=100, height=80, fovy_deg=40)
    np.testing.assert_allclose(cam.centre, [0.0, 1.0, 5.0], atol=1e-12)
    uv, z = cam.project(np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 2.0, 0.0]]))
    assert z[0] == pytest.approx(5.0)
    np.testing.assert_allclose(uv[0], [49.5, 39.5])  # the target at the image centre
    assert uv[1, 0] > uv[0, 0]  # world +x is image right for a camera looking down -z
    assert uv[2, 1] < uv[0, 1]  # world up is image up (y down)


def test_calibration_round_trip_and_bad_files(tmp_path):
    cams = camera_ring(4, width=64, image_height=48)
    path = tmp_path / "calib.json"
    write_calibration(path, cams)
    back = read_calibration(path)
    for a, b in zip(cams, back, strict=False):
        assert a.name == b.name and (a.width, a.height) == (b.width, b.height)
        np.testing.assert_allclose(a.K, b.K)
        np.testing.assert_allclose(a.R, b.R)
        np.testing.assert_allclose(a.t, b.t)
    data = json.loads(path.read_text())
    data["cameras"][1]["R"] = np.diag([1.0, 1.0, -1.0]).tolist()  # a reflection
    path.write_text(json.dumps(data))
    with pytest.raises(InputError, match="camera 1 .*not a rotation"):
        read_calibration(path)
    path.write_text('{"cameras": [{"name": "a", "K": [[1, 0, 0]]}]}')
    with pytest.raises(InputError, match="camera 0"):
        read_calibration(path)
    path.write_text("not json")
    with pytest.raises(InputError, match="cannot read the calibration"):
        read_calibration(path)


def test_leave_one_camera_out(renderer, stand):
    from surfanim.appearance.fvv import psnr, render_view, ssim, vertex_visibility

    renderer.set_texture(stand.texture)
    cams = camera_ring(8, width=256, image_height=256)
    v = stand.vertices[30]
    images = np.stack([renderer.image(v, stand.faces, c, uv=stand.uv, uv_faces=stand.uv_faces)[0] for c in cams])
    depths = np.stack([renderer.positions(v, stand.faces, c)[1] for c in cams])
    vis = vertex_visibility(v, cams, depths)
    assert 0.3 < vis.mean() < 0.6  # each camera sees about half of a closed body
    for hold in (0, 3, 6):
        others = [i for i in range(8) if i != hold]
        tri, bary = renderer.barycentric(v, stand.faces, cams[hold])
        out, covered = render_view(
            tri, bary, stand.faces, v, cams[hold].centre, [cams[i] for i in others], images[others], vis[others]
        )
        m = (tri >= 0) & covered
        assert m.sum() > 0.95 * (tri >= 0).sum()
        assert psnr(out, images[hold], m) > 26
        assert ssim(out, images[hold], m) > 0.85
        # Its own camera back in: the view reproduces the camera's image almost exactly.
        own, _ = render_view(tri, bary, stand.faces, v, cams[hold].centre, cams, images, vis)
        assert psnr(own, images[hold], m & vis[hold][stand.faces[np.maximum(tri, 0)]].all(-1)) > 40


def test_psnr_and_ssim_references():
    from surfanim.appearance.fvv import psnr, ssim

    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (64, 64, 3)).astype(np.uint8)
    m = np.ones((64, 64), bool)
    assert psnr(a, a, m) == float("inf") and ssim(a, a, m) == pytest.approx(1.0)
    b = np.clip(a.astype(int) + 10, 0, 255).astype(np.uint8)
    mse = ((a.astype(float) - b) ** 2).mean()
    assert psnr(a, b, m) == pytest.approx(10 * np.log10(255**2 / mse))
    assert ssim(a, 255 - a, m) < 0.1


@pytest.fixture(scope="module")
def blend_setup(tmp_path_factory):
    """A walk/jog parametric space at 3,000 vertices, the studio capture of the frames three of
    its samples show (384 px, 8 cameras, appearance drift on)."""
    from surfanim.data.store import Store
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.studio import build_studio
    from surfanim.studio.capture import studio_capture

    names = ["stand", "walk", "jog"]
    store = Store.create(tmp_path_factory.mktemp("vt") / "db")
    store.write_sequences(list(build_studio(n_vertices=3000, motions=names)))
    seqs = {n: store.load_sequence(n) for n in names}
    layout = {
        "spaces": {"stand": {"sources": ["stand"]}, "locomotion": {"sources": ["walk", "jog"], "parameter": "speed"}},
        "links": [["stand", "locomotion"]],
        "roles": {"idle": "stand", "locomotion": "locomotion"},
    }
    graph, _ = build_parametric_graph(seqs, layout, hybrid=2, log=None)
    sp = graph.spaces["locomotion"]
    ks = [3, 17]
    frames = {n: sorted({int(round(sp.source_frames[i, k])) for k in ks}) for i, n in enumerate(sp.spec.sources)}
    caps = studio_capture(store, ["walk", "jog"], cameras=8, size=384, frames=frames)
    return store, seqs, sp, ks, caps


def test_capture_is_stored_with_its_calibration(blend_setup):
    from surfanim.appearance.capture import load_capture

    store, seqs, sp, ks, caps = blend_setup
    cap = load_capture(store, "walk")
    assert cap.images.shape[:2] == (8, len(cap.frames)) and cap.images.shape[2:] == (384, 384, 3)
    assert cap.visibility.shape == (len(cap.frames), 8, seqs["walk"].n_vertices)
    # Most vertices some camera sees (not the insides of thighs, arms, the skirt), and the
    # performer is in every image.
    assert cap.visibility.any(1).mean() > 0.9
    assert all((np.asarray(cap.images[c, 0]).max(-1) > 0).mean() > 0.03 for c in range(8))
    np.testing.assert_allclose(cap.cameras[2].K, caps["walk"].cameras[2].K)


def test_flow_alignment_beats_plain_blending_against_ground_truth(blend_setup):
    from surfanim.appearance.fvv import psnr, ssim
    from surfanim.appearance.texture import follow_view, source_views, texture_frame
    from surfanim.appearance.views import ViewRenderer
    from surfanim.parametric.motion import place
    from surfanim.studio.capture import exact_appearance

    store, seqs, sp, ks, caps = blend_setup
    faces = seqs["walk"].faces
    r = ViewRenderer()
    r.set_texture(seqs["walk"].texture)
    gains = []
    for k in ks:
        u = 0.5
        proxy = place(sp.pose(k, u), 0.3, -0.2, 0.4)
        view = follow_view(proxy, 0.4, size=384)
        srcs = source_views(caps, seqs, sp.spec.sources, sp.source_frames[:, k], sp.weights(u))
        flowed, mask, renders = texture_frame(r, proxy, faces, view, srcs, flow=True)
        plain, _, _ = texture_frame(r, proxy, faces, view, srcs, flow=False)
        assert len(renders) == 2
        # The truth: the blend's surface with the sources' appearance drift blended by the weights.
        truth, tmask = exact_appearance(r, proxy, seqs["walk"], view, {"walk": 0.5, "jog": 0.5})
        m = mask & tmask
        assert psnr(flowed, truth, m) > 20
        gains.append((psnr(flowed, truth, m) - psnr(plain, truth, m), ssim(flowed, truth, m) - ssim(plain, truth, m)))
    r.release()
    assert all(dp > 0.1 and ds > 0.02 for dp, ds in gains), gains


@pytest.fixture(scope="module")
def small_store(tmp_path_factory):
    from surfanim.data.store import Store
    from surfanim.studio import build_studio

    store = Store.create(tmp_path_factory.mktemp("cli") / "db")
    store.write_sequences(list(build_studio(n_vertices=2000, motions=["stand", "walk_slow", "walk"])))
    return store


def test_capture_render_and_play_with_4dvt_from_the_command_line(small_store, tmp_path, capsys):
    from surfanim.appearance.capture import load_capture
    from surfanim.cli import main
    from surfanim.data.store import Store

    db = str(small_store.path)
    argv = ["capture", db, "--sequences", "walk", "--cameras", "4", "--size", "128", "--every", "10", "--quiet"]
    assert main([*argv, "--json"]) == 0
    captured = json.loads(capsys.readouterr().out)  # --json: what was captured, on stdout
    assert captured["sequences"] == [{"name": "walk", "cameras": 4, "frames": list(range(0, 101, 10))}]
    cap = load_capture(Store.open(db), "walk")
    assert cap.images.shape[:3] == (4, 11, 128) and list(cap.frames[:3]) == [0, 10, 20]
    out = tmp_path / "fvv.mp4"
    assert (
        main(["render", db, "--sequence", "walk", "--4dvt", "--width", "128", "-o", str(out), "--quiet", "--json"]) == 0
    )
    rendered = json.loads(capsys.readouterr().out)
    assert (rendered["kind"], rendered["frames"], rendered["output"]) == ("4dvt", 11, str(out))
    from conftest import decode_mp4

    frames, _ = decode_mp4(out, 128, 128)
    assert len(frames) == 11 and frames.std() > 5  # a picture, not a blank
    assert main(["render", db, "--sequence", "stand", "--4dvt", "-o", str(tmp_path / "x.mp4")]) == 2
    assert "no multi-view capture" in capsys.readouterr().err
    script = tmp_path / "run.json"
    script.write_text(json.dumps([{"t": 0.2, "speed": 1.0}, {"t": 1.5, "stop": True}]))
    run = tmp_path / "run"
    assert main(["play", db, "--script", str(script), "-o", str(run), "--4dvt", "--no-video", "--quiet", "--json"]) == 0
    report = json.loads((run / "report.json").read_text())
    assert json.loads(capsys.readouterr().out) == report  # --json: report.json's object
    assert (run / "animation_4dvt.mp4").exists() and report["4dvt"]["frames"] == report["frames"]
    assert set(report["4dvt"]["sources"]) <= {"stand", "walk_slow", "walk"}


def test_ingest_attaches_user_views(small_store, tmp_path, capsys):
    import imageio.v3 as iio

    from surfanim.appearance.capture import load_capture
    from surfanim.appearance.views import ViewRenderer
    from surfanim.cli import main
    from surfanim.data.store import Store
    from surfanim.io.export import export_sequence

    seq = small_store.load_sequence("walk_slow")
    seq = type(seq)("clip", seq.vertices[:6], seq.faces, fps=seq.fps)
    frames_dir = tmp_path / "clip"
    export_sequence(seq, frames_dir, fmt="obj")
    cams = camera_ring(3, width=96, image_height=80)
    write_calibration(tmp_path / "calib.json", cams)
    views = tmp_path / "views"
    r = ViewRenderer()
    for cam in cams:
        (views / cam.name).mkdir(parents=True)
        for f in range(6):
            iio.imwrite(views / cam.name / f"{f:04d}.png", r.image(seq.vertices[f], seq.faces, cam)[0])
    r.release()
    db = tmp_path / "user_db"
    # A camera with one image too few: one line, nothing written.
    (views / "cam01" / "0005.png").rename(tmp_path / "spare.png")
    argv = [
        "ingest",
        str(frames_dir),
        "-o",
        str(db),
        "--views",
        str(views),
        "--calibration",
        str(tmp_path / "calib.json"),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "5 images for the 6 frames" in err and len(err.splitlines()) == 1 and not db.exists()
    (tmp_path / "spare.png").rename(views / "cam01" / "0005.png")
    assert main([*argv, "--quiet"]) == 0
    cap = load_capture(Store.open(db), "clip")
    assert cap.images.shape == (3, 6, 80, 96, 3) and [c.name for c in cap.cameras] == [c.name for c in cams]
    np.testing.assert_array_equal(np.asarray(cap.images[2, 4]), iio.imread(views / "cam02" / "0004.png")[..., :3])
    assert cap.visibility.any()


def test_synthesis_sources_follow_segments_and_blend_windows():
    from surfanim.appearance.texture import frames_needed
    from surfanim.data.records import FrameSource as S
    from surfanim.graph.records import Segment, Transition
    from surfanim.synthesis.concat import TransitionBlend
    from surfanim.synthesis.sources import frame_sources

    segments = [Segment("a", 0, 9), Segment("b", 5, 14)]
    details = [
        TransitionBlend(
            Transition("a", 9, "b", 4, L=2, cost=0.0, angle=0.0), L_blend=2, output_frame=9, method="nonlinear blend"
        )
    ]
    per = frame_sources(segments, details)
    assert len(per) == 20 and per[0] == [S("a", 0.0, 1.0)] and per[19] == [S("b", 14.0, 1.0)]
    assert per[8] == [S("a", 8.0, 0.75), S("b", 3.0, 0.25)] and per[10] == [S("a", 10.0, 0.25), S("b", 5.0, 0.75)]
    assert per[7] == [S("a", 7.0, 1.0)] and per[11] == [S("b", 6.0, 1.0)]  # window ends are the sources
    assert frames_needed(per)["a"] == list(range(11)) and frames_needed(per)["b"] == list(range(3, 15))
