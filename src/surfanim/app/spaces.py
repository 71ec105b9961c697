"""``surfanim spaces``: a starting spaces file for ``play --spaces``, measured from the database."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from surfanim.errors import InputError

__all__ = ["SpacesRequest", "SpacesResult", "run_spaces"]

SCHEMA_URL = "https://surfanim.org/schemas/spaces.schema.json"


@dataclass(frozen=True)
class SpacesRequest:
    """Where to write the spaces file.

    Attributes
    ----------
    output : Path
        The spaces file (JSON).
    replace : bool
        Overwrite it if it exists.
    """

    output: Path
    replace: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "output", Path(self.output))


@dataclass(frozen=True)
class SpacesResult:
    """The spaces file written.

    Attributes
    ----------
    request : SpacesRequest
        What was asked.
    layout : dict
        The layout as written (``spaces``, ``links``, ...), valid for ``play --spaces``.
    notes : tuple of str
        What the user should check (a measure left out, a guess).
    """

    request: SpacesRequest
    layout: dict
    notes: tuple[str, ...]

    def to_json(self) -> dict:
        """The layout, as the file holds it."""
        return self.layout

    def text(self) -> str:
        """The file's text: strict JSON (what was not measured is null)."""
        return json.dumps(self.layout, indent=2, allow_nan=False)


def run_spaces(store, request: SpacesRequest, *, bar=None) -> SpacesResult:
    """Measure every 4D sequence of ``store`` and write a spaces file for ``play --spaces``.

    Parameters
    ----------
    store : Store
        The database.
    request : SpacesRequest
        Where to write the file.
    bar : callable, optional
        A progress-bar factory like ``surfanim.progress.bar`` (the default).

    Returns
    -------
    SpacesResult

    Raises
    ------
    InputError
        The file exists and ``replace`` is False.
    """
    from surfanim.files import atomic_file
    from surfanim.parametric.build import validate_layout
    from surfanim.parametric.suggest import suggest_for_store

    if bar is None:
        from surfanim.progress import bar
    out = request.output
    if out.exists() and not request.replace:
        raise InputError(f"{out} exists (give --replace to overwrite it)")
    with bar(len(store.sequence_names), "measuring", unit="sequence") as step:
        layout, notes = suggest_for_store(store, progress=step)
    result = SpacesResult(request, {"$schema": SCHEMA_URL, **layout}, tuple(notes))
    validate_layout(result.layout, str(out))  # what is written is what play accepts
    text = result.text()
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(out) as tmp:
        tmp.write_text(text + "\n")
    return result
