"""Point caches for Blender, Maya, Houdini and 3ds Max: PC2 and MDD, beside a rest mesh.

A point cache holds vertex positions only, frame after frame; the connectivity, texture
coordinates and texture travel in the rest mesh (an OBJ of frame 0, vertex order kept, as
:func:`~surfanim.io.meshfile.write_obj` writes it), to which a DCC applies the cache
(Blender's Mesh Cache modifier, Maya's Geometry Cache import, Houdini's File node). Both
formats need one vertex count for every frame: 4D video only.

Coordinates are the sequence's own: metres, y up, right-handed; no axis is swapped. Blender
(z up) and 3ds Max read y-up caches with their importer's axis option (Blender's Mesh Cache
modifier: *Forward -Z*, *Up Y*), Maya and Houdini (y up) read them as they are.

PC2 (little endian): ``char[12] "POINTCACHE2\\0"``, ``int32 version = 1``, ``int32 points``,
``float32 start_frame``, ``float32 sample_rate`` (frames per sample), ``int32 samples``, then
``float32 x, y, z`` per point per sample. Written with start frame 0 and one sample a frame.

MDD (big endian): ``int32 frames``, ``int32 points``, ``float32 time`` per frame (seconds),
then ``float32 x, y, z`` per point per frame.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from surfanim.errors import InputError

POINT_CACHE_FORMATS = ("pc2", "mdd")


def check_point_cache(seq, fmt: str) -> None:
    """Refuse 3D video (a point cache has one vertex count), in one line."""
    if not seq.consistent_topology:
        raise InputError(
            f"{seq.name}: a {fmt.upper()} point cache needs one vertex count in every frame; "
            "this is 3D video (export it as GLB, USD or a folder of frames)"
        )


def _frames(vertices, rows: int = 64):
    """Slabs of frames (held on disk or not), float32."""
    for start in range(0, vertices.shape[0], rows):
        yield np.asarray(vertices[start : start + rows], np.float32)


def write_pc2(path: str | Path, seq) -> None:
    """Write the sequence's frames as a PC2 point cache (start frame 0, a sample a frame).

    Parameters
    ----------
    path : str or Path
        The ``.pc2`` file.
    seq : MeshSequence
        4D video; frames are read a slab at a time.

    Raises
    ------
    InputError
        The sequence is 3D video.
    """
    check_point_cache(seq, "pc2")
    with open(path, "wb") as fh:
        fh.write(struct.pack("<12siiffi", b"POINTCACHE2\0", 1, seq.n_vertices, 0.0, 1.0, seq.n_frames))
        for slab in _frames(seq.vertices):
            fh.write(slab.astype("<f4").tobytes())


def write_mdd(path: str | Path, seq) -> None:
    """Write the sequence's frames as an MDD point cache (times ``k / fps`` seconds).

    Parameters
    ----------
    path : str or Path
        The ``.mdd`` file.
    seq : MeshSequence
        4D video; frames are read a slab at a time.

    Raises
    ------
    InputError
        The sequence is 3D video.
    """
    check_point_cache(seq, "mdd")
    with open(path, "wb") as fh:
        fh.write(struct.pack(">ii", seq.n_frames, seq.n_vertices))
        fh.write((np.arange(seq.n_frames) / seq.fps).astype(">f4").tobytes())
        for slab in _frames(seq.vertices):
            fh.write(slab.astype(">f4").tobytes())


def write_point_cache(folder: Path, seq, fmt: str, stem: str) -> list[Path]:
    """The cache and its rest mesh in ``folder``: ``STEM.pc2|mdd`` and ``STEM.obj`` (with
    ``STEM.mtl`` and ``STEM.png`` when the sequence is textured).

    Parameters
    ----------
    folder : Path
        An existing folder.
    seq : MeshSequence
        4D video.
    fmt : {"pc2", "mdd"}
        The cache format.
    stem : str
        File name stem of every file written.

    Returns
    -------
    list of Path
        The files written.
    """
    from surfanim.io.meshfile import write_obj

    if fmt not in POINT_CACHE_FORMATS:
        raise InputError(f"point cache format must be pc2 or mdd, not {fmt!r}")
    cache = folder / f"{stem}.{fmt}"
    (write_pc2 if fmt == "pc2" else write_mdd)(cache, seq)
    rest = folder / f"{stem}.obj"
    write_obj(rest, seq.frame_vertices(0), seq.faces, uv=seq.uv, uv_faces=seq.uv_faces, texture=seq.texture)
    return sorted(folder.iterdir())
