"""``surfanim blend``: a time-warped blend of related sequences."""

from __future__ import annotations

from surfanim.cli.options import add_json_option, add_output_options, add_video_options, emit_json, human, quiet_log


def add_parser(sub, parents):
    """Declare ``surfanim blend``: a time-warped blend of related sequences."""
    s = sub.add_parser(
        "blend",
        parents=parents,
        help="time-warped blend of related sequences",
        description="Time-warp related sequences onto one another (DTW on pose distance) and blend "
        "them with the given weights; writes a result folder (store/, GLB, USD, animation.mp4, "
        "report.json) and, with --into, adds the blend to a database.",
    )
    s.add_argument("database", metavar="DB")
    s.add_argument("--sequences", required=True, metavar="A,B[,C]")
    s.add_argument("--weights", required=True, metavar="0.3,0.7")
    add_output_options(s, what="store/, NAME.glb, NAME.usdc, animation.mp4, report.json")
    s.add_argument("--method", choices=["nonlinear", "linear"], default="nonlinear")
    s.add_argument("--name", help="name of the blended sequence")
    s.add_argument(
        "--into",
        metavar="DB",
        help="also add the blend to this database (created if missing; may be DB itself); by default no "
        "database is changed",
    )
    add_video_options(s)
    add_json_option(s)
    return s


def run(args) -> int:
    """Blend ``--sequences`` with ``--weights`` into a result folder (and ``--into`` a database).


    Raises
    ------
    InputError
        ``--weights`` are not numbers separated by commas.
    """
    from surfanim.app.blend import BlendRequest, run_blend
    from surfanim.data.store import Store
    from surfanim.errors import InputError
    from surfanim.wording import folder, plural

    names = [n for n in args.sequences.split(",") if n]
    try:
        weights = [float(w) for w in args.weights.split(",")]
    except ValueError:
        raise InputError(f"--weights must be numbers separated by commas, got {args.weights!r}") from None
    request = BlendRequest(
        tuple(names),
        tuple(weights),
        args.output,
        method=args.method,
        name=args.name,
        video=not args.no_video,
        width=args.width,
        height=args.height,
        replace=args.replace,
    )
    store = Store.open(args.database)
    into = None if args.into is None else Store.open_or_create(args.into)
    result = run_blend(store, request, into=into, log=quiet_log(args))
    where = folder(args.output) + (f", store {args.into}" if args.into else "")
    human(args)(f"{result.name}: {plural(result.frames, 'frame')} ({args.method}) -> {where}")
    emit_json(args, result.to_json())
    return 0
