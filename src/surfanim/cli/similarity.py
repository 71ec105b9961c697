"""``surfanim similarity``: export the similarity matrix (and best angles) as .npy."""

from __future__ import annotations

from surfanim.cli.options import add_graph_options


def add_parser(sub, parents):
    """Declare ``surfanim similarity``: export the similarity matrix as .npy."""
    s = sub.add_parser(
        "similarity",
        parents=parents,
        help="export the similarity matrix",
        description="Write the (N, N) shape similarity matrix (and the best rotation angles) as .npy.",
    )
    s.add_argument("database", metavar="DB")
    add_graph_options(s)
    s.add_argument("-o", "--output", required=True, metavar="C.npy")
    s.add_argument("--angles", metavar="A.npy", help="also write the best rotation about y (radians)")
    return s


def run(args) -> int:
    """Build (or reuse) the similarity stage and write it (and ``--angles``) as .npy.


    Raises
    ------
    InputError
        ``-o`` or ``--angles`` is not a .npy file, or both name one file.
    """
    from pathlib import Path

    from surfanim.cli.graph import build
    from surfanim.errors import InputError
    from surfanim.graph.build import export_similarity

    out = Path(args.output)
    if out.suffix != ".npy" or (args.angles and Path(args.angles).suffix != ".npy"):
        raise InputError("-o and --angles must be .npy files")
    if args.angles and Path(args.angles).resolve() == out.resolve():
        raise InputError(f"-o and --angles are both {out}: give the angles a file of their own")
    if args.angles and not Path(args.angles).parent.is_dir():  # before the long computation
        raise InputError(f"--angles {args.angles}: no such folder {Path(args.angles).parent}")
    _, _, sim = build(args)
    n = export_similarity(sim, out, angles=args.angles)
    print(f"{n}x{n} similarity matrix -> {out}" + (f", angles -> {args.angles}" if args.angles else ""))
    return 0
