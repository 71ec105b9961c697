"""The ``surfanim`` command: one module per subcommand.

Each command module has ``add_parser(subparsers, parents)``, which declares its options, and
``run(args) -> int``, which calls the library: the module parses, the library decides and does.
Every :class:`~surfanim.errors.SurfanimError` becomes one line on stderr and exit status 2;
``--verbose`` (before or after the subcommand) shows the traceback as well.
"""

from __future__ import annotations

import argparse
import re
import sys

from surfanim.cli import (
    blend,
    capture,
    demo,
    export,
    graph,
    info,
    ingest,
    play,
    register,
    render,
    similarity,
    spaces,
    studio,
    synthesize,
    view,
    warm,
)
from surfanim.cli.options import common_parent
from surfanim.errors import ParameterError, SurfanimError

__all__ = ["EXIT_ERROR", "build_parser", "main"]

EXIT_ERROR = 2

#: The subcommands, in the order ``surfanim --help`` lists them.
COMMANDS = (
    studio,
    ingest,
    register,
    info,
    export,
    render,
    graph,
    similarity,
    blend,
    synthesize,
    spaces,
    play,
    view,
    capture,
    demo,
    warm,
)


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line, like every other error (no usage block)."""

    def error(self, message: str):
        self.exit(EXIT_ERROR, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``surfanim`` parser, with one subcommand per module of ``COMMANDS``.

    Returns
    -------
    ArgumentParser
        Each subcommand's ``func`` default is its module's ``run``.
    """
    from surfanim import __version__

    p = _Parser(
        prog="surfanim",
        parents=[common_parent(top_level=True)],
        description="Surface-based character animation from 4D video.",
    )
    p.add_argument("--version", action="version", version=f"surfanim {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True, parser_class=_Parser)
    parent = common_parent(top_level=False)
    for command in COMMANDS:
        command.add_parser(sub, [parent]).set_defaults(func=command.run)
    return p


def _option_names(parser: argparse.ArgumentParser, command: str) -> dict[str, str]:
    """``dest -> --option`` of one subcommand (to print a library parameter as its option)."""
    assert parser._subparsers is not None
    for action in parser._subparsers._group_actions:  # the one subparsers action
        assert isinstance(action, argparse._SubParsersAction)
        sub = action.choices.get(command)
        if sub is not None:
            return {a.dest: max(a.option_strings, key=len) for a in sub._actions if a.option_strings}
    return {}


def _message(exc: Exception, parser: argparse.ArgumentParser, command: str) -> str:
    text = str(exc)
    if isinstance(exc, ParameterError):
        options = _option_names(parser, command)
        for name in exc.names:
            if name in options:  # its first mention: the word may recur as a plain word
                text = re.sub(rf"\b{re.escape(name)}\b", options[name], text, count=1)
    return text


def main(argv: list[str] | None = None) -> int:
    """Run the ``surfanim`` command line.

    A :class:`~surfanim.errors.SurfanimError` or an ``OSError`` becomes one line on stderr
    (with its traceback under ``--verbose``).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: the command's, ``EXIT_ERROR`` (2) on an error, 130 when interrupted.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    from surfanim.progress import set_enabled

    set_enabled(not args.quiet)
    try:
        return args.func(args)
    except SurfanimError as exc:
        if args.verbose:
            import traceback

            traceback.print_exc()
        print(f"surfanim {args.command}: error: {_message(exc, parser, args.command)}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"surfanim {args.command}: interrupted; nothing half-written was kept", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `surfanim graph DB --json | head`
        sys.stderr.close()
        return 0
    except OSError as exc:  # unreadable input, unwritable output, a folder where a file was expected
        if args.verbose:
            import traceback

            traceback.print_exc()
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"surfanim {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_ERROR
