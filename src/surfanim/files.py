"""Writing outputs so that they are whole or absent: every file is written under a hidden
name beside its target (:func:`partial_path`), flushed, checked from its own bytes
(:func:`surfanim.verify.check_written`) and renamed into place; folders are staged the same way
(:func:`staged_folder`); leftovers of killed writers go (:func:`clean_partials`); a full disk
is one line (:func:`write_failed`). And the checks of output names and folders every command
makes before any work (:func:`check_name`, :func:`check_output`).

The bottom layer: it imports nothing of surfanim but errors, processes and verify, so every
writer can use it (the result folders of :mod:`surfanim.outputs` are built on it).
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import shutil
import unicodedata
from collections.abc import Iterator
from pathlib import Path

from surfanim.errors import InputError, OutputError

__all__ = [
    "WRITE_ERRORS",
    "atomic_file",
    "check_name",
    "check_output",
    "clean_partials",
    "finish_file",
    "partial_path",
    "staged_folder",
    "write_failed",
]


def check_output(out: Path, replace: bool, *, remedy: str = "use --replace to overwrite it") -> None:
    """Refuse an output folder that exists and is not empty, unless ``replace``: the one
    wording of that refusal.

    Parameters
    ----------
    out : Path
        The result folder asked for.
    replace : bool
        Allow an existing ``out`` (it is replaced when the new folder is complete).
    remedy : str
        What the user can do, ending the message.

    Raises
    ------
    InputError
        ``out`` is a file, or a folder with something in it, and ``replace`` is False.
    """
    if out.exists() and not replace and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"{out}: exists and is not an empty folder; {remedy}")


def check_name(name: str, option: str = "--name") -> str:
    """A sequence name that is also a plain file name (the result files are named after it).

    Parameters
    ----------
    name : str
        The name to check.
    option : str
        The option it came from, named in the error.

    Returns
    -------
    str
        ``name``, unchanged.

    Raises
    ------
    InputError
        ``name`` is empty, ``.``/``..``, or holds a path separator, NUL or a control
        character (tab, newline, an invisible format character).
    """
    if not name or name in (".", "..") or any(c in name for c in "/\\\0"):
        raise InputError(f"{option} {name!r}: must be a plain file name")
    odd = next((c for c in name if unicodedata.category(c) in _CONTROL), None)
    if odd is not None:  # a tab or newline breaks USD prim names, terminals and every log line
        raise InputError(f"{option} {name!r}: holds the control character {odd!r}; use letters, digits, - or _")
    return name


# Unicode categories of characters a name may not hold: controls (tab, newline, ESC), format
# characters (invisible: zero-width joiners, bidi overrides), line and paragraph separators.
_CONTROL = frozenset({"Cc", "Cf", "Zl", "Zp"})


# Every output is first written under this name beside its target: the writer's pid tells a
# later run whether the writer is still alive or its leftover can go.
_PARTIAL = re.compile(r"^\.partial-(?P<pid>\d+)-[0-9a-f]{8}-.")


def partial_path(target: str | Path) -> Path:
    """The temporary name an output is written under before it is renamed to ``target``.

    Hidden, beside it (same file system, so the rename is atomic), with the writer's pid (so
    :func:`clean_partials` can tell a dead writer's leftover) and the target's suffix (ffmpeg
    and matplotlib pick the format by it).

    Parameters
    ----------
    target : str or Path
        The output's final path.

    Returns
    -------
    Path
        ``.partial-PID-RANDOM-NAME`` in ``target``'s folder.
    """
    target = Path(target)
    return target.parent / f".partial-{os.getpid()}-{secrets.token_hex(4)}-{target.name}"


def clean_partials(folder: str | Path) -> list[Path]:
    """Remove the leftovers of writers that died in ``folder`` (killed mid-write).

    Returns
    -------
    list of Path
        What was removed: ``partial_path`` names whose writer process is gone.
    """
    from surfanim.processes import pid_alive

    removed: list[Path] = []
    folder = Path(folder)
    if not folder.is_dir():
        return removed
    for p in folder.iterdir():
        m = _PARTIAL.match(p.name)
        if m is None or pid_alive(int(m["pid"])):
            continue
        shutil.rmtree(p, ignore_errors=True) if p.is_dir() and not p.is_symlink() else p.unlink(missing_ok=True)
        removed.append(p)
    return removed


@contextlib.contextmanager
def atomic_file(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write one output file at; on success it replaces ``target``
    (flushed to disk first), on failure or interruption it goes and ``target`` is untouched.

    Nested, several files are all or nothing up to the renames at the end: write them all
    inside, and a failure in any leaves none.

    Raises
    ------
    InputError
        ``target`` is a folder, or its folder does not exist.
    """
    target = Path(target)
    if target.is_dir():
        raise InputError(f"{target}: is a folder; give a file name")
    if not target.parent.is_dir():
        raise InputError(f"{target}: no such folder {target.parent}")
    clean_partials(target.parent)
    tmp = partial_path(target)
    try:
        try:
            yield tmp
            if tmp.exists():
                finish_file(tmp, target)
        except OSError as exc:
            if exc.errno not in WRITE_ERRORS:
                raise
            raise write_failed(target, exc) from exc
    finally:
        tmp.unlink(missing_ok=True)


# What a write to a full or failing disk raises (a file-size limit, EFBIG, reads the same).
WRITE_ERRORS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO})


def write_failed(target: Path, exc: OSError) -> OutputError:
    """The one-line error for an output that could not be written (its old file is kept)."""
    kept = "the previous file is kept" if target.exists() else "nothing was written"
    return OutputError(f"{target}: could not be written ({exc.strerror or exc}); {kept}")


def finish_file(tmp: Path, target: Path) -> None:
    """Flush ``tmp``, check it from its own bytes (:func:`~surfanim.verify.check_written`)
    and rename it to ``target``; a damaged file raises and ``target`` is left as it was."""
    from surfanim.verify import check_written, sync_file

    sync_file(tmp)
    try:
        check_written(tmp, str(target))
    except OutputError as exc:
        kept = "the previous file is kept" if target.exists() else "nothing was written"
        raise OutputError(f"{exc}; {kept}") from None
    os.replace(tmp, target)


@contextlib.contextmanager
def staged_folder(out: Path) -> Iterator[Path]:
    """Yield an empty folder beside ``out``; on success it replaces ``out``, on failure it goes.

    Parameters
    ----------
    out : Path
        The folder to make (or replace: a file or folder there is removed on success).

    Yields
    ------
    Path
        The hidden staging folder (a :func:`partial_path` beside ``out``).
    """
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_partials(out.parent)
    staging = partial_path(out)
    try:
        staging.mkdir()
        yield staging
        if out.exists():
            shutil.rmtree(out) if out.is_dir() else out.unlink()
        staging.rename(out)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
