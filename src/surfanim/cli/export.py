"""``surfanim export``: write a stored sequence as USD, GLB or a folder of OBJ/PLY frames."""

from __future__ import annotations


def add_parser(sub, parents):
    """Declare ``surfanim export``: a stored sequence as USD, GLB or OBJ/PLY frames."""
    s = sub.add_parser("export", parents=parents, help="write a sequence as USD, GLB or OBJ/PLY files")
    s.add_argument("database", metavar="DB")
    s.add_argument("--sequence", required=True, metavar="NAME")
    s.add_argument("-o", "--output", required=True, metavar="OUT", help="file.usd|.usdc|.usda|.glb, or a folder")
    s.add_argument("--format", choices=["obj", "ply"], help="per-frame format when OUT is a folder (default obj)")
    return s


def run(args) -> int:
    """Write ``--sequence`` to ``--output`` (format by suffix, or a folder of frames)."""
    from surfanim.data.store import Store
    from surfanim.io.export import export_sequence
    from surfanim.progress import bar

    store = Store.open(args.database)
    store.require([args.sequence], option="--sequence")
    seq = store.load_sequence(args.sequence)
    with bar(seq.n_frames, "export") as step:
        out = export_sequence(seq, args.output, fmt=args.format, progress=step)
    print(f"{seq.name}: {seq.n_frames} frames -> {out}")
    return 0
