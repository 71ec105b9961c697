"""Shared validators. Each names the sequence and frame it found a problem in."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from surfanim.data.hashing import is_array
from surfanim.errors import InvalidMeshError
from surfanim.tolerances import MAX_ABS_COORDINATE, MAX_FPS, SLAB_BYTES

if TYPE_CHECKING:
    from surfanim.data.sequence import MeshSequence


def _where(name: str, frame: int | None) -> str:
    return f"sequence {name!r}" + (f", frame {frame}" if frame is not None else "")


def mesh_arrays(vertices, faces, *, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Check one mesh and return it as contiguous float32 vertices and int32 faces.

    Parameters
    ----------
    vertices : (V, 3) array_like of float
        Vertex positions, finite, at most ``MAX_ABS_COORDINATE`` (metres) in magnitude.
    faces : (T, 3) array_like of int
        Triangles, indices in ``[0, V)``.
    where : str
        Which file or frame the mesh came from, the start of every error message.

    Returns
    -------
    vertices : (V, 3) float32
    faces : (T, 3) int32

    Raises
    ------
    InvalidMeshError
        Wrong shape or dtype, no vertices or no faces, NaN/Inf or huge coordinates, or a
        face index out of range.
    """
    v = np.asarray(vertices)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InvalidMeshError(f"{where}: vertices must have shape (V, 3), got {v.shape}")
    if v.shape[0] == 0:
        raise InvalidMeshError(f"{where}: empty mesh (no vertices)")
    if not np.issubdtype(v.dtype, np.floating):
        raise InvalidMeshError(f"{where}: vertices must be floating point, got {v.dtype}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise InvalidMeshError(f"{where}: faces must have shape (T, 3), got {f.shape}")
    if f.shape[0] == 0:
        raise InvalidMeshError(f"{where}: empty mesh (no faces)")
    if not np.issubdtype(f.dtype, np.integer):
        raise InvalidMeshError(f"{where}: face indices must be integers, got {f.dtype}")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise InvalidMeshError(
            f"{where}: {int(bad.sum())} vertices have NaN or Inf coordinates (first: vertex {int(np.argmax(bad))})"
        )
    if np.abs(v).max() > MAX_ABS_COORDINATE:
        raise InvalidMeshError(f"{where}: coordinates beyond {MAX_ABS_COORDINATE:g} look corrupt")
    lo, hi = int(f.min()), int(f.max())
    if lo < 0 or hi >= v.shape[0]:
        raise InvalidMeshError(f"{where}: face index out of range [{lo}, {hi}] for {v.shape[0]} vertices")
    return np.ascontiguousarray(v, dtype=np.float32), np.ascontiguousarray(f, dtype=np.int32)


def _colors(colors, n_vertices: int, where: str) -> np.ndarray:
    c = np.asarray(colors)
    if c.ndim != 2 or c.shape[0] != n_vertices or c.shape[1] not in (3, 4):
        raise InvalidMeshError(f"{where}: colors must have shape ({n_vertices}, 3|4), got {c.shape}")
    if c.dtype != np.uint8:
        raise InvalidMeshError(f"{where}: colors must be uint8, got {c.dtype}")
    return np.ascontiguousarray(c)


def sequence_fields(seq: MeshSequence) -> None:
    """Validate and normalise a :class:`MeshSequence` in place.

    Arrays become contiguous float32/int32 (offsets int64) and per-frame lists are packed
    into 3D video; see :class:`MeshSequence` for the fields.

    Parameters
    ----------
    seq : MeshSequence
        The sequence whose fields are checked and replaced.

    Raises
    ------
    InvalidMeshError
        Any invalid field, naming the sequence and, where it applies, the frame.
    """
    if not isinstance(seq.name, str) or not seq.name.strip():
        raise InvalidMeshError(f"sequence name must be a non-empty string, got {seq.name!r}")
    name = seq.name
    if not (0 < seq.fps <= MAX_FPS):
        raise InvalidMeshError(f"{_where(name, None)}: fps must be in (0, {MAX_FPS:g}], got {seq.fps}")
    seq.fps = float(seq.fps)

    if isinstance(seq.vertices, (list, tuple)):
        _per_frame_lists(seq)
    elif seq.vertex_offsets is not None or seq.face_offsets is not None:
        _packed(seq)
    else:
        _shared(seq)
    if not isinstance(seq.metadata, dict):
        raise InvalidMeshError(f"{_where(name, None)}: metadata must be a dict")


def _shared(seq: MeshSequence) -> None:
    name = seq.name
    lazy = not isinstance(seq.vertices, np.ndarray) and is_array(seq.vertices)
    v = seq.vertices if lazy else np.asarray(seq.vertices)
    if lazy:  # 4D video held on disk (a zarr array): checked a slab of frames at a time, kept there
        if len(v.shape) != 3 or v.shape[-1] != 3 or v.shape[0] == 0 or np.dtype(v.dtype) != np.float32:
            raise InvalidMeshError(
                f"{_where(name, None)}: stored vertices must be (F, V, 3) float32 with F > 0, got {v.shape} {v.dtype}"
            )
        step = max(1, SLAB_BYTES // (12 * v.shape[1]))
        for start in range(0, v.shape[0], step):
            _check_frames(np.asarray(v[start : start + step]), name, start)
        _, faces = mesh_arrays(np.asarray(v[0]), seq.faces, where=_where(name, 0))
    else:
        faces = _shared_in_memory(seq, v)
    seq.faces = faces
    n_vertices = v.shape[1]
    _shared_appearance(seq, n_vertices)


def _check_frames(v: np.ndarray, name: str, first: int) -> None:
    """Finite, plausible coordinates in frames ``first ..`` of ``v`` (F, V, 3)."""
    finite = np.isfinite(v).reshape(v.shape[0], -1).all(axis=1)
    if not finite.all():
        raise InvalidMeshError(f"{_where(name, first + int(np.argmin(finite)))}: NaN or Inf coordinates")
    if v.size and np.abs(v).max() > MAX_ABS_COORDINATE:
        frame = int(np.argmax(np.abs(v).reshape(v.shape[0], -1).max(axis=1) > MAX_ABS_COORDINATE))
        raise InvalidMeshError(f"{_where(name, first + frame)}: coordinates beyond {MAX_ABS_COORDINATE:g} look corrupt")


def _shared_in_memory(seq: MeshSequence, v: np.ndarray) -> np.ndarray:
    name = seq.name
    if v.ndim != 3 or v.shape[-1] != 3:
        raise InvalidMeshError(f"{_where(name, None)}: vertices must have shape (F, V, 3), got {v.shape}")
    if v.shape[0] == 0:
        raise InvalidMeshError(f"{_where(name, None)}: sequence has no frames")
    if not np.issubdtype(v.dtype, np.floating):
        raise InvalidMeshError(f"{_where(name, None)}: vertices must be floating point, got {v.dtype}")
    _check_frames(v, name, 0)
    # Faces and the remaining checks once, on the first frame: they are shared.
    _, faces = mesh_arrays(v[0], seq.faces, where=_where(name, 0))
    seq.vertices = np.ascontiguousarray(v, dtype=np.float32)
    return faces


def _shared_appearance(seq: MeshSequence, n_vertices: int) -> None:
    name, faces = seq.name, seq.faces
    if seq.uv is not None:
        uv = np.asarray(seq.uv)
        if uv.ndim != 2 or uv.shape[1] != 2 or not np.isfinite(uv).all():
            raise InvalidMeshError(f"{_where(name, None)}: uv must be finite with shape (U, 2), got {uv.shape}")
        if seq.uv_faces is None:
            if uv.shape[0] != n_vertices:
                raise InvalidMeshError(
                    f"{_where(name, None)}: per-vertex uv needs {n_vertices} rows, got {uv.shape[0]}"
                )
        else:
            uf = np.asarray(seq.uv_faces)
            if uf.shape != faces.shape or not np.issubdtype(uf.dtype, np.integer):
                raise InvalidMeshError(f"{_where(name, None)}: uv_faces must be integer with shape {faces.shape}")
            if uf.min() < 0 or uf.max() >= uv.shape[0]:
                raise InvalidMeshError(f"{_where(name, None)}: uv_faces index out of range for {uv.shape[0]} uvs")
            seq.uv_faces = np.ascontiguousarray(uf, dtype=np.int32)
        seq.uv = np.ascontiguousarray(uv, dtype=np.float32)
    elif seq.uv_faces is not None:
        raise InvalidMeshError(f"{_where(name, None)}: uv_faces given without uv")
    if seq.texture is not None:
        tex = np.asarray(seq.texture)
        if tex.ndim != 3 or tex.shape[2] not in (3, 4) or tex.dtype != np.uint8 or min(tex.shape[:2]) == 0:
            raise InvalidMeshError(
                f"{_where(name, None)}: texture must be (H, W, 3|4) uint8, got {tex.shape} {tex.dtype}"
            )
        if seq.uv is None:
            raise InvalidMeshError(f"{_where(name, None)}: a texture needs uv coordinates")
        seq.texture = np.ascontiguousarray(tex)
    if seq.colors is not None:
        seq.colors = _colors(seq.colors, n_vertices, _where(name, None))


def _per_frame_lists(seq: MeshSequence) -> None:
    """3D video given as per-frame lists: check each frame (naming it), then pack."""
    name = seq.name
    if seq.vertex_offsets is not None or seq.face_offsets is not None:
        raise InvalidMeshError(f"{_where(name, None)}: offsets go with packed arrays, not with per-frame lists")
    if not isinstance(seq.faces, (list, tuple)) or len(seq.faces) != len(seq.vertices):
        raise InvalidMeshError(f"{_where(name, None)}: per-frame vertices need one face array per frame")
    if len(seq.vertices) == 0:
        raise InvalidMeshError(f"{_where(name, None)}: sequence has no frames")
    checked = [
        mesh_arrays(v, f, where=_where(name, i)) for i, (v, f) in enumerate(zip(seq.vertices, seq.faces, strict=False))
    ]
    _no_texture(seq)
    colors = None
    if seq.colors is not None:
        if not isinstance(seq.colors, (list, tuple)) or len(seq.colors) != len(checked):
            raise InvalidMeshError(f"{_where(name, None)}: 3D video needs one colour array per frame")
        colors = [
            _colors(c, len(v), _where(name, i)) for i, (c, (v, _)) in enumerate(zip(seq.colors, checked, strict=False))
        ]
        for i, c in enumerate(colors):
            if c.shape[1] != colors[0].shape[1]:
                raise InvalidMeshError(
                    f"{_where(name, i)}: colors have {c.shape[1]} channels, frame 0's {colors[0].shape[1]}: "
                    "3D video needs one colour layout for all frames"
                )
    seq.vertices = np.concatenate([v for v, _ in checked])
    seq.faces = np.concatenate([f for _, f in checked])
    seq.vertex_offsets = np.concatenate([[0], np.cumsum([len(v) for v, _ in checked])]).astype(np.int64)
    seq.face_offsets = np.concatenate([[0], np.cumsum([len(f) for _, f in checked])]).astype(np.int64)
    seq.colors = None if colors is None else np.concatenate(colors)


def _offsets(values, total: int, what: str, name: str) -> np.ndarray:
    o = np.asarray(values)
    if o.ndim != 1 or o.size == 0 or not np.issubdtype(o.dtype, np.integer):
        raise InvalidMeshError(
            f"{_where(name, None)}: {what} must be integers with shape (F + 1,), got {o.shape} {o.dtype}"
        )
    if o[0] != 0 or o[-1] != total or (np.diff(o) < 0).any():
        raise InvalidMeshError(f"{_where(name, None)}: {what} must rise from 0 to {total}, got {o[0]} .. {o[-1]}")
    return np.ascontiguousarray(o, dtype=np.int64)


def _packed(seq: MeshSequence) -> None:
    """3D video given packed: whole-array checks, then each frame's (naming it) on views."""
    name = seq.name
    if seq.vertex_offsets is None or seq.face_offsets is None:
        raise InvalidMeshError(f"{_where(name, None)}: packed 3D video needs both vertex_offsets and face_offsets")
    v, f = np.asarray(seq.vertices), np.asarray(seq.faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InvalidMeshError(f"{_where(name, None)}: packed vertices must have shape (sum V_f, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise InvalidMeshError(f"{_where(name, None)}: packed faces must have shape (sum T_f, 3), got {f.shape}")
    if not np.issubdtype(v.dtype, np.floating):
        raise InvalidMeshError(f"{_where(name, None)}: vertices must be floating point, got {v.dtype}")
    if not np.issubdtype(f.dtype, np.integer):
        raise InvalidMeshError(f"{_where(name, None)}: face indices must be integers, got {f.dtype}")
    vo = _offsets(seq.vertex_offsets, len(v), "vertex_offsets", name)
    fo = _offsets(seq.face_offsets, len(f), "face_offsets", name)
    if len(vo) != len(fo):
        raise InvalidMeshError(
            f"{_where(name, None)}: vertex_offsets give {len(vo) - 1} frames, face_offsets {len(fo) - 1}"
        )
    if len(vo) < 2:
        raise InvalidMeshError(f"{_where(name, None)}: sequence has no frames")
    for i in range(len(vo) - 1):  # views; a copy only where the dtypes are not float32 and int32
        mesh_arrays(v[vo[i] : vo[i + 1]], f[fo[i] : fo[i + 1]], where=_where(name, i))
    v, f = np.ascontiguousarray(v, dtype=np.float32), np.ascontiguousarray(f, dtype=np.int32)
    _no_texture(seq)
    if seq.colors is not None:
        seq.colors = _colors(seq.colors, len(v), _where(name, None))
    seq.vertices, seq.faces, seq.vertex_offsets, seq.face_offsets = v, f, vo, fo


def _no_texture(seq: MeshSequence) -> None:
    if seq.uv is not None or seq.uv_faces is not None or seq.texture is not None:
        raise InvalidMeshError(
            f"{_where(seq.name, None)}: texture coordinates need one connectivity for all frames; "
            "use per-frame vertex colours for 3D video"
        )
