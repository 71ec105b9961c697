"""User-written JSON files (scripts, spaces, calibrations): read with one clear line on failure."""

from __future__ import annotations

import json
from pathlib import Path

from surfanim.errors import InputError


def read_json(path: str | Path, what: str):
    """The parsed content of a JSON file.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What the file is (``"script"``, ``"calibration"``), named in the error.

    Returns
    -------
    object
        The parsed JSON value.

    Raises
    ------
    InputError
        "PATH: cannot read the WHAT (why)" when the file cannot be read or parsed.
    """
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: cannot read the {what} ({exc})") from None
