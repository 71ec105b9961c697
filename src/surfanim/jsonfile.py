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
        size = path.stat().st_size
        if size > MAX_JSON_BYTES:
            raise InputError(
                f"{path}: the {what} is {size / 2**20:.0f} MB; a {what} of more than "
                f"{MAX_JSON_BYTES / 2**20:.0f} MB is not one surfanim writes or needs"
            )
        return json.loads(path.read_text(encoding="utf-8"), parse_constant=_no_constant)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: cannot read the {what} ({exc})") from None
    except RecursionError:
        raise InputError(f"{path}: cannot read the {what} (nested too deep)") from None
    except ValueError as exc:  # an integer of thousands of digits, NaN or Infinity
        raise InputError(f"{path}: cannot read the {what} ({str(exc).splitlines()[0]})") from None


# Scripts, spaces files and calibrations are kilobytes; this bounds what parsing one can cost.
MAX_JSON_BYTES = 64 * 2**20


def _no_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")
