"""The ``surfanim`` command.

Every subcommand turns a :class:`~surfanim.errors.SurfanimError` into one line on stderr
and exit status 2; ``--verbose`` shows the traceback as well.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from surfanim.errors import InputError, SurfanimError

EXIT_ERROR = 2


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _even_size(text: str) -> int:
    value = _positive_int(text)
    if value % 2 or value < 16:
        raise argparse.ArgumentTypeError(f"must be an even number of pixels >= 16 (H.264), got {text}")
    return value


# ----------------------------------------------------------------------------- commands
def cmd_studio(args) -> int:
    from surfanim.data.store import Store, save_database
    from surfanim.progress import bar
    from surfanim.studio import build_studio

    out = Path(args.output)
    if Store.exists(out) and not args.replace:
        raise InputError(f"{out}: a database store already exists (use --replace to overwrite its sequences)")
    if not 2000 <= args.vertices <= 60000:
        raise InputError(f"--vertices must be between 2000 and 60000, got {args.vertices}")
    if args.capture and args.remesh:
        raise InputError("--capture renders 4D video (one textured connectivity): not with --remesh")
    start = time.perf_counter()
    from surfanim.studio.motions import motion_library

    with bar(len(motion_library()), "studio", unit="motion") as step:
        db = build_studio(n_vertices=args.vertices, seed=args.seed, remesh=args.remesh, fps=args.fps, progress=step)
    save_database(db, out)
    print(f"studio: {len(db)} motions, {db.n_frames} frames, {db.metadata['studio']['vertices']} vertices "
          f"({'3D video, remeshed' if args.remesh else '4D video'}) -> {out} in {time.perf_counter() - start:.1f} s")
    if args.capture:
        from surfanim.appearance.capture import studio_capture

        t = time.perf_counter()
        studio_capture(Store.open(out), [s.name for s in db], cameras=8, size=args.capture_size)
        print(f"multi-view capture: 8 cameras x {db.n_frames} frames at {args.capture_size}x{args.capture_size} "
              f"({time.perf_counter() - t:.0f} s)")
    return 0


def cmd_ingest(args) -> int:
    from surfanim.data.store import Store
    from surfanim.io.ingest import read_source
    from surfanim.progress import bar

    if args.name and len(args.sources) > 1:
        raise InputError("--name applies to a single source; ingest several sources without it")
    if (args.views is None) != (args.calibration is None):
        raise InputError("--views and --calibration go together (multi-view images and their cameras)")
    cameras = None
    if args.calibration is not None:
        from surfanim.appearance.cameras import read_calibration

        cameras = read_calibration(args.calibration)
    sequences = []
    for src in args.sources:  # read and validate everything before writing anything
        with bar(None, f"reading {Path(src).name}") as step:
            sequences += read_source(src, name=args.name, fps=args.fps, up=args.up, scale=args.scale,
                                     topology=args.topology, progress=step)
    names = [s.name for s in sequences]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise InputError(f"two sources give the sequence name {dupes[0]!r}; ingest them separately with --name")
    images = None
    if cameras is not None:
        from surfanim.appearance.capture import read_views

        if len(sequences) != 1:
            raise InputError(f"--views attach to one sequence; the sources give {len(sequences)}")
        images = read_views(args.views, cameras, sequences[0].n_frames, where=f" of {sequences[0].name}")
    store = Store.open_or_create(args.output)
    store.write_sequences(sequences, replace=args.replace)
    if images is not None:
        from surfanim.appearance.capture import attach_views

        with bar(sequences[0].n_frames, "visibility") as step:
            attach_views(store, sequences[0].name, cameras, images, source=str(args.views), progress=step)
        print(f"{sequences[0].name}: {len(cameras)} cameras x {images.shape[1]} frames of multi-view images attached")
    for s in sequences:
        kind = "4D video" if s.consistent_topology else "3D video (per-frame topology)"
        notes = [s.metadata[k] for k in ("topology_note", "texture_note", "note") if k in s.metadata]
        print(f"{s.name}: {s.n_frames} frames, {s.n_vertices} vertices, {s.n_faces} faces, {kind}"
              + "".join(f" [{n}]" for n in notes))
    heights = [float(s.bounds()[1, 1] - s.bounds()[0, 1]) for s in sequences]
    odd = [(s.name, h) for s, h in zip(sequences, heights) if not 0.3 < h < 3.0]
    if odd:
        print(f"note: {odd[0][0]} is {odd[0][1]:.3g} units tall (and {len(odd) - 1} more look off); surfanim works in "
              "metres: re-ingest with --scale (e.g. 0.01 for centimetres) if this is not a giant", file=sys.stderr)
    print(f"-> {args.output} ({len(store.sequence_names)} sequences)")
    return 0


def info_dict(store) -> dict:
    seqs = []
    for e in store.manifest["sequences"]:
        seqs.append({
            "name": e["name"], "frames": e["frames"], "vertices": e["vertices"], "faces": e["faces"],
            "fps": e["fps"], "consistent_topology": e["consistent_topology"], "duration": e["duration"],
            "bounds": e["bounds"], "distance": e["distance"], "textured": e.get("textured", False),
        })
    m = store.manifest
    return {
        "path": str(store.path), "units": m.get("units"), "up_axis": m.get("up_axis"),
        "shared_topology": store.shared_topology, "frames": sum(s["frames"] for s in seqs),
        "sequences": seqs, "derived": sorted(m.get("derived", {})),
    }


def cmd_info(args) -> int:
    from surfanim.data.store import Store

    store = Store.open(args.database)
    info = info_dict(store)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{info['path']}: {len(info['sequences'])} sequences, {info['frames']} frames, "
          f"units {info['units']}, {info['up_axis']} up, shared topology: {'yes' if info['shared_topology'] else 'no'}")
    header = f"{'sequence':24s} {'frames':>6s} {'verts':>7s} {'faces':>7s} {'fps':>5s} {'secs':>6s} {'dist m':>7s}  topology  bounds (m)"
    print(header)
    for s in info["sequences"]:
        lo, hi = s["bounds"]
        print(f"{s['name'][:24]:24s} {s['frames']:6d} {s['vertices']:7d} {s['faces']:7d} {s['fps']:5g} {s['duration']:6.2f} "
              f"{s['distance']:7.2f}  {'4D' if s['consistent_topology'] else '3D':8s}  "
              f"[{lo[0]:.2f} {lo[1]:.2f} {lo[2]:.2f}]..[{hi[0]:.2f} {hi[1]:.2f} {hi[2]:.2f}]")
    if info["derived"]:
        print(f"cached results: {', '.join(info['derived'])}")
    return 0


def _load_one(database: str, name: str):
    from surfanim.data.store import Store

    store = Store.open(database)
    if name not in store.sequence_names:
        known = ", ".join(store.sequence_names) or "none"
        raise InputError(f"--sequence {name!r} is not in {database} (known: {known})")
    return store.load_sequence(name)


def cmd_export(args) -> int:
    from surfanim.io.export import export_sequence
    from surfanim.progress import bar

    seq = _load_one(args.database, args.sequence)
    with bar(seq.n_frames, "export") as step:
        out = export_sequence(seq, args.output, fmt=args.format, progress=step)
    print(f"{seq.name}: {seq.n_frames} frames -> {out}")
    return 0


def cmd_render(args) -> int:
    from surfanim.progress import bar
    from surfanim.render.video import render_sequence

    out = Path(args.output)
    if out.suffix.lower() != ".mp4":
        raise InputError(f"{out}: output must be an .mp4 file")
    if args.four_dvt:
        from surfanim.appearance.capture import load_capture
        from surfanim.appearance.texture import texture_sequence
        from surfanim.data.store import Store

        store = Store.open(args.database)
        if args.sequence not in store.sequence_names:
            raise InputError(f"no sequence {args.sequence!r} in {args.database} (known: {', '.join(store.sequence_names)})")
        capture = load_capture(store, args.sequence)
        if capture is None:
            raise InputError(f"{args.sequence}: no multi-view capture in {args.database} (surfanim capture, or ingest "
                             "--views --calibration)")
        seq = store.load_sequence(args.sequence)
        with bar(len(capture.frames), "free-viewpoint") as step:
            stats = texture_sequence(seq, capture, out, size=args.width, progress=step)
        print(f"{seq.name}: {stats['frames']} captured frames from a moving viewpoint at {args.width}x{args.width} -> {out} "
              f"({stats['frames_per_s']:.1f} frames/s)")
        return 0
    seq = _load_one(args.database, args.sequence)
    with bar(seq.n_frames, "render") as step:
        stats = render_sequence(seq, out, width=args.width, height=args.height, camera=args.camera,
                                frames_dir=args.frames_dir, progress=step)
    print(f"{seq.name}: {stats['frames']} frames at {args.width}x{args.height} -> {out} ({stats['fps']:.1f} frames/s)")
    return 0


def _graph_params(args):
    from surfanim.graph.transitions import TransitionParams
    from surfanim.shape.histogram import HistogramParams

    for name in ("shells", "theta", "phi", "sub", "L_min", "L_max", "top", "block"):
        if getattr(args, name) <= 0:
            raise InputError(f"--{name.replace('_', '-')} must be positive")
    if args.min_gap < 1:
        raise InputError(f"--min-gap must be at least 1 frame (0 would report every frame as a loop onto itself), got {args.min_gap}")
    if getattr(args, "show", 0) < 0:
        raise InputError("--show must not be negative")
    if args.L_min > args.L_max:
        raise InputError(f"--L-min ({args.L_min}) is larger than --L-max ({args.L_max})")
    if args.voxel is not None and not args.voxel > 0:
        raise InputError("--voxel must be positive (metres)")
    if args.phi * args.sub > 32767:
        raise InputError("--phi times --sub is too large")
    hist = HistogramParams(shells=args.shells, theta=args.theta, phi=args.phi, sub=args.sub, voxel=args.voxel)
    trans = TransitionParams(L_min=args.L_min, L_max=args.L_max, top=args.top, min_gap=args.min_gap,
                             normalise=args.normalise)
    return hist, trans


def _build(args):
    from surfanim.data.store import Store
    from surfanim.graph.build import build_graph

    store = Store.open(args.database)
    hist, trans = _graph_params(args)
    graph, sim, stages = build_graph(store, histogram=hist, transitions=trans, scheduler=args.scheduler, block=args.block)
    for s in stages:
        print(f"{s.name}: {'reused from the store' if s.cached else f'computed in {s.seconds:.1f} s'}", file=sys.stderr)
    return store, graph, sim


def cmd_graph(args) -> int:
    store, graph, sim = _build(args)
    if args.plot:
        from surfanim.graph.plots import plot_graph, plot_similarity

        out = Path(args.plot)
        paths = plot_similarity(sim["dist"], graph, out) + plot_graph(graph, out)
        (out / "graph.json").write_text(graph.to_json())
        print(f"pictures -> {', '.join(str(p) for p in paths)}", file=sys.stderr)
    if args.json:
        print(graph.to_json())
    else:
        loops = sum(t["from"] == t["to"] for t in graph.transitions)
        print(f"{store.path}: {len(graph.sequences)} sequences, {len(graph.transitions)} transitions ({loops} loops)")
        for t in sorted(graph.transitions, key=lambda t: t["cost"])[: args.show]:
            print(f"  {t['from']}:{t['m']} -> {t['to']}:{t['n']}  L={t['L']}  cost={t['cost']:.5f}  "
                  f"angle={np.degrees(t['angle']):+.0f} deg")
    return 0


def cmd_similarity(args) -> int:
    out = Path(args.output)
    if out.suffix != ".npy" or (args.angles and Path(args.angles).suffix != ".npy"):
        raise InputError("-o and --angles must be .npy files")
    _, graph, sim = _build(args)
    from surfanim.shape.similarity import shift_to_angle

    n = sim["dist"].shape[0]
    out.parent.mkdir(parents=True, exist_ok=True)
    np.save(out, np.asarray(sim["dist"][...]))
    if args.angles:
        np.save(args.angles, shift_to_angle(sim["shift"][...], int(sim.attrs["fine_bins"])).astype(np.float32))
    print(f"{n}x{n} similarity matrix -> {out}" + (f", angles -> {args.angles}" if args.angles else ""))
    return 0


def cmd_blend(args) -> int:
    from surfanim.blend.timewarp import blend_sequences
    from surfanim.data.sequence import MeshSequence
    from surfanim.data.store import Store
    from surfanim.errors import TopologyMismatchError
    from surfanim.io.export import export_sequence
    from surfanim.progress import bar

    names = [n for n in args.sequences.split(",") if n]
    try:
        weights = [float(w) for w in args.weights.split(",")]
    except ValueError:
        raise InputError(f"--weights must be numbers separated by commas, got {args.weights!r}") from None
    if len(names) < 2 or len(names) != len(weights):
        raise InputError(f"--sequences and --weights need the same number (at least 2) of entries, got {len(names)} and {len(weights)}")
    if not all(np.isfinite(w) and w >= 0 for w in weights) or sum(weights) <= 0:
        raise InputError(f"--weights must be finite, non-negative and not all zero, got {args.weights!r}")
    store = Store.open(args.database)
    for n in names:
        if n not in store.sequence_names:
            raise InputError(f"--sequences: {n!r} is not in {args.database} (known: {', '.join(store.sequence_names)})")
    seqs = [store.load_sequence(n) for n in names]
    if not all(s.consistent_topology for s in seqs) or not all(np.array_equal(s.faces, seqs[0].faces) for s in seqs):
        raise TopologyMismatchError("blending needs sequences of one mesh connectivity (4D video of one character)")
    out = Path(args.output)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"{out}: exists and is not an empty folder")
    total = sum(weights)
    name = args.name or "blend_" + "_".join(f"{n}{w / total:.2f}" for n, w in zip(names, weights))
    if name in store.sequence_names and not args.replace:
        raise InputError(f"--name: {name!r} is already a sequence of {args.database} (use --replace to overwrite it)")
    with bar(None, "blend") as step:
        verts = blend_sequences([s.vertices for s in seqs], seqs[0].faces, weights, method=args.method, progress=step)
    seq = MeshSequence(name, verts, seqs[0].faces, fps=seqs[0].fps, uv=seqs[0].uv, uv_faces=seqs[0].uv_faces,
                       texture=seqs[0].texture, colors=seqs[0].colors,
                       metadata={"blend": {"sequences": names, "weights": [w / total for w in weights], "method": args.method}})
    store.write_sequences([seq], replace=args.replace)
    out.mkdir(parents=True, exist_ok=True)
    export_sequence(seq, out / f"{name}.glb")
    try:
        export_sequence(seq, out / f"{name}.usdc")
    except SurfanimError as exc:  # USD is an optional extra
        print(f"note: {exc}", file=sys.stderr)
    if not args.no_video:
        from surfanim.render.video import render_sequence

        render_sequence(seq, out / f"{name}.mp4")
    print(f"{name}: {seq.n_frames} frames ({args.method}) -> store {args.database}, {out}/")
    return 0


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (value >= 0 and np.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a non-negative number, got {text}")
    return value


class _Ordered(argparse.Action):
    """Keeps --key, --distance and --frames in the order given: a target applies to the
    interval ending at the next key-frame."""

    def __call__(self, parser, namespace, values, option_string=None):
        items = getattr(namespace, "ordered", None) or []
        items.append((self.dest, values))
        namespace.ordered = items


def _intervals(ordered):
    from surfanim.synthesis.plan import Interval, parse_key

    keys, intervals, pending = [], [], Interval()
    for what, value in ordered or []:
        if what == "key":
            if keys:
                intervals.append(pending)
            elif pending.distance is not None or pending.frames is not None:
                raise InputError("--distance/--frames before the first --key apply to no interval: "
                                 "put them between the two key-frames they join")
            keys.append(parse_key(value))
            pending = Interval()
        elif getattr(pending, what) is not None:
            raise InputError(f"--{what} given twice for the interval ending at key-frame {len(keys) + 1}")
        else:
            setattr(pending, what, value)
    if pending.distance is not None or pending.frames is not None:
        raise InputError("--distance/--frames after the last --key apply to no interval: add the key-frame they lead to")
    if len(keys) < 2:
        raise InputError("give at least two key-frames: --key SEQUENCE:FRAME --key SEQUENCE:FRAME")
    return keys, intervals


def cmd_synthesize(args) -> int:
    from surfanim.data.store import Store
    from surfanim.outputs import check_output
    from surfanim.synthesis.run import synthesize

    keys, intervals = _intervals(args.ordered)
    if not (args.w_dist >= 0 and args.w_time > 0):
        raise InputError("--w-dist must be >= 0 and --w-time > 0")
    check_output(Path(args.output), args.replace)
    store = Store.open(args.database)
    log = (lambda *a, **k: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    report = synthesize(store, keys, intervals, args.output, w_dist=args.w_dist, w_time=args.w_time, solver=args.solver,
                        name=args.name, video=not args.no_video, width=args.width, height=args.height,
                        replace=args.replace, four_dvt=args.four_dvt, log=log)
    a, c = report["achieved"], report["cost"]
    print(f"{args.name}: {a['frames']} frames, {a['distance']:.2f} m, {len(report['transitions'])} transitions, "
          f"cost {c['total']:.4f} (transitions {c['transition']:.4f}, distance {c['distance']:.4f}, "
          f"time {c['time']:.4f}) -> {args.output}/")
    return 0


def _transition_options(args) -> dict:
    if args.l_max < 1:
        raise InputError(f"--l-max must be at least 1 frame, got {args.l_max}")
    return {"l_max": args.l_max, "du": args.du, "lam": args.latency_weight}


def cmd_play(args) -> int:
    from surfanim.data.store import Store
    from surfanim.parametric.build import read_layout
    from surfanim.outputs import check_output

    layout = read_layout(args.spaces) if args.spaces else None
    if args.script is None:
        from surfanim.viewer.server import serve

        if not 0 <= args.port <= 65535:
            raise InputError(f"--port must be 0..65535, got {args.port}")
        for path in [args.database, *args.playback]:
            Store.open(path)  # a clear error before the long build
        log = (lambda *a, **k: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr))
        return serve(args.database, layout, host=args.host, port=args.port, hz=args.hz, playback=args.playback,
                     transition_options=_transition_options(args), log=log)
    from surfanim.parametric.run import play_script, read_script

    if args.output is None:
        raise InputError("--script needs -o OUT for the stored run")
    script = read_script(args.script)
    check_output(Path(args.output), args.replace)
    store = Store.open(args.database)
    log = (lambda *a, **k: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    report = play_script(store, script, args.output, layout=layout, name=args.name, video=not args.no_video,
                         width=args.width, height=args.height, replace=args.replace,
                         transition_options=_transition_options(args), four_dvt=args.four_dvt, log=log)
    print(f"{args.name}: {report['frames']} frames, {len(report['transitions'])} transitions, "
          f"{len(report['messages'])} messages, tick {report['tick_ms']['mean']:.2f} ms mean -> {args.output}/")
    return 0


def cmd_capture(args) -> int:
    from surfanim.appearance.capture import studio_capture
    from surfanim.data.store import Store

    if not 2 <= args.cameras <= 64:
        raise InputError(f"--cameras must be 2..64, got {args.cameras}")
    if not 64 <= args.size <= 4096:
        raise InputError(f"--size must be 64..4096 pixels, got {args.size}")
    store = Store.open(args.database)
    names = args.sequences.split(",") if args.sequences else store.sequence_names
    for n in names:
        if n not in store.sequence_names:
            raise InputError(f"--sequences: no sequence {n!r} in {args.database} (known: {', '.join(store.sequence_names)})")
    frames = None
    if args.every > 1:
        frames = {n: list(range(0, store.load_sequence(n).n_frames, args.every)) for n in names}
    log = (lambda *a, **k: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    studio_capture(store, names, cameras=args.cameras, size=args.size, frames=frames, log=log)
    print(f"captured {len(names)} sequences with {args.cameras} cameras at {args.size}x{args.size} -> {args.database}")
    return 0


def cmd_demo(args) -> int:
    from surfanim.demo import run_demo

    run_demo(Path(args.output), vertices=args.vertices, width=args.width, height=args.height)
    return 0


# ------------------------------------------------------------------------------ parser
def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="store_true", help="show tracebacks on errors")
    common.add_argument("-q", "--quiet", action="store_true", help="no progress bars")

    p = argparse.ArgumentParser(prog="surfanim", parents=[common],
                                description="Surface-based character animation from 4D video.")
    from surfanim import __version__

    p.add_argument("--version", action="version", version=f"surfanim {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    s = sub.add_parser("studio", parents=[common], help="generate the built-in capture studio database",
                       description="Generate the built-in synthetic capture: a textured humanoid with a skirt "
                                   "performing 14 motions with exact ground truth.")
    s.add_argument("-o", "--output", required=True, metavar="DB", help="database store to write")
    s.add_argument("--vertices", type=_positive_int, default=10000, help="approximate vertex count (default 10000)")
    s.add_argument("--seed", type=int, default=0, help="random seed (remeshing, fabric noise)")
    s.add_argument("--remesh", action="store_true", help="give every frame its own triangulation (3D video)")
    s.add_argument("--fps", type=_positive_float, default=25.0, help="frame rate (default 25)")
    s.add_argument("--replace", action="store_true", help="overwrite sequences of an existing store")
    s.add_argument("--capture", action="store_true",
                   help="also the multi-view capture of every motion (8 cameras; minutes): see surfanim capture")
    s.add_argument("--capture-size", dest="capture_size", type=_positive_int, default=512,
                   help="capture image size (default 512)")
    s.set_defaults(func=cmd_studio)

    s = sub.add_parser("ingest", parents=[common], help="add capture files to a database",
                       description="Add one sequence per source (folder of OBJ/PLY frames, USD file, single mesh) "
                                   "or per animation clip (glTF/GLB) to a database store, creating it if needed.")
    s.add_argument("sources", nargs="+", metavar="SRC")
    s.add_argument("-o", "--output", required=True, metavar="DB")
    s.add_argument("--name", help="sequence name (default: the folder or file name; a prefix for glTF clips)")
    s.add_argument("--fps", type=_positive_float, help="frame rate (default: the file's, else 25)")
    s.add_argument("--up", choices=["x", "y", "z"], help="the source's up axis (default: the file's, else y)")
    s.add_argument("--scale", type=_positive_float, default=1.0, help="multiply coordinates to get metres")
    s.add_argument("--topology", choices=["consistent", "per-frame", "auto"], default="consistent",
                   help="consistent: 4D video, frames must share one mesh (default); per-frame: 3D video, "
                        "each frame its own mesh; auto: whichever the data is")
    s.add_argument("--replace", action="store_true", help="replace sequences of the same name")
    s.add_argument("--views", metavar="DIR", help="multi-view images of the (single) sequence: per camera a folder of "
                   "images or CAMERA.mp4, named as in --calibration")
    s.add_argument("--calibration", metavar="JSON", help="cameras of --views: K, R, t per camera (OpenCV conventions)")
    s.set_defaults(func=cmd_ingest)

    s = sub.add_parser("info", parents=[common], help="describe a database")
    s.add_argument("database", metavar="DB")
    s.add_argument("--json", action="store_true", help="machine-readable output")
    s.set_defaults(func=cmd_info)

    s = sub.add_parser("export", parents=[common], help="write a sequence as USD, GLB or OBJ/PLY files")
    s.add_argument("database", metavar="DB")
    s.add_argument("--sequence", required=True, metavar="NAME")
    s.add_argument("-o", "--output", required=True, metavar="OUT", help="file.usd|.usdc|.usda|.glb, or a folder")
    s.add_argument("--format", choices=["obj", "ply"], help="per-frame format when OUT is a folder (default obj)")
    s.set_defaults(func=cmd_export)

    s = sub.add_parser("render", parents=[common], help="render a sequence to an MP4 video",
                       description="Offscreen (headless EGL) rendering of a sequence to H.264 MP4.")
    s.add_argument("database", metavar="DB")
    s.add_argument("--sequence", required=True, metavar="NAME")
    s.add_argument("-o", "--output", required=True, metavar="OUT.mp4")
    s.add_argument("--width", type=_even_size, default=640)
    s.add_argument("--height", type=_even_size, default=480)
    s.add_argument("--camera", choices=["follow", "fixed", "orbit"], default="follow")
    s.add_argument("--frames-dir", metavar="DIR", help="also write PNG frames here")
    s.add_argument("--4dvt", dest="four_dvt", action="store_true",
                   help="free-viewpoint video from the sequence's multi-view capture (square, --width pixels)")
    s.set_defaults(func=cmd_render)

    graph_opts = argparse.ArgumentParser(add_help=False)
    g = graph_opts.add_argument_group("shape histograms")
    g.add_argument("--shells", type=int, default=5, help="radial shells (default 5)")
    g.add_argument("--theta", type=int, default=10, help="polar bins (default 10)")
    g.add_argument("--phi", type=int, default=20, help="azimuth bins about the vertical (default 20)")
    g.add_argument("--sub", type=int, default=2, help="rotation search steps per azimuth bin (default 2: 9 degrees)")
    g.add_argument("--voxel", type=float, help="voxel size in metres (default: the database's radius / 40)")
    g = graph_opts.add_argument_group("transitions")
    g.add_argument("--L-min", dest="L_min", type=int, default=2, help="shortest blend half-length in frames (default 2)")
    g.add_argument("--L-max", dest="L_max", type=int, default=10, help="longest blend half-length (default 10)")
    g.add_argument("--top", type=int, default=4, help="transitions kept per ordered pair of sequences (default 4)")
    g.add_argument("--min-gap", type=int, default=10, help="shortest loop within a sequence, frames (default 10)")
    g.add_argument("--normalise", choices=["mean", "sum"], default="mean",
                   help="distortion as a weighted mean over the blend (default) or the chapter's raw sum")
    g = graph_opts.add_argument_group("computation")
    g.add_argument("--scheduler", default="threads",
                   help="'threads' (dask, local threads; default), 'local' (no dask) or a dask.distributed address")
    g.add_argument("--block", type=int, default=1024, help="similarity block size = store chunk (default 1024)")

    s = sub.add_parser("graph", parents=[common, graph_opts], help="build the Surface Motion Graph",
                       description="Shape histograms, similarity matrix and transitions of a database; each stage "
                                   "is cached in the store and reused while its data and parameters are unchanged.")
    s.add_argument("database", metavar="DB")
    s.add_argument("--plot", metavar="DIR", help="write the similarity matrix and graph pictures (PNG, SVG) and graph.json")
    s.add_argument("--json", action="store_true", help="print the graph as JSON")
    s.add_argument("--show", type=int, default=15, help="cheapest transitions to list (default 15)")
    s.set_defaults(func=cmd_graph)

    s = sub.add_parser("similarity", parents=[common, graph_opts], help="export the similarity matrix",
                       description="Write the (N, N) shape similarity matrix (and the best rotation angles) as .npy.")
    s.add_argument("database", metavar="DB")
    s.add_argument("-o", "--output", required=True, metavar="C.npy")
    s.add_argument("--angles", metavar="A.npy", help="also write the best rotation about y (radians)")
    s.set_defaults(func=cmd_similarity)

    s = sub.add_parser("blend", parents=[common], help="time-warped blend of related sequences",
                       description="Time-warp related sequences onto one another (DTW on pose distance) and blend "
                                   "them with the given weights; writes the result to the store, as GLB/USD and MP4.")
    s.add_argument("database", metavar="DB")
    s.add_argument("--sequences", required=True, metavar="A,B[,C]")
    s.add_argument("--weights", required=True, metavar="0.3,0.7")
    s.add_argument("-o", "--output", required=True, metavar="DIR")
    s.add_argument("--method", choices=["nonlinear", "linear"], default="nonlinear")
    s.add_argument("--name", help="name of the blended sequence in the store")
    s.add_argument("--no-video", action="store_true", help="skip the MP4")
    s.add_argument("--replace", action="store_true", help="overwrite a sequence of the same name in the store")
    s.set_defaults(func=cmd_blend)

    s = sub.add_parser("synthesize", parents=[common], help="new motion through key-frames (Surface Motion Graph)",
                       description="The optimal path through the Surface Motion Graph between key-frames (hard) under "
                                   "distance and time targets (soft), concatenated with aligned non-linear blends; "
                                   "writes the sequence (store, GLB, USD), animation.mp4 and report.json to -o. "
                                   "Each --distance/--frames applies to the interval that ends at the next --key. "
                                   "--frames counts both key-frames of its interval.",
                       epilog="example: surfanim synthesize out/demo/studio --key stand:0 --distance 10 --frames 250 "
                              "--key hit:45 -o out/stand_to_hit")
    s.add_argument("database", metavar="DB")
    s.add_argument("--key", action=_Ordered, metavar="SEQ:FRAME", help="a key-frame (at least two, in order)")
    s.add_argument("--distance", action=_Ordered, type=_non_negative_float, metavar="METRES",
                   help="target ground distance of the interval ending at the next key-frame")
    s.add_argument("--frames", action=_Ordered, type=_positive_int, metavar="N",
                   help="target frame count of the interval ending at the next key-frame (both key-frames included)")
    s.add_argument("--w-dist", dest="w_dist", type=_non_negative_float, default=1 / 0.3,
                   help="cost per metre of distance error (default 1/0.3, the chapter's)")
    s.add_argument("--w-time", dest="w_time", type=_positive_float, default=0.1,
                   help="cost per frame of time error (default 1/10, the chapter's)")
    s.add_argument("--solver", choices=["label", "milp"], default="label",
                   help="exact label search (default) or the integer program on HiGHS")
    s.add_argument("-o", "--output", required=True, metavar="DIR")
    s.add_argument("--name", default="synthesis", help="name of the synthesized sequence (default synthesis)")
    s.add_argument("--no-video", action="store_true", help="skip animation.mp4")
    s.add_argument("--width", type=_even_size, default=640)
    s.add_argument("--height", type=_even_size, default=480)
    s.add_argument("--replace", action="store_true", help="overwrite -o if it is not empty")
    s.add_argument("--4dvt", dest="four_dvt", action="store_true",
                   help="also animation_4dvt.mp4: the new motion in its sources' own multi-view video (4D Video "
                        "Textures; textured sequences without a capture get one of the frames shown)")
    s.set_defaults(func=cmd_synthesize, ordered=None)

    s = sub.add_parser("play", parents=[common], help="the interactive character (4D Parametric Motion Graph)",
                       description="Builds parametric spaces (speed, direction, jump length and height) and their "
                                   "links from the database, then either drives the character with a JSON script "
                                   "(--script, -o: stored sequence, GLB, animation.mp4, parameters.png, report.json) "
                                   "or starts the browser viewer (bound to 127.0.0.1 unless --host says otherwise).",
                       epilog="example: surfanim play out/demo/studio --script run.json -o out/run")
    s.add_argument("database", metavar="DB")
    s.add_argument("--script", metavar="JSON", help="commands with times: {\"commands\": [{\"t\": 1, \"speed\": 1.3}, ...]}")
    s.add_argument("--spaces", metavar="JSON", help="spaces, links and roles (default: the studio's layout)")
    s.add_argument("-o", "--output", metavar="DIR")
    s.add_argument("--name", default="play", help="name of the stored sequence (default play)")
    s.add_argument("--no-video", action="store_true", help="skip animation.mp4")
    s.add_argument("--width", type=_even_size, default=640)
    s.add_argument("--height", type=_even_size, default=480)
    s.add_argument("--replace", action="store_true", help="overwrite -o if it is not empty")
    s.add_argument("--host", default="127.0.0.1", help="viewer address (default 127.0.0.1: this machine only)")
    s.add_argument("--port", type=int, default=8080, help="viewer port (default 8080; the next free one if busy)")
    s.add_argument("--hz", type=_positive_float, default=40.0, help="viewer ticks per second (default 40)")
    s.add_argument("--l-max", dest="l_max", type=int, default=10,
                   help="transition trellis depth in frames on each side (default 10)")
    s.add_argument("--du", type=_positive_float, default=0.1,
                   help="weight change per frame along a trellis (default 0.1)")
    s.add_argument("--latency-weight", dest="latency_weight", type=_non_negative_float, default=0.002,
                   help="lambda: cost per frame of transition latency against shape mismatch (default 0.002)")
    s.add_argument("--4dvt", dest="four_dvt", action="store_true",
                   help="with --script: also animation_4dvt.mp4, the run in its sources' own multi-view video "
                        "(4D Video Textures; textured sequences without a capture get one)")
    s.add_argument("--playback", action="append", default=[], metavar="STORE",
                   help="also list this store's sequences for playback (e.g. a synthesize run's OUT/store)")
    s.set_defaults(func=cmd_play)

    s = sub.add_parser("capture", parents=[common], help="render multi-view capture data of stored sequences (studio rig)",
                       description="A ring of calibrated cameras around each sequence's capture volume renders its "
                                   "textured frames (with the studio's appearance drift: see docs/appearance.md) into "
                                   "the store, for free-viewpoint rendering and 4D Video Textures.")
    s.add_argument("database", metavar="DB")
    s.add_argument("--sequences", metavar="A,B", help="which sequences (default all)")
    s.add_argument("--cameras", type=int, default=8, help="cameras in the ring (default 8)")
    s.add_argument("--size", type=int, default=512, help="image width and height (default 512)")
    s.add_argument("--every", type=_positive_int, default=1, help="capture every N-th frame (default 1: all)")
    s.set_defaults(func=cmd_capture)

    s = sub.add_parser("demo", parents=[common], help="run the whole pipeline on the built-in studio",
                       description="Studio -> store -> contact sheet and one MP4 per motion.")
    s.add_argument("-o", "--output", default="out/demo", metavar="DIR", help="results folder (default out/demo)")
    s.add_argument("--vertices", type=_positive_int, default=10000)
    s.add_argument("--width", type=_even_size, default=640)
    s.add_argument("--height", type=_even_size, default=480)
    s.set_defaults(func=cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from surfanim.progress import set_enabled

    set_enabled(not args.quiet)
    try:
        return args.func(args)
    except SurfanimError as exc:
        if args.verbose:
            import traceback

            traceback.print_exc()
        print(f"surfanim {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyError as exc:  # unknown sequence names and the like, raised with a message
        if args.verbose:
            raise
        print(f"surfanim {args.command}: error: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"surfanim {args.command}: interrupted; nothing half-written was kept", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `surfanim graph DB --json | head`
        sys.stderr.close()
        return 0
    except OSError as exc:  # unreadable input, unwritable output, a folder where a file was expected
        if args.verbose:
            import traceback

            traceback.print_exc()
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"surfanim {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
