"""Blending speed and quality: non-linear blend time at ~10k and ~40k vertices (inputs
decomposed once, as in a time-warped sequence; from scratch, with the quaternion polar
decomposition and with the old per-triangle SVD in the same run; repeated on the same meshes,
decomposition cached; and through ``surfanim.blend``), factorisation time, hybrid blends per
second, and the hybrid's error against the full blend by sample count (medians of repeats);
then edge and volume errors against linear blending and libigl's ARAP, samba included at a
half turn between the inputs.

Run: python benchmarks/bench_blend.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import surfanim

sys.path.insert(0, str(Path(__file__).parent))
from _machine import header  # noqa: E402
from surfanim.blend.nonlinear import HybridBlender, NonlinearBlender, linear_blend  # noqa: E402
from surfanim.studio import build_studio  # noqa: E402


def bench(n_vertices: int):
    db = build_studio(n_vertices=n_vertices, motions=["walk", "jog"])
    a, b = db["walk"].vertices[10], db["jog"].vertices[7]
    faces = db["walk"].faces
    t = time.perf_counter()
    blender = NonlinearBlender(db["walk"].vertices[0], faces)
    t_factor = time.perf_counter() - t
    meshes = np.stack([a, b])
    quats, stretch = blender.decompose(meshes)
    vols = blender.volumes(meshes)  # the studio body is closed: every blend keeps its volume
    lin = linear_blend(meshes, [0.5, 0.5])
    blender.blend_decomposed(quats, stretch, [0.5, 0.5], lin, volumes=vols)
    reps = 40
    times, free = [], []
    for k in range(reps):  # with and without the volume step in turn: a shared machine's load hits both alike
        w = k / (reps - 1)
        t = time.perf_counter()
        blender.blend_decomposed(quats, stretch, np.array([1 - w, w]), linear_blend(meshes, [1 - w, w]), vols)
        times.append(time.perf_counter() - t)
        t = time.perf_counter()
        blender.blend_decomposed(quats, stretch, np.array([1 - w, w]), linear_blend(meshes, [1 - w, w]))
        free.append(time.perf_counter() - t)
    t_blend = float(np.median(times))
    t_free = float(np.median(free))  # the Poisson solution alone, without the volume step

    def scratch(method, n):
        # Decomposition included every time, as for meshes never blended before.
        times = []
        for _ in range(n):
            t = time.perf_counter()
            q, s = blender.decompose(meshes, method=method)
            v = blender.volumes(meshes)
            blender.blend_decomposed(q, s, np.array([0.3, 0.7]), linear_blend(meshes, [0.3, 0.7]), v)
            times.append(time.perf_counter() - t)
        return float(np.median(times))

    t_full = scratch("quaternion", 11)
    t_svd = scratch("svd", 5)
    blender.blend(meshes, [0.3, 0.7])
    times = []
    for k in range(11):
        t = time.perf_counter()
        blender.blend(meshes, [0.3 + 0.04 * k, 0.7 - 0.04 * k])  # same meshes, decomposition cached
        times.append(time.perf_counter() - t)
    t_cached = float(np.median(times))
    api = []
    for _ in range(6):
        t = time.perf_counter()
        surfanim.blend(meshes, [0.3, 0.7], faces=faces, reference=db["walk"].vertices[0])
        api.append(time.perf_counter() - t)
    hybrid = HybridBlender(blender, meshes, samples=9)
    t = time.perf_counter()
    n = 2000
    for k in range(n):
        hybrid.blend((k % 100) / 99)
    rate = n / (time.perf_counter() - t)
    print(
        f"{len(a)} vertices, {len(faces)} faces ({blender.backend}): factorise {t_factor * 1000:.0f} ms | "
        f"non-linear blend {t_blend * 1000:.1f} ms (inputs decomposed; {t_free * 1000:.1f} ms without the volume "
        f"step), {t_full * 1000:.1f} ms from scratch "
        f"(old SVD path {t_svd * 1000:.0f} ms), {t_cached * 1000:.1f} ms repeated (decomposition cached) | "
        f"surfanim.blend first call {api[0] * 1000:.0f} ms (factorisation included), "
        f"repeated {np.median(api[1:]) * 1000:.1f} ms | hybrid {rate:.0f} blends/s"
    )
    probes = np.linspace(0.05, 0.95, 10)
    exact = [
        blender.blend_decomposed(quats, stretch, np.array([1 - w, w]), linear_blend(meshes, [1 - w, w]), vols)
        for w in probes
    ]
    errs = []
    for k in (2, 3, 5, 9, 17):
        h = HybridBlender(blender, meshes, samples=k)
        errs.append((k, max(float(np.abs(h.blend(w) - x).max()) for w, x in zip(probes, exact, strict=False))))
    print(
        "  hybrid max vertex error vs full non-linear blend (mm): "
        + ", ".join(f"{k} samples {e * 1000:.2f}" for k, e in errs)
    )


def tube(bend, n_ring=32, n_len=64, r=0.08, length=1.0):
    tests = Path(__file__).parents[1] / "tests"
    sys.path[:0] = [str(tests), str(tests / "blend")]  # test_blend imports the tests' conftest
    from test_blend import bent_cylinder

    return bent_cylinder(bend, n_ring=n_ring, n_len=n_len, r=r, length=length)


def quality(label, a, b, faces, w=0.5):
    """Edge-length and volume error at weight w against the inputs' interpolated values, for
    linear, surfanim's non-linear blend, and libigl's ARAP anchored on the linear blend."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    lengths = lambda x: np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)  # noqa: E731
    vol = lambda x: float(np.einsum("ij,ij->i", x[faces][:, 0], np.cross(x[faces][:, 1], x[faces][:, 2])).sum() / 6)  # noqa: E731
    ref_l = (1 - w) * lengths(a.astype(np.float64)) + w * lengths(b.astype(np.float64))
    ref_v = (1 - w) * vol(a.astype(np.float64)) + w * vol(b.astype(np.float64))
    meshes = np.stack([a, b])
    lin = linear_blend(meshes, [1 - w, w]).astype(np.float64)
    t = time.perf_counter()
    blender = NonlinearBlender(a, faces)
    t_pre = time.perf_counter() - t
    t = time.perf_counter()
    nl = blender.blend(meshes, [1 - w, w]).astype(np.float64)
    t_nl = time.perf_counter() - t
    rows = [("linear", lin, 0.0, 0.0), ("surfanim non-linear", nl, t_pre, t_nl)]
    try:
        import igl

        anchors = np.arange(0, len(a), 20).astype(np.int32)  # 5 % of the vertices held at the linear blend
        data = igl.ARAPData()
        data.max_iter = 10
        t = time.perf_counter()
        igl.arap_precomputation(a.astype(np.float64), faces.astype(np.int64), 3, anchors, data)
        t_pre = time.perf_counter() - t
        t = time.perf_counter()
        arap = igl.arap_solve(lin[anchors], data, lin)
        rows.append(
            ("libigl ARAP (5 % anchors on the linear blend, 10 iterations)", arap, t_pre, time.perf_counter() - t)
        )
    except ImportError:
        print("  (libigl not installed: pip install libigl for the ARAP comparison)")
    print(
        f"{label}, w = {w}: "
        + " | ".join(
            f"{name}: edges {np.mean(np.abs(lengths(x) - ref_l) / ref_l) * 100:.2f} %, volume {(vol(x) / ref_v - 1) * 100:+.2f} %, "
            f"precompute {pre * 1000:.0f} ms, blend {bt * 1000:.0f} ms"
            for name, x, pre, bt in rows
        )
    )


def pictures(out_dir: Path):
    """Blends at w = 0, 0.25, 0.5, 0.75, 1: linear (top row) and non-linear (bottom)."""
    from PIL import Image

    from surfanim.render.camera import camera_path
    from surfanim.render.gl import OffscreenRenderer

    out_dir.mkdir(parents=True, exist_ok=True)
    r = OffscreenRenderer(320, 320)
    db = build_studio(n_vertices=10000, motions=["hit"])
    hit = db["hit"]
    punch = hit.metadata["ground_truth"]["punch_frame"]
    cases = {"hit": (hit.vertices[12], hit.vertices[punch], hit.faces, hit), "tube": tube(0.0) + (tube(np.pi)[0],)}
    for name, case in cases.items():
        if name == "tube":
            a, faces, b = case
        else:
            a, b, faces, seq = case
        blender = NonlinearBlender(a, faces)
        meshes = np.stack([a, b])
        cen = meshes.reshape(-1, 3).mean(0)
        bounds = np.stack([meshes.reshape(-1, 3).min(0), meshes.reshape(-1, 3).max(0)])
        eye, target = camera_path(
            cen[None], bounds, mode="fixed", aspect=1.0, azimuth=np.radians(70 if name == "hit" else 0)
        )
        rows = []
        for method in ("linear", "nonlinear"):
            tiles = []
            for w in (0.0, 0.25, 0.5, 0.75, 1.0):
                x = linear_blend(meshes, [1 - w, w]) if method == "linear" else blender.blend(meshes, [1 - w, w])
                if name == "hit":
                    r.set_texture(seq.texture)
                    img = r.render(x, faces, eye[0], target[0], uv=seq.uv, uv_faces=seq.uv_faces)
                else:
                    r.set_texture(None)
                    img = r.render(x, faces, eye[0], target[0], colors=np.full((len(x), 3), (120, 160, 210), np.uint8))
                tiles.append(img)
            rows.append(np.concatenate(tiles, 1))
        Image.fromarray(np.concatenate(rows, 0)).save(out_dir / f"blend_{name}.png")
        print(f"picture -> {out_dir / f'blend_{name}.png'} (top: linear, bottom: non-linear; w = 0 .. 1)")
    r.release()


if __name__ == "__main__":
    header("blending")
    bench(10000)
    bench(40000)
    a, faces = tube(0.0)
    quality("tube bent by 180 degrees", a, tube(np.pi)[0], faces)
    hit = build_studio(n_vertices=10000, motions=["hit"])["hit"]
    quality(
        "studio hit: guard -> punch",
        hit.vertices[12],
        hit.vertices[hit.metadata["ground_truth"]["punch_frame"]],
        hit.faces,
    )
    samba = Path(__file__).resolve().parents[2] / "shared" / "data" / "vlasic_samba"
    if samba.exists():
        from surfanim.blend import align_rigid_y, apply_rigid_y
        from surfanim.io.ingest import read_source

        s = read_source(samba)[0]
        angle, t = align_rigid_y(s.vertices[75], s.vertices[20])
        quality("samba frames 20 and 75", s.vertices[20], apply_rigid_y(s.vertices[75], angle, t), s.faces)
        # The blend aligns its inputs itself: the same pair, the second turned a half turn.
        turned = apply_rigid_y(s.vertices[75] - s.vertices[75].mean(0), np.pi, s.vertices[75].mean(0))
        quality("samba frames 20 and 75, the second turned 180 degrees", s.vertices[20], turned, s.faces)
    if "--pictures" in sys.argv:
        pictures(Path(sys.argv[sys.argv.index("--pictures") + 1]))
