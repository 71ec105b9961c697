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
    import json
    import sys
    from pathlib import Path

    from surfanim.data.store import Store
    from surfanim.errors import InputError
    from surfanim.files import atomic_file
    from surfanim.parametric.build import validate_layout
    from surfanim.parametric.suggest import suggest_for_store
    from surfanim.progress import bar

    out = Path(args.output)
    if out.exists() and not args.replace:
        raise InputError(f"{out} exists (give --replace to overwrite it)")
    store = Store.open(args.database)
    with bar(len(store.sequence_names), "measuring", unit="sequence") as step:
        layout, notes = suggest_for_store(store, progress=step)
    layout = {"$schema": "https://surfanim.org/schemas/spaces.schema.json", **layout}
    validate_layout(layout, str(out))  # what is written is what play accepts
    text = json.dumps(layout, indent=2, allow_nan=False)  # strict JSON: what was not measured is null
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(out) as tmp:
        tmp.write_text(text + "\n")
    log = quiet_log(args)
    for note in notes:  # what the user should check: shown even with -q
        print(f"note: {note}", file=sys.stderr)
    for name, d in layout["spaces"].items():
        what = d.get("parameter") or ", ".join(f"{k} {v}" for k, v in d.get("parameters", {}).items()) or "-"
        kind = "cycle" if d.get("cyclic", True) else "clip"
        log(f"{name}: {', '.join(d['sources'])} ({kind}; {what})")
    log(f"-> {out} ({len(layout['spaces'])} spaces, {len(layout['links'])} links)")
    if args.json:
        print(text)
    return 0
