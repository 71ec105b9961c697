"""Free-viewpoint rendering and 4D Video Textures on the CPU: frames/s, the leave-one-camera-out
image quality on captured frames, 4DVT with optical-flow alignment against plain blending
(reference and GL renderer) against the studio's exact appearance of the blended motion, the GL
renderer against the reference (PSNR) and its frame rate at 384 and 512 pixels, the flow's
preset and resolution by measurement, a whole 4DVT video's rate, and the peak memory of
`ingest --views` on a 200-frame, 8-camera sequence.

The studio (10k vertices) is captured by 8 cameras at 512x512 with its appearance drift (each
sequence's texture offset from its vertices by its own smooth field, as a real
reconstruction's tracked surface drifts against the cloth); the ground truth of a walk/jog blend
is its surface with the drifts blended by the weights. With a GPU the EGL renders move there;
the per-pixel texturing and the flow stay on the CPU.

Run: python benchmarks/bench_appearance.py [--quick] [--picture docs/images/4dvt_alignment.png] [--no-ingest]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import header  # noqa: E402


def main(quick: bool, picture: str | None) -> None:
    from surfanim.appearance.fvv import psnr, render_view, ssim
    from surfanim.appearance.projective import ProjectiveTexturer
    from surfanim.appearance.texture import follow_view, source_views, texture_frame
    from surfanim.appearance.views import ViewRenderer
    from surfanim.data.store import Store
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.parametric.motion import place
    from surfanim.studio import build_studio
    from surfanim.studio.capture import exact_appearance, studio_capture

    header("Free-viewpoint rendering and 4D Video Textures")
    n_vertices, size = (3000, 384) if quick else (10000, 512)
    names = ["stand", "walk", "jog"]
    store = Store.create(Path(tempfile.mkdtemp()) / "db")
    store.write_sequences(list(build_studio(n_vertices=n_vertices, motions=names)))
    seqs = {n: store.load_sequence(n) for n in names}
    layout = {
        "spaces": {"stand": {"sources": ["stand"]}, "locomotion": {"sources": ["walk", "jog"], "parameter": "speed"}},
        "links": [["stand", "locomotion"]],
    }
    graph, _ = build_parametric_graph(seqs, layout, hybrid=2, log=None)
    sp = graph.spaces["locomotion"]
    ks = list(range(0, sp.samples, max(1, sp.samples // (3 if quick else 6))))
    frames = {n: sorted({int(round(sp.source_frames[i, k])) for k in ks}) for i, n in enumerate(sp.spec.sources)}
    t = time.perf_counter()
    caps = studio_capture(store, ["walk", "jog"], cameras=8, size=size, frames=frames)
    n_imgs = 8 * sum(len(f) for f in frames.values())
    print(
        f"\nstudio {seqs['walk'].n_vertices} vertices; capture: 8 cameras x {sum(len(f) for f in frames.values())} "
        f"frames at {size}x{size} in {time.perf_counter() - t:.1f} s ({n_imgs / (time.perf_counter() - t):.1f} images/s "
        "with depth and visibility)"
    )
    r = ViewRenderer()
    faces = seqs["walk"].faces

    print("\n## leave one camera out (captured walk frames; the held-out camera rendered from the other 7)")
    cap = caps["walk"]
    ps, ss, times = [], [], []
    for j in range(len(cap.frames)):
        images, vis, f = cap.views(int(cap.frames[j]))
        v = seqs["walk"].vertices[f]
        for hold in range(0, 8, 1 if not quick else 4):
            others = [c for c in range(8) if c != hold]
            t = time.perf_counter()
            tri, bary = r.barycentric(v, faces, cap.cameras[hold])
            out, covered = render_view(
                tri,
                bary,
                faces,
                v,
                cap.cameras[hold].centre,
                [cap.cameras[c] for c in others],
                images[others],
                vis[others],
            )
            times.append(time.perf_counter() - t)
            m = (tri >= 0) & covered
            ps.append(psnr(out, images[hold], m))
            ss.append(ssim(out, images[hold], m))
    print(
        f"{len(ps)} views: PSNR {np.mean(ps):.2f} dB (min {np.min(ps):.2f}), SSIM {np.mean(ss):.3f} (min {np.min(ss):.3f}), "
        f"masked to the character; {1 / np.median(times):.1f} frames/s at {size}x{size} (median {1000 * np.median(times):.0f} ms,"
        " GL barycentric pass included)"
    )

    print("\n## 4D Video Textures of a walk/jog blend (w = 0.5) against the exact appearance")
    rows: dict[str, tuple[list, list, list]] = {
        name: ([], [], []) for name in ("flow", "no flow", "flow (GL)", "no flow (GL)")
    }
    shown = None
    r.set_texture(seqs["walk"].texture)
    fast = ProjectiveTexturer(faces)
    versus = []
    for k in ks:
        proxy = place(sp.pose(k, 0.5), 0.3, -0.2, 0.4)
        view = follow_view(proxy, 0.4, size=size)
        srcs = source_views(caps, seqs, sp.spec.sources, sp.source_frames[:, k], sp.weights(0.5))
        truth, tmask = exact_appearance(r, proxy, seqs["walk"], view, {"walk": 0.5, "jog": 0.5})
        fast.frame(proxy, view, srcs)  # the GL renderer's source frames uploaded once
        for label in ("flow", "flow (GL)"):
            for name, flow in ((label, True), (label.replace("flow", "no flow"), False)):
                for _ in range(3):  # the shared CPU is noisy: the median of three runs of each frame
                    t = time.perf_counter()
                    if label == "flow":
                        img, mask, _ = texture_frame(r, proxy, faces, view, srcs, flow=flow)
                    else:
                        img, mask, _ = fast.frame(proxy, view, srcs, flow=flow)
                    rows[name][2].append(time.perf_counter() - t)
                m = mask & tmask
                rows[name][0].append(psnr(img, truth, m))
                rows[name][1].append(ssim(img, truth, m))
                if name == "flow":
                    reference = img
                if name == "flow (GL)":
                    versus.append(psnr(img, reference, mask))
                if k == ks[len(ks) // 2] and label == "flow":
                    shown = (shown or {}) | {name: img, "truth": truth, "mask": m}
    print("| method | PSNR dB | SSIM | frames/s |")
    print("|---|---|---|---|")
    for name, (p, s, tt) in rows.items():
        print(f"| {name} | {np.mean(p):.2f} | {np.mean(s):.3f} | {1 / np.median(tt):.1f} |")
    print(f"\nGL against the reference (flow): PSNR {np.mean(versus):.1f} dB (min {np.min(versus):.1f}; goal >= 35)")
    fast.release()
    r.release()
    texture_rates(store, seqs, sp, caps, faces, size)
    flow_choices(seqs, sp, caps, faces, size)
    if picture and shown is not None:
        import imageio.v3 as iio

        m = shown["mask"]
        ys, xs = np.nonzero(m)
        y0, y1, x0, x1 = max(ys.min() - 8, 0), ys.max() + 8, max(xs.min() - 8, 0), xs.max() + 8
        crop = [shown[n][y0:y1, x0:x1] for n in ("no flow", "flow", "truth")]
        iio.imwrite(picture, np.concatenate(crop, 1))
        print(f"\npicture (no flow | flow | truth) -> {picture}")


def texture_rates(store, seqs, sp, caps, faces, size) -> None:
    """Frames/s of one 4DVT frame (GL at 384 and 512, the reference at 384) over the space's
    samples at w = 0.5, and of a whole video (100 frames, written to MP4) for each method."""
    from surfanim.appearance.projective import ProjectiveTexturer
    from surfanim.appearance.texture import follow_view, source_views, texture_frame, texture_video
    from surfanim.appearance.views import ViewRenderer
    from surfanim.data.records import FrameSource
    from surfanim.parametric.motion import place
    from surfanim.studio.capture import studio_capture

    print("\n## frame rate: the view-dependent renders, the flow alignment and the blend of one frame")
    ks = list(range(sp.samples))
    frames = {n: sorted({int(round(sp.source_frames[i, k])) for k in ks}) for i, n in enumerate(sp.spec.sources)}
    print("| renderer | size | frames/s | ms/frame |")
    print("|---|---|---|---|")
    from surfanim.data.store import Store

    for px in (384, 512):
        # A store per size: a new capture replaces a sequence's stored one (and the arrays of
        # the Capture objects read from it).
        own = Store.create(Path(tempfile.mkdtemp()) / "db")
        own.write_sequences([seqs["walk"], seqs["jog"]])
        caps = studio_capture(own, ["walk", "jog"], cameras=8, size=px, frames=frames)
        jobs = []
        for k in ks:
            proxy = place(sp.pose(k, 0.5), 0.3, -0.2, 0.4)
            view = follow_view(proxy, 0.4, size=px)
            jobs.append(
                (proxy, view, source_views(caps, seqs, sp.spec.sources, sp.source_frames[:, k], sp.weights(0.5)))
            )
        fast = ProjectiveTexturer(faces)
        for proxy, view, srcs in jobs:
            fast.frame(proxy, view, srcs)  # uploads and compiles
        t = time.perf_counter()
        for _ in range(3):
            for proxy, view, srcs in jobs:
                fast.frame(proxy, view, srcs)
        dt = (time.perf_counter() - t) / (3 * len(jobs))
        fast.release()
        print(f"| GL (one pass per source) | {px} | **{1 / dt:.1f}** | {1000 * dt:.1f} |")
        if px == 384:
            ref = ViewRenderer()
            t = time.perf_counter()
            for proxy, view, srcs in jobs:
                texture_frame(ref, proxy, faces, view, srcs)
            dt = (time.perf_counter() - t) / len(jobs)
            ref.release()
            print(f"| reference (numpy gathers) | {px} | {1 / dt:.1f} | {1000 * dt:.1f} |")
            video_caps = caps
    # A whole video: 100 frames through the space at w = 0.5, from the swinging follow view.
    n = 100
    idx = np.arange(n) % sp.samples
    verts = np.stack([place(sp.pose(int(k), 0.5), 0.3, -0.2, 0.4) for k in idx]).astype(np.float32)
    per_frame = [
        [FrameSource(name, float(sp.source_frames[i, k]), 0.5) for i, name in enumerate(sp.spec.sources)] for k in idx
    ]
    out = Path(tempfile.mkdtemp()) / "v.mp4"
    for method in ("gl", "reference"):
        fig = texture_video(verts, faces, per_frame, video_caps, seqs, out, size=384, method=method)
        print(f"video of {n} frames at 384, {method}: {fig['frames_per_s']:.1f} frames/s (MP4 written as it goes)")


def flow_choices(seqs, sp, caps, faces, size) -> None:
    """The DIS preset and the flow's resolution, measured: SSIM gain over no flow against the
    exact appearance, and the flow's own time (GL renders)."""
    from surfanim.appearance.fvv import blend_renders, ssim
    from surfanim.appearance.projective import ProjectiveTexturer
    from surfanim.appearance.texture import follow_view, source_views
    from surfanim.appearance.views import ViewRenderer
    from surfanim.parametric.motion import place
    from surfanim.studio.capture import exact_appearance

    print(f"\n## the flow's preset and resolution ({size} px renders; SSIM against the exact appearance)")
    r, fast = ViewRenderer(), ProjectiveTexturer(faces)
    r.set_texture(seqs["walk"].texture)
    ks = list(range(0, sp.samples, max(1, sp.samples // 6)))
    cases = []
    for k in ks:
        proxy = place(sp.pose(k, 0.5), 0.3, -0.2, 0.4)
        view = follow_view(proxy, 0.4, size=size)
        srcs = source_views(caps, seqs, sp.spec.sources, sp.source_frames[:, k], sp.weights(0.5))
        _, _, renders = fast.frame(proxy, view, srcs, flow=False)
        masks = [im.max(-1) > 0 for im in renders]
        truth, tmask = exact_appearance(r, proxy, seqs["walk"], view, {"walk": 0.5, "jog": 0.5})
        cases.append((renders, masks, truth, tmask & np.logical_or.reduce(masks)))
    r.release()
    fast.release()
    plain = np.mean([ssim(blend_renders(rs, [0.5, 0.5], ms, flow=False), t, m) for rs, ms, t, m in cases])
    print("| preset | flow size | SSIM gain over no flow | ms per frame (flow and blend) |")
    print("|---|---|---|---|")
    for preset in ("ultrafast", "fast", "medium"):
        for flow_size in (size // 4, size // 2, size):
            t = time.perf_counter()
            outs = [blend_renders(rs, [0.5, 0.5], ms, preset=preset, flow_size=flow_size) for rs, ms, _, _ in cases]
            dt = (time.perf_counter() - t) / len(cases)
            gain = np.mean([ssim(o, t_, m) for o, (_, _, t_, m) in zip(outs, cases, strict=True)]) - plain
            print(f"| {preset} | {flow_size} | {gain:+.4f} | {1000 * dt:.1f} |")


def ingest_memory(frames: int = 200, cameras: int = 8, px: int = 256) -> None:
    """Peak memory of `surfanim ingest --views` (one MP4 per camera) at a quarter of ``frames``
    and at ``frames``: what the longer sequence adds, against its images' bytes."""
    import subprocess

    import imageio.v3 as iio

    from surfanim.appearance.cameras import camera_ring, write_calibration
    from surfanim.appearance.views import ViewRenderer
    from surfanim.io.export import export_sequence
    from surfanim.studio import build_studio

    print(f"\n## ingest --views: {cameras} cameras at {px}x{px}, one MP4 per camera")
    walk = build_studio(n_vertices=2000, motions=["walk"])["walk"]
    cams = camera_ring(cameras, width=px, image_height=px)
    r = ViewRenderer()
    peaks = {}
    for n in (frames // 4, frames):
        reps = -(-n // walk.n_frames)
        seq = type(walk)("clip", np.concatenate([walk.vertices] * reps)[:n], walk.faces, fps=walk.fps)
        tmp = Path(tempfile.mkdtemp())
        export_sequence(seq, tmp / "meshes", fmt="obj")
        write_calibration(tmp / "cameras.json", cams)
        (tmp / "views").mkdir()
        for cam in cams:
            shots = np.stack([r.image(seq.vertices[f], seq.faces, cam)[0] for f in range(n)])
            iio.imwrite(tmp / "views" / f"{cam.name}.mp4", shots, fps=25, codec="libx264", macro_block_size=1)
        argv = ["-q", "ingest", str(tmp / "meshes"), "-o", str(tmp / "db")]
        argv += ["--views", str(tmp / "views"), "--calibration", str(tmp / "cameras.json")]
        # VmHWM of the process itself: ru_maxrss would carry this (large) parent's over fork/exec.
        code = (
            "import sys; from surfanim.cli import main; code = main(" + repr(argv) + "); "
            "print([l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM')][0]); sys.exit(code)"
        )
        t = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
        peaks[n] = int(done.stdout.split()[-1]) / 1024  # kB on Linux
        images_mb = cameras * n * px * px * 3 / 2**20
        print(
            f"{n} frames: peak RSS {peaks[n]:.0f} MB for {images_mb:.0f} MB of images ({time.perf_counter() - t:.1f} s)"
        )
    r.release()
    lo, hi = frames // 4, frames
    added = cameras * (hi - lo) * px * px * 3 / 2**20
    print(
        f"the {hi - lo} frames more add {peaks[hi] - peaks[lo]:.0f} MB of peak memory, against {added:.0f} MB of "
        "images held at once before streaming"
    )


if __name__ == "__main__":
    pic = sys.argv[sys.argv.index("--picture") + 1] if "--picture" in sys.argv else None
    main("--quick" in sys.argv, pic)
    if "--no-ingest" not in sys.argv:
        ingest_memory(frames=40 if "--quick" in sys.argv else 200)
