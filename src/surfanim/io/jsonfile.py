"""User-written JSON files (scripts, spaces, calibrations): read with one clear line on failure."""

from __future__ import annotations

import json
from pathlib import Path

from surfanim.errors import InputError


def read_json(path: str | Path, what: str):
    """The parsed content of ``path``; ``InputError`` "PATH: cannot read the WHAT (why)"."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: cannot read the {what} ({exc})") from None
