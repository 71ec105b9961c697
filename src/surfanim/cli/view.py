"""``surfanim view``: play back a stored sequence in the browser."""

from __future__ import annotations

from surfanim.cli.options import quiet_log


def add_parser(sub, parents):
    """Declare ``surfanim view``: play back a stored sequence in the browser."""
    s = sub.add_parser(
        "view",
        parents=parents,
        help="play back a stored sequence in the browser",
        description="Serves one stored sequence (4D video with its texture or vertex colours, or 3D "
        "video) to the browser at its own frame rate, with a frame slider to scrub and a play/pause "
        "button; bound to 127.0.0.1 unless --host says otherwise. Ctrl-C stops it.",
        epilog="example: surfanim view out/demo/studio --sequence walk",
    )
    s.add_argument("database", metavar="DB")
    s.add_argument("--sequence", metavar="NAME", help="the sequence to play (default: the store's first)")
    s.add_argument("--host", default="127.0.0.1", help="viewer address (default 127.0.0.1: this machine only)")
    s.add_argument("--port", type=int, default=8080, help="viewer port (default 8080; the next free one if busy)")
    return s


def run(args) -> int:
    """Serve the sequence until Ctrl-C.

    Raises
    ------
    InputError
        ``--port`` is outside 0..65535, ``--sequence`` is not in the store, or the store is empty.
    StoreError
        The store cannot be opened.
    """
    from surfanim.errors import InputError
    from surfanim.viewer.playback import view

    if not 0 <= args.port <= 65535:
        raise InputError(f"--port must be 0..65535, got {args.port}")
    return view(args.database, args.sequence, host=args.host, port=args.port, log=quiet_log(args))
