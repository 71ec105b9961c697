"""``surfanim register``: 3D video of one character onto one template (4D video, a new store)."""

from __future__ import annotations

from surfanim.cli.options import add_json_option, emit_json, human, quiet_log


def add_parser(sub, parents):
    """Declare ``surfanim register``: per-frame reconstructions onto one template."""
    s = sub.add_parser(
        "register",
        parents=parents,
        help="register 3D video (a mesh per frame) onto one template: 4D video in a new store",
        description="Deforms one template onto every frame of a character (an embedded deformation graph, "
        "coarse to fine, then Laplacian detail), visiting the frames along a minimum spanning tree of their "
        "shape similarity so that each starts from its most similar registered frame; writes the sequences, "
        "one connectivity for all, to a new store with each frame's fit residual. See docs/guide.md, "
        "'From per-frame reconstructions (3D video)'.",
        epilog="example: surfanim register recon --template-frame walk:0 -o registered",
    )
    s.add_argument("database", metavar="DB")
    s.add_argument("-o", "--output", required=True, metavar="OUT", help="the new store (never DB itself)")
    s.add_argument("--character", help="whose sequences (default: the one character of DB)")
    t = s.add_mutually_exclusive_group()
    t.add_argument("--template", metavar="MESH", help="an OBJ/PLY of the performer to deform (its uv and texture kept)")
    t.add_argument(
        "--template-frame",
        dest="template_frame",
        metavar="SEQ:FRAME",
        help="a frame of the character to deform (default: the first frame of its first sequence)",
    )
    s.add_argument("--replace", action="store_true", help="overwrite OUT if it exists")
    add_json_option(s, what="per sequence its residuals and flagged frames")
    return s


def run(args) -> int:
    """Register the character's sequences into ``--output``."""
    import sys

    from surfanim.app.register import RegisterRequest, run_register
    from surfanim.data.store import Store
    from surfanim.errors import InputError
    from surfanim.synthesis.plan import parse_key
    from surfanim.wording import plural

    frame = None
    if args.template_frame is not None:
        try:
            frame = parse_key(args.template_frame)
        except InputError:
            raise InputError(
                f"--template-frame {args.template_frame!r}: expected SEQUENCE:FRAME, e.g. walk:0"
            ) from None
    request = RegisterRequest(
        args.output, character=args.character, template=args.template, template_frame=frame, replace=args.replace
    )
    result = run_register(
        Store.open(args.database), request, log=quiet_log(args), warn=lambda line: print(line, file=sys.stderr)
    )
    say = human(args)
    for r in result.sequences:
        j = r.to_json()
        say(
            f"{r.name}: {plural(r.frames, 'frame')}, residual {1000 * j['residual_mean']:.1f} mm mean, "
            f"{1000 * j['residual_p95_max']:.1f} mm p95 at worst" + (f", {len(r.flagged)} flagged" if r.flagged else "")
        )
    say(
        f"-> {args.output} ({plural(len(result.sequences), 'sequence')} of {result.template_vertices} vertices, "
        f"{result.frames / max(result.seconds, 1e-9):.1f} frames/s)"
    )
    emit_json(args, result.to_json())
    return 0
