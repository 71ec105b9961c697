"""Registration (issue 27.3): the studio's motions reconstructed as 3D video, registered onto
one template, scored against where each template point truly is; and, on the same frames,
plain time-order tracking and trimesh's non-rigid ICP (Amberg et al. 2007) for comparison.

The template is the studio performer's true mesh (stand, frame 0), so each registered vertex
is scored against the true vertex it is. Figures per run: mean and 95th-percentile vertex
error as % of the performer's height, drift
(the last 50 frames' mean error over the first 50 frames', per sequence, the worst), surface
residual mean (mm), frames/s of the fits.

With ``--samba DIR`` (the Vlasic samba capture's OBJ frames) the same for a real capture:
its frames reconstructed as 3D video, registered onto its first tracked frame, scored against
the tracked frames.

Run: python benchmarks/bench_register.py [--vertices 10000] [--voxel 0.01] [--fps 25]
     [--motions stand,walk,... | all] [--amberg-frames 5] [--no-compare] [--samba DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small dense solves: threads only contend

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import header  # noqa: E402


def score(registered, true) -> dict:
    """Errors of every registered vertex against the true vertex it is (the template is the
    true mesh of stand's first frame: same vertices), per sequence, metres."""
    return {
        name: np.linalg.norm(verts - np.asarray(true[name].vertices[: len(verts)]), axis=2)
        for name, verts in registered.items()
    }


def summary(errors: dict, height: float, residuals: np.ndarray, seconds: float, frames: int) -> str:
    e = np.concatenate([v.ravel() for v in errors.values()])
    drift = max(
        (
            v.mean(axis=1)[-50:].mean() / max(v.mean(axis=1)[:50].mean(), 1e-12)
            for v in errors.values()
            if len(v) >= 100
        ),
        default=float("nan"),
    )
    return (
        f"error mean {100 * e.mean() / height:.2f} % of height, 95 % {100 * np.percentile(e, 95) / height:.2f} %; "
        f"drift (last 50 / first 50 frames, worst) {drift:.2f}; residual mean {1000 * residuals.mean():.2f} mm; "
        f"{frames / seconds:.2f} frames/s ({frames} frames in {seconds:.0f} s)"
    )


def main() -> None:
    from surfanim.app.register import RegisterRequest, run_register
    from surfanim.data.database import Database
    from surfanim.data.store import Store, save_database
    from surfanim.shape.reconstruct import reconstruct_sequence, write_truth
    from surfanim.studio import build_studio

    p = argparse.ArgumentParser()
    p.add_argument("--vertices", type=int, default=10000)
    p.add_argument("--voxel", type=float, default=0.01)
    p.add_argument("--fps", type=float, default=25)
    p.add_argument("--motions", default="stand,walk,jog,jump_long")
    p.add_argument("--amberg-frames", type=int, default=5)
    p.add_argument("--no-compare", action="store_true", help="tree order only (no time order, no Amberg)")
    p.add_argument("--samba", type=Path, help="the samba capture's folder of OBJ frames instead of the studio")
    a = p.parse_args()
    header("register")
    if a.samba is not None:
        from surfanim.io.ingest import read_source

        (samba,) = read_source(a.samba)
        true = {samba.name: samba}
        first = samba
    else:
        motions = None if a.motions == "all" else a.motions.split(",")
        true = {s.name: s for s in build_studio(n_vertices=a.vertices, motions=motions, fps=a.fps)}
        first = true["stand"] if "stand" in true else next(iter(true.values()))
    height = float(np.ptp(first.vertices[0][:, 1]))
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        made = [reconstruct_sequence(s, a.voxel, seed=1) for s in true.values()]
        frames = sum(r.sequence.n_frames for r in made)
        print(f"reconstructed {frames} frames at {a.voxel * 100:g} cm in {time.perf_counter() - t:.0f} s")
        store = save_database(Database([r.sequence for r in made]), Path(tmp) / "recon")
        for r in made:
            write_truth(store, r.sequence.name, r.truth)
        from surfanim.io.meshfile import write_obj

        template = Path(tmp) / "template.obj"  # the performer's true mesh, as a studio would scan it
        write_obj(template, first.vertices[0], first.faces)
        result = run_register(store, RegisterRequest(Path(tmp) / "reg", template=template), log=lambda _: None)
        reg = Store.open(Path(tmp) / "reg")
        registered = {n: np.asarray(reg.load_sequence(n).vertices) for n in reg.sequence_names}
        residuals = np.concatenate([s.residual_mean for s in result.sequences])
        errors = score(registered, true)
        print(
            f"tree order, the {len(first.vertices[0])}-vertex true mesh as template: "
            + summary(errors, height, residuals, result.seconds, result.frames)
        )
        import resource

        print(f"peak memory of the process so far: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6:.2f} GB")
        for name, e in errors.items():
            per_frame = e.mean(axis=1)
            drift = per_frame[-50:].mean() / max(per_frame[:50].mean(), 1e-12) if len(e) >= 100 else float("nan")
            print(
                f"  {name}: {len(e)} frames, error mean {100 * e.mean() / height:.2f} %, "
                f"95 % {100 * np.percentile(e, 95) / height:.2f} %, drift {drift:.2f}"
            )
        if not a.no_compare:
            time_order(true, first, height, made)
            amberg(true, first, height, made, a.amberg_frames)


def time_order(true, first, height, made) -> None:
    """Each sequence tracked frame after frame from the template frame (walk and the rest
    start from the template pose moved onto their first frame), constant-velocity prediction."""
    from surfanim.registration import fit_frame, make_template, predict, rigid_state

    template = make_template(first.vertices[0], first.faces)
    t = time.perf_counter()
    registered, res, n = {}, [], 0
    for r in made:
        s = r.sequence
        states, out = [], []
        for f in range(s.n_frames):
            v, fc = s.frame_vertices(f), s.frame_faces(f)
            if not states:
                start = rigid_state(template, np.eye(3), v.mean(axis=0) - template.vertices.mean(axis=0))
            elif len(states) == 1:
                start = states[-1]
            else:
                start = predict(states[-1], states[-2])
            fit = fit_frame(template, v, fc, start)
            states.append(fit.state)
            out.append(fit.vertices)
            res.append(fit.residual_mean)
            n += 1
        registered[s.name] = np.stack(out)
    seconds = time.perf_counter() - t
    print("time order, same template: " + summary(score(registered, true), height, np.array(res), seconds, n))


def amberg(true, first, height, made, count: int) -> None:
    """trimesh's nricp_amberg on the first ``count`` walk frames, each from the template (its
    API fits one frame from the template's own pose)."""
    import trimesh
    from trimesh.registration import nricp_amberg

    source = trimesh.Trimesh(first.vertices[0], first.faces, process=False)
    walk = next((r for r in made if r.sequence.name == "walk"), made[-1]).sequence
    t = time.perf_counter()
    fitted = []
    for f in range(min(count, walk.n_frames)):
        target = trimesh.Trimesh(walk.frame_vertices(f), walk.frame_faces(f), process=False)
        moved = source.copy()
        moved.apply_translation(target.vertices.mean(axis=0) - source.vertices.mean(axis=0))
        fitted.append(np.asarray(nricp_amberg(moved, target)))
    seconds = time.perf_counter() - t
    e = score({walk.name: np.stack(fitted)}, true)[walk.name]
    print(
        f"trimesh nricp_amberg, first {len(fitted)} {walk.name} frames from the template: error mean "
        f"{100 * e.mean() / height:.2f} % of height, 95 % {100 * np.percentile(e, 95) / height:.2f} %; "
        f"{len(fitted) / seconds:.3f} frames/s"
    )


if __name__ == "__main__":
    main()
