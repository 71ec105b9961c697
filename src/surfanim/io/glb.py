"""The GLB writer: a sequence as a binary glTF that plays in any glTF viewer.

Layouts (what :func:`write_glb` writes):

* 4D video: one mesh whose frames are morph targets, one per frame, shown in turn by
  linearly interpolated weights. Vertices are split only where one position meets different
  texture coordinate *values* (:func:`~surfanim.data.geometry.split_seams`), so a studio
  mesh of 10,092 positions has 11,148 glTF vertices, not one per face corner. Each glTF
  vertex carries ``_SURFANIM_VERTEX``, the index of the position it came from, so the reader
  welds the seams again: an export reads back with the sequence's own vertex count and
  connectivity.
* 3D video: one node per frame, shown in turn by a STEP scale animation; identical
  connectivity (or whole identical frames) is written once and shared.

Normals, per frame, int8 (``KHR_mesh_quantization``, required in every layout). glTF adds a
morph target's normal to the base normal and normalises the sum; the base must be a unit
vector, and a difference of unit normals spans [-2, 2], beyond a normalised int8. So with
``compress="none"`` every frame's target holds that frame's unit normal itself, and one more
target, always fully on, holds minus the base normal: base + (-base) + n_k = n_k (frame 0's
and that cancelling target have no position data: accessors without a buffer view read as
zeros). The quantized layouts chain their targets instead (frame k minus frame k - 1,
cumulative weights, :func:`_chained_targets`), where normal steps are small.

Compression (``compress``):

* ``"none"``: positions float32, exactly the sequence's (up to the float32 sum base + delta).
* ``"quantize"``: ``KHR_mesh_quantization`` alone, readable without any decoder: morph
  deltas as int16 on a grid of ``max |delta| / 32767`` after the frame's root translation
  (its bounding-box centre, animated on the node) is taken out, texture coordinates as
  uint16. The grid step is recorded in the scene's ``extras`` (``surfanim.position_step_m``);
  the error is at most half a step per coordinate.
* ``"meshopt"``: the quantized data, vertices reordered for the vertex cache and fetch, and
  every attribute, index and animation buffer view compressed with
  ``EXT_meshopt_compression`` (the ``meshoptimizer`` package's codec, vertex codec version 0
  as that extension requires).

The binary chunk is spooled to a temporary file as it is built and frames are read a slab at
a time, so memory does not grow with the length (the file does: a 4D video's morph weights
are frames x (frames + 1) floats).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import struct
from collections.abc import Iterable, Iterator
from typing import Any, BinaryIO, Literal

import numpy as np

from surfanim.data.colors import srgb_to_linear
from surfanim.data.geometry import split_seams, vertex_normals
from surfanim.errors import InputError

Compress = Literal["none", "quantize", "meshopt"]
COMPRESS_CHOICES = ("none", "quantize", "meshopt")

#: The attribute that names each glTF vertex's position in the sequence (a float, as glTF
#: forbids unsigned integer application attributes; exact up to 2**24 vertices).
VERTEX_ATTRIBUTE = "_SURFANIM_VERTEX"

_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_COMPONENT = {
    np.dtype("float32"): 5126,
    np.dtype("uint32"): 5125,
    np.dtype("uint16"): 5123,
    np.dtype("int16"): 5122,
    np.dtype("uint8"): 5121,
    np.dtype("int8"): 5120,
}


def glb_weight_bytes(frames: int) -> float:
    """Bytes of a 4D video GLB's morph weights (and their copy in the file being built): a
    weight per target (one per frame and the normals' cancelling one) per key, so they grow
    with the square of the frame count."""
    return 8.0 * frames * (frames + 1)


# A GLB's header and chunk lengths are uint32: one file holds at most 4 GiB.
GLB_LIMIT = 2**32 - 1


def check_glb_size(frames: int, vertices: int, what: str, lower: str, *, consistent: bool = True) -> None:
    """Refuse, before any work, a sequence whose GLB cannot be written (over 4 GiB).

    The figure is a lower bound of what :func:`write_glb` writes at its most compact: int16
    positions (6 bytes) and int8 normals (3) per vertex and frame, and for 4D video a float32
    weight per target and key, ``frames * (frames + 1)`` of them.

    Parameters
    ----------
    frames, vertices : int
        The sequence's size.
    what : str
        What makes it, for the message (``"synthesizing 30000 frames of 2000 vertices"``).
    lower : str
        The options that lower it.
    consistent : bool
        4D video (morph targets) rather than 3D video (a node per frame).

    Raises
    ------
    InputError
        The GLB would exceed 4 GiB.
    """
    need = 9.0 * frames * vertices + (4.0 * frames * (frames + 1) if consistent else 0.0)
    if need > GLB_LIMIT:
        raise InputError(
            f"{what}: its GLB would take at least {need / 2**30:.1f} GiB, more than the 4 GiB one glTF binary "
            f"file can hold: {lower}"
        )


def _meshopt():
    try:
        import meshoptimizer
    except ImportError:
        raise InputError(
            "--compress meshopt needs the meshoptimizer package: pip install 'surfanim[gltf]'"
            " (or --compress quantize, which needs none)"
        ) from None
    meshoptimizer.encode_vertex_version(0)  # EXT_meshopt_compression decoders read version 0 only
    return meshoptimizer


class _GlbBuilder:
    """A GLB document whose binary chunk is spooled to a temporary file as it is built, so a
    long sequence is written without its buffer ever being held in memory.

    With ``meshopt`` every buffer view but the image's is written compressed
    (``EXT_meshopt_compression``); its uncompressed layout lives in a fallback buffer that
    holds no data.
    """

    def __init__(self, *, meshopt: bool = False):
        import tempfile

        self.bin = tempfile.TemporaryFile()
        self.length = 0
        self.fallback = 0  # bytes of the (data-less) uncompressed buffer
        self.meshopt = _meshopt() if meshopt else None
        self.extensions: set[str] = set()
        self.doc: dict[str, Any] = {
            "asset": {"version": "2.0", "generator": "surfanim"},
            "buffers": [],
            "bufferViews": [],
            "accessors": [],
        }

    def _pad(self) -> None:
        if self.length % 4:
            self.bin.write(b"\0" * (-self.length % 4))
            self.length += -self.length % 4

    def _write(self, pieces: Iterable[bytes]) -> tuple[int, int]:
        self._pad()
        start = self.length
        for piece in pieces:
            self.bin.write(piece)
            self.length += len(piece)
        return start, self.length - start

    def view(
        self,
        data: bytes | Iterable[bytes],
        target: int | None = None,
        *,
        stride: int | None = None,
        plain: bool = False,
    ) -> int:
        """A buffer view of ``data`` (bytes, or pieces written one after another).

        ``stride`` is the element size: recorded for vertex attributes, and the unit meshopt
        encodes; ``plain`` keeps the view uncompressed (the image).
        """
        pieces = [data] if isinstance(data, (bytes, bytearray)) else data
        if self.meshopt is None or plain:
            start, length = self._write(pieces)
            view: dict[str, Any] = {"buffer": 0, "byteOffset": start, "byteLength": length}
        else:
            raw = b"".join(pieces)
            size = stride or 4
            count = len(raw) // size
            if target == _ELEMENT_ARRAY_BUFFER:
                # INDICES, not TRIANGLES: the triangle codec may rotate a triangle's corners,
                # and the connectivity is to read back exactly as it was.
                mode = "INDICES"
                idx = np.frombuffer(raw, "<u2" if size == 2 else "<u4").astype(np.uint32)
                enc = self.meshopt.encode_index_sequence(idx, len(idx), int(idx.max()) + 1)
            else:
                mode = "ATTRIBUTES"
                enc = self.meshopt.encode_vertex_buffer(np.frombuffer(raw, np.uint8).reshape(count, size), count, size)
            start, length = self._write([enc])
            self.fallback += -self.fallback % 4
            view = {
                "buffer": 1,
                "byteOffset": self.fallback,
                "byteLength": len(raw),
                "extensions": {
                    "EXT_meshopt_compression": {
                        "buffer": 0,
                        "byteOffset": start,
                        "byteLength": length,
                        "byteStride": size,
                        "count": count,
                        "mode": mode,
                    }
                },
            }
            self.fallback += len(raw)
            self.extensions.add("EXT_meshopt_compression")
        if target:
            view["target"] = target
        if target == _ARRAY_BUFFER and stride:
            view["byteStride"] = stride
        self.doc["bufferViews"].append(view)
        return len(self.doc["bufferViews"]) - 1

    def accessor(
        self,
        arr: np.ndarray,
        *,
        kind: str,
        target: int | None = None,
        normalized: bool = False,
        minmax: bool = False,
    ) -> int:
        """An accessor over ``arr`` (rows of one element each), in a view of its own.

        Vertex attribute rows are padded to a multiple of 4 bytes (glTF aligns every element
        of a vertex attribute to 4 bytes): an int8 VEC3 takes 4.
        """
        arr = np.ascontiguousarray(arr)
        rows = arr.reshape(arr.shape[0], -1)
        width = rows.shape[1] * arr.dtype.itemsize
        stride = width
        if target == _ARRAY_BUFFER and width % 4:
            stride = width + (-width % 4)
            padded = np.zeros((rows.shape[0], stride), np.uint8)
            padded[:, :width] = rows.view(np.uint8).reshape(rows.shape[0], width)
            data = padded.tobytes()
        else:
            data = rows.tobytes()
        acc: dict[str, Any] = {
            "bufferView": self.view(data, target, stride=stride),
            "componentType": _COMPONENT[arr.dtype],
            "count": int(arr.shape[0]),
            "type": kind,
        }
        if normalized:
            acc["normalized"] = True
        if minmax:
            acc["min"], acc["max"] = _minmax(rows)
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def zeros(self, count: int, kind: str = "VEC3") -> int:
        """A float accessor of zeros with no buffer view (it costs no bytes)."""
        n = {"SCALAR": 1, "VEC3": 3}[kind]
        self.doc["accessors"].append(
            {"componentType": 5126, "count": count, "type": kind, "min": [0.0] * n, "max": [0.0] * n}
        )
        return len(self.doc["accessors"]) - 1

    def finish(self, fh: BinaryIO) -> None:
        """Write the GLB container to ``fh``: header, JSON chunk, then the spooled binary chunk."""
        self._pad()
        self.doc["buffers"] = [{"byteLength": self.length}]
        if self.fallback:
            self.doc["buffers"].append(
                {"byteLength": self.fallback, "extensions": {"EXT_meshopt_compression": {"fallback": True}}}
            )
        if self.extensions:
            self.doc["extensionsUsed"] = sorted(self.extensions)
            self.doc["extensionsRequired"] = sorted(self.extensions)
        text = json.dumps(self.doc, separators=(",", ":")).encode()
        text += b" " * (-len(text) % 4)
        fh.write(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text) + 8 + self.length))
        fh.write(struct.pack("<II", len(text), 0x4E4F534A) + text)
        fh.write(struct.pack("<II", self.length, 0x004E4942))
        self.bin.seek(0)
        shutil.copyfileobj(self.bin, fh, 16 << 20)
        self.bin.close()


def _minmax(rows: np.ndarray) -> tuple[list, list]:
    if rows.dtype.kind == "f":
        return rows.min(0).tolist(), rows.max(0).tolist()
    return [int(x) for x in rows.min(0)], [int(x) for x in rows.max(0)]


def _int8_normals(n: np.ndarray) -> np.ndarray:
    """Unit normals ``(V, 3)`` as normalised int8 (glTF decodes ``max(c / 127, -1)``)."""
    return np.clip(np.round(n * 127.0), -127, 127).astype(np.int8)


def _unit_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals; +y where a vertex's faces cancel or are degenerate (a glTF
    NORMAL must be a unit vector)."""
    n = vertex_normals(vertices, faces)
    zero = ~np.any(n, axis=1)
    n[zero] = (0.0, 1.0, 0.0)
    return n


def glb_bytes(seq, *, compress: Compress = "quantize") -> bytes:
    """The GLB :func:`write_glb` writes, as bytes (for small sequences and tests)."""
    import io

    fh = io.BytesIO()
    write_glb(seq, fh, compress=compress)
    return fh.getvalue()


def _slabs(vertices, first: int = 0, rows: int = 64) -> Iterator[np.ndarray]:
    """Frames ``first ..`` of ``vertices`` one at a time, read a slab of ``rows`` at a time
    (frames held on disk are read once, not once per frame)."""
    for start in range(first, vertices.shape[0], rows):
        yield from np.asarray(vertices[start : start + rows])


def write_glb(seq, fh: BinaryIO, *, compress: Compress = "quantize") -> None:
    """A binary glTF that plays the sequence at its fps in any glTF viewer.

    4D video becomes one mesh whose frames are morph targets (positions and normals, weights
    keyed per frame, linearly interpolated); 3D video becomes one node per frame, shown in
    turn by a STEP scale animation. Textures are embedded as PNG; vertex colours become
    linear ``COLOR_0``. See the module docstring for the layout and what ``compress`` does.

    Parameters
    ----------
    seq : MeshSequence
        The sequence (metres, y up, as glTF wants); its vertices may be held on disk (zarr).
    fh : binary file
        Written from its current position.
    compress : {"quantize", "none", "meshopt"}
        ``"quantize"`` (default): ``KHR_mesh_quantization``, int16 positions on a grid of
        about 1/45,000 of the motion's extent (the studio walk: 21 um, errors below 11 um;
        every GLB needs the extension anyway for its int8 normals), 1.28x the raw float32
        vertex data; ``"none"``: float32 positions, exact, 1.66x; ``"meshopt"``: quantized
        and ``EXT_meshopt_compression``, 0.49x.

    Raises
    ------
    InputError
        ``compress`` is unknown, or ``"meshopt"`` without the meshoptimizer package.
    """
    if compress not in COMPRESS_CHOICES:
        raise InputError(f"compress must be one of {', '.join(COMPRESS_CHOICES)}, not {compress!r}")
    b = _GlbBuilder(meshopt=compress == "meshopt")
    b.extensions.add("KHR_mesh_quantization")  # int8 normals, in every layout
    material = _material(b, seq, jpeg=compress == "meshopt")
    if seq.consistent_topology:
        _write_4d(b, seq, material, quantize=compress != "none", reorder=compress == "meshopt")
    else:
        _write_3d(b, seq, material, quantize=compress != "none")
    b.doc["scenes"] = [{"nodes": [0]}]
    b.doc["scene"] = 0
    b.finish(fh)


def _gpu_vertices(seq) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(vertex_index (V',) int64, faces (T, 3) uint32 over the glTF vertices, uv (V', 2) or
    None): positions split only where their texture coordinate values differ."""
    if seq.uv is not None and seq.uv_faces is not None:
        index, split_uv, faces = split_seams(seq.faces, seq.uv_faces, seq.uv)
        return index, faces, split_uv
    own = None if seq.uv is None else np.asarray(seq.uv, np.float32)
    return np.arange(seq.n_vertices), seq.faces.astype(np.uint32), own


def _fetch_order(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """The vertices in the order the triangles first use them (meshoptimizer's vertex fetch
    order): ``(faces', order)`` with glTF vertex ``i`` = old vertex ``order[i]``. Neighbours
    then sit close in the buffer, which is what meshopt's delta coding compresses. The
    triangles keep their order, so the connectivity reads back as it was."""
    mo = _meshopt()
    idx = np.ascontiguousarray(faces, np.uint32).reshape(-1)
    remap = np.zeros(n_vertices, np.uint32)
    mo.optimize_vertex_fetch_remap(remap, idx, len(idx), n_vertices)  # old -> new
    order = np.empty(n_vertices, np.int64)
    order[remap.astype(np.int64)] = np.arange(n_vertices)
    return remap[idx].reshape(-1, 3), order


def _indices(b: _GlbBuilder, faces: np.ndarray, n_vertices: int) -> int:
    # uint16 below 65535 vertices (that value is reserved for primitive restart).
    dtype = np.uint16 if n_vertices < 65535 else np.uint32
    return b.accessor(np.asarray(faces, dtype).reshape(-1), kind="SCALAR", target=_ELEMENT_ARRAY_BUFFER)


def _write_4d(b: _GlbBuilder, seq, material: int | None, *, quantize: bool, reorder: bool) -> None:
    index, faces, uv = _gpu_vertices(seq)
    if reorder:
        faces, order = _fetch_order(faces, len(index))
        index, uv = index[order], None if uv is None else uv[order]
    n_frames, n = seq.n_frames, len(index)
    first = np.asarray(seq.vertices[0], np.float32)
    base = first[index]
    base_normals = _unit_normals(first, seq.faces)[index]
    node: dict[str, Any] = {"name": seq.name, "mesh": 0}
    shift = np.zeros((n_frames, 3), np.float32)
    step = 1.0
    if quantize:
        # Root translation: each frame's bounding-box centre, taken out of the deltas so the
        # int16 grid spans the body's own motion, not the distance walked (the studio walk:
        # 0.69 m instead of 5.4 m, a 21 um grid).
        centre = seq.frame_bounds().mean(axis=1)
        shift = (centre - centre[0]).astype(np.float32)
        step = _grid_step(seq, index, base, shift)
        node["scale"] = [step] * 3
        b.doc["extras"] = {"surfanim": {"position_step_m": step}}
    prim: dict[str, Any] = {
        "attributes": {
            "POSITION": b.accessor(
                (base / np.float32(step)).astype(np.float32), kind="VEC3", target=_ARRAY_BUFFER, minmax=True
            ),
            "NORMAL": b.accessor(base_normals, kind="VEC3", target=_ARRAY_BUFFER),
        },
        "indices": _indices(b, faces, n),
    }
    if uv is not None:
        st = np.stack([uv[:, 0], 1 - uv[:, 1]], 1).astype(np.float32)  # glTF's origin is top-left
        if quantize and st.min() >= 0 and st.max() <= 1:
            prim["attributes"]["TEXCOORD_0"] = b.accessor(
                np.round(st * 65535).astype(np.uint16), kind="VEC2", target=_ARRAY_BUFFER, normalized=True
            )
        else:
            prim["attributes"]["TEXCOORD_0"] = b.accessor(st, kind="VEC2", target=_ARRAY_BUFFER)
    if seq.colors is not None:
        prim["attributes"]["COLOR_0"] = b.accessor(srgb_to_linear(seq.colors[index]), kind="VEC3", target=_ARRAY_BUFFER)
    prim["attributes"][VERTEX_ATTRIBUTE] = b.accessor(index.astype(np.float32), kind="SCALAR", target=_ARRAY_BUFFER)
    if material is not None:
        prim["material"] = material
    mesh: dict[str, Any] = {"name": seq.name, "primitives": [prim]}
    b.doc["nodes"] = [node]
    b.doc["meshes"] = [mesh]
    frames = ((v[index], _unit_normals(v, seq.faces)[index]) for v in _slabs(seq.vertices, 1))
    if quantize:
        prim["targets"] = _chained_targets(b, frames, base, base_normals, shift, step)
        mesh["weights"] = [0.0] * (n_frames - 1)
    else:
        prim["targets"] = _frame_targets(b, frames, base, base_normals)
        mesh["weights"] = [0.0] * (n_frames - 1) + [1.0, 1.0]  # the rest pose: frame 0
    if n_frames > 1:
        times = (np.arange(n_frames) / seq.fps).astype(np.float32)
        samplers = [
            {
                "input": b.accessor(times, kind="SCALAR", minmax=True),
                "output": _weights_accessor(b, n_frames, chained=quantize),
                "interpolation": "LINEAR",
            }
        ]
        channels = [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]
        if np.any(shift):
            samplers.append({"input": samplers[0]["input"], "output": b.accessor(shift, kind="VEC3")})
            channels.append({"sampler": 1, "target": {"node": 0, "path": "translation"}})
        b.doc["animations"] = [{"name": seq.name, "samplers": samplers, "channels": channels}]


def _grid_step(seq, index: np.ndarray, base: np.ndarray, shift: np.ndarray) -> float:
    """The int16 grid (metres a unit) of the chained targets: every frame's offset from the
    base and every frame-to-frame step must fit in +-32767 units."""
    reach, stride, previous = 0.0, 0.0, None
    for k, v in enumerate(_slabs(seq.vertices)):
        offset = v[index] - base - shift[k]
        reach = max(reach, float(np.abs(offset).max()))
        if previous is not None:
            stride = max(stride, float(np.abs(offset - previous).max()))
        previous = offset
    # A step of 2x the offset's own grid when a frame jumps by more than the whole reach.
    need = max(reach, stride / 2.0)
    return need / 32767.0 if need > 0 else 1.0


def _frame_targets(b: _GlbBuilder, frames, base: np.ndarray, base_normals: np.ndarray) -> list[dict]:
    """One target per frame (float32 position delta, the frame's unit normal), frame 0's,
    and the cancelling one; weights one-hot (:func:`_weights_accessor`)."""
    n = len(base)
    targets = []
    for v, normals in frames:
        targets.append(
            {
                "POSITION": b.accessor((v - base).astype(np.float32), kind="VEC3", target=_ARRAY_BUFFER, minmax=True),
                "NORMAL": b.accessor(_int8_normals(normals), kind="VEC3", target=_ARRAY_BUFFER, normalized=True),
            }
        )
    for normals in (base_normals, -base_normals):  # frame 0, then the cancelling target
        targets.append(
            {
                "POSITION": b.zeros(n),
                "NORMAL": b.accessor(_int8_normals(normals), kind="VEC3", target=_ARRAY_BUFFER, normalized=True),
            }
        )
    return targets


def _chained_targets(
    b: _GlbBuilder, frames, base: np.ndarray, base_normals: np.ndarray, shift: np.ndarray, step: float
) -> list[dict]:
    """Target k - 1 holds frame k minus frame k - 1, as integers on the grid (int16 positions,
    int8 normal steps); weights are cumulative (key k turns targets 0 .. k - 1 fully on), so
    frame k is the base plus the sum of the first k steps.

    The position sums are exact: integers, so the float sums a viewer does are too, and frame
    k lands on its own grid point (at most half a step from the sequence). A normal's step
    beyond one int8 (a turn of more than ~60 degrees in one frame) carries its remainder to
    the next frame. Small steps are what meshopt compresses best (16% smaller than offsets
    from frame 0 on the studio walk).
    """
    previous = np.zeros((len(base), 3), np.int64)
    normal_sum = np.round(base_normals * 127.0).astype(np.int64)  # the base, as the chain sees it
    targets = []
    for k, (v, normals) in enumerate(frames, start=1):
        grid = np.round((v - base - shift[k]) / step).astype(np.int64)
        dq = grid - previous
        previous = grid
        dn = np.clip(np.round(normals * 127.0).astype(np.int64) - normal_sum, -127, 127)
        normal_sum += dn
        targets.append(
            {
                "POSITION": b.accessor(dq.astype(np.int16), kind="VEC3", target=_ARRAY_BUFFER, minmax=True),
                "NORMAL": b.accessor(dn.astype(np.int8), kind="VEC3", target=_ARRAY_BUFFER, normalized=True),
            }
        )
    return targets


def _weights_accessor(b: _GlbBuilder, frames: int, *, chained: bool) -> int:
    """The morph weights, a row per key, written a block of keys at a time.

    Chained (``frames - 1`` targets): key k turns targets 0 .. k - 1 on. Per frame
    (``frames + 1`` targets): key k shows its frame's target (k - 1; frame 0's is target
    F - 1) and the cancelling one (target F)."""
    width = frames - 1 if chained else frames + 1

    def rows():
        for start in range(0, frames, 256):
            keys = np.arange(start, min(frames, start + 256))
            if chained:
                block = (np.arange(width)[None, :] < keys[:, None]).astype(np.float32)
            else:
                block = np.zeros((len(keys), width), np.float32)
                block[np.arange(len(keys)), np.where(keys >= 1, keys - 1, frames - 1)] = 1.0
                block[:, frames] = 1.0
            yield block.tobytes()

    b.doc["accessors"].append(
        {"bufferView": b.view(rows(), stride=4), "componentType": 5126, "count": frames * width, "type": "SCALAR"}
    )
    return len(b.doc["accessors"]) - 1


def _write_3d(b: _GlbBuilder, seq, material: int | None, *, quantize: bool) -> None:
    """One node per frame; identical frames share a mesh, identical connectivity one index
    accessor (content hashes of the arrays)."""
    b.doc["meshes"], b.doc["nodes"] = [], [{"name": seq.name, "children": list(range(1, seq.n_frames + 1))}]
    samplers, channels = [], []
    dt = np.float32(1.0 / seq.fps)
    meshes: dict[bytes, tuple[int, list[float], list[float]]] = {}
    indices: dict[bytes, int] = {}
    for k in range(seq.n_frames):
        v, f = np.asarray(seq.frame_vertices(k), np.float32), np.asarray(seq.frame_faces(k))
        c = seq.frame_colors(k)
        key = hashlib.blake2b(v.tobytes() + f.tobytes() + (b"" if c is None else c.tobytes())).digest()
        if key not in meshes:
            translation, scale = [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]
            if quantize:
                lo, hi = v.min(0), v.max(0)
                centre = (lo + hi) / 2
                reach = float((hi - lo).max()) / 2
                s = reach / 32767.0 if reach > 0 else 1.0
                pos = b.accessor(
                    np.round((v - centre) / s).astype(np.int16), kind="VEC3", target=_ARRAY_BUFFER, minmax=True
                )
                translation, scale = [float(x) for x in centre], [s] * 3
            else:
                pos = b.accessor(v, kind="VEC3", target=_ARRAY_BUFFER, minmax=True)
            fkey = hashlib.blake2b(f.tobytes()).digest()
            if fkey not in indices:
                indices[fkey] = _indices(b, f, len(v))
            normals = _unit_normals(v, f)
            prim: dict[str, Any] = {
                "attributes": {
                    "POSITION": pos,
                    "NORMAL": b.accessor(normals, kind="VEC3", target=_ARRAY_BUFFER)
                    if not quantize
                    else b.accessor(_int8_normals(normals), kind="VEC3", target=_ARRAY_BUFFER, normalized=True),
                },
                "indices": indices[fkey],
            }
            if c is not None:
                prim["attributes"]["COLOR_0"] = b.accessor(srgb_to_linear(c), kind="VEC3", target=_ARRAY_BUFFER)
            if material is not None:
                prim["material"] = material
            b.doc["meshes"].append({"primitives": [prim]})
            meshes[key] = (len(b.doc["meshes"]) - 1, translation, scale)
        mesh_index, translation, scale = meshes[key]
        node = {"name": f"frame{k:04d}", "mesh": mesh_index, "translation": translation}
        node["scale"] = scale if k == 0 else [0.0, 0.0, 0.0]
        b.doc["nodes"].append(node)
        t = np.array([0.0, k * dt, (k + 1) * dt], np.float32) if k > 0 else np.array([0.0, dt], np.float32)
        on = np.array(scale, np.float32)
        off = np.zeros(3, np.float32)
        keyed = np.stack([off, on, off]) if k > 0 else np.stack([on, off])
        if k == seq.n_frames - 1:  # the last frame stays until the clip ends
            t, keyed = t[:-1], keyed[:-1]
        samplers.append(
            {
                "input": b.accessor(t, kind="SCALAR", minmax=True),
                "output": b.accessor(keyed, kind="VEC3"),
                "interpolation": "STEP",
            }
        )
        channels.append({"sampler": k, "target": {"node": k + 1, "path": "scale"}})
    if seq.n_frames > 1:
        b.doc["animations"] = [{"name": seq.name, "samplers": samplers, "channels": channels}]


def _material(b: _GlbBuilder, seq, *, jpeg: bool = False) -> int | None:
    """The texture's material. ``jpeg``: an RGB texture as JPEG (quality 90, as the viewer
    sends it): the studio's 1536 px texture is 0.35 MB instead of 1.8 MB as PNG."""
    if seq.texture is None:
        return None
    import io

    from PIL import Image

    buf = io.BytesIO()
    jpeg = jpeg and seq.texture.shape[2] == 3
    Image.fromarray(seq.texture).save(buf, format="JPEG", quality=90) if jpeg else Image.fromarray(seq.texture).save(
        buf, format="PNG"
    )
    mime = "image/jpeg" if jpeg else "image/png"
    b.doc["images"] = [{"bufferView": b.view(buf.getvalue(), plain=True), "mimeType": mime}]
    b.doc["samplers"] = [{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["materials"] = [
        {
            "name": "capture",
            "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0, "roughnessFactor": 0.9},
        }
    ]
    return 0
