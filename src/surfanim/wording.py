"""Small helpers for the words of messages: counts in the right number, paths as typed once,
an exception in one line."""

from __future__ import annotations

import traceback
from pathlib import Path

__all__ = ["error_line", "folder", "plural"]


def plural(n: int, noun: str, plural_form: str | None = None) -> str:
    """``"1 frame"``, ``"2 frames"``: a count with its noun in the right number.

    Parameters
    ----------
    n : int
        The count.
    noun : str
        The singular.
    plural_form : str, optional
        The plural, where adding ``s`` (``es`` after s, x, ch, sh) is wrong.

    Returns
    -------
    str
    """
    if n == 1:
        return f"{n} {noun}"
    if plural_form is None:
        plural_form = noun + ("es" if noun.endswith(("s", "x", "ch", "sh")) else "s")
    return f"{n} {plural_form}"


def folder(path: str | Path) -> str:
    """A folder as the user typed it, with exactly one trailing slash (``out/run/``, never
    ``out/run//``).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    str
    """
    text = str(path)
    stripped = text.rstrip("/")
    return (stripped or "/") + ("/" if stripped else "")


def error_line(exc: BaseException) -> str:
    """An exception in one line: its type, message and the innermost surfanim frame.

    Parameters
    ----------
    exc : BaseException

    Returns
    -------
    str
        E.g. ``ValueError: attempt to get argmin of an empty sequence (space.py:201 in inverse)``.
    """
    frames = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in frames if "surfanim" in f.filename] or frames
    where = ""
    if ours:
        f = ours[-1]
        where = f" ({f.filename.rsplit('/', 1)[-1]}:{f.lineno} in {f.name})"
    text = " ".join(str(exc).split()) or "(no message)"
    return f"{type(exc).__name__}: {text}{where}"
