"""``surfanim spaces``: a starting spaces file for ``play --spaces``, measured from the database."""

from __future__ import annotations

from surfanim.cli.options import quiet_log


def add_parser(sub, parents):
    """Declare ``surfanim spaces``: write a starting spaces file measured from the database."""
    s = sub.add_parser(
        "spaces",
        parents=parents,
        help="write a starting spaces file (4D Parametric Motion Graph) measured from the database",
        description="Measures every 4D sequence (cycle, root speed and turn rate, in place or not, "
        "foot-sliding speed of in-place clips, jump rise) and writes a layout for `play --spaces`: an idle "
        "space, a speed space of the locomotion cycles (annotated speeds for in-place clips), a direction "
        "space of turning cycles, one clip space per other action, and links. The file says what was "
        "measured; edit it, then `surfanim play DB --spaces FILE`. See docs/parametric.md.",
        epilog="example: surfanim spaces robot -o spaces.json && surfanim play robot --spaces spaces.json",
    )
    s.add_argument("database", metavar="DB")
    s.add_argument("-o", "--output", required=True, metavar="JSON", help="the spaces file to write")
    s.add_argument("--replace", action="store_true", help="overwrite the file if it exists")
    s.add_argument("--json", action="store_true", help="also print the layout on stdout")
    return s


def run(args) -> int:
    """Measure the database and write the spaces file."""
    import sys

    from surfanim.app.spaces import SpacesRequest, run_spaces
    from surfanim.data.store import Store

    result = run_spaces(Store.open(args.database), SpacesRequest(args.output, replace=args.replace))
    log = quiet_log(args)
    for note in result.notes:  # what the user should check: shown even with -q
        print(f"note: {note}", file=sys.stderr)
    spaces = result.layout["spaces"]
    for name, d in spaces.items():
        what = d.get("parameter") or ", ".join(f"{k} {v}" for k, v in d.get("parameters", {}).items()) or "-"
        kind = "cycle" if d.get("cyclic", True) else "clip"
        log(f"{name}: {', '.join(d['sources'])} ({kind}; {what})")
    log(f"-> {result.request.output} ({len(spaces)} spaces, {len(result.layout['links'])} links)")
    if args.json:
        print(result.text())
    return 0
