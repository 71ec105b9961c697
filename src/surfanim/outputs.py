"""Result folders: what ``synthesize -o``, ``play --script -o`` and ``blend -o`` write.

Every result folder has one layout::

    OUT/store/        a database store holding the new sequence (``surfanim info OUT/store``)
    OUT/NAME.glb      the sequence for any glTF viewer
    OUT/NAME.usdc     the sequence for USD tools (with the 'usd' extra)
    OUT/animation.mp4 the sequence rendered, camera following (unless --no-video)
    OUT/*.png         the stage's pictures
    OUT/report.json   what was asked, what was achieved, timings; lists the other files

The folder is checked before any work (:func:`check_output`), assembled in a hidden sibling
and renamed into place only when complete (:func:`result_folder`), so a failure or Ctrl-C
leaves nothing half-written at ``OUT``.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import secrets
import shutil
import time
import unicodedata
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from surfanim.errors import InputError, OutputError, SurfanimError

__all__ = [
    "ResultFolder",
    "atomic_file",
    "check_name",
    "check_output",
    "clean_partials",
    "finish_file",
    "json_default",
    "partial_path",
    "result_folder",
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
    from surfanim.data.store import pid_alive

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
    """Flush ``tmp``, check it from its own bytes (:func:`~surfanim.io.verify.check_written`)
    and rename it to ``target``; a damaged file raises and ``target`` is left as it was."""
    from surfanim.io.verify import check_written, sync_file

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


def json_default(o: Any) -> Any:
    """``json.dumps(default=...)`` for numpy scalars and the library's records.

    Parameters
    ----------
    o : object
        What ``json`` cannot serialise itself.

    Returns
    -------
    object
        A Python scalar for a numpy scalar, ``o.to_dict()`` for a record.

    Raises
    ------
    TypeError
        For anything else (as ``json`` expects).
    """
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if hasattr(o, "to_dict"):
        return o.to_dict()
    raise TypeError(f"not JSON serialisable: {type(o)}")


#: Frames streamed to disk above this many bytes are not written as USD (it holds all of them
#: in memory to save them).
USD_MAX_STREAMED = 256 << 20


@dataclass
class ResultFolder:
    """A result folder being assembled; its files go to ``path`` (the staging folder).

    Made by :func:`result_folder`.

    Attributes
    ----------
    path : Path
        The staging folder, renamed to the result folder when complete.
    log : callable
        ``log(message)`` for notes (an optional extra missing).
    final : Path
        Where the folder will be once complete (for messages).
    """

    path: Path
    log: Callable[[str], None]
    final: Path = Path()

    def add_sequence(self, seq) -> None:
        """``store/`` holding ``seq``, ``NAME.glb`` and (when the USD extra is there) ``NAME.usdc``.

        Any error of the USD export becomes a note in the log.

        Parameters
        ----------
        seq : MeshSequence
            The result; its name names the files.
        """
        from surfanim.data.store import Store
        from surfanim.io.export import export_sequence

        Store.create(self.path / "store").write_sequences([seq])
        export_sequence(seq, self.path / f"{seq.name}.glb")
        if not isinstance(seq.vertices, np.ndarray) and seq.vertices.nbytes > USD_MAX_STREAMED:
            # The frames were streamed to disk; USD would hold them all in memory to save them.
            self.log(
                f"note: {seq.name}.usdc left out: USD holds all {seq.n_frames} frames in memory; "
                f"`surfanim export {self.final / 'store'} --sequence {seq.name} -o {seq.name}.usdc` writes it"
            )
            return
        try:
            export_sequence(seq, self.path / f"{seq.name}.usdc")
        except SurfanimError as exc:  # USD is an optional extra
            self.log(f"note: {exc}")

    def add_video(self, seq, *, width: int, height: int, bar) -> float:
        """``animation.mp4`` of ``seq`` (camera following).

        Parameters
        ----------
        seq : MeshSequence
            The result.
        width, height : int
            Video size, pixels (even).
        bar : callable
            Progress-bar factory, ``bar(total, desc)`` (:func:`surfanim.progress.bar`).

        Returns
        -------
        float
            The seconds it took.

        Raises
        ------
        InputError
            An odd video size.
        RenderError
            No OpenGL context or video writer; a size out of range.
        """
        from surfanim.render.video import render_sequence

        t = time.perf_counter()
        with bar(seq.n_frames, "render") as step:
            render_sequence(seq, self.path / "animation.mp4", width=width, height=height, progress=step)
        return time.perf_counter() - t

    def add_picture(self, name: str, draw: Callable[[Path], None]) -> None:
        """``draw(path)`` writes a picture; without matplotlib (the 'plot' extra) a note instead.

        Parameters
        ----------
        name : str
            The picture's file name (``path.png``).
        draw : callable
            ``draw(path)`` writes it; an ``ImportError`` from it becomes a note.
        """
        try:
            draw(self.path / name)
        except ImportError:
            self.log(f"note: install surfanim[plot] for {name}")

    def add_report(self, report: dict) -> None:
        """``report.json``, listing the folder's other files under ``outputs``.

        Call it last, so that the list is complete.

        Parameters
        ----------
        report : dict
            JSON-serialisable with :func:`json_default`; ``outputs`` is added to it (in place).
        """
        # Dot names are scratch (a synthesis's .frames.zarr), removed before the folder lands.
        report["outputs"] = sorted(p.name for p in self.path.iterdir() if not p.name.startswith("."))
        (self.path / "report.json").write_text(json.dumps(report, indent=1, default=json_default))


@contextlib.contextmanager
def result_folder(out: str | Path, *, log: Callable[[str], None] = print) -> Iterator[ResultFolder]:
    """Assemble a result folder for ``out``: renamed into place on success, gone on failure.

    Parameters
    ----------
    out : str or Path
        The result folder, replaced on success (check it with :func:`check_output` before
        any work: it is not checked here).
    log : callable
        ``log(message)`` for notes.

    Yields
    ------
    ResultFolder
        Add the files to it.
    """
    with staged_folder(Path(out)) as staging:
        yield ResultFolder(staging, log, Path(out))
