"""``surfanim warm``: compile the pipeline's numba kernels into their cache, once after installing."""

from __future__ import annotations


def add_parser(sub, parents):
    """Declare ``surfanim warm``."""
    return sub.add_parser(
        "warm",
        parents=parents,
        help="compile the numba kernels now (once after installing)",
        description="Compile the numba kernels (path search, histograms, similarity, transitions, blends) into "
        "their cache, so the first runs do not spend ~35 s compiling them. `make` runs it after installing.",
    )


def run(args) -> int:
    """Compile the kernels (``surfanim.warm.compile_all``) and say how long each group took
    (on stderr, unless ``-q``)."""
    from surfanim.cli.options import quiet_log
    from surfanim.warm import compile_all

    log = quiet_log(args)
    seconds = compile_all(log=log)
    log(f"kernels compiled and cached ({sum(seconds.values()):.1f} s)")
    return 0
