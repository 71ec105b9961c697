"""``surfanim demo``: the whole pipeline on the built-in studio."""

from __future__ import annotations

from surfanim.cli.options import add_video_options, positive_int


def add_parser(sub, parents):
    """Declare ``surfanim demo``: the whole pipeline on the built-in studio."""
    s = sub.add_parser(
        "demo",
        parents=parents,
        help="run the whole pipeline on the built-in studio",
        description="Studio -> store -> contact sheet, the Surface Motion Graph, a blend, a synthesis, "
        "a scripted interactive run and its 4D Video Textures, with one MP4 per motion.",
    )
    s.add_argument("-o", "--output", default="out/demo", metavar="DIR", help="results folder (default out/demo)")
    s.add_argument("--vertices", type=positive_int, default=10000)
    add_video_options(s)
    return s


def run(args) -> int:
    """Run the demo into ``--output``."""
    from pathlib import Path

    from surfanim.demo import run_demo

    run_demo(Path(args.output), vertices=args.vertices, width=args.width, height=args.height)
    return 0
