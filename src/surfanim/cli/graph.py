"""``surfanim graph``: build the Surface Motion Graph (every stage cached in the store)."""

from __future__ import annotations

from surfanim.cli.options import add_graph_options, human
from surfanim.wording import plural


def add_parser(sub, parents):
    """Declare ``surfanim graph``: build the Surface Motion Graph."""
    s = sub.add_parser(
        "graph",
        parents=parents,
        help="build the Surface Motion Graph",
        description="Shape histograms, similarity matrix and transitions of a database; each stage "
        "is cached in the store and reused while its data and parameters are unchanged.",
    )
    s.add_argument("database", metavar="DB")
    add_graph_options(s)
    s.add_argument(
        "--plot", metavar="DIR", help="write the similarity matrix and graph pictures (PNG, SVG) and graph.json"
    )
    s.add_argument(
        "--json",
        action="store_true",
        help="print the graph as JSON on stdout (what --plot's graph.json holds); the usual lines go to stderr",
    )
    s.add_argument("--show", type=int, default=15, help="cheapest transitions to list (default 15)")
    return s


def build(args, *, say_stages: bool = True):
    """The graph of ``args.database`` with the options of :func:`add_graph_options`.

    Says on stderr which stages were reused (unless ``-q``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``graph``, ``similarity`` or ``synthesize``.
    say_stages : bool
        Say on stderr which stages were reused or computed.

    Returns
    -------
    store : Store
    graph : SurfaceMotionGraph
    similarity : zarr.Group
        ``dist (N, N) float32`` and ``shift (N, N) int16``.

    Raises
    ------
    StoreError
        ``args.database`` is not a store.
    InputError, ParameterError
        As :func:`~surfanim.graph.build.build_graph`, or an option value out of range.
    """
    import sys

    from surfanim.data.store import Store
    from surfanim.graph.build import build_graph
    from surfanim.graph.transitions import TransitionParams
    from surfanim.shape.histogram import HistogramParams

    hist = HistogramParams(shells=args.shells, theta=args.theta, phi=args.phi, sub=args.sub, voxel=args.voxel)
    trans = TransitionParams(
        L_min=args.L_min,
        L_max=args.L_max,
        top=args.top,
        min_gap=args.min_gap,
        normalise=args.normalise,
        floor=args.floor,
        max_cost=args.max_cost,
        max_relative=args.max_relative,
        across_characters=args.across_characters,
    )
    store = Store.open(args.database)
    graph, sim, stages = build_graph(
        store, histogram=hist, transitions=trans, scheduler=args.scheduler, block=args.block
    )
    if getattr(args, "sequences", None):
        graph = graph.subset([n for n in args.sequences.split(",") if n])
    if say_stages and not args.quiet:
        for s in stages:  # the "graph" stage finds the transitions
            print(
                f"{'transitions' if s.kind == 'graph' else s.kind}: {'reused from the store' if s.cached else f'computed in {s.seconds:.1f} s'}",
                file=sys.stderr,
            )
    return store, graph, sim


def run(args) -> int:
    """Build (or reuse) the graph, then list its cheapest transitions, print it as JSON or plot it.


    Raises
    ------
    InputError
        ``--show`` is negative.
    """
    import sys

    import numpy as np

    from surfanim.errors import InputError

    if args.show < 0:
        raise InputError("--show must not be negative")
    store, graph, sim = build(args)
    if args.plot:
        from pathlib import Path

        from surfanim.graph.plots import plot_graph, plot_similarity

        out = Path(args.plot)
        paths = plot_similarity(sim["dist"], graph, out) + plot_graph(graph, out)
        from surfanim.files import atomic_file

        with atomic_file(out / "graph.json") as tmp:
            tmp.write_text(graph.to_json())
        print(f"pictures -> {', '.join(str(p) for p in paths)}", file=sys.stderr)
    say = human(args)
    loops = sum(t.is_loop for t in graph.transitions)
    say(
        f"{store.path}: {plural(len(graph.sequences), 'sequence')}, {plural(len(graph.transitions), 'transition')} "
        f"({plural(loops, 'loop')})"
    )
    cyclic = [f"{s['name']} ({s['cycle']})" for s in graph.sequences if s.get("cycle")]
    if cyclic:
        say(f"  loop end to start (period in frames): {', '.join(cyclic)}")
    for t in sorted(graph.transitions, key=lambda t: t.cost)[: args.show]:
        say(f"  {t.source}:{t.m} -> {t.target}:{t.n}  L={t.L}  cost={t.cost:.5f}  angle={np.degrees(t.angle):+.0f} deg")
    if args.json:
        print(graph.to_json())
    return 0
