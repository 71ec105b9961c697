"""A user's multi-view data: several sequences in one ingest, videos per camera, the calibration
converted with --up/--scale like the meshes, images streamed into the store, and --4dvt on a
sequence without a capture refused in one line (the studio's appearance drift is the studio's)."""

import json

import numpy as np
import pytest

from surfanim.appearance.cameras import camera_ring, convert_cameras, write_calibration
from surfanim.cli import main

pytestmark = pytest.mark.render


@pytest.fixture(scope="module")
def clip():
    from surfanim.studio import build_studio

    walk = build_studio(n_vertices=2000, motions=["walk"])["walk"]
    return type(walk)("clip", walk.vertices[:8], walk.faces, fps=walk.fps)


@pytest.fixture(scope="module")
def renderer():
    from surfanim.appearance.views import ViewRenderer

    r = ViewRenderer()
    yield r
    r.release()


def _write_frames(seq, folder, vertices=None):
    """OBJ frames of ``seq`` (or of ``vertices``, its frames in another world)."""
    from surfanim.io.export import export_sequence

    v = seq.vertices if vertices is None else vertices
    export_sequence(type(seq)(seq.name, v.astype(np.float32), seq.faces, fps=seq.fps), folder, fmt="obj")


def _write_views(folder, seq, cams, renderer, *, video=False):
    import imageio.v3 as iio

    folder.mkdir(parents=True)
    for cam in cams:
        shots = [renderer.image(seq.vertices[f], seq.faces, cam)[0] for f in range(seq.n_frames)]
        if video:
            iio.imwrite(folder / f"{cam.name}.mp4", np.stack(shots), fps=25, codec="libx264", macro_block_size=1)
        else:
            (folder / cam.name).mkdir()
            for f, im in enumerate(shots):
                iio.imwrite(folder / cam.name / f"{f:04d}.png", im)


def test_a_scaled_z_up_copy_gives_the_same_cameras_and_renders(clip, renderer, tmp_path):
    """The capture of a clip given in centimetres with z up (meshes and calibration alike)
    ingests to the same cameras, the same projections and the same visibility as the clip in
    metres with y up."""
    from surfanim.appearance.capture import load_capture
    from surfanim.data.geometry import up_axis_matrix
    from surfanim.data.store import Store

    cams = camera_ring(3, width=96, image_height=80)
    m, scale = up_axis_matrix("z"), 0.01
    source_v = (clip.vertices.astype(np.float64) / scale) @ m  # X = M^T X' / s, row-wise
    source_cams = [type(c)(c.name, c.K, c.R @ m, c.t / scale, c.width, c.height, c.dist) for c in cams]
    back = convert_cameras(source_cams, "z", scale)
    for a, b in zip(back, cams, strict=True):
        np.testing.assert_allclose(a.R, b.R, atol=1e-12)
        np.testing.assert_allclose(a.t, b.t, atol=1e-12)
    views = tmp_path / "views"
    _write_views(views, clip, cams, renderer)
    for name, (v, calib, extra) in {
        "metres": (None, cams, []),
        "centimetres": (source_v, source_cams, ["--up", "z", "--scale", str(scale)]),
    }.items():
        _write_frames(clip, tmp_path / name / "clip", v)
        write_calibration(tmp_path / name / "calib.json", calib)
        db = tmp_path / name / "db"
        argv = ["-q", "ingest", str(tmp_path / name / "clip"), "-o", str(db), *extra]
        assert main([*argv, "--views", str(views), "--calibration", str(tmp_path / name / "calib.json")]) == 0
    a = load_capture(Store.open(tmp_path / "metres" / "db"), "clip")
    b = load_capture(Store.open(tmp_path / "centimetres" / "db"), "clip")
    va = Store.open(tmp_path / "metres" / "db").load_sequence("clip").vertices[3]
    vb = Store.open(tmp_path / "centimetres" / "db").load_sequence("clip").vertices[3]
    np.testing.assert_allclose(vb, va, atol=1e-4)
    for ca, cb in zip(a.cameras, b.cameras, strict=True):
        np.testing.assert_allclose(cb.project(vb)[0], ca.project(va)[0], atol=1e-3)  # pixels
    assert (a.visibility == b.visibility).mean() > 0.999
    np.testing.assert_array_equal(np.asarray(a.images[1, 3]), np.asarray(b.images[1, 3]))


def test_several_sequences_from_videos_and_folders_in_one_ingest(clip, renderer, tmp_path, capsys):
    from surfanim.appearance.capture import load_capture
    from surfanim.data.store import Store

    other = type(clip)("other", clip.vertices[::-1].copy(), clip.faces, fps=clip.fps)
    cams = camera_ring(2, width=96, image_height=80)
    write_calibration(tmp_path / "calib.json", cams)
    for seq in (clip, other):
        _write_frames(seq, tmp_path / "src" / seq.name)
    views = tmp_path / "views"
    _write_views(views / "clip", clip, cams, renderer, video=True)  # one MP4 per camera
    _write_views(views / "other", other, cams, renderer)  # a folder of images per camera
    db = tmp_path / "db"
    sources = [str(tmp_path / "src" / "clip"), str(tmp_path / "src" / "other")]
    calib = ["--views", str(views), "--calibration", str(tmp_path / "calib.json")]
    # A sequence without its folder: one line, nothing written.
    (views / "other").rename(tmp_path / "aside")
    assert main(["ingest", *sources, "-o", str(db), *calib]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no folder 'other'" in err[0] and not db.exists()
    (tmp_path / "aside").rename(views / "other")
    assert main(["ingest", *sources, "-o", str(db), *calib]) == 0
    out = capsys.readouterr().out
    assert "clip: 2 cameras x 8 frames of multi-view images attached" in out and "other: 2 cameras" in out
    store = Store.open(db)
    a, b = load_capture(store, "clip"), load_capture(store, "other")
    assert a.images.shape == b.images.shape == (2, 8, 80, 96, 3)
    # H.264 is lossy: the video's frames are the renders up to compression.
    truth = renderer.image(clip.vertices[5], clip.faces, cams[1])[0].astype(int)
    assert np.abs(np.asarray(a.images[1, 5]).astype(int) - truth).mean() < 4.0
    np.testing.assert_array_equal(
        np.asarray(b.images[0, 2]), renderer.image(other.vertices[2], other.faces, cams[0])[0]
    )


def test_views_stream_into_the_store(clip, renderer, tmp_path):
    """Peak memory of attaching views does not grow with the sequence's length: the images go
    into the store one at a time (before: all C x F x H x W x 3 bytes at once)."""
    import tracemalloc

    from surfanim.appearance.capture import attach_views, find_views
    from surfanim.data.store import Store

    cams = camera_ring(4, width=160, image_height=160)
    peaks = {}
    for n in (8, 32):
        seq = type(clip)(f"c{n}", np.concatenate([clip.vertices] * (n // 8)), clip.faces, fps=clip.fps)
        views = tmp_path / f"views{n}"
        _write_views(views, seq, cams, renderer)
        store = Store.create(tmp_path / f"db{n}")
        store.write_sequences([seq])
        files = find_views(views, cams, n)
        tracemalloc.start()
        attach_views(store, seq.name, cams, files, source="test")
        peaks[n] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    all_at_once = 4 * (32 - 8) * 160 * 160 * 3  # the images' bytes the longer sequence adds
    assert peaks[32] - peaks[8] < 0.25 * all_at_once, peaks


def test_4dvt_without_a_capture_is_refused_and_the_drift_is_the_studios(clip, tmp_path, capsys):
    from surfanim.appearance.capture import load_capture
    from surfanim.data.store import Store
    from surfanim.studio import build_studio

    user = build_studio(n_vertices=2000, motions=["stand", "walk_slow", "walk"])
    seqs = [
        type(s)(s.name, s.vertices, s.faces, fps=s.fps, uv=s.uv, uv_faces=s.uv_faces, texture=s.texture) for s in user
    ]
    store = Store.create(tmp_path / "db")
    store.write_sequences(seqs)  # textured, but not the studio's: no "surfanim studio" source
    script = tmp_path / "run.json"
    script.write_text(json.dumps([{"t": 0.2, "speed": 1.0}, {"t": 1.0, "stop": True}]))
    argv = ["-q", "play", str(store.path), "--script", str(script), "-o", str(tmp_path / "run"), "--4dvt", "--no-video"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no multi-view capture" in err[0] and "--views DIR --calibration" in err[0]
    assert "surfanim capture DB --sequences" in err[0]
    assert all(load_capture(store, n) is None for n in store.sequence_names)  # nothing captured behind the user's back
    # `surfanim capture` of a user's textured sequence: a clean capture, no studio drift.
    assert (
        main(
            [
                "-q",
                "capture",
                str(store.path),
                "--sequences",
                "stand",
                "--cameras",
                "2",
                "--size",
                "64",
                "--every",
                "20",
            ]
        )
        == 0
    )
    store = Store.open(store.path)  # the capture was written by the command: read the manifest again
    group = store.cached("capture-stand", {}, [store.hash_of("stand")], 1)
    assert "drift 0.0 " in group.attrs["source"]


def test_camera_paths(tmp_path):
    from surfanim.errors import InputError
    from surfanim.render.camera import read_camera_path

    path = tmp_path / "cam.json"
    path.write_text(
        json.dumps(
            {
                "fovy_deg": 50,
                "keys": [
                    {"t": 0.0, "eye": [0, 1, 4], "target": [0, 1, 0]},
                    {"frame": 10, "eye": [4, 1, 0], "target": [0, 1, 0]},
                ],
            }
        )
    )
    eyes, targets, fovy = read_camera_path(path, 16, 25.0)
    assert fovy == 50 and eyes.shape == (16, 3)
    np.testing.assert_allclose(eyes[5], [2, 1, 2])  # halfway between the keys
    np.testing.assert_allclose(eyes[12], [4, 1, 0])  # held after the last
    for bad, key in [
        ({"keys": [{"t": 0, "eye": [0, 1], "target": [0, 0, 0]}]}, "keys.0.eye"),
        ({"keys": [{"eye": [0, 1, 2], "target": [0, 0, 0]}]}, "keys.0 needs a time"),
        (
            {
                "keys": [
                    {"t": 1, "eye": [0, 1, 2], "target": [0, 0, 0]},
                    {"t": 1, "eye": [1, 1, 2], "target": [0, 0, 0]},
                ]
            },
            "keys.1: times",
        ),
        ({"keys": [{"t": 0, "eye": [0, 1, 2], "target": [0, 1, 2]}]}, "eye is on its target"),
        ({"fovy_deg": 0, "keys": [{"t": 0, "eye": [0, 1, 2], "target": [0, 0, 0]}]}, "fovy_deg"),
    ]:
        path.write_text(json.dumps(bad))
        with pytest.raises(InputError, match=key):
            read_camera_path(path, 4, 25.0)


def test_4dvt_from_a_chosen_viewpoint_reproduces_that_camera(tmp_path, capsys):
    """`render --4dvt --camera cam.json` with the pose of one of the capture's own cameras:
    the free-viewpoint video shows the character where that camera saw it (and `--camera
    fixed` another view than the default circling one)."""
    from conftest import decode_mp4
    from surfanim.appearance.capture import load_capture
    from surfanim.data.store import Store
    from surfanim.studio import build_studio

    store = Store.create(tmp_path / "db")
    store.write_sequences(list(build_studio(n_vertices=2000, motions=["stand"])))  # in place: a large figure
    db = str(store.path)
    assert main(["-q", "capture", db, "--sequences", "stand", "--cameras", "4", "--size", "128", "--every", "20"]) == 0
    cap = load_capture(Store.open(db), "stand")
    cam = cap.cameras[1]
    forward = cam.R[2]  # the camera's +z in the world
    fovy = float(np.degrees(2 * np.arctan(0.5 * cam.height / cam.K[1, 1])))
    path = tmp_path / "cam.json"
    key = {"t": 0, "eye": cam.centre.tolist(), "target": (cam.centre + forward).tolist()}
    path.write_text(json.dumps({"fovy_deg": fovy, "keys": [key]}))
    out = {}
    for name, extra in {"chosen": ["--camera", str(path)], "fixed": ["--camera", "fixed"], "default": []}.items():
        argv = [
            "-q",
            "render",
            db,
            "--sequence",
            "stand",
            "--4dvt",
            "--width",
            "128",
            "-o",
            str(tmp_path / f"{name}.mp4"),
        ]
        assert main([*argv, *extra]) == 0
        out[name], _ = decode_mp4(tmp_path / f"{name}.mp4", 128, 128)
    # The character's silhouette: what the capture camera saw (on black) against the video's
    # (on the studio grey backdrop).
    seen = np.asarray(cap.images[1, 0]).astype(int).sum(-1) > 30

    def silhouette(frame):
        return np.abs(frame.astype(int) - [205, 207, 212]).sum(-1) > 45

    def iou(a, b):
        return (a & b).sum() / (a | b).sum()

    chosen, default = iou(silhouette(out["chosen"][0]), seen), iou(silhouette(out["default"][0]), seen)
    # Not 1: at 128 pixels the edges, H.264 and the white shirt stripes near the grey backdrop.
    assert chosen > 0.7 and default < chosen - 0.2, (chosen, default)  # measured 0.80 and 0.44
    assert np.abs(out["fixed"].astype(float) - out["default"].astype(float)).mean() > 5
    # A bad --camera is one line.
    with pytest.raises(SystemExit) as exc:  # argparse's own usage line and exit status
        main(["render", db, "--sequence", "stand", "--camera", "nowhere.json", "-o", str(tmp_path / "x.mp4")])
    assert exc.value.code == 2 and "no camera path file" in capsys.readouterr().err
