"""``surfanim info``: describe a database."""

from __future__ import annotations


def add_parser(sub, parents):
    """Declare ``surfanim info``: describe a database."""
    s = sub.add_parser("info", parents=parents, help="describe a database")
    s.add_argument("database", metavar="DB")
    s.add_argument("--json", action="store_true", help="machine-readable output")
    return s


def run(args) -> int:
    """Print a database's sequences and cached results (as JSON with ``--json``); a sequence
    whose root moves slower than 0.05 m/s is marked ``in place``."""
    import json

    from surfanim.data.store import Store
    from surfanim.wording import plural

    store = Store.open(args.database)
    info = store.describe()
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    seqs = info["sequences"]
    print(
        f"{info['path']}: {plural(len(seqs), 'sequence')}, {plural(info['frames'], 'frame')}, "
        f"units {info['units']}, {info['up_axis']} up, shared topology: {'yes' if info['shared_topology'] else 'no'}"
    )
    # The name column fits the longest name: a name is printed whole, so it can be pasted back
    # into --sequence or --key.
    w = max([len("sequence"), *(len(s["name"]) for s in seqs)])
    print(
        f"{'sequence':{w}s} {'frames':>6s} {'verts':>7s} {'faces':>7s} {'fps':>5s} {'secs':>6s} {'dist m':>7s} "
        f"{'m/s':>5s}  topology  bounds (m)"
    )
    for s in seqs:
        lo, hi = s["bounds"]
        print(
            f"{s['name']:{w}s} {s['frames']:6d} {s['vertices']:7d} {s['faces']:7d} {s['fps']:5g} "
            f"{s['duration']:6.2f} {s['distance']:7.2f} {s['distance'] / s['duration']:5.2f}  "
            f"{'4D' if s['consistent_topology'] else '3D':8s}  "
            f"[{lo[0]:.2f} {lo[1]:.2f} {lo[2]:.2f}]..[{hi[0]:.2f} {hi[1]:.2f} {hi[2]:.2f}]"
            + ("  in place" if s["in_place"] else "")
        )
    made = store.manifest.get("metadata", {}).get("studio", {}).get("reconstruct")
    if made:
        print(
            f"3D video reconstructed at {made['voxel']:g} m voxels (noise {made['noise']:g} m, "
            f"{plural(made['holes'], 'hole')} a frame) from the studio's performance: "
            "each vertex's closest true surface point is stored (truth-<sequence>)"
        )
    registered = store.manifest.get("metadata", {}).get("registration")
    if registered:
        _say_registration(registered)
    if any(s["in_place"] is None for s in seqs):
        print("note: this store predates the root distance: re-ingest to measure it and mark in-place clips")
    if info["derived"]:
        print(f"cached results: {', '.join(info['derived'])}")
    return 0


def _say_registration(registered: dict) -> None:
    """The residuals of a registered store (``surfanim register``) and its flagged frames."""
    from surfanim.wording import plural

    per = registered["sequences"]
    means = [m for s in per.values() for m in s["residual_mean"]]
    worst = max((p for s in per.values() for p in s["residual_p95"]), default=0.0)
    flagged = {n: s["flagged"] for n, s in per.items() if s["flagged"]}
    print(
        f"registered onto one template of {registered['template_vertices']} vertices: residual "
        f"{1000 * sum(means) / max(len(means), 1):.1f} mm mean, {1000 * worst:.1f} mm p95 at worst; "
        + (
            "flagged frames (over the bound): " + "; ".join(f"{n} {', '.join(map(str, f))}" for n, f in flagged.items())
            if flagged
            else f"no frame over the bound ({plural(len(means), 'frame')})"
        )
    )
