"""``surfanim play``: the interactive character on a 4D Parametric Motion Graph."""

from __future__ import annotations

from surfanim.cli.options import (
    add_camera_option,
    add_json_option,
    add_video_options,
    emit_json,
    human,
    non_negative_float,
    positive_float,
    quiet_log,
)


def add_parser(sub, parents):
    """Declare ``surfanim play``: the interactive character on a 4D Parametric Motion Graph."""
    s = sub.add_parser(
        "play",
        parents=parents,
        help="the interactive character (4D Parametric Motion Graph)",
        description="Builds parametric spaces (speed, direction, jump length and height) and their "
        "links from the database, then either drives the character with a JSON script "
        "(--script, -o: stored sequence, GLB, animation.mp4, parameters.png, report.json) "
        "or starts the browser viewer (bound to 127.0.0.1 unless --host says otherwise).",
        epilog="example: surfanim play out/demo/studio --script run.json -o out/run",
    )
    s.add_argument("database", metavar="DB")
    s.add_argument("--script", metavar="JSON", help='commands with times: {"commands": [{"t": 1, "speed": 1.3}, ...]}')
    s.add_argument("--spaces", metavar="JSON", help="spaces, links and roles (default: the studio's layout)")
    s.add_argument("-o", "--output", metavar="DIR", help="with --script: the result folder")
    s.add_argument("--name", default="play", help="name of the stored sequence (default play)")
    s.add_argument("--no-video", action="store_true", help="skip animation.mp4")
    add_video_options(s)
    s.add_argument("--replace", action="store_true", help="overwrite -o if it is not empty")
    s.add_argument("--host", default="127.0.0.1", help="viewer address (default 127.0.0.1: this machine only)")
    s.add_argument("--port", type=int, default=8080, help="viewer port (default 8080; the next free one if busy)")
    s.add_argument("--hz", type=positive_float, default=40.0, help="viewer ticks per second (default 40)")
    s.add_argument(
        "--l-max",
        dest="l_max",
        type=int,
        default=10,
        help="transition trellis depth in frames on each side (default 10)",
    )
    s.add_argument(
        "--du", type=positive_float, default=0.1, help="weight change per frame along a trellis (default 0.1)"
    )
    s.add_argument(
        "--latency-weight",
        dest="latency_weight",
        type=non_negative_float,
        default=0.002,
        help="lambda: cost per frame of transition latency against shape mismatch (default 0.002)",
    )
    s.add_argument(
        "--4dvt",
        dest="four_dvt",
        action="store_true",
        help="4D Video Textures (the sources' own multi-view video): with --script also animation_4dvt.mp4; "
        "in the viewer the character as each page's camera sees it, with a toggle to the textured mesh "
        "(the studio's sequences without a capture get one)",
    )
    add_camera_option(s, default=None, what="with --4dvt: a view that follows and swings around the character")
    s.add_argument(
        "--playback",
        action="append",
        default=[],
        metavar="STORE",
        help="also list this store's sequences for playback (e.g. a synthesize run's OUT/store)",
    )
    add_json_option(s, what="with --script: the report (what report.json holds)")
    return s


def run(args) -> int:
    """Run ``--script`` into the result folder ``-o``, or without a script serve the viewer.


    Raises
    ------
    InputError
        ``--l-max`` is below 1, ``--port`` is outside 0..65535, or ``--script`` is given
        without ``-o``.
    """
    from surfanim.data.store import Store
    from surfanim.errors import InputError
    from surfanim.parametric.build import read_layout

    if args.l_max < 1:
        raise InputError(f"--l-max must be at least 1 frame, got {args.l_max}")
    options = {"l_max": args.l_max, "du": args.du, "lam": args.latency_weight}
    layout = read_layout(args.spaces) if args.spaces else None
    log = quiet_log(args)
    if args.script is None:
        from surfanim.viewer.server import serve

        if args.json:
            raise InputError("--json reports a --script run; the viewer has no report")
        if not 0 <= args.port <= 65535:
            raise InputError(f"--port must be 0..65535, got {args.port}")
        for path in [args.database, *args.playback]:
            Store.open(path)  # a clear error before the long build
        return serve(
            args.database,
            layout,
            host=args.host,
            port=args.port,
            hz=args.hz,
            playback=args.playback,
            transition_options=options,
            four_dvt=args.four_dvt,
            verbose=args.verbose,
            log=log,
        )
    from surfanim.app.play import PlayRequest, run_play
    from surfanim.parametric.script import read_script

    if args.output is None:
        raise InputError("--script needs -o OUT for the stored run")
    request = PlayRequest(
        read_script(args.script),
        args.output,
        layout=layout,
        name=args.name,
        video=not args.no_video,
        width=args.width,
        height=args.height,
        replace=args.replace,
        transition_options=options,
        four_dvt=args.four_dvt,
        camera=args.camera,
        where=args.script,
    )
    result = run_play(Store.open(args.database), request, log=log)
    from surfanim.wording import folder, plural

    human(args)(
        f"{args.name}: {plural(result.frames, 'frame')}, {plural(len(result.transitions), 'transition')}, "
        f"{plural(len(result.messages), 'message')}, tick {result.tick_ms['mean']:.2f} ms mean "
        f"-> {folder(args.output)}"
    )
    emit_json(args, result.to_json())
    return 0
