"""``surfanim warm``: compile the path search's numba kernels into their cache, once after installing."""

from __future__ import annotations


def add_parser(sub, parents):
    """Declare ``surfanim warm``."""
    return sub.add_parser(
        "warm",
        parents=parents,
        help="compile the path search's kernels now (once after installing)",
        description="Compile the label search's numba kernels into their cache, so the first synthesis "
        "does not spend ~20 s compiling them. `make` runs it after installing.",
    )


def run(args) -> int:
    """Compile the kernels (``surfanim.solvers.label.compile_kernels``) and say how long it took
    (on stderr, unless ``-q``)."""
    from surfanim.cli.options import quiet_log
    from surfanim.solvers.label import compile_kernels

    quiet_log(args)(f"path search kernels compiled and cached ({compile_kernels():.1f} s)")
    return 0
