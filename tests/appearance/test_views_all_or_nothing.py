"""`ingest --views --calibration` writes the sequence and its capture in one commit or not at
all (issue 25.5): a bad image, video or calibration value is one line naming the file or the
camera and the value, exit 2, the store as it was (none at all when the ingest created it),
and the corrected rerun works without --replace. ffmpeg's banner never reaches the user.

On the studio and on real frames (the Vlasic samba capture, from ../shared/data)."""

import json
import shutil

import numpy as np
import pytest

from conftest import shared
from surfanim.appearance.cameras import camera_ring, write_calibration
from surfanim.cli import main

pytestmark = pytest.mark.render

FRAMES = 6


@pytest.fixture(scope="module")
def renderer():
    from surfanim.appearance.views import ViewRenderer

    r = ViewRenderer()
    yield r
    r.release()


@pytest.fixture(scope="module", params=["studio", "samba"])
def capture(request, renderer, tmp_path_factory):
    """A sequence's OBJ frames, its views (a PNG folder per camera) and their calibration."""
    from surfanim.io.export import export_sequence
    from surfanim.io.ingest import read_source

    root = tmp_path_factory.mktemp(request.param)
    if request.param == "studio":
        from surfanim.studio import build_studio

        seq = build_studio(n_vertices=2000, motions=["walk"])["walk"]
        seq = type(seq)("clip", seq.vertices[:FRAMES], seq.faces, fps=seq.fps)
        export_sequence(seq, root / "clip", fmt="obj")
    else:
        (root / "clip").mkdir()
        for f in sorted(shared("vlasic_samba").glob("*.obj"))[:FRAMES]:
            shutil.copy(f, root / "clip" / f.name)
    seq = read_source(root / "clip")[0]
    centre = seq.bounds().mean(axis=0)
    cams = camera_ring(2, width=96, image_height=80, centre=(centre[0], centre[2]), target=(0, centre[1], 0))
    write_calibration(root / "calib.json", cams)
    import imageio.v3 as iio

    for cam in cams:
        (root / "views" / cam.name).mkdir(parents=True)
        for f in range(FRAMES):
            iio.imwrite(root / "views" / cam.name / f"{f:04d}.png", renderer.image(seq.vertices[f], seq.faces, cam)[0])
    return root, cams


def _ingest(root, db, views, calib, capsys, *extra):
    code = main(
        ["-q", "ingest", str(root / "clip"), "-o", str(db), "--views", str(views), "--calibration", str(calib), *extra]
    )
    captured = capsys.readouterr()
    return code, captured.err.strip().splitlines()


def _spoil_views(root, tmp, how):
    """A copy of the good views, spoiled one way; the message a user must see."""
    import imageio.v3 as iio

    views = tmp / f"views-{how}"
    shutil.copytree(root / "views", views)
    first = views / "cam01" / "0003.png"
    if how == "size":
        iio.imwrite(first, np.zeros((40, 48, 3), np.uint8))
        return views, "is 48x40, camera cam01 is calibrated for 96x80"
    if how == "truncated":
        first.write_bytes(first.read_bytes()[: len(first.read_bytes()) // 2])
        return views, "0003.png: frame 3 cannot be read as an image"
    if how == "corrupt":
        first.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)
        return views, "0003.png: frame 3 cannot be read as an image"
    if how == "symlink":
        first.unlink()
        first.symlink_to(root / "calib.json")
        return views, "0003.png: frame 3 cannot be read as an image"
    if how == "too many":
        shutil.copy(first, views / "cam01" / "0099.png")
        return views, f"7 images for the {FRAMES} frames"
    if how == "video too long":
        shots = [iio.imread(p) for p in sorted((views / "cam01").iterdir())]
        shutil.rmtree(views / "cam01")
        iio.imwrite(views / "cam01.mp4", np.stack(shots + shots), fps=25, codec="libx264", macro_block_size=1)
        return views, f"{2 * FRAMES} frames for the {FRAMES} frames"
    if how == "folder and video":
        shots = [iio.imread(p) for p in sorted((views / "cam01").iterdir())]
        iio.imwrite(views / "cam01.mp4", np.stack(shots), fps=25, codec="libx264", macro_block_size=1)
        return views, "has both a folder cam01/ and a video cam01.mp4"
    if how == "corrupt video":
        shutil.rmtree(views / "cam01")
        (views / "cam01.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 8)
        return views, "cam01.mp4: not a readable video (ffmpeg: "
    raise AssertionError(how)


SPOILS = ["size", "truncated", "corrupt", "symlink", "too many", "video too long", "folder and video", "corrupt video"]


def test_bad_views_leave_nothing_and_the_corrected_rerun_works(capture, tmp_path, capsys):
    from surfanim.appearance.capture import load_capture
    from surfanim.data.store import Store

    root, cams = capture
    for how in SPOILS:
        views, message = _spoil_views(root, tmp_path, how)
        db = tmp_path / f"db-{how}"
        code, err = _ingest(root, db, views, root / "calib.json", capsys)
        assert code == 2 and len(err) == 1 and message in err[0], (how, err)
        assert not db.exists(), how  # the ingest created the store: nothing of it stays
    # Into a store that already holds the sequence (--replace): it stays as it was.
    db = tmp_path / "db"
    assert main(["-q", "ingest", str(root / "clip"), "-o", str(db)]) == 0
    before = (db / "surfanim.json").read_text()
    views = tmp_path / "views-truncated"  # spoiled above
    code, err = _ingest(root, db, views, root / "calib.json", capsys, "--replace")
    assert code == 2 and len(err) == 1 and "cannot be read as an image" in err[0]
    assert (db / "surfanim.json").read_text() == before and load_capture(Store.open(db), "clip") is None
    # The corrected run, into a fresh store: no "already exists (use --replace)".
    fresh = tmp_path / "db-truncated"
    code, err = _ingest(root, fresh, root / "views", root / "calib.json", capsys)
    assert code == 0 and err == []
    capture_ = load_capture(Store.open(fresh), "clip")
    assert capture_.images.shape == (2, FRAMES, 80, 96, 3) and capture_.visibility.any()


def test_a_video_capture_keeps_ffmpegs_banner_to_itself(capture, tmp_path, capfd):
    """The subprocesses' own stderr (ffmpeg prints a banner of 15-23 lines by default) goes
    nowhere; the user sees the tool's lines only."""
    import imageio.v3 as iio

    root, _ = capture
    views = tmp_path / "views"
    shutil.copytree(root / "views", views)
    for cam in ("cam00", "cam01"):
        shots = [iio.imread(p) for p in sorted((views / cam).iterdir())]
        shutil.rmtree(views / cam)
        iio.imwrite(views / f"{cam}.mp4", np.stack(shots), fps=25, codec="libx264", macro_block_size=1)
    capfd.readouterr()
    code = main(
        [
            "ingest",
            str(root / "clip"),
            "-o",
            str(tmp_path / "db"),
            "--views",
            str(views),
            "--calibration",
            str(root / "calib.json"),
        ]
    )
    err = capfd.readouterr().err
    assert code == 0
    for noise in ("ffmpeg version", "configuration:", "libavcodec", "Stream #", "Input #"):
        assert noise not in err, err


def _spoil_calibration(cams, how):
    data = {"cameras": [c.to_json() for c in cams]}
    cam = data["cameras"][1]
    if how == "dist NaN":
        cam["dist"] = [float("nan"), 0, 0, 0, 0]
    elif how == "dist 'nan'":
        cam["dist"] = ["nan", 0, 0, 0, 0]
    elif how == "dist Infinity":
        cam["dist"] = [0, float("inf"), 0, 0, 0]
    elif how == "t '-inf'":
        cam["t"] = [0, "-inf", 0]
    elif how == "dist 1e30":
        cam["dist"] = [1e30, 0, 0, 0, 0]
    elif how == "focal 1e300":
        cam["K"][0][0] = 1e300
    elif how == "focal 1e-300":
        cam["K"][1][1] = 1e-300
    elif how == "K last row":
        cam["K"][2] = [5, 5, 0]
    elif how == "t 1e300":
        cam["t"] = [0.0, 0.0, 1e300]
    elif how == "1000 terms":
        cam["dist"] = [0.0] * 1000
    elif how == "width 96.5":
        cam["width"] = 96.5
    elif how == "width 10^6":
        cam["width"] = cam["height"] = 10**6
    elif how == "elsewhere":
        cam["t"] = [100.0, 0.0, 5.0]  # a valid camera looking at another place
    else:
        raise AssertionError(how)
    return data


CALIBRATION_SPOILS = {
    "dist NaN": "NaN is not a JSON number",  # the JSON reader's line, before any camera is read
    "dist 'nan'": "camera 1 (cam01): dist holds a value that is not finite",
    "dist Infinity": "Infinity is not a JSON number",
    "t '-inf'": "camera 1 (cam01): t holds a value that is not finite",
    "dist 1e30": "distortion term 1e+30 is beyond 100",
    "focal 1e300": "focal length fx = 1e+300 pixels is outside",
    "focal 1e-300": "focal length fy = 1e-300 pixels is outside",
    "K last row": "K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]",
    "t 1e300": "camera cam01 sees none of clip",
    "1000 terms": "dist has 1000 terms",
    "width 96.5": "width must be a whole number of pixels, got 96.5",
    "width 10^6": "width 1e+06 is outside 1-16384 pixels",
    "elsewhere": "camera cam01 sees none of clip",
}


def test_every_calibration_value_is_checked(capture, tmp_path, capsys):
    root, cams = capture
    for how, message in CALIBRATION_SPOILS.items():
        calib = tmp_path / f"{how}.json"
        calib.write_text(json.dumps(_spoil_calibration(cams, how)))
        db = tmp_path / f"db-{how}"
        code, err = _ingest(root, db, root / "views", calib, capsys)
        assert code == 2 and len(err) == 1 and message in err[0], (how, err)
        assert ("cam01" in err[0] or "JSON" in message) and not db.exists(), (how, err)


def test_views_of_3d_video_write_nothing(capture, tmp_path, capsys):
    """Multi-view texturing needs one connectivity: views given with 3D video (every frame its
    own triangulation) are one line and no store; before, the sequence was committed without
    its capture and the corrected rerun needed --replace."""
    from surfanim.io.export import export_sequence
    from surfanim.studio import build_studio

    root, _ = capture
    if "studio" not in root.name:
        pytest.skip("one connectivity check: the studio's views serve (samba's frames are 4D video)")
    seq = build_studio(n_vertices=2000, motions=["walk"], remesh=True)["walk"]
    frames = [seq.frame(f) for f in range(FRAMES)]
    clip = tmp_path / "clip"
    for f, (v, faces) in enumerate(frames):
        one = type(seq)("clip", v[None], faces, fps=seq.fps)
        export_sequence(one, tmp_path / f"f{f}", fmt="obj")
        (tmp_path / f"f{f}" / "clip_0000.obj").rename(tmp_path / f"frame_{f:04d}.obj")
    clip.mkdir()
    for f in range(FRAMES):
        (tmp_path / f"frame_{f:04d}.obj").rename(clip / f"frame_{f:04d}.obj")
    db = tmp_path / "db"
    argv = ["-q", "ingest", str(clip), "-o", str(db), "--topology", "per-frame", "--views", str(root / "views")]
    code = main([*argv, "--calibration", str(root / "calib.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "needs 4D video" in err[0], err
    assert not db.exists()
