"""``surfanim capture``: render multi-view capture data of stored sequences (studio rig)."""

from __future__ import annotations

from surfanim.cli.options import add_json_option, emit_json, human, positive_int, quiet_log


def add_parser(sub, parents):
    """Declare ``surfanim capture``: multi-view capture data of stored sequences."""
    s = sub.add_parser(
        "capture",
        parents=parents,
        help="render multi-view capture data of stored sequences (studio rig)",
        description="A ring of calibrated cameras around each sequence's capture volume renders its "
        "textured frames (with the studio's appearance drift: see docs/appearance.md) into "
        "the store, for free-viewpoint rendering and 4D Video Textures.",
    )
    s.add_argument("database", metavar="DB")
    s.add_argument("--sequences", metavar="A,B", help="which sequences (default all)")
    s.add_argument("--cameras", type=int, default=8, help="cameras in the ring (default 8)")
    s.add_argument("--size", type=int, default=512, help="image width and height (default 512)")
    s.add_argument("--every", type=positive_int, default=1, help="capture every N-th frame (default 1: all)")
    add_json_option(s, what="what was captured (per sequence its cameras and frames)")
    return s


def run(args) -> int:
    """Render the studio rig's views of the chosen sequences into the store."""
    from surfanim.app.capture import CaptureRequest, run_capture
    from surfanim.data.store import Store
    from surfanim.wording import plural

    sequences = tuple(args.sequences.split(",")) if args.sequences else None
    request = CaptureRequest(sequences, cameras=args.cameras, size=args.size, every=args.every)
    result = run_capture(Store.open(args.database), request, log=quiet_log(args))
    human(args)(
        f"captured {plural(len(result.sequences), 'sequence')} with {plural(args.cameras, 'camera')} at "
        f"{args.size}x{args.size} -> {args.database}"
    )
    emit_json(args, result.to_json())
    return 0
