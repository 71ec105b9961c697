"""Headless rendering, checked against pinhole projection computed independently."""

import numpy as np
import pytest

from conftest import box_mesh, decode_mp4
from surfanim import MeshSequence
from surfanim.render.camera import camera_path, look_at, perspective
from surfanim.render.gl import OffscreenRenderer
from surfanim.render.video import render_sequence

BG = np.array([0.93, 0.94, 0.96]) * 255


@pytest.fixture(scope="module")
def renderer():
    r = OffscreenRenderer(320, 240)
    yield r
    r.release()


def project(points, eye, target, w, h, fovy=35.0):
    view = look_at(np.asarray(eye, float), np.asarray(target, float))
    proj = perspective(fovy, w / h, 0.05, 200.0)
    p = np.c_[points, np.ones(len(points))] @ (proj @ view).T
    ndc = p[:, :2] / p[:, 3:]
    return np.stack([(ndc[:, 0] + 1) / 2 * w, (1 - ndc[:, 1]) / 2 * h], 1)


def test_silhouette_matches_pinhole_projection(renderer):
    v, f = box_mesh(0.5, centre=(0.2, 1.0, 0.0))
    eye, target = (0.5, 1.3, 3.0), (0.0, 1.0, 0.0)
    img = renderer.render(
        v, f, np.array(eye), np.array(target), colors=np.full((8, 3), (200, 30, 30), np.uint8), ground=False
    )
    mask = np.abs(img.astype(float) - BG).sum(axis=2) > 30
    ys, xs = np.nonzero(mask)
    uv = project(v, eye, target, 320, 240)
    assert xs.min() == pytest.approx(uv[:, 0].min(), abs=2)
    assert xs.max() == pytest.approx(uv[:, 0].max(), abs=2)
    assert ys.min() == pytest.approx(uv[:, 1].min(), abs=2)
    assert ys.max() == pytest.approx(uv[:, 1].max(), abs=2)
    # Vertex colour shows (red dominates under white light).
    r, g, b = np.median(img[mask].astype(float), axis=0)
    assert r > g + 60 and r > b + 60


def test_texture_orientation(renderer):
    # A quad facing the camera, textured left half red, right half blue; top row green.
    v = np.array([[-1, 0, 0], [1, 0, 0], [1, 2, 0], [-1, 2, 0]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    tex = np.zeros((64, 64, 3), np.uint8)
    tex[:, :32] = (255, 0, 0)
    tex[:, 32:] = (0, 0, 255)
    tex[:8] = (0, 255, 0)  # image row 0 is the top of the texture (v = 1)
    renderer.set_texture(tex)
    try:
        img = renderer.render(v, f, np.array([0.0, 1.0, 4.0]), np.array([0.0, 1.0, 0.0]), uv=uv, ground=False)
    finally:
        renderer.set_texture(None)
    uvp = (
        project(np.array([[-0.5, 1.0, 0], [0.5, 1.0, 0], [0.0, 1.95, 0]]), (0, 1, 4), (0, 1, 0), 320, 240)
        .round()
        .astype(int)
    )
    left, right, top = (img[y, x].astype(int) for x, y in uvp)
    assert left[0] > 100 and left[2] < 50
    assert right[2] > 100 and right[0] < 50
    assert top[1] > 100 and top[0] < 50


def test_follow_camera_keeps_character_centred():
    t = np.linspace(0, 4, 100)
    centroids = np.stack([0 * t, np.full_like(t, 0.9), 1.3 * t], 1)
    bounds = np.array([[-0.3, 0.0, -0.2], [0.3, 1.75, 5.4]])
    eyes, targets = camera_path(centroids, bounds, mode="follow", fps=25)
    for k in (10, 50, 90):
        px = project(centroids[k : k + 1], eyes[k], targets[k], 640, 480)[0]
        assert abs(px[0] - 320) < 40 and abs(px[1] - 240) < 80
    # The camera distance frames a 1.75 m tall character.
    assert 2.5 < np.linalg.norm(eyes[0] - targets[0]) < 5.0
    eyes_o, _ = camera_path(centroids, bounds, mode="orbit", fps=25)
    assert not np.allclose(eyes_o[0] - targets[0], eyes_o[50] - targets[50])


def box_sequence(frames=10):
    v, f = box_mesh(0.4, centre=(0, 0.2, 0))
    verts = np.stack([v + [0.05 * i, 0, 0] for i in range(frames)]).astype(np.float32)
    return MeshSequence("slide", verts, f, fps=10, colors=np.full((8, 3), (220, 20, 20), np.uint8))


def test_mp4_and_png_frames(tmp_path, renderer):
    seq = box_sequence()
    out = tmp_path / "v" / "slide.mp4"
    stats = render_sequence(seq, out, renderer=renderer, frames_dir=tmp_path / "frames", camera="fixed")
    assert stats["frames"] == 10 and stats["fps"] > 0
    frames, log = decode_mp4(out, 320, 240)
    assert len(frames) == 10
    assert "Video: h264" in log and "320x240" in log and "10 fps" in log
    # Seen by a fixed camera, the red box slides across the picture monotonically.
    red = [(f[..., 0].astype(int) - f[..., 1] > 80) for f in frames]
    cols = np.array([np.nonzero(m.any(0))[0].mean() for m in red])
    steps = np.diff(cols)
    assert np.all(steps * np.sign(steps.sum()) > 0) and abs(cols[-1] - cols[0]) > 20
    assert sorted(p.name for p in (tmp_path / "frames").iterdir())[0] == "frame_00000.png"
    assert len(list((tmp_path / "frames").iterdir())) == 10
    assert [p.name for p in out.parent.iterdir()] == ["slide.mp4"]


def test_failed_render_leaves_nothing(tmp_path, renderer):
    seq = box_sequence()

    def boom(i, n):
        if i == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render_sequence(seq, tmp_path / "out.mp4", renderer=renderer, frames_dir=tmp_path / "frames", progress=boom)
    assert list(tmp_path.iterdir()) == []


def test_textured_studio_character_renders(studio_db, renderer):
    seq = studio_db["walk"]
    eyes, targets = camera_path(seq.centroids(), seq.bounds(), aspect=320 / 240, fps=seq.fps)
    renderer.set_texture(seq.texture)
    img = renderer.render(
        seq.vertices[10], seq.faces, eyes[10], targets[10], uv=seq.uv, uv_faces=seq.uv_faces, ground=False
    )
    renderer.set_texture(None)
    mask = np.abs(img.astype(float) - BG).sum(axis=2) > 60
    # The character fills a plausible part of the frame and shows several texture colours.
    assert 0.02 < mask.mean() < 0.5
    colours = np.unique((img[mask] // 64).reshape(-1, 3), axis=0)
    assert len(colours) >= 6


def test_streamed_frames_are_the_rendered_ones(studio_db, renderer):
    """stream() draws frame i while frame i+1's vertex data is made: the same images as
    render() one at a time, textured and plain, in order."""
    from surfanim.render.video import frame_job, render_frame

    seq = studio_db["walk"]
    eyes, targets = camera_path(seq.centroids(), seq.bounds(), aspect=320 / 240, fps=seq.fps)
    renderer.set_texture(seq.texture)
    frames = [0, 7, 8, 30]
    one_by_one = [render_frame(renderer, seq, i, eyes[i], targets[i]) for i in frames]
    streamed = list(renderer.stream(frame_job(seq, i, eyes[i], targets[i]) for i in frames))
    renderer.set_texture(None)
    plain = list(renderer.stream(frame_job(seq, i, eyes[i], targets[i]) for i in frames[:2]))
    assert len(streamed) == len(frames)
    for a, b in zip(streamed, one_by_one, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(plain[0], streamed[0])  # untextured: the plain clay colour
    assert list(renderer.stream(iter([]))) == []
