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
    reconstruct: float | None = None,
    noise: float = 0.0,
    holes: int = 0,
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
    capture, capture_size, cameras
        Also render every motion's multi-view capture into the store, from ``cameras``
        cameras of ``capture_size`` pixels square.
    reconstruct : float, optional
        Voxel size (metres) of a multi-view reconstruction of every frame (3D video,
        :func:`surfanim.shape.reconstruct.reconstruct_sequence`); each sequence's truth is
        stored beside it (:func:`~surfanim.shape.reconstruct.load_truth`).
    noise, holes
        The reconstruction's noise (metres) and hole count per frame.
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
        ``capture`` with ``remesh`` or ``reconstruct`` (3D video); ``reconstruct`` with
        ``remesh`` or out of range; ``noise`` or ``holes`` without it.
    RenderError
        With ``capture``, no headless OpenGL context can be made.
    """
    from surfanim.studio import build_studio
    from surfanim.studio.motions import motion_library

    if bar is None:
        from surfanim.progress import bar
    out = Path(out)
    _check_request(out, vertices=vertices, replace=replace, capture=capture, remesh=remesh)
    _check_reconstruct(reconstruct, noise, holes, remesh=remesh, capture=capture)  # before any work
    start = time.perf_counter()
    with bar(len(motion_library()), "studio", unit="motion") as step:
        db = build_studio(n_vertices=vertices, seed=seed, remesh=remesh, fps=fps, progress=step)
    db = _save(db, out, reconstruct, noise, holes, seed, bar)
    seconds = time.perf_counter() - start
    report = {
        "motions": len(db),
        "frames": db.n_frames,
        "vertices": db.metadata["studio"]["vertices"],
        "seconds": seconds,
    }
    if capture:
        report["capture"] = _capture(out, [s.name for s in db], cameras=cameras, size=capture_size, log=log)
    return report


def _capture(out: Path, names: list[str], *, cameras: int, size: int, log) -> dict:
    """Render the studio capture of ``names`` into the store ``out``: the report's entry."""
    from surfanim.data.store import Store
    from surfanim.studio.capture import studio_capture

    t = time.perf_counter()
    studio_capture(Store.open(out), names, cameras=cameras, size=size, log=log)
    return {"cameras": cameras, "size": size, "seconds": time.perf_counter() - t}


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


def _check_reconstruct(reconstruct: float | None, noise: float, holes: int, *, remesh: bool, capture: bool) -> None:
    """Refuse reconstruction options that cannot be met, naming them as ``make_studio`` does."""
    from surfanim.shape.reconstruct import check_options

    if reconstruct is None:
        if noise or holes:
            raise ParameterError("noise and holes apply to a reconstruction: add reconstruct", "noise", "reconstruct")
        return
    if remesh:
        raise ParameterError("reconstruct makes 3D video of its own: not with remesh", "reconstruct", "remesh")
    if capture:
        raise ParameterError(
            "capture renders 4D video (one textured connectivity): not with reconstruct", "capture", "reconstruct"
        )
    check_options(reconstruct, noise, holes, voxel_name="reconstruct")


def _save(db, out: Path, voxel: float | None, noise: float, holes: int, seed: int, bar):
    """Save the studio database to ``out``; with a ``voxel``, every sequence reconstructed
    (3D video) with its truth beside it. Returns the database saved."""
    from surfanim.data.database import Database
    from surfanim.data.store import save_database
    from surfanim.shape.reconstruct import reconstruct_sequence, write_truth

    if voxel is None:
        save_database(db, out)
        return db
    with bar(db.n_frames, "reconstruct", unit="frame") as step:
        made = [reconstruct_sequence(s, voxel, noise=noise, holes=holes, seed=seed, progress=step) for s in db]
    meta = {
        **db.metadata,
        "studio": {**db.metadata["studio"], "reconstruct": {"voxel": voxel, "noise": noise, "holes": holes}},
    }
    made_db = Database([r.sequence for r in made], metadata=meta)
    store = save_database(made_db, out)
    for r in made:
        write_truth(store, r.sequence.name, r.truth)
    return made_db
