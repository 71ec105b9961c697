"""Small helpers for the words of messages: counts in the right number, paths as typed once."""

from __future__ import annotations

from pathlib import Path

__all__ = ["folder", "plural"]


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
