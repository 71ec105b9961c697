"""Export a sequence: USD (time-sampled points and normals, textured), GLB (playable animation),
PC2/MDD point caches beside a rest mesh, OBJ/PLY folders."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from surfanim.errors import InputError, OutputError, ParameterError
from surfanim.files import WRITE_ERRORS, check_output, clean_partials, partial_path, write_failed
from surfanim.io.glb import COMPRESS_CHOICES, Compress, glb_bytes, glb_weight_bytes, write_glb
from surfanim.io.meshfile import write_obj, write_ply
from surfanim.verify import check_written, sync_file

__all__ = ["EXPORT_FORMATS", "check_output_memory", "export_sequence", "glb_bytes", "glb_weight_bytes", "write_glb"]

#: What each output suffix writes (no suffix: a folder of OBJ or PLY frames).
EXPORT_FORMATS = {
    ".usd": "usd",
    ".usdc": "usd",
    ".usda": "usd",
    ".usdz": "usd",
    ".glb": "glb",
    ".pc2": "point cache",
    ".mdd": "point cache",
}
#: Formats of a folder's frames, and of a point cache named by ``fmt``.
FRAME_FORMATS = ("obj", "ply")


def export_sequence(
    seq,
    out: str | Path,
    *,
    fmt: str | None = None,
    compress: Compress | None = None,
    replace: bool = False,
    progress=None,
) -> list[Path]:
    """Write a sequence to USD, GLB, a PC2/MDD point cache, or a folder of OBJ/PLY frames.

    Output is written beside the target under a temporary name, flushed, checked from its own
    bytes (:func:`~surfanim.verify.check_written`: a full disk that the writer did not
    report leaves a short file) and moved into place when complete, so a failure leaves
    nothing half-written and the previous file at ``out`` intact. Files already there are
    refused unless ``replace``, the files written beside ``out`` (a point cache's rest mesh,
    a stage's texture) included.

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
    replace : bool
        Overwrite files (or a folder) already at the paths written.
    progress : callable, optional
        ``progress(done, total)`` after each frame file of a folder.

    Returns
    -------
    list of Path
        The paths written: ``out`` first, then the files beside it.

    Raises
    ------
    InputError
        Unknown suffix or ``fmt``, an existing output without ``replace``, or USD without the
        ``usd`` extra.
    OutputError
        A write failed or a file did not read back whole (the previous files are kept).
    """
    out, suffix, kind = _export_target(Path(out), fmt, compress)
    written = _check_export(seq, out, suffix, kind, replace)
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_partials(out.parent)
    tmp = partial_path(out)
    try:
        if kind == "frames":
            _replace_with_frames(seq, tmp, out, fmt or "obj", progress)
            return written
        _write_checked(seq, tmp, out, kind, compress, written)
    except OutputError as exc:
        kept = "the previous files are kept" if any(p.exists() for p in written) else "nothing was written"
        said = str(exc).replace(str(tmp / out.name), str(out))  # the name the user gave, not the hidden one
        raise OutputError(f"{said}; {kept}") from None
    except OSError as exc:
        if exc.errno not in WRITE_ERRORS:
            raise
        raise write_failed(out, exc) from exc
    finally:
        if tmp.exists():
            shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()
    return written


def _export_target(out: Path, fmt: str | None, compress: Compress | None) -> tuple[Path, str, str]:
    """The path an export writes (a point cache's suffix added), its suffix and kind of
    output; unknown suffixes and options that do not apply are refused."""
    from surfanim.io.pointcache import POINT_CACHE_FORMATS

    suffix = out.suffix.lower()
    if fmt in POINT_CACHE_FORMATS and suffix == "":
        out, suffix = out.with_suffix(f".{fmt}"), f".{fmt}"
    kind = EXPORT_FORMATS.get(suffix, "frames" if suffix == "" else None)
    if kind is None:
        known = list(EXPORT_FORMATS)
        raise InputError(f"{out}: output must end in {', '.join(known[:-1])} or {known[-1]}, or be a folder")
    if fmt is not None and fmt not in (*FRAME_FORMATS, *POINT_CACHE_FORMATS):
        raise ParameterError(f"fmt must be {', '.join((*FRAME_FORMATS, *POINT_CACHE_FORMATS))}, not {fmt!r}", "fmt")
    if fmt in POINT_CACHE_FORMATS and suffix != f".{fmt}":
        raise ParameterError(f"{out}: fmt {fmt} writes a .{fmt} file", "fmt")
    if compress is not None and compress not in COMPRESS_CHOICES:
        raise ParameterError(f"compress must be one of {', '.join(COMPRESS_CHOICES)}, not {compress!r}", "compress")
    if compress is not None and kind != "glb":
        raise ParameterError(f"{out}: compress applies to GLB output only", "compress")
    if suffix and out.is_dir():
        raise InputError(f"{out}: is a folder; give a file name")
    return out, suffix, kind


def _check_export(seq, out: Path, suffix: str, kind: str, replace: bool) -> list[Path]:
    """The paths the export will write, checked before anything is: files already there
    (unless ``replace``), what the format can hold and the memory it needs."""
    written = _files_written(seq, out, kind)
    taken = [p for p in written if p.exists() and (p != out or suffix != "" or not p.is_dir() or any(p.iterdir()))]
    if taken and not replace:
        if kind == "frames":
            check_output(out, replace)
        also = f" (written beside {out.name})" if taken[0] != out else ""
        raise InputError(f"{taken[0]}: exists{also}; use --replace to overwrite it")
    if kind == "point cache":
        from surfanim.io.pointcache import check_point_cache

        check_point_cache(seq, suffix[1:])
    _check_export_memory(seq, kind, suffix, out)
    if kind == "glb":
        from surfanim.io.glb import check_glb_size

        check_glb_size(
            seq.n_frames,
            seq.n_vertices,
            f"exporting {seq.name} ({seq.n_frames} frames)",
            "export a shorter sequence, or USD (.usdc) or a point cache (.pc2), which have no such limit",
            consistent=seq.consistent_topology,
        )
    return written


def _replace_with_frames(seq, tmp: Path, out: Path, fmt: str, progress) -> None:
    """A folder of frame files written at ``tmp``, flushed, and moved to ``out``."""
    _write_frames(seq, tmp, fmt, progress)
    for f in tmp.iterdir():
        sync_file(f)
    if out.exists():
        shutil.rmtree(out) if out.is_dir() else out.unlink()
    os.replace(tmp, out)


def _write_checked(seq, tmp: Path, out: Path, kind: str, compress: Compress | None, written: list[Path]) -> None:
    """A USD, GLB or point cache and the files beside it, written into the hidden folder
    ``tmp``, read back and moved beside ``out``."""
    suffix = out.suffix.lower()
    # Every format writes into a hidden folder, checked whole before any file is renamed.
    tmp.mkdir()
    if kind == "usd":
        from surfanim.io.usd import write_usd

        write_usd(tmp / out.name, seq)  # the stage and its texture (STEM.png)
    elif kind == "glb":
        with open(tmp / out.name, "wb") as fh:
            write_glb(seq, fh, compress=compress or "quantize")
    else:
        from surfanim.io.pointcache import write_point_cache

        write_point_cache(tmp, seq, suffix[1:], out.stem)
    made = sorted(p.name for p in tmp.iterdir())
    assert made == sorted(p.name for p in written), f"export wrote {made}, not {[p.name for p in written]}"
    for f in tmp.iterdir():
        sync_file(f)
        check_written(f, str(out.parent / f.name))
    _move_beside(tmp, out)


def _files_written(seq, out: Path, kind: str) -> list[Path]:
    """The paths an export writes: ``out``, then what goes beside it (a stage's or a rest
    mesh's texture and material, a point cache's rest mesh)."""
    textured = seq.texture is not None
    if kind == "usd" and out.suffix.lower() != ".usdz":  # a .usdz packs its texture inside
        return [out, *([out.with_suffix(".png")] if textured else [])]
    if kind == "point cache":
        beside = [".obj", *([".mtl", ".png"] if textured else [])]
        return [out, *(out.with_suffix(x) for x in beside)]
    return [out]


def _move_beside(tmp: Path, out: Path) -> None:
    """Rename every file of the hidden folder ``tmp`` into ``out``'s folder, ``out`` itself
    last: a point cache is never without its rest mesh, a stage never without its texture."""
    for f in sorted(tmp.iterdir(), key=lambda f: f.name == out.name):
        os.replace(f, out.parent / f.name)


def _check_export_memory(seq, kind: str, suffix: str, out: Path) -> None:
    from surfanim.memory import check_disk, check_memory

    size = float(seq.vertices.nbytes + (seq.faces.nbytes if not seq.consistent_topology else 0))
    if kind in ("glb", "point cache"):  # streamed to the file: the disk is what it needs
        glb = kind == "glb" and seq.consistent_topology
        check_disk(
            1.5 * size + (glb_weight_bytes(seq.n_frames) if glb else 0.0),
            out.parent,
            f"exporting {seq.name} ({seq.n_frames} frames) as {suffix[1:].upper()}",
            "export a shorter sequence",
        )
    elif kind == "usd":  # USD holds every time sample (points and normals) in memory until it saves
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


#: Copies of a new sequence a command holds at its peak: the frames, the GLB and USD exports
#: built from them, and the blending and measuring temporaries.
OUTPUT_COPIES = 3.5


def check_output_memory(frames: int, vertices: int, lower: str, *, faces: int = 0, consistent: bool = True) -> None:
    """Refuse making a new sequence (synthesis, parametric run, blend) that cannot fit.

    Parameters
    ----------
    frames : int
        Its frame count.
    vertices, faces : int
        Per frame (``faces`` counts only for 3D video, which stores them per frame).
    lower : str
        The options that lower the figure, for the message.
    consistent : bool
        4D video (one connectivity): its GLB's morph weights grow with ``frames`` squared.

    Raises
    ------
    MemoryLimitError
        When the estimate exceeds the budget.
    """
    from surfanim.io.glb import check_glb_size
    from surfanim.memory import check_memory

    frames = max(int(frames), 0)
    per_frame = 12 * vertices + (0 if consistent else 12 * faces + 4 * vertices)
    need = OUTPUT_COPIES * per_frame * frames + (glb_weight_bytes(frames) if consistent else 0.0)
    check_memory(need, f"making {frames} frames of {vertices} vertices", lower)
    check_glb_size(frames, vertices, f"making {frames} frames of {vertices} vertices", lower, consistent=consistent)
