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
    """Render ``--sequence`` to ``--output`` (or its free-viewpoint video with ``--4dvt``).


    Raises
    ------
    InputError
        The output is not an .mp4 file.
    """
    from pathlib import Path

    from surfanim.data.store import Store
    from surfanim.errors import InputError
    from surfanim.progress import bar
    from surfanim.wording import plural

    out = Path(args.output)
    if out.suffix.lower() != ".mp4":
        raise InputError(f"{out}: output must be an .mp4 file")
    store = Store.open(args.database)
    store.require([args.sequence], option="--sequence")
    if args.four_dvt:
        from surfanim.appearance.texture import free_viewpoint_video

        stats = free_viewpoint_video(store, args.sequence, out, size=args.width, camera=args.camera)
        human(args)(
            f"{args.sequence}: {plural(stats['frames'], 'captured frame')} from a moving viewpoint at "
            f"{args.width}x{args.width} -> {out} ({stats['frames_per_s']:.1f} frames/s)"
        )
        emit_json(
            args,
            {"sequence": args.sequence, "output": str(out), "kind": "4dvt", "width": args.width, "height": args.width}
            | stats,
        )
        return 0
    from surfanim.render.video import render_sequence

    seq = store.load_sequence(args.sequence)
    with bar(seq.n_frames, "render") as step:
        stats = render_sequence(
            seq,
            out,
            width=args.width,
            height=args.height,
            camera=args.camera or "follow",
            frames_dir=args.frames_dir,
            progress=step,
        )
    human(args)(
        f"{seq.name}: {plural(stats['frames'], 'frame')} at {args.width}x{args.height} -> {out} "
        f"({stats['fps']:.1f} frames/s)"
    )
    emit_json(
        args,
        {"sequence": seq.name, "output": str(out), "kind": "surface", "width": args.width, "height": args.height}
        | {"frames": stats["frames"], "seconds": stats["seconds"], "frames_per_s": stats["fps"]},
    )
    return 0
