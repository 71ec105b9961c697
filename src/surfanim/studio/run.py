"""``surfanim studio``: the built-in database, written to a store (and optionally captured)."""

from __future__ import annotations

import time
from pathlib import Path

from surfanim.errors import InputError, ParameterError

__all__ = ["make_studio"]


def make_studio(
    out: str | Path,
    *,
    vertices: int = 10000,
    seed: int = 0,
    remesh: bool = False,
    fps: float = 25.0,
    replace: bool = False,
    capture: bool = False,
    capture_size: int = 512,
    cameras: int = 8,
    bar=None,
    log=print,
) -> dict:
    """Generate the studio and write it to the store ``out``.

    Parameters
    ----------
    out : path
        The store to write (created; an existing one only with ``replace``).
    vertices : int
        Approximate vertex count, 2,000 to 60,000.
    seed, remesh, fps
        As :func:`surfanim.studio.build_studio`.
    replace : bool
        Write into an existing store, replacing its sequences of the same names.
    capture : bool
        Also render every motion's multi-view capture (``cameras`` cameras, ``capture_size``
        pixels square) into the store.
    capture_size, cameras : int
        The capture's square image size in pixels and its camera count.
    bar : callable, optional
        A progress-bar factory like ``surfanim.progress.bar`` (the default).
    log : callable
        ``log(message)`` after each captured sequence.

    Returns
    -------
    dict
        ``motions``, ``frames``, ``vertices``, ``seconds`` and, with ``capture``, a
        ``capture`` entry (``cameras``, ``size``, ``seconds``).

    Raises
    ------
    InputError
        ``out`` is already a store and ``replace`` is False; ``vertices`` out of range;
        ``capture`` with ``remesh`` (3D video has no single texture to capture).
    RenderError
        With ``capture``, no headless OpenGL context can be made.
    """
    from surfanim.data.store import Store, save_database
    from surfanim.studio import build_studio
    from surfanim.studio.motions import motion_library

    if bar is None:
        from surfanim.progress import bar
    out = Path(out)
    _check_request(out, vertices=vertices, replace=replace, capture=capture, remesh=remesh)
    start = time.perf_counter()
    with bar(len(motion_library()), "studio", unit="motion") as step:
        db = build_studio(n_vertices=vertices, seed=seed, remesh=remesh, fps=fps, progress=step)
    save_database(db, out)
    report = {
        "motions": len(db),
        "frames": db.n_frames,
        "vertices": db.metadata["studio"]["vertices"],
        "seconds": time.perf_counter() - start,
    }
    if capture:
        from surfanim.studio.capture import studio_capture

        t = time.perf_counter()
        studio_capture(Store.open(out), [s.name for s in db], cameras=cameras, size=capture_size, log=log)
        report["capture"] = {"cameras": cameras, "size": capture_size, "seconds": time.perf_counter() - t}
    return report


def _check_request(out: Path, *, vertices: int, replace: bool, capture: bool, remesh: bool) -> None:
    """Refuse a studio run that would overwrite a store, or whose options cannot be met."""
    from surfanim.data.store import Store

    # A store with no sequences is what an interrupted run leaves: it does not block the rerun.
    if Store.exists(out) and not replace and Store.open(out).sequence_names:
        raise InputError(f"{out}: a database store already exists (use --replace to overwrite its sequences)")
    if not 2000 <= vertices <= 60000:
        raise ParameterError(f"vertices must be between 2000 and 60000, got {vertices}", "vertices")
    if capture and remesh:
        raise ParameterError(
            "capture renders 4D video (one textured connectivity): not with remesh", "capture", "remesh"
        )
