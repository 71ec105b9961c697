"""Option types and option groups shared by several commands: one place for each.

Values are checked by ``type=`` validators at parse time (argparse prints the one-line usage
error); what needs the data to check (a sequence name, a key-frame) is checked by the stage.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = [
    "add_graph_options",
    "add_json_option",
    "add_output_options",
    "add_video_options",
    "common_parent",
    "emit_json",
    "even_size",
    "human",
    "non_negative_float",
    "positive_float",
    "positive_int",
    "quiet_log",
]


def _number(kind: Callable, text: str, what: str):
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not {what}: {text!r}") from None


def positive_float(text: str) -> float:
    """A float > 0 and finite (an argparse ``type=``).

    Raises
    ------
    argparse.ArgumentTypeError
        ``text`` is not a number, or not positive and finite.
    """
    value = _number(float, text, "a number")
    if not value > 0 or value == math.inf:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def non_negative_float(text: str) -> float:
    """A float >= 0 and finite (an argparse ``type=``).

    Raises
    ------
    argparse.ArgumentTypeError
        ``text`` is not a number, or negative or not finite.
    """
    value = _number(float, text, "a number")
    if not (value >= 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a non-negative number, got {text}")
    return value


def positive_int(text: str) -> int:
    """An integer > 0 (an argparse ``type=``).

    Raises
    ------
    argparse.ArgumentTypeError
        ``text`` is not an integer, or not positive.
    """
    value = _number(int, text, "an integer")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def even_size(text: str) -> int:
    """A video side: an even number of pixels >= 16, as H.264 needs (an argparse ``type=``).

    Raises
    ------
    argparse.ArgumentTypeError
        ``text`` is not a positive integer, or odd or below 16.
    """
    value = positive_int(text)
    if value % 2 or value < 16:
        raise argparse.ArgumentTypeError(f"must be an even number of pixels >= 16 (H.264), got {text}")
    return value


def common_parent(*, top_level: bool) -> argparse.ArgumentParser:
    """``-v`` and ``-q``, accepted before and after the subcommand.

    The subcommands' copies default to ``SUPPRESS`` so that a flag given before the
    subcommand is not reset to False by the subparser's own default.

    Parameters
    ----------
    top_level : bool
        The copy for the ``surfanim`` parser itself (defaults False) or for a subcommand.

    Returns
    -------
    ArgumentParser
        A parent parser (no ``-h``).
    """
    parent = argparse.ArgumentParser(add_help=False)
    default = False if top_level else argparse.SUPPRESS
    parent.add_argument("-v", "--verbose", action="store_true", default=default, help="show tracebacks on errors")
    parent.add_argument("-q", "--quiet", action="store_true", default=default, help="no progress bars or notes")
    return parent


def quiet_log(args) -> Callable[[str], None]:
    """Where notes go: stderr, or nowhere with ``-q``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``quiet``).

    Returns
    -------
    callable
        ``log(message)``.
    """
    import sys

    if args.quiet:
        return lambda msg: None
    return lambda msg: print(msg, file=sys.stderr)


def add_json_option(p: argparse.ArgumentParser, *, what: str = "the report (what report.json holds)") -> None:
    """``--json`` of the commands that report: the report on stdout, the human lines on stderr.

    Parameters
    ----------
    p : ArgumentParser
        The command's parser.
    what : str
        What is printed, for the help.
    """
    p.add_argument("--json", action="store_true", help=f"print {what} as JSON on stdout; the usual lines go to stderr")


def human(args) -> Callable[[str], None]:
    """Where a command's summary lines go: stdout, or stderr with ``--json`` (stdout is the JSON's).

    Unlike :func:`quiet_log` they are not silenced by ``-q``: they are the command's answer.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``json``, absent for a command without ``--json``).

    Returns
    -------
    callable
        ``say(line)``.
    """
    import sys

    stream = sys.stderr if getattr(args, "json", False) else sys.stdout
    return lambda line: print(line, file=stream)


def emit_json(args, report) -> None:
    """Print ``report`` on stdout as JSON when ``--json`` was given (numpy scalars and records
    converted as in ``report.json``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``json``).
    report : dict
        The command's report.
    """
    if getattr(args, "json", False):
        import json

        from surfanim.outputs import json_default

        print(json.dumps(report, indent=1, default=json_default))


def camera_option(text: str) -> str:
    """``--camera``: ``follow``, ``fixed``, ``orbit``, or a JSON camera path file."""
    from pathlib import Path

    if text in ("follow", "fixed", "orbit"):
        return text
    if text.lower().endswith(".json"):
        if not Path(text).is_file():
            raise argparse.ArgumentTypeError(f"no camera path file {text!r}")
        return text
    raise argparse.ArgumentTypeError(f"expected follow, fixed, orbit or a .json camera path, got {text!r}")


def add_camera_option(p: argparse.ArgumentParser, *, default: str | None, what: str) -> None:
    """``--camera`` of the commands that render (render, and the 4D Video Textures outputs).

    Parameters
    ----------
    p : ArgumentParser
        The command's parser.
    default : str or None
        The default mode; None: the command's own viewpoint (said in ``what``).
    what : str
        The default, in words, for the help.
    """
    p.add_argument(
        "--camera",
        type=camera_option,
        default=default,
        metavar="MODE|PATH.json",
        help="follow, fixed, orbit, or a JSON camera path "
        '({"keys": [{"t": s, "eye": [x, y, z], "target": [x, y, z]}], "fovy_deg": 35}); ' + f"default {what}",
    )


def add_video_options(p: argparse.ArgumentParser, *, width: int = 640, height: int = 480) -> None:
    """``--width`` and ``--height`` of the commands that render video (even pixels >= 16).

    Parameters
    ----------
    p : ArgumentParser
        The command's parser.
    width, height : int
        The defaults, pixels.
    """
    p.add_argument("--width", type=even_size, default=width, help=f"video width in pixels (default {width})")
    p.add_argument("--height", type=even_size, default=height, help=f"video height in pixels (default {height})")


def add_output_options(p: argparse.ArgumentParser, *, what: str) -> None:
    """``-o DIR``, ``--no-video`` and ``--replace`` of the commands that write a result folder.

    Parameters
    ----------
    p : ArgumentParser
        The command's parser.
    what : str
        What the folder holds, for ``-o``'s help.
    """
    p.add_argument("-o", "--output", required=True, metavar="DIR", help=f"result folder ({what})")
    p.add_argument("--no-video", action="store_true", help="skip animation.mp4")
    p.add_argument("--replace", action="store_true", help="overwrite -o if it is not empty")


def add_graph_options(p: argparse.ArgumentParser) -> None:
    """The shape histogram, transition and computation options of ``graph`` and ``similarity``.

    Their values are checked by :class:`~surfanim.shape.histogram.HistogramParams` and
    :class:`~surfanim.graph.transitions.TransitionParams`, where the library's users meet
    the same checks.

    Parameters
    ----------
    p : ArgumentParser
        The command's parser.
    """
    g = p.add_argument_group("shape histograms")
    g.add_argument("--shells", type=int, default=5, help="radial shells (default 5)")
    g.add_argument("--theta", type=int, default=10, help="polar bins (default 10)")
    g.add_argument("--phi", type=int, default=20, help="azimuth bins about the vertical (default 20)")
    g.add_argument("--sub", type=int, default=2, help="rotation search steps per azimuth bin (default 2: 9 degrees)")
    g.add_argument("--voxel", type=float, help="voxel size in metres (default: the database's radius / 40)")
    g = p.add_argument_group("transitions")
    g.add_argument(
        "--L-min", dest="L_min", type=int, default=2, help="shortest blend half-length in frames (default 2)"
    )
    g.add_argument("--L-max", dest="L_max", type=int, default=10, help="longest blend half-length (default 10)")
    g.add_argument("--top", type=int, default=4, help="transitions kept per ordered pair of sequences (default 4)")
    g.add_argument("--min-gap", type=int, default=10, help="shortest loop within a sequence, frames (default 10)")
    g.add_argument("--floor", type=int, default=10, help="transitions kept out of each sequence at least (default 10)")
    g.add_argument("--max-cost", type=positive_float, help="no transition costs more than this")
    g.add_argument(
        "--max-relative",
        type=positive_float,
        metavar="K",
        help="no transition costs more than K x the median loop cost",
    )
    g.add_argument(
        "--across-characters",
        action="store_true",
        help="allow transitions between different characters (connectivity, or height for 3D video)",
    )
    g.add_argument(
        "--normalise",
        choices=["mean", "sum"],
        default="mean",
        help="distortion as a weighted mean over the blend (default) or the chapter's raw sum",
    )
    g.add_argument(
        "--sequences",
        metavar="A,B,C",
        help="only these sequences and the transitions among them (the stages stay those of the whole database)",
    )
    g = p.add_argument_group("computation")
    g.add_argument(
        "--scheduler",
        default="threads",
        help="'threads' (dask, local threads; default), 'local' (no dask) or a dask.distributed address",
    )
    g.add_argument("--block", type=int, default=1024, help="similarity block size = store chunk (default 1024)")


def frame_rate(text: str) -> float:
    """A ``--fps`` value: positive and at most ``tolerances.MAX_FPS``.

    Raises
    ------
    argparse.ArgumentTypeError
        When ``text`` is not such a number.
    """
    from surfanim.tolerances import MAX_FPS

    value = positive_float(text)
    if value > MAX_FPS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_FPS:g} frames per second, got {text}")
    return value
