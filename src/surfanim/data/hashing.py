"""Content hashes: the keys that make cached results impossible to reuse when stale."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from typing import Any

import numpy as np

from surfanim.tolerances import SLAB_BYTES


def canonical_json(value: Any) -> str:
    """JSON with sorted keys and no whitespace: equal values give equal strings.

    Parameters
    ----------
    value : JSON-serialisable
        Numpy scalars and arrays are converted to Python numbers and lists.

    Returns
    -------
    str
        The canonical JSON text.

    Raises
    ------
    TypeError
        ``value`` holds something that is not JSON-serialisable.
    """
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=_default)


def _default(value: Any):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def hash_arrays(parts: Iterable[Any]) -> str:
    """Hex digest over a mix of arrays (dtype, shape and bytes) and JSON-able values.

    Parameters
    ----------
    parts : iterable
        ``None``, numpy arrays (hashed with their dtype and shape) or JSON-serialisable
        values (hashed as :func:`canonical_json`), in order.

    Returns
    -------
    str
        32 hex digits (BLAKE2b, 16 bytes).
    """
    h = hashlib.blake2b(digest_size=16)
    for part in parts:
        if part is None:
            h.update(b"\x00none")
        elif is_array(part):
            h.update(f"{np.dtype(part.dtype).str}{tuple(part.shape)}".encode())
            # A slab of rows at a time: the same bytes in the same order as the whole array, so
            # an array held on disk (zarr) hashes as it would in memory, without being loaded.
            rows = max(1, SLAB_BYTES // max(1, int(np.prod(part.shape[1:])) * np.dtype(part.dtype).itemsize))
            for start in range(0, max(part.shape[0], 1) if part.ndim else 1, rows):
                h.update(np.ascontiguousarray(part[start : start + rows] if part.ndim else part).data)
        else:
            h.update(canonical_json(part).encode())
    return h.hexdigest()


def is_array(value: Any) -> bool:
    """Whether ``value`` is a numpy array or an array held elsewhere (a zarr array: ``shape``,
    ``dtype`` and slicing), as opposed to a JSON-able value.

    Parameters
    ----------
    value : object

    Returns
    -------
    bool
    """
    return isinstance(value, np.ndarray) or (
        hasattr(value, "shape") and hasattr(value, "dtype") and hasattr(value, "__getitem__") and hasattr(value, "ndim")
    )


def sequence_hash(seq) -> str:
    """Content hash of a :class:`~surfanim.data.sequence.MeshSequence`.

    Stores record it, so its input never changes: 3D video is hashed frame by frame (every
    frame's vertices, then faces, then colours), as when it was held as per-frame lists.

    Parameters
    ----------
    seq : MeshSequence
        Name, fps, metadata, geometry and appearance all enter the hash.

    Returns
    -------
    str
        32 hex digits, as :func:`hash_arrays`.
    """
    per_frame = not seq.consistent_topology
    parts: list[Any] = [seq.name, seq.fps, per_frame, seq.metadata]
    if per_frame:
        frames = range(seq.n_frames)
        parts += [seq.frame_vertices(i) for i in frames] + [seq.frame_faces(i) for i in frames]
        if seq.colors is not None:
            parts += [seq.frame_colors(i) for i in frames]
    else:
        parts += [seq.vertices, seq.faces, seq.colors]
    parts += [seq.uv, seq.uv_faces, seq.texture]
    return hash_arrays(parts)


def combine(hashes: Iterable[str], extra: Any = None) -> str:
    """One hash from an ordered list of hashes and optional JSON-able parameters.

    Parameters
    ----------
    hashes : iterable of str
        Input hashes; their order matters.
    extra : JSON-serialisable, optional
        Parameters hashed with them.

    Returns
    -------
    str
        32 hex digits, as :func:`hash_arrays`.
    """
    return hash_arrays([list(hashes), extra])
