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
    """Render the studio rig's views of the chosen sequences into the store.


    Raises
    ------
    InputError
        ``--cameras`` is outside 2..64 or ``--size`` outside 64..4096 pixels.
    """
    from surfanim.data.store import Store
    from surfanim.errors import InputError
    from surfanim.studio.capture import studio_capture

    if not 2 <= args.cameras <= 64:
        raise InputError(f"--cameras must be 2..64, got {args.cameras}")
    if not 64 <= args.size <= 4096:
        raise InputError(f"--size must be 64..4096 pixels, got {args.size}")
    store = Store.open(args.database)
    names = args.sequences.split(",") if args.sequences else store.sequence_names
    store.require(names, option="--sequences")
    frames = None
    if args.every > 1:
        counts = {e.name: e.frames for e in store.entries}
        frames = {n: list(range(0, counts[n], args.every)) for n in names}
    captured = studio_capture(store, names, cameras=args.cameras, size=args.size, frames=frames, log=quiet_log(args))
    from surfanim.wording import plural

    human(args)(
        f"captured {plural(len(names), 'sequence')} with {plural(args.cameras, 'camera')} at {args.size}x{args.size} "
        f"-> {args.database}"
    )
    emit_json(
        args,
        {
            "store": str(args.database),
            "cameras": args.cameras,
            "size": args.size,
            "every": args.every,
            "sequences": [
                {"name": n, "cameras": len(c.cameras), "frames": [int(f) for f in c.frames]}
                for n, c in captured.items()
            ],
        },
    )
    return 0
