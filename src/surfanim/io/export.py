"""Export a sequence: USD (time-sampled points), GLB (playable animation), OBJ/PLY folders."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from surfanim.errors import InputError
from surfanim.io.glb import glb_bytes, glb_weight_bytes, write_glb
from surfanim.io.meshfile import write_obj, write_ply
from surfanim.outputs import clean_partials, partial_path

__all__ = ["export_sequence", "glb_bytes", "glb_weight_bytes", "write_glb"]


def export_sequence(seq, out: str | Path, *, fmt: str | None = None, progress=None) -> Path:
    """Write a sequence to USD, GLB, or a folder of one OBJ/PLY file per frame.

    Output is written beside the target under a temporary name and moved into place when
    complete, so a failure leaves nothing half-written at ``out``.

    Parameters
    ----------
    seq : MeshSequence
        The sequence (metres, y up), 4D or 3D video.
    out : str or Path
        ``.usd``/``.usdc``/``.usda`` (:func:`~surfanim.io.usd.write_usd`), ``.glb``
        (:func:`glb_bytes`), or a folder without suffix that is new or empty.
    fmt : {"obj", "ply"}, optional
        File format of a folder's frames (default ``"obj"``); ignored for a file.
    progress : callable, optional
        ``progress(done, total)`` after each frame file of a folder.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    InputError
        Unknown suffix or ``fmt``, a folder that exists and is not empty, or USD without the
        ``usd`` extra.
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in ("", ".usd", ".usdc", ".usda", ".glb"):
        raise InputError(f"{out}: output must end in .usd, .usdc, .usda or .glb, or be a folder")
    if suffix == "" and (fmt or "obj") not in ("obj", "ply"):
        raise InputError(f"--format must be obj or ply, not {fmt!r}")
    if suffix == "" and out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"{out}: exists and is not an empty folder; choose a new output folder")
    _check_export_memory(seq, suffix, out)
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_partials(out.parent)
    tmp = partial_path(out)
    try:
        if suffix in (".usd", ".usdc", ".usda"):
            from surfanim.io.usd import write_usd

            write_usd(tmp, seq)
        elif suffix == ".glb":
            with open(tmp, "wb") as fh:
                write_glb(seq, fh)
        else:
            _write_frames(seq, tmp, fmt or "obj", progress)
        if suffix == "" and out.exists():
            out.rmdir()  # empty, checked above
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()
    return out


def _check_export_memory(seq, suffix: str, out: Path) -> None:
    from surfanim.memory import check_disk, check_memory

    size = float(seq.vertices.nbytes + (seq.faces.nbytes if not seq.consistent_topology else 0))
    if suffix == ".glb":  # streamed to the file: the disk is what it needs
        check_disk(
            1.1 * size + (glb_weight_bytes(seq.n_frames) if seq.consistent_topology else 0.0),
            out.parent,
            f"exporting {seq.name} ({seq.n_frames} frames) as GLB",
            "export a shorter sequence",
        )
    elif suffix != "":  # USD holds every time sample in memory until it saves
        check_memory(
            2.5 * size,
            f"exporting {seq.name} ({seq.n_frames} frames) as {suffix}",
            "export a shorter sequence, or a GLB or a folder of OBJ/PLY frames (-o FOLDER)",
        )


def _write_frames(seq, folder: Path, fmt: str, progress) -> None:
    folder.mkdir()
    stem = "".join(c if c.isalnum() or c in "-_" else "_" for c in seq.name)
    for i in range(seq.n_frames):
        f = folder / f"{stem}_{i:04d}.{fmt}"
        if fmt == "obj":
            write_obj(
                f,
                seq.frame_vertices(i),
                seq.frame_faces(i),
                uv=seq.uv,
                uv_faces=seq.uv_faces,
                texture=seq.texture if i == 0 else None,
                material=f"{stem}_0000" if seq.texture is not None else None,
            )
        else:
            write_ply(f, seq.frame_vertices(i), seq.frame_faces(i), colors=seq.frame_colors(i))
        if progress is not None:
            progress(i + 1, seq.n_frames)
