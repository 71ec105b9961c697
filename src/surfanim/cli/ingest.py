"""``surfanim ingest``: add capture files to a database."""

from __future__ import annotations

from surfanim.cli.options import add_json_option, emit_json, frame_rate, human, positive_float


def add_parser(sub, parents):
    """Declare ``surfanim ingest``: add capture files to a database."""
    s = sub.add_parser(
        "ingest",
        parents=parents,
        help="add capture files to a database",
        description="Add one sequence per source (folder of OBJ/PLY frames, USD file, single mesh) "
        "or per animation clip (glTF/GLB) to a database store, creating it if needed.",
    )
    s.add_argument("sources", nargs="+", metavar="SRC")
    s.add_argument("-o", "--output", required=True, metavar="DB")
    s.add_argument("--name", help="sequence name (default: the folder or file name; a prefix for glTF clips)")
    s.add_argument("--fps", type=frame_rate, help="frame rate (default: the file's, else 25)")
    s.add_argument("--up", choices=["x", "y", "z"], help="the source's up axis (default: the file's, else y)")
    s.add_argument("--scale", type=positive_float, default=1.0, help="multiply coordinates to get metres")
    s.add_argument(
        "--topology",
        choices=["consistent", "per-frame", "auto"],
        default="consistent",
        help="consistent: 4D video, frames must share one mesh (default); per-frame: 3D video, "
        "each frame its own mesh; auto: whichever the data is",
    )
    s.add_argument("--replace", action="store_true", help="replace sequences of the same name")
    s.add_argument(
        "--views",
        metavar="DIR",
        help="multi-view images: per camera a folder of images or CAMERA.mp4, named as in --calibration; "
        "with several sequences, one such folder per sequence, named as the sequence",
    )
    s.add_argument(
        "--calibration",
        metavar="JSON",
        help="cameras of --views: K, R, t per camera (OpenCV conventions, in the source's units and axes: "
        "converted with --up and --scale like the meshes)",
    )
    for flag, what in (
        ("--cyclic", "loop from their last frame back to their first, whatever the seam"),
        ("--acyclic", "never loop end to start, even when the last frame leads back to the first"),
    ):
        s.add_argument(
            flag,
            type=_names,
            metavar="NAMES",
            help=f"these sequences (comma-separated, or 'all' for every one read) {what} "
            "(default: detected when the graph is built)",
        )
    add_json_option(s, what="what was stored (sequences, views, warnings, the store's sequence count)")
    return s


def _names(text: str) -> list[str] | bool:
    """``'all'`` -> True, else the comma-separated names."""
    names = [n for n in (p.strip() for p in text.split(",")) if n]
    return True if names == ["all"] else names


def run(args) -> int:
    """Ingest the sources into ``--output``, creating the store if needed."""
    import sys

    from surfanim.app.ingest import IngestRequest, run_ingest
    from surfanim.wording import plural

    request = IngestRequest(
        tuple(args.sources),
        args.output,
        name=args.name,
        fps=args.fps,
        up=args.up,
        scale=args.scale,
        topology=args.topology,
        replace=args.replace,
        views=args.views,
        calibration=args.calibration,
        cyclic=args.cyclic,
        acyclic=args.acyclic,
    )
    result = run_ingest(request)
    say = human(args)
    for v in result.views:
        say(
            f"{v['sequence']}: {plural(v['cameras'], 'camera')} x {plural(v['frames'], 'frame')} "
            "of multi-view images attached"
        )
    for s in result.sequences:
        kind = "4D video" if s.consistent_topology else "3D video (per-frame topology)"
        say(
            f"{s.name}: {plural(s.frames, 'frame')}, {plural(s.vertices, 'vertex', 'vertices')}, "
            f"{plural(s.faces, 'face')}, {kind}" + "".join(f" [{n}]" for n in s.notes)
        )
    for warning in result.warnings:
        print(f"note: {warning}", file=sys.stderr)
    say(f"-> {args.output} ({plural(result.stored, 'sequence')} in the store)")
    emit_json(args, {"store": str(args.output), **result.to_json()})
    return 0
