"""Export a sequence: USD (time-sampled points and normals, textured), GLB (playable animation),
PC2/MDD point caches beside a rest mesh, OBJ/PLY folders."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from surfanim.errors import InputError
from surfanim.io.glb import COMPRESS_CHOICES, Compress, glb_bytes, glb_weight_bytes, write_glb
from surfanim.io.meshfile import write_obj, write_ply
from surfanim.outputs import clean_partials, partial_path

__all__ = ["export_sequence", "glb_bytes", "glb_weight_bytes", "write_glb"]


def export_sequence(
    seq, out: str | Path, *, fmt: str | None = None, compress: Compress | None = None, progress=None
) -> Path:
    """Write a sequence to USD, GLB, a PC2/MDD point cache, or a folder of OBJ/PLY frames.

    Output is written beside the target under a temporary name and moved into place when
    complete, so a failure leaves nothing half-written at ``out``.

    Parameters
    ----------
    seq : MeshSequence
        The sequence (metres, y up), 4D or 3D video.
    out : str or Path
        ``.usd``/``.usdc``/``.usda``/``.usdz`` (:func:`~surfanim.io.usd.write_usd`), ``.glb``
        (:func:`~surfanim.io.glb.write_glb`), ``.pc2``/``.mdd``
        (:mod:`~surfanim.io.pointcache`: the cache and ``OUT.obj``, the rest mesh, beside
        it), or a folder without suffix that is new or empty.
    fmt : {"obj", "ply", "pc2", "mdd"}, optional
        File format of a folder's frames (default ``"obj"``); ``"pc2"``/``"mdd"`` write a
        point cache (``OUT.pc2`` when ``out`` has no suffix).
    compress : {"quantize", "none", "meshopt"}, optional
        GLB only: see :func:`~surfanim.io.glb.write_glb` (default ``"quantize"``).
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
    from surfanim.io.pointcache import POINT_CACHE_FORMATS

    out = Path(out)
    suffix = out.suffix.lower()
    if fmt in POINT_CACHE_FORMATS and suffix == "":
        out, suffix = out.with_suffix(f".{fmt}"), f".{fmt}"
    if suffix not in ("", ".usd", ".usdc", ".usda", ".usdz", ".glb", ".pc2", ".mdd"):
        raise InputError(f"{out}: output must end in .usd, .usdc, .usda, .usdz, .glb, .pc2 or .mdd, or be a folder")
    if fmt is not None and fmt not in ("obj", "ply", *POINT_CACHE_FORMATS):
        raise InputError(f"--format must be obj, ply, pc2 or mdd, not {fmt!r}")
    if fmt in POINT_CACHE_FORMATS and suffix != f".{fmt}":
        raise InputError(f"{out}: --format {fmt} writes a .{fmt} file")
    if compress is not None and compress not in COMPRESS_CHOICES:
        raise InputError(f"--compress must be one of {', '.join(COMPRESS_CHOICES)}, not {compress!r}")
    if compress is not None and suffix != ".glb":
        raise InputError(f"{out}: --compress applies to GLB output only")
    if suffix == "" and out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"{out}: exists and is not an empty folder; choose a new output folder")
    if suffix in (".pc2", ".mdd"):
        from surfanim.io.pointcache import check_point_cache

        check_point_cache(seq, suffix[1:])
    _check_export_memory(seq, suffix, out)
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_partials(out.parent)
    tmp = partial_path(out)
    try:
        if suffix in (".usd", ".usdc", ".usda", ".usdz"):
            from surfanim.io.usd import write_usd

            # The stage and its texture (STEM.png) together in the hidden folder, then moved.
            tmp.mkdir()
            write_usd(tmp / out.name, seq)
            _move_beside(tmp, out)
            return out
        elif suffix == ".glb":
            with open(tmp, "wb") as fh:
                write_glb(seq, fh, compress=compress or "quantize")
        elif suffix in (".pc2", ".mdd"):
            from surfanim.io.pointcache import write_point_cache

            tmp.mkdir()
            write_point_cache(tmp, seq, suffix[1:], out.stem)
            _move_beside(tmp, out)
            return out
        else:
            _write_frames(seq, tmp, fmt or "obj", progress)
        if suffix == "" and out.exists():
            out.rmdir()  # empty, checked above
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()
    return out


def _move_beside(tmp: Path, out: Path) -> None:
    """Rename every file of the hidden folder ``tmp`` into ``out``'s folder, ``out`` itself
    last: a point cache is never without its rest mesh, a stage never without its texture."""
    for f in sorted(tmp.iterdir(), key=lambda f: f.name == out.name):
        os.replace(f, out.parent / f.name)


def _check_export_memory(seq, suffix: str, out: Path) -> None:
    from surfanim.memory import check_disk, check_memory

    size = float(seq.vertices.nbytes + (seq.faces.nbytes if not seq.consistent_topology else 0))
    if suffix in (".glb", ".pc2", ".mdd"):  # streamed to the file: the disk is what it needs
        glb = suffix == ".glb" and seq.consistent_topology
        check_disk(
            1.5 * size + (glb_weight_bytes(seq.n_frames) if glb else 0.0),
            out.parent,
            f"exporting {seq.name} ({seq.n_frames} frames) as {suffix[1:].upper()}",
            "export a shorter sequence",
        )
    elif suffix != "":  # USD holds every time sample (points and normals) in memory until it saves
        check_memory(
            4.5 * size,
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
