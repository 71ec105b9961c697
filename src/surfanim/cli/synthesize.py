"""``surfanim synthesize``: new motion through key-frames on the Surface Motion Graph."""

from __future__ import annotations

import argparse
import sys

from surfanim.cli.options import (
    add_camera_option,
    add_graph_options,
    add_json_option,
    add_output_options,
    add_video_options,
    emit_json,
    human,
    non_negative_float,
    positive_float,
    positive_int,
    quiet_log,
)


class _Ordered(argparse.Action):
    """Keeps --key, --distance and --frames in the order given: a target applies to the
    interval ending at the next key-frame."""

    def __call__(self, parser, namespace, values, option_string=None):
        items = getattr(namespace, "ordered", None) or []
        items.append((self.dest, values))
        namespace.ordered = items


def add_parser(sub, parents):
    """Declare ``surfanim synthesize``: new motion through key-frames."""
    s = sub.add_parser(
        "synthesize",
        parents=parents,
        help="new motion through key-frames (Surface Motion Graph)",
        description="The optimal path through the Surface Motion Graph between key-frames (hard) under "
        "distance and time targets (soft), concatenated with aligned non-linear blends; "
        "writes the sequence (store, GLB, USD), animation.mp4 and report.json to -o. "
        "Each --distance/--frames applies to the interval that ends at the next --key. "
        "--frames counts both key-frames of its interval.",
        epilog="example: surfanim synthesize out/demo/studio --key stand:0 --distance 10 --frames 250 "
        "--key hit:45 -o out/stand_to_hit",
    )
    s.add_argument("database", metavar="DB")
    s.add_argument("--key", action=_Ordered, metavar="SEQ:FRAME", help="a key-frame (at least two, in order)")
    s.add_argument(
        "--distance",
        action=_Ordered,
        type=non_negative_float,
        metavar="METRES",
        help="target ground distance of the interval ending at the next key-frame",
    )
    s.add_argument(
        "--frames",
        action=_Ordered,
        type=positive_int,
        metavar="N",
        help="target frame count of the interval ending at the next key-frame (both key-frames included)",
    )
    s.add_argument(
        "--w-dist",
        dest="w_dist",
        type=non_negative_float,
        default=1 / 0.3,
        help="cost per metre of distance error (default 1/0.3, the chapter's)",
    )
    s.add_argument(
        "--w-time",
        dest="w_time",
        type=positive_float,
        default=0.1,
        help="cost per frame of time error (default 1/10, the chapter's)",
    )
    s.add_argument(
        "--solver",
        choices=["label", "milp"],
        default="label",
        help="exact label search (default) or the integer program on HiGHS",
    )
    add_output_options(s, what="store/, NAME.glb, NAME.usdc, animation.mp4, path.png, report.json")
    s.add_argument("--name", default="synthesis", help="name of the synthesized sequence (default synthesis)")
    add_video_options(s)
    add_graph_options(s)
    s.add_argument(
        "--4dvt",
        dest="four_dvt",
        action="store_true",
        help="also animation_4dvt.mp4: the new motion in its sources' own multi-view video (4D Video "
        "Textures; the studio's sequences without a capture get one of the frames shown)",
    )
    add_camera_option(s, default=None, what="a view that follows and swings around the character")
    add_json_option(s)
    s.set_defaults(ordered=None)
    return s


def request_from(args):
    """The :class:`~surfanim.app.synthesize.SynthesisRequest` the options ask for."""
    from surfanim.app.synthesize import SynthesisRequest
    from surfanim.synthesis.plan import intervals_from_options

    keys, intervals = intervals_from_options(args.ordered)
    return SynthesisRequest(
        tuple(keys),
        tuple(intervals),
        args.output,
        w_dist=args.w_dist,
        w_time=args.w_time,
        solver=args.solver,
        name=args.name,
        video=not args.no_video,
        width=args.width,
        height=args.height,
        replace=args.replace,
        four_dvt=args.four_dvt,
        camera=args.camera,
    )


def run(args) -> int:
    """Synthesize the motion through the ``--key`` frames into the result folder ``-o``."""
    from surfanim.app.synthesize import run_synthesis
    from surfanim.cli.graph import build
    from surfanim.data.store import Store
    from surfanim.files import check_output
    from surfanim.synthesis.database import check_keys
    from surfanim.wording import folder, plural

    request = request_from(args)
    check_output(request.out, request.replace)  # before the graph: a mistake costs nothing
    check_keys(Store.open(args.database), list(request.keys))  # a frame outside its sequence costs nothing either
    store, graph, _ = build(args, say_stages=False)  # the graph options of `surfanim graph` apply here too
    # A target out of reach is said even with -q.
    result = run_synthesis(
        store, request, graph=graph, log=quiet_log(args), warn=lambda line: print(line, file=sys.stderr)
    )
    plan, c = result.plan, result.plan.cost
    human(args)(
        f"{request.name}: {plural(plan.frames, 'frame')}, {plan.distance:.2f} m planned "
        f"({result.distance_measured:.2f} m measured), {plural(len(result.blends), 'transition')}, "
        f"cost {c['total']:.4f} (transitions {c['transition']:.4f}, distance {c['distance']:.4f}, "
        f"time {c['time']:.4f}) -> {folder(args.output)}"
    )
    emit_json(args, result.to_json())
    return 0
