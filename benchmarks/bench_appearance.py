"""Free-viewpoint rendering and 4D Video Textures at 512x512 on the CPU: frames/s, the
leave-one-camera-out image quality on captured frames, and 4DVT with optical-flow alignment
against plain blending, both against the studio's exact appearance of the blended motion.

The studio (10k vertices) is captured by 8 cameras at 512x512 with its appearance drift (each
sequence's texture offset from its vertices by its own smooth field, as a real
reconstruction's tracked surface drifts against the cloth); the ground truth of a walk/jog blend
is its surface with the drifts blended by the weights. With a GPU the EGL renders move there;
the per-pixel texturing and the flow stay on the CPU.

Run: python benchmarks/bench_appearance.py [--quick] [--picture docs/images/4dvt_alignment.png]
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
    from surfanim.appearance.texture import follow_view, source_views, texture_frame
    from surfanim.appearance.views import ViewRenderer
    from surfanim.data.store import Store
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.parametric.motion import place
    from surfanim.studio import build_studio
    from surfanim.studio.capture import drift, studio_capture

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
    faces, uv = seqs["walk"].faces, seqs["walk"].uv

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
    rows = {"flow": ([], [], []), "no flow": ([], [], [])}
    shown = None
    r.set_texture(seqs["walk"].texture)
    for k in ks:
        proxy = place(sp.pose(k, 0.5), 0.3, -0.2, 0.4)
        view = follow_view(proxy, 0.4, size=size)
        srcs = source_views(caps, seqs, sp.spec.sources, sp.source_frames[:, k], sp.weights(0.5))
        truth, tmask = r.image(
            proxy, faces, view, uv=uv + 0.5 * drift("walk", uv) + 0.5 * drift("jog", uv), uv_faces=seqs["walk"].uv_faces
        )
        for name, flow in (("flow", True), ("no flow", False)):
            for _ in range(3):  # the shared CPU is noisy: the median of three runs of each frame
                t = time.perf_counter()
                img, mask, _ = texture_frame(r, proxy, faces, view, srcs, flow=flow)
                rows[name][2].append(time.perf_counter() - t)
            m = mask & tmask
            rows[name][0].append(psnr(img, truth, m))
            rows[name][1].append(ssim(img, truth, m))
            if k == ks[len(ks) // 2]:
                shown = (shown or {}) | {name: img, "truth": truth, "mask": m}
    print("| method | PSNR dB | SSIM | frames/s |")
    print("|---|---|---|---|")
    for name, (p, s, tt) in rows.items():
        print(f"| {name} | {np.mean(p):.2f} | {np.mean(s):.3f} | {1 / np.median(tt):.1f} |")
    r.release()
    if picture and shown is not None:
        import imageio.v3 as iio

        m = shown["mask"]
        ys, xs = np.nonzero(m)
        y0, y1, x0, x1 = max(ys.min() - 8, 0), ys.max() + 8, max(xs.min() - 8, 0), xs.max() + 8
        crop = [shown[n][y0:y1, x0:x1] for n in ("no flow", "flow", "truth")]
        iio.imwrite(picture, np.concatenate(crop, 1))
        print(f"\npicture (no flow | flow | truth) -> {picture}")


if __name__ == "__main__":
    pic = sys.argv[sys.argv.index("--picture") + 1] if "--picture" in sys.argv else None
    main("--quick" in sys.argv, pic)
