"""Result folders (``synthesize -o``, ``play --script -o``): checked before any work, assembled
in a hidden sibling folder and renamed into place only when complete, so a failure or Ctrl-C
leaves nothing half-written at ``out``."""

from __future__ import annotations

import contextlib
import json
import shutil
import time
from pathlib import Path

import numpy as np

from surfanim.errors import InputError


def check_output(out: Path, replace: bool) -> None:
    if out.exists() and not replace and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"{out}: exists and is not an empty folder (use --replace to overwrite it)")


@contextlib.contextmanager
def staged_folder(out: Path):
    """Yield an empty folder beside ``out``; on success it replaces ``out``, on failure it goes."""
    staging = out.parent / f".{out.name}.partial-{int(time.time() * 1e6)}"
    try:
        staging.mkdir(parents=True)
        yield staging
        if out.exists():
            shutil.rmtree(out) if out.is_dir() else out.unlink()
        staging.rename(out)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)


def json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def write_report(folder: Path, report: dict) -> None:
    """``report.json``, listing the folder's other outputs under ``outputs``."""
    report["outputs"] = sorted(p.name for p in folder.iterdir())
    (folder / "report.json").write_text(json.dumps(report, indent=1, default=json_default))


def render_animation(seq, folder: Path, *, width: int, height: int, bar) -> float:
    """``animation.mp4`` of ``seq`` (camera following); returns the seconds it took."""
    from surfanim.render.video import render_sequence

    t = time.perf_counter()
    with bar(seq.n_frames, "render") as step:
        render_sequence(seq, folder / "animation.mp4", width=width, height=height, progress=step)
    return time.perf_counter() - t
