"""``surfanim render``: a stored sequence to an MP4 video (or its free-viewpoint video)."""

from __future__ import annotations

from surfanim.cli.options import add_camera_option, add_json_option, add_video_options, emit_json, human


def add_parser(sub, parents):
    """Declare ``surfanim render``: a stored sequence to an MP4 video."""
    s = sub.add_parser(
        "render",
        parents=parents,
        help="render a sequence to an MP4 video",
        description="Offscreen (headless EGL) rendering of a sequence to H.264 MP4.",
    )
    s.add_argument("database", metavar="DB")
    s.add_argument("--sequence", required=True, metavar="NAME")
    s.add_argument("-o", "--output", required=True, metavar="OUT.mp4")
    add_video_options(s)
    add_camera_option(s, default=None, what="follow (with --4dvt: circling the character once)")
    s.add_argument("--frames-dir", metavar="DIR", help="also write PNG frames here")
    s.add_argument(
        "--4dvt",
        dest="four_dvt",
        action="store_true",
        help="free-viewpoint video from the sequence's multi-view capture (square, --width pixels)",
    )
    add_json_option(s, what="what was rendered (frames, size, seconds, frames per second)")
    return s


def run(args) -> int:
    """Render ``--sequence`` to ``--output`` (or its free-viewpoint video with ``--4dvt``)."""
    from surfanim.app.render import RenderRequest, run_render
    from surfanim.data.store import Store
    from surfanim.wording import plural

    request = RenderRequest(
        args.sequence,
        args.output,
        width=args.width,
        height=args.height,
        camera=args.camera,
        frames_dir=args.frames_dir,
        four_dvt=args.four_dvt,
    )
    result = run_render(Store.open(args.database), request)
    if args.four_dvt:
        human(args)(
            f"{args.sequence}: {plural(result.frames, 'captured frame')} from a moving viewpoint at "
            f"{args.width}x{args.width} -> {request.output} ({result.frames_per_s:.1f} frames/s)"
        )
    else:
        human(args)(
            f"{args.sequence}: {plural(result.frames, 'frame')} at {args.width}x{args.height} -> {request.output} "
            f"({result.frames_per_s:.1f} frames/s)"
        )
    emit_json(args, result.to_json())
    return 0
