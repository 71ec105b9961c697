"""``surfanim export``: a stored sequence as USD, GLB, a PC2/MDD point cache or OBJ/PLY frames."""

from __future__ import annotations


def add_parser(sub, parents):
    """Declare ``surfanim export``: a stored sequence as USD, GLB or OBJ/PLY frames."""
    from surfanim.io.glb import COMPRESS_CHOICES

    s = sub.add_parser(
        "export", parents=parents, help="write a sequence as USD, GLB, a PC2/MDD point cache or OBJ/PLY files"
    )
    s.add_argument("database", metavar="DB")
    s.add_argument("--sequence", required=True, metavar="NAME")
    s.add_argument(
        "-o", "--output", required=True, metavar="OUT", help="file.usd|.usdc|.usda|.usdz|.glb|.pc2|.mdd, or a folder"
    )
    s.add_argument(
        "--format",
        dest="fmt",  # the library's name, so its messages name the option (ParameterError)
        choices=["obj", "ply", "pc2", "mdd"],
        help="per-frame format when OUT is a folder (default obj); pc2|mdd: a point cache OUT.pc2|.mdd "
        "with the rest mesh OUT.obj beside it (y up, metres)",
    )
    s.add_argument(
        "--compress",
        nargs="?",
        const="meshopt",
        default=None,
        choices=COMPRESS_CHOICES,
        help="GLB: quantize (the default: KHR_mesh_quantization, int16 positions, 1.28x the raw vertex data), "
        "meshopt (that and EXT_meshopt_compression, 0.49x; given alone) or none (float32 positions, exact, 1.66x)",
    )
    s.add_argument("--replace", action="store_true", help="overwrite OUT (and the files written beside it)")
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
        written = export_sequence(
            seq, args.output, fmt=args.fmt, compress=args.compress, replace=args.replace, progress=step
        )
    beside = f" (and beside it {', '.join(p.name for p in written[1:])})" if len(written) > 1 else ""
    print(f"{seq.name}: {seq.n_frames} frames -> {written[0]}{beside}")
    return 0
