"""Result folders: what ``synthesize -o``, ``play --script -o`` and ``blend -o`` write.

Every result folder has one layout::

    OUT/store/        a database store holding the new sequence (``surfanim info OUT/store``)
    OUT/NAME.glb      the sequence for any glTF viewer
    OUT/NAME.usdc     the sequence for USD tools (with the 'usd' extra)
    OUT/animation.mp4 the sequence rendered, camera following (unless --no-video)
    OUT/*.png         the stage's pictures
    OUT/report.json   what was asked, what was achieved, timings; lists the other files

The folder is checked before any work (:func:`surfanim.files.check_output`), assembled in a
hidden sibling and renamed into place only when complete (:func:`result_folder`), so a failure or Ctrl-C
leaves nothing half-written at ``OUT``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from surfanim.errors import SurfanimError
from surfanim.files import staged_folder

__all__ = ["ResultFolder", "json_default", "result_folder"]


class _Result(Protocol):
    """An operation's result (:mod:`surfanim.app`): a frozen dataclass with these."""

    @property
    def files(self) -> tuple[str, ...] | None: ...

    def to_json(self) -> dict: ...


R = TypeVar("R", bound=_Result)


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
        report["outputs"] = list(self._files())
        (self.path / "report.json").write_text(json.dumps(report, indent=1, default=json_default))

    def add_result(self, result: R) -> R:
        """``report.json`` of an operation's result (its ``to_json()``), listing the folder's
        other files, which the returned copy of ``result`` carries as ``files``.

        Call it last, so that the list is complete.

        Parameters
        ----------
        result : frozen dataclass with ``files`` and ``to_json()``
            A result of :mod:`surfanim.app` (``SynthesisResult``, ``BlendResult``, ...).

        Returns
        -------
        The same result with ``files`` set.
        """
        result = dataclasses.replace(result, files=self._files())  # type: ignore[type-var]  # a dataclass
        (self.path / "report.json").write_text(json.dumps(result.to_json(), indent=1, default=json_default))
        return result

    def _files(self) -> tuple[str, ...]:
        # Dot names are scratch (a synthesis's .frames.zarr), removed before the folder lands.
        return tuple(sorted(p.name for p in self.path.iterdir() if not p.name.startswith(".")))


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
