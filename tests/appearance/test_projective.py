"""The real-time 4D Video Textures (one GL pass per source) against the numpy reference."""

import numpy as np
import pytest

from conftest import shared

pytestmark = pytest.mark.render


def test_face_bits_match_a_loop_over_cameras_and_triangles():
    from surfanim.appearance.projective import face_bits

    rng = np.random.default_rng(3)
    for cameras in (1, 8, 32, 40, 64):
        vis = rng.random((cameras, 50)) > 0.3
        faces = rng.integers(0, 50, (200, 3))
        bits = face_bits(vis, faces)
        for t in range(0, 200, 7):
            for c in range(cameras):
                seen = bool(vis[c, faces[t]].all())
                assert bool((int(bits[t, c // 32]) >> (c % 32)) & 1) == seen


@pytest.fixture(scope="module")
def walk_jog(tmp_path_factory):
    """A walk/jog space at 3,000 vertices and the studio capture of the frames two samples show."""
    from surfanim.data.store import Store
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.studio import build_studio
    from surfanim.studio.capture import studio_capture

    names = ["stand", "walk", "jog"]
    store = Store.create(tmp_path_factory.mktemp("gl4dvt") / "db")
    store.write_sequences(list(build_studio(n_vertices=3000, motions=names)))
    seqs = {n: store.load_sequence(n) for n in names}
    layout = {
        "spaces": {"stand": {"sources": ["stand"]}, "locomotion": {"sources": ["walk", "jog"], "parameter": "speed"}},
        "links": [["stand", "locomotion"]],
    }
    graph, _ = build_parametric_graph(seqs, layout, hybrid=2, log=None)
    sp = graph.spaces["locomotion"]
    ks = [4, 15]
    frames = {n: sorted({int(round(sp.source_frames[i, k])) for k in ks}) for i, n in enumerate(sp.spec.sources)}
    caps = studio_capture(store, ["walk", "jog"], cameras=8, size=256, frames=frames)
    return seqs, sp, ks, caps


def test_gl_4dvt_matches_the_reference_and_still_beats_plain_blending(walk_jog):
    """The issue's bar: >= 35 dB between the GL pass and the reference on the studio, and the
    flow-aligned GL frame closer to the studio's exact appearance than the plain blend."""
    from surfanim.appearance.fvv import psnr, ssim
    from surfanim.appearance.projective import ProjectiveTexturer
    from surfanim.appearance.texture import follow_view, source_views, texture_frame
    from surfanim.appearance.views import ViewRenderer
    from surfanim.parametric.motion import place
    from surfanim.studio.capture import exact_appearance

    seqs, sp, ks, caps = walk_jog
    faces = seqs["walk"].faces
    ref, fast = ViewRenderer(), ProjectiveTexturer(faces)
    ref.set_texture(seqs["walk"].texture)
    try:
        for k in ks:
            proxy = place(sp.pose(k, 0.5), 0.3, -0.2, 0.4)
            view = follow_view(proxy, 0.4, size=256)
            srcs = source_views(caps, seqs, sp.spec.sources, sp.source_frames[:, k], sp.weights(0.5))
            want, want_mask, want_renders = texture_frame(ref, proxy, faces, view, srcs, flow=True)
            got, mask, renders = fast.frame(proxy, view, srcs, flow=True)
            assert (mask == want_mask).mean() > 0.999 and mask.sum() > 2000
            assert len(renders) == len(want_renders) == 2
            for a, b in zip(renders, want_renders, strict=True):
                coloured_a, coloured_b = a.max(-1) > 0, b.max(-1) > 0
                assert (coloured_a == coloured_b).mean() > 0.999
                assert psnr(a, b, coloured_a & coloured_b) > 40  # measured 54-55 dB
            assert psnr(got, want, mask) > 35  # measured 51-54 dB
            plain, _, _ = fast.frame(proxy, view, srcs, flow=False)
            truth, tmask = exact_appearance(ref, proxy, seqs["walk"], view, {"walk": 0.5, "jog": 0.5})
            m = mask & tmask
            assert psnr(got, truth, m) > psnr(plain, truth, m)
            assert ssim(got, truth, m) > ssim(plain, truth, m)
        # Every source frame went up once: the second pass of each frame found them kept.
        assert fast.uploads == len(
            {
                (s.capture.name, s.index)
                for k in ks
                for s in source_views(caps, seqs, sp.spec.sources, sp.source_frames[:, k], sp.weights(0.5))
            }
        )
    finally:
        ref.release()
        fast.release()


def test_lens_distortion_and_a_single_source_match_the_reference(walk_jog):
    """A capture whose cameras have lens distortion and a frame seen from one of them: the
    shader's pinhole-and-lens model is Camera.project's."""
    from dataclasses import replace

    from surfanim.appearance.capture import Capture
    from surfanim.appearance.fvv import psnr, render_view
    from surfanim.appearance.projective import ProjectiveTexturer
    from surfanim.appearance.texture import SourceView
    from surfanim.appearance.views import ViewRenderer

    seqs, sp, ks, caps = walk_jog
    cap = caps["walk"]
    bent = Capture(
        cap.name,
        [replace(c, dist=np.array([-0.12, 0.03, 0.002, -0.001, 0.01])) for c in cap.cameras],
        cap.frames,
        np.asarray(cap.images),
        cap.visibility,
    )
    f = int(cap.frames[0])
    v, faces = seqs["walk"].vertices[f], seqs["walk"].faces
    view = replace(cap.cameras[2], name="view")
    ref, fast = ViewRenderer(), ProjectiveTexturer(faces)
    try:
        tri, bary = ref.barycentric(v, faces, view)
        want, want_covered = render_view(
            tri, bary, faces, v, view.centre, bent.cameras, bent.images[:, 0], cap.visibility[0]
        )
        got, coloured, covered = fast.render_source(v, view, SourceView(bent, 0, v, cap.visibility[0], 1.0))
        assert (covered == (tri >= 0)).mean() > 0.999
        assert (coloured == want_covered).mean() > 0.999
        assert psnr(got, want, coloured & want_covered) > 40
    finally:
        ref.release()
        fast.release()


def test_gl_4dvt_on_the_khronos_fox(tmp_path):
    """Real data: the Fox's walk and run (one connectivity, its own texture), captured without
    drift, blended half and half: the GL pass against the reference."""
    from surfanim.appearance.fvv import psnr
    from surfanim.appearance.projective import ProjectiveTexturer
    from surfanim.appearance.texture import follow_view, source_views, texture_frame
    from surfanim.appearance.views import ViewRenderer
    from surfanim.data.store import Store
    from surfanim.io.ingest import read_source
    from surfanim.studio.capture import studio_capture

    seqs = {s.name: s for s in read_source(shared("fox", "Fox.glb"), fps=25, scale=0.01)}
    names = [n for n in seqs if n.lower().endswith(("walk", "run"))][:2]
    assert len(names) == 2, sorted(seqs)
    store = Store.create(tmp_path / "db")
    store.write_sequences([seqs[n] for n in names])
    loaded = {n: store.load_sequence(n) for n in names}
    caps = studio_capture(store, names, cameras=6, size=192, frames={n: [3] for n in names}, sequences=loaded)
    faces = loaded[names[0]].faces
    proxy = 0.5 * loaded[names[0]].vertices[3] + 0.5 * loaded[names[1]].vertices[3]
    view = follow_view(proxy, 0.0, size=192, distance=2.2)
    srcs = source_views(caps, loaded, names, np.array([3.0, 3.0]), np.array([0.5, 0.5]))
    ref, fast = ViewRenderer(), ProjectiveTexturer(faces)
    try:
        want, want_mask, _ = texture_frame(ref, proxy, faces, view, srcs)
        got, mask, _ = fast.frame(proxy, view, srcs)
    finally:
        ref.release()
        fast.release()
    assert mask.sum() > 1000 and (mask == want_mask).mean() > 0.999
    assert psnr(got, want, mask) > 35


def test_the_fused_blend_is_the_numpy_blend():
    from surfanim.appearance.fvv import _weighted_mean, _weighted_mean_numpy

    rng = np.random.default_rng(5)
    for n in (1, 2, 3):
        ims = rng.integers(0, 256, (n, 40, 30, 3)).astype(np.uint8)
        ms = rng.random((n, 40, 30)) > 0.3
        w = rng.random(n).astype(np.float32)
        w /= w.sum()
        np.testing.assert_array_equal(_weighted_mean(ims, ms, w), _weighted_mean_numpy(ims, ms, w))
    # Halves round to even, as np.rint does.
    ims = np.array([[[[10, 11, 12]]], [[[11, 12, 13]]]], np.uint8)
    half = np.array([0.5, 0.5], np.float32)
    np.testing.assert_array_equal(_weighted_mean(ims, np.ones((2, 1, 1), bool), half), [[[10, 12, 12]]])


def test_streamed_frames_are_the_single_frames(walk_jog):
    """stream() overlaps a frame's GL passes with the previous one's blend: the same images
    as frame() one at a time, in order (a frame without sources included)."""
    from surfanim.appearance.projective import ProjectiveTexturer
    from surfanim.appearance.texture import follow_view, source_views
    from surfanim.parametric.motion import place

    seqs, sp, ks, caps = walk_jog
    fast = ProjectiveTexturer(seqs["walk"].faces)
    try:
        jobs = []
        for k, w in ((ks[0], 0.5), (ks[1], 0.3), (ks[0], None), (ks[1], 0.8)):
            proxy = place(sp.pose(k, 0.5), 0.3, -0.2, 0.4)
            view = follow_view(proxy, 0.4, size=128)
            srcs = [] if w is None else source_views(caps, seqs, sp.spec.sources, sp.source_frames[:, k], sp.weights(w))
            jobs.append((proxy, view, srcs))
        one = [fast.frame(*j) for j in jobs]
        streamed = list(fast.stream(iter(jobs)))
    finally:
        fast.release()
    assert len(streamed) == len(one)
    for (a, am, _), (b, bm, _) in zip(streamed, one, strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(am, bm)
    assert streamed[2][0].max() == 0 and streamed[2][1].sum() > 100  # no source: the proxy, uncoloured


def test_unreferenced_vertices_are_drawn_by_no_triangle(walk_jog):
    """A proxy (and sources) with a vertex no triangle uses, as user meshes have: the same
    frame as without it."""
    from surfanim.appearance.capture import Capture
    from surfanim.appearance.projective import ProjectiveTexturer
    from surfanim.appearance.texture import SourceView, follow_view

    seqs, sp, ks, caps = walk_jog
    cap = caps["walk"]
    f = int(cap.frames[0])
    v, faces = seqs["walk"].vertices[f], seqs["walk"].faces
    extra = np.vstack([v, [[5.0, 5.0, 5.0]]]).astype(np.float32)
    padded = Capture(
        cap.name, cap.cameras, cap.frames, np.asarray(cap.images), np.pad(cap.visibility, ((0, 0), (0, 0), (0, 1)))
    )
    view = follow_view(v, 0.3, size=128)
    fast = ProjectiveTexturer(faces)
    try:
        want = fast.render_source(v, view, SourceView(cap, 0, v, cap.visibility[0], 1.0))
        got = fast.render_source(extra, view, SourceView(padded, 0, extra, padded.visibility[0], 1.0))
        covered = fast.coverage(extra, view)
    finally:
        fast.release()
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(covered, want[2])


def test_free_viewpoint_video_gl_and_reference(walk_jog, tmp_path):
    """texture_sequence (render --4dvt) through the GL pass and through the reference: the
    same video up to H.264, each saying which it used."""
    from conftest import decode_mp4
    from surfanim.appearance.fvv import psnr
    from surfanim.appearance.texture import texture_sequence

    seqs, sp, ks, caps = walk_jog
    videos, methods = {}, {}
    for method in ("gl", "reference"):
        fig = texture_sequence(seqs["walk"], caps["walk"], tmp_path / f"{method}.mp4", size=128, method=method)
        methods[method] = fig["method"]
        videos[method], _ = decode_mp4(tmp_path / f"{method}.mp4", 128, 128)
    assert methods == {"gl": "gl", "reference": "reference"}
    assert len(videos["gl"]) == len(videos["reference"]) == len(caps["walk"].frames)
    everywhere = np.ones((128, 128), bool)
    assert min(psnr(a, b, everywhere) for a, b in zip(videos["gl"], videos["reference"], strict=True)) > 35
