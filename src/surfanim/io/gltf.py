"""glTF 2.0 / GLB import: every animation clip baked into a mesh sequence.

Each clip is sampled at a fixed frame rate; at each sample the node hierarchy is evaluated
(translation, rotation, scale and morph-target weight channels; LINEAR, STEP and
CUBICSPLINE interpolation) and every mesh of the scene is posed: skinned primitives by linear
blend skinning with the skin's joint matrices, rigid ones by their node's world transform
(parts parented to bones). All primitives are merged into one mesh, in a fixed order, so
every frame of every clip has the same connectivity.

Only the standard library, numpy and Pillow are used; the binary buffers are read with
``np.frombuffer`` and accessor strides, never per element.
"""

from __future__ import annotations

import base64
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from surfanim.data.geometry import quat_to_matrix
from surfanim.errors import InvalidMeshError, SurfanimError
from surfanim.memory import check_memory
from surfanim.tolerances import SLAB_BYTES

_COMPONENT = {5120: "i1", 5121: "u1", 5122: "i2", 5123: "u2", 5125: "u4", 5126: "f4"}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_NORM_MAX = {"i1": 127.0, "u1": 255.0, "i2": 32767.0, "u2": 65535.0, "u4": 4294967295.0}
#: Extensions a file may require and still be read: quantized attributes are read as any
#: accessor is; meshopt-compressed views are decoded with the meshoptimizer package.
SUPPORTED_EXTENSIONS = {"KHR_mesh_quantization", "EXT_meshopt_compression"}
#: The attribute this project's GLB writer gives each vertex: the index of the sequence's
#: position it was split from at a texture seam (surfanim.io.glb.VERTEX_ATTRIBUTE).
_VERTEX_ATTRIBUTE = "_SURFANIM_VERTEX"
#: glTF's floats are float32: a number beyond this in the JSON (which Python's json reads, as
#: it reads NaN, Infinity and 1e999) is no float32, and posed coordinates beyond it have no
#: float32 to be stored in. Bounding every value that enters the posing by it also keeps the
#: float64 products of a node chain, skinning and morphing far from overflow.
_FLOAT32_MAX = float(np.finfo(np.float32).max)


class GltfFile:
    """The JSON document and binary buffers of a .gltf or .glb file.

    Buffers are read at construction: the GLB binary chunk, ``data:`` URIs, or files beside
    the document.

    Parameters
    ----------
    path : str or Path
        A ``.gltf`` or ``.glb`` file.

    Attributes
    ----------
    path : Path
        The file.
    doc : dict
        The parsed glTF JSON document.
    buffers : list of bytes
        One per entry of ``doc["buffers"]``.

    Raises
    ------
    InvalidMeshError
        Not glTF 2.0, truncated, needs an unsupported extension, or a buffer is missing or
        short.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        data = self.path.read_bytes()
        self.buffers: list[bytes] = []
        glb_bin = None
        if data[:4] == b"glTF":
            if len(data) < 20:
                raise InvalidMeshError(f"{self.path}: truncated GLB (no JSON chunk)")
            _, version, length = struct.unpack_from("<III", data, 0)
            if version != 2:
                raise InvalidMeshError(f"{self.path}: GLB version {version} is not supported (need 2)")
            if length > len(data):
                raise InvalidMeshError(f"{self.path}: truncated GLB ({len(data)} of {length} bytes)")
            pos = 12
            chunks: dict[int, bytes] = {}
            while pos + 8 <= length:
                clen, ctype = struct.unpack_from("<II", data, pos)
                if pos + 8 + clen > length:
                    raise InvalidMeshError(f"{self.path}: truncated GLB chunk")
                chunks.setdefault(ctype, data[pos + 8 : pos + 8 + clen])
                pos += 8 + ((clen + 3) & ~3)
            if 0x4E4F534A not in chunks:
                raise InvalidMeshError(f"{self.path}: GLB has no JSON chunk")
            text = chunks[0x4E4F534A]
            glb_bin = chunks.get(0x004E4942)
        else:
            text = data
        try:
            self.doc = json.loads(text.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InvalidMeshError(f"{self.path}: not a glTF file ({exc.__class__.__name__}: {exc})") from None
        if not isinstance(self.doc, dict) or "asset" not in self.doc:
            raise InvalidMeshError(f"{self.path}: not a glTF file (no 'asset')")
        required = set(self.doc.get("extensionsRequired", [])) - SUPPORTED_EXTENSIONS
        if required:
            raise InvalidMeshError(f"{self.path}: needs unsupported glTF extensions: {', '.join(sorted(required))}")
        for i, buf in enumerate(self.doc.get("buffers", [])):
            uri = buf.get("uri")
            if buf.get("extensions", {}).get("EXT_meshopt_compression", {}).get("fallback"):
                self.buffers.append(b"")  # no data: every view into it is compressed elsewhere
                continue
            if uri is None:
                if glb_bin is None:
                    raise InvalidMeshError(f"{self.path}: buffer {i} has no data")
                self.buffers.append(glb_bin)
            elif uri.startswith("data:"):
                self.buffers.append(base64.b64decode(uri.split(",", 1)[1]))
            else:
                file = self.path.parent / uri
                if not file.is_file():
                    raise InvalidMeshError(f"{self.path}: buffer file {uri!r} is missing")
                self.buffers.append(file.read_bytes())
            if len(self.buffers[-1]) < buf.get("byteLength", 0):
                raise InvalidMeshError(f"{self.path}: buffer {i} is truncated")
        self._decoded = self._decode_meshopt()

    def _decode_meshopt(self) -> dict[int, bytes]:
        """The buffer views compressed with EXT_meshopt_compression, decoded (view -> bytes)."""
        out: dict[int, bytes] = {}
        for i, view in enumerate(self.doc.get("bufferViews", [])):
            ext = view.get("extensions", {}).get("EXT_meshopt_compression")
            if ext is None:
                continue
            try:
                import meshoptimizer
            except ImportError:
                raise InvalidMeshError(
                    f"{self.path}: is compressed with EXT_meshopt_compression; reading it needs the "
                    "meshoptimizer package (pip install 'surfanim[gltf]')"
                ) from None
            try:
                data = self.buffers[ext["buffer"]]
                off, length, count, stride = (
                    ext.get("byteOffset", 0),
                    ext["byteLength"],
                    ext["count"],
                    ext["byteStride"],
                )
                if ext.get("filter", "NONE") != "NONE":
                    raise InvalidMeshError(f"{self.path}: meshopt filter {ext['filter']} is not supported")
                raw = np.frombuffer(data, np.uint8, length, off)
                if ext["mode"] == "ATTRIBUTES":
                    decoded = meshoptimizer.decode_vertex_buffer(count, stride, raw).tobytes()
                elif ext["mode"] == "TRIANGLES":
                    decoded = meshoptimizer.decode_index_buffer(count, stride, raw).tobytes()[: count * stride]
                else:
                    decoded = meshoptimizer.decode_index_sequence(count, stride, raw).tobytes()[: count * stride]
            except (KeyError, IndexError, TypeError, ValueError, RuntimeError) as exc:
                raise InvalidMeshError(f"{self.path}: buffer view {i} cannot be decoded (meshopt: {exc})") from None
            out[i] = decoded
        return out

    def view_bytes(self, index: int) -> tuple[bytes, int, int, int | None]:
        """Where buffer view ``index`` lies.

        Parameters
        ----------
        index : int
            Index into ``doc["bufferViews"]``.

        Returns
        -------
        buffer : bytes
            The whole buffer the view is in.
        offset, length : int
            The view's byte offset and byte length in it.
        stride : int or None
            Its byte stride, None when tightly packed.
        """
        view = self.doc["bufferViews"][index]
        if index in self._decoded:
            return self._decoded[index], 0, view["byteLength"], view.get("byteStride")
        return self.buffers[view["buffer"]], view.get("byteOffset", 0), view["byteLength"], view.get("byteStride")

    def accessor_layout(self, index: int) -> tuple[dict, np.dtype, int, int]:
        """Accessor ``index``'s entry, component type, components per element and count.

        Raises
        ------
        InvalidMeshError
            No such accessor (a negative index too: -1 would read the last one, as Python
            indexes a list), or its type, component type or count is not valid.
        """
        try:
            if isinstance(index, bool) or not isinstance(index, int) or index < 0:
                raise TypeError
            acc = self.doc["accessors"][index]
            dtype = np.dtype("<" + _COMPONENT[acc["componentType"]])
            ncomp = _NCOMP[acc["type"]]
            count = acc["count"]
            if isinstance(count, bool) or not isinstance(count, int) or count < 0:
                raise TypeError
        except (KeyError, IndexError, TypeError):
            raise InvalidMeshError(f"{self.path}: accessor {index} is malformed") from None
        return acc, dtype, ncomp, count

    def accessor(self, index: int) -> np.ndarray:
        """One accessor's data, sparse substitution applied.

        Parameters
        ----------
        index : int
            Index into ``doc["accessors"]``.

        Returns
        -------
        (count, components) ndarray
            Components per element from the type (``VEC3`` 3, ``MAT4`` 16, ...); float32
            for float or normalised integer data (normalised to [0, 1], or [-1, 1] for signed
            types), else the stored integer type.

        Raises
        ------
        InvalidMeshError
            The accessor is malformed or reads past the end of its buffer view.
        """
        acc, dtype, ncomp, count = self.accessor_layout(index)
        if "bufferView" in acc:
            buf, off, length, stride = self.view_bytes(acc["bufferView"])
            off += acc.get("byteOffset", 0)
            elem = dtype.itemsize * ncomp
            stride = stride or elem
            need = off + stride * (count - 1) + elem if count else off
            view_end = off - acc.get("byteOffset", 0) + length
            if need > len(buf) or need > view_end:
                raise InvalidMeshError(
                    f"{self.path}: accessor {index} reads past the end of its buffer (truncated file?)"
                )
            arr = np.ndarray((count, ncomp), dtype, buffer=buf, offset=off, strides=(stride, dtype.itemsize)).copy()
        else:
            arr = np.zeros((count, ncomp), dtype)
        sparse = acc.get("sparse")
        if sparse:
            idx_acc = sparse["indices"]
            buf, off, _, _ = self.view_bytes(idx_acc["bufferView"])
            idx = np.frombuffer(
                buf, "<" + _COMPONENT[idx_acc["componentType"]], sparse["count"], off + idx_acc.get("byteOffset", 0)
            )
            val = sparse["values"]
            buf, off, _, _ = self.view_bytes(val["bufferView"])
            arr[idx] = np.frombuffer(buf, dtype, sparse["count"] * ncomp, off + val.get("byteOffset", 0)).reshape(
                -1, ncomp
            )
        if acc.get("normalized") and dtype.kind in "iu":
            return np.maximum(arr.astype(np.float32) / _NORM_MAX[dtype.str[1:]], -1.0)
        if dtype.kind == "f":
            with np.errstate(invalid="ignore"):  # signalling NaNs warn on any arithmetic
                finite = bool(np.isfinite(arr).all())
            if not finite:
                raise InvalidMeshError(f"{self.path}: accessor {index} holds values that are not finite")
            return arr.astype(np.float32)
        return arr

    def integers(self, index: int, what: str) -> np.ndarray:
        """An accessor that numbers things (indices, joints, ids), as int64.

        Parameters
        ----------
        index : int
            Index into ``doc["accessors"]``.
        what : str
            What it numbers, for the message (``"indices"``).

        Returns
        -------
        (count, components) int64

        Raises
        ------
        InvalidMeshError
            The accessor is malformed, or not of an integer type (a float's cast would wrap
            or warn), or holds negative values.
        """
        arr = self.accessor(index)
        if arr.dtype.kind not in "iu":
            raise InvalidMeshError(f"{self.path}: accessor {index} ({what}) is not of an integer type")
        if arr.size and arr.min() < 0:
            raise InvalidMeshError(f"{self.path}: accessor {index} ({what}) holds negative values")
        return arr.astype(np.int64)

    def image(self, index: int) -> np.ndarray:
        """Decode image ``index`` (embedded, ``data:`` URI or a file beside the document).

        Parameters
        ----------
        index : int
            Index into ``doc["images"]``.

        Returns
        -------
        (H, W, 3|4) uint8
            RGB, or RGBA where the image has alpha.

        Raises
        ------
        InvalidMeshError
            The image file is missing or cannot be decoded.
        """
        import io as _io

        from PIL import Image

        img = self.doc["images"][index]
        if "bufferView" in img:
            buf, off, length, _ = self.view_bytes(img["bufferView"])
            raw = buf[off : off + length]
        elif img.get("uri", "").startswith("data:"):
            raw = base64.b64decode(img["uri"].split(",", 1)[1])
        else:
            file = self.path.parent / img.get("uri", "")
            if not file.is_file():
                raise InvalidMeshError(f"{self.path}: image file {img.get('uri')!r} is missing")
            raw = file.read_bytes()
        try:
            with Image.open(_io.BytesIO(raw)) as im:
                return np.asarray(im.convert("RGBA" if "A" in im.mode else "RGB"), dtype=np.uint8).copy()
        except (
            OSError,
            SyntaxError,
            ValueError,
            Image.DecompressionBombError,
        ) as exc:  # PIL: SyntaxError on a broken chunk
            raise InvalidMeshError(f"{self.path}: image {index} cannot be decoded ({exc})") from None


def _numbers(value, size: int | None, what: str, path) -> np.ndarray:
    """Floats the JSON document gives (a node's TRS or matrix, morph weights, a colour factor).

    Parameters
    ----------
    value : list of numbers
        As the document has it.
    size : int or None
        How many there must be; None for any number.
    what : str
        Where they are, for the message (``"node 3 ('Hips'): rotation"``).
    path : Path
        The file, for the message.

    Returns
    -------
    (size,) float64

    Raises
    ------
    InvalidMeshError
        Not a list of that many numbers, or one is not finite as a float32 (NaN, Infinity
        and 1e999 parse in Python's json; nothing later may turn them into NaN coordinates).
    """
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1 if size is None else size)
    except (TypeError, ValueError):
        many = f"{size} " if size else ""
        raise InvalidMeshError(f"{path}: {what} is not a list of {many}numbers") from None
    if not (np.abs(arr) <= _FLOAT32_MAX).all():  # NaN fails the comparison too, without a warning
        raise InvalidMeshError(f"{path}: {what} holds values that are not finite")
    return arr


def _unit_quaternions(q: np.ndarray, what: str, path) -> np.ndarray:
    """Rotations normalised, a zero one refused: glTF's rotations are unit quaternions, and a
    zero one (a damaged key, or an accessor that points into other data) has no direction
    (0 / 0 would make the node and its whole subtree NaN). Any other length is normalised,
    as readers do."""
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if not (norm > 0).all():
        raise InvalidMeshError(f"{path}: {what} holds a rotation of length 0 (not a unit quaternion)")
    return q / norm


def _node_name(nodes: list[dict], n: int) -> str:
    name = nodes[n].get("name") if isinstance(nodes[n], dict) else None
    return f"node {n} ({name!r})" if isinstance(name, str) else f"node {n}"


# --------------------------------------------------------------------------- transforms
def slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of quaternions, along the shorter arc.

    Parameters
    ----------
    q0, q1 : (K, 4) float
        Unit quaternions (x, y, z, w) at ``u = 0`` and ``u = 1``.
    u : (K,) float
        Fractions in [0, 1].

    Returns
    -------
    (K, 4) float
        Unit quaternions.
    """
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta < 1e-6
    s = np.sin(np.where(small, 1.0, theta))
    a = np.where(small, 1 - u, np.sin((1 - u) * theta) / s)
    b = np.where(small, u, np.sin(u * theta) / s)
    out = a[:, None] * q0 + b[:, None] * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def sample_channel(times: np.ndarray, values: np.ndarray, interpolation: str, path: str, t: np.ndarray) -> np.ndarray:
    """Evaluate one animation sampler at the given times (clamped to its key range).

    Parameters
    ----------
    times : (n,) or (n, 1) float
        Key times, seconds, not decreasing (the sampler's ``input`` accessor).
    values : ndarray
        The sampler's ``output`` accessor: ``n`` key values, or ``3 n`` (in-tangent, value,
        out-tangent) for ``CUBICSPLINE``; rotations of non-zero length (see
        :func:`_sampler_keys`).
    interpolation : {"LINEAR", "STEP", "CUBICSPLINE"}
        The sampler's interpolation.
    path : str
        The channel's target path; ``"rotation"`` is slerped (LINEAR) or renormalised
        (CUBICSPLINE).
    t : (K,) float
        Times to sample, seconds.

    Returns
    -------
    (K, C) float64
        The value at each time, ``C`` components per key (4 for a rotation, the morph-target
        count for weights).
    """
    times = times.reshape(-1).astype(np.float64)
    n = len(times)
    if interpolation == "CUBICSPLINE":
        values = values.reshape(n, 3, -1)  # in-tangent, value, out-tangent
        key = values[:, 1]
    else:
        key = values.reshape(n, -1)
    if n == 1:
        return np.repeat(key[:1], len(t), axis=0).astype(np.float64)
    tc = np.clip(t, times[0], times[-1])
    i = np.clip(np.searchsorted(times, tc, side="right") - 1, 0, n - 2)
    dt = times[i + 1] - times[i]
    u = np.where(dt > 0, (tc - times[i]) / np.where(dt > 0, dt, 1.0), 0.0)
    if interpolation == "STEP":
        # A key stored a float32 rounding after the sample time counts as reached: a
        # frame-per-node 3D video keys each frame at exactly its frame time.
        reached = times[i + 1] - tc <= 1e-6 * np.maximum(1.0, np.abs(tc))  # float32 keys: ~6e-8 relative
        return np.where(reached[:, None], key[i + 1], key[i]).astype(np.float64)
    if interpolation == "CUBICSPLINE":
        u2, u3 = u * u, u * u * u
        p0, m0 = key[i], values[i, 2] * dt[:, None]
        p1, m1 = key[i + 1], values[i + 1, 0] * dt[:, None]
        out = (
            (2 * u3 - 3 * u2 + 1)[:, None] * p0
            + (u3 - 2 * u2 + u)[:, None] * m0
            + (-2 * u3 + 3 * u2)[:, None] * p1
            + (u3 - u2)[:, None] * m1
        )
        if path == "rotation":
            # Unit keys rarely give a zero spline between them; where one does, no rotation.
            norm = np.linalg.norm(out, axis=-1, keepdims=True)
            out = np.where(norm > 0, out / np.where(norm > 0, norm, 1.0), [0.0, 0.0, 0.0, 1.0])
        return out
    if path == "rotation":
        return slerp(key[i].astype(np.float64), key[i + 1].astype(np.float64), u)
    return (1 - u)[:, None] * key[i] + u[:, None] * key[i + 1]


def _sampler_keys(gl: GltfFile, sampler: dict, path: str, node: str) -> tuple[np.ndarray, np.ndarray]:
    """One animation sampler's key times and values, checked where they enter the posing.

    Parameters
    ----------
    gl : GltfFile
        The file.
    sampler : dict
        The sampler (``input``, ``output``, ``interpolation``).
    path : str
        Its channel's target path (``"rotation"``, ...).
    node : str
        The target node, for the messages (``"node 3 ('Hips')"``).

    Returns
    -------
    times : (n,) float64
        Key times, not decreasing.
    values : (n x C or 3 n x C) float
        The output accessor's values; rotation keys normalised (float64).

    Raises
    ------
    InvalidMeshError
        Values that are not finite (see :meth:`GltfFile.accessor`), key times that go back
        (the interpolation would extrapolate from the wrong keys, far beyond their values), or
        a rotation key of length 0.
    """
    times = gl.accessor(sampler["input"]).reshape(-1).astype(np.float64)
    if (np.diff(times) < 0).any():
        raise InvalidMeshError(f"{gl.path}: accessor {sampler['input']} ({node}'s {path} key times) goes back in time")
    values = gl.accessor(sampler["output"])  # float32: morph weights of a 4D-video GLB are frames^2
    if path == "rotation":
        what = f"accessor {sampler['output']} ({node}'s rotation keys)"
        if sampler.get("interpolation", "LINEAR") == "CUBICSPLINE":  # in-tangent, value, out-tangent
            values = values.reshape(len(times), 3, 4).astype(np.float64)
            values[:, 1] = _unit_quaternions(values[:, 1], what, gl.path)
        else:
            values = _unit_quaternions(values.reshape(len(times), 4).astype(np.float64), what, gl.path)
    return times, values.reshape(-1, values.shape[-1])


def _values_of(gl: GltfFile, index: int) -> int:
    """How many values accessor ``index`` holds (elements x components), from the document."""
    _, _, ncomp, count = gl.accessor_layout(index)
    return count * ncomp


def _trs_matrix(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    m = np.zeros(t.shape[:-1] + (4, 4))
    r = r / np.linalg.norm(r, axis=-1, keepdims=True)
    m[..., :3, :3] = quat_to_matrix(r[..., [3, 0, 1, 2]]) * s[..., None, :]  # glTF's x, y, z, w
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


# --------------------------------------------------------------------------- baking
#: Bytes per node and time while node matrices are made (float64): the world matrix (128)
#: and the translation, rotation and scale rows (80).
_NODE_BYTES = 208


def _pose_bytes(skinned: bool, morphed: bool) -> int:
    """Bytes per vertex and time while one primitive is posed, at most (float64 but the
    result): homogeneous positions (32), the matrix product (32) and the float32 result
    (12); morph targets' blend (24); skinning's sum (24), one influence's joint matrices
    gathered per vertex (128) and weighted (24). Their sum, though not all are held at once."""
    return 76 + 24 * morphed + 176 * skinned


#: The temporaries of one chunk of times at most: four slabs, so that a large mesh still
#: poses several frames a chunk (each chunk samples every channel again).
_CHUNK_BYTES = 4 * SLAB_BYTES


#: Bytes per primitive and time while finding what is shown: its node's 3x3 matrices
#: gathered (72) and the determinant's working copy (72), float64.
_SHOWN_BYTES = 160


def _chunk(bytes_per_time: int, most: int, budget: int = _CHUNK_BYTES) -> int:
    """Times per chunk: as many as fit ``budget``, at least 1, at most ``most``."""
    return int(max(1, min(most, budget // max(1, bytes_per_time))))


def _clips_text(names: list[str]) -> str:
    return f"clip {names[0]!r}" if len(names) == 1 else f"{len(names)} clips"


@dataclass
class _Sizes:
    """What the memory of a glTF bake depends on, and its estimates.

    The estimates are of what the bake and :func:`surfanim.io.ingest.read_gltf` allocate
    after the check, where the file and its primitives are read (and so already out of the
    available memory). The peak is the larger of two moments: the last clip baked (the
    frames, the rest pose and a chunk's temporaries, beside the primitives), and the last
    sequence made of them (the frames, their copies in metres and the packed 3D video, after
    the file's buffers and the primitives are freed, so ``freed`` is counted back).

    Attributes
    ----------
    vertices, faces : list of int
        Per primitive.
    nodes : int
        Node count.
    colors : bool
        Whether vertex colours are kept (3 bytes a vertex).
    posing : int
        Bytes per time while the largest primitive (in :func:`_pose_bytes`) is posed.
    keys : int
        Values of the largest animation sampler (one is read at a time, per chunk).
    freed : int
        Bytes the reader holds at the check that are freed before the sequences are made:
        the file's buffers and the primitives' arrays.
    steps : (int, int, int)
        Times per chunk while finding what is shown, posing one mesh and posing in turn.
    """

    vertices: list[int]
    faces: list[int]
    nodes: int
    colors: bool
    posing: int
    keys: int
    freed: int
    steps: tuple[int, int, int]

    def least(self, frames: int) -> int:
        """The least a bake of ``frames`` frames needs (each shows a primitive, at least), and
        finding what is shown: a chunk's node matrices and its primitives' 3x3 determinants."""
        finding = self.steps[0] * (_NODE_BYTES * self.nodes + _SHOWN_BYTES * len(self.vertices))
        return 12 * frames * min(self.vertices) + finding + 12 * self.keys

    def bake(self, frames: list[int], shown: list[list[np.ndarray] | None]) -> tuple[int, str]:
        """Bytes the bake of clips of ``frames`` frames needs, and those sizes in words.

        Parameters
        ----------
        frames : list of int
            Each clip's frame count.
        shown : list of (list of int arrays) or None
            Each clip's primitives shown per frame (nodes shown in turn), or None where every
            primitive is in every frame (one mesh posed: 4D video).

        Returns
        -------
        need : int
            Bytes.
        what : str
            The frames and vertices, for the message.
        """
        _, pose_step, turn_step = self.steps
        v_all = sum(self.vertices)
        v = np.asarray(self.vertices, np.int64)
        t = np.asarray(self.faces, np.int64)
        c = 3 if self.colors else 0
        posed = [f for f, s in zip(frames, shown, strict=True) if s is None]
        in_turn = [s for s in shown if s is not None]
        shown_v = sum(int(v[q].sum()) for s in in_turn for q in s)
        shown_t = sum(int(t[q].sum()) for s in in_turn for q in s)
        # The frames as baked: float32 vertices of the whole mesh (posed into one array), or
        # of the shown primitives with their faces and colours; and the rest pose.
        frames_bytes = 12 * v_all * sum(posed) + (12 + c) * shown_v + 12 * shown_t + 12 * v_all
        # One chunk posing at a time: node matrices and one primitive's temporaries (a mesh
        # shown in turn is posed one frame at a time), and the sampler being read.
        chunk = max(
            pose_step * (_NODE_BYTES * self.nodes + self.posing) if posed else 0,
            turn_step * _NODE_BYTES * self.nodes + self.posing,
        )
        baking = frames_bytes + chunk + 12 * self.keys
        # The sequences: 4D video's in metres (float32), beside the largest clip's float64
        # slab of the conversion (a copy and the product) or, after it, the validation's |v|;
        # 3D video's frames in metres and then packed (vertices, faces, colours).
        sequences = 12 * v_all * sum(posed) + 12 * shown_v + (12 + c) * shown_v + 12 * shown_t
        if posed:
            sequences += max(2 * min(SLAB_BYTES, 24 * v_all * max(posed)), 12 * v_all * max(posed))
        need = max(baking, frames_bytes + sequences - self.freed)
        parts = [f"{sum(posed)} frames of {v_all} vertices"] if posed else []
        if in_turn:
            parts.append(f"{sum(len(s) for s in in_turn)} frames, each its own mesh: {shown_v} vertices in all")
        return int(need), " and ".join(parts)


@dataclass
class BakedClip:
    """One animation baked at a frame rate.

    Attributes
    ----------
    name : str
        The clip's name (``clipN`` for an unnamed clip ``N``).
    vertices : (F, V, 3) float32 or None
        Posed vertices of the merged mesh per frame, in the file's units and axes (4D video); None when the clip shows its nodes in turn.
    duration : float
        Seconds from the first key to the last.
    frames : list of (vertices (V_f, 3) float32, faces (T_f, 3) int32, colours (V_f, 3) uint8 or None)
        The shown meshes per frame (3D video): set instead of ``vertices`` when the clip hides
        and shows nodes (by scale 0), as a frame-per-node export does.
    """

    name: str
    vertices: np.ndarray | None
    duration: float
    frames: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] | None = None


@dataclass
class GltfCharacter:
    """The merged mesh of a glTF scene and every clip baked at one frame rate.

    Attributes
    ----------
    faces : (T, 3) int32
        Triangles of all primitives, merged in scene order.
    clips : list of BakedClip
        The baked clips, in the file's order.
    uv : (V, 2) float32 or None
        Per-vertex texture coordinates (OpenGL convention, origin bottom-left), when every
        primitive uses one base-colour image.
    texture : (H, W, 3|4) uint8 or None
        That image.
    colors : (V, 3) uint8 or None
        sRGB vertex colours from base-colour factors, ``COLOR_0`` and sampled textures,
        where there is no single texture; None for an all-white mesh.
    rest : (V, 3) float32 or None
        The scene in its rest pose (no animation applied).
    metadata : dict
        ``{"source": path}``.
    uv_faces : (T, 3) int32 or None
        Corner indices into ``uv`` where the file says which vertices were split from one
        position at a texture seam (this project's own GLB, ``_SURFANIM_VERTEX``): the seams
        are welded again, ``faces`` index the welded positions and ``uv`` keeps one entry
        per glTF vertex.
    """

    faces: np.ndarray
    clips: list[BakedClip]
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    colors: np.ndarray | None = None
    rest: np.ndarray | None = None
    metadata: dict = field(default_factory=dict)
    uv_faces: np.ndarray | None = None


def _primitive_faces(prim: dict, gl: GltfFile, n_vertices: int) -> np.ndarray | None:
    mode = prim.get("mode", 4)
    idx = gl.integers(prim["indices"], "indices").reshape(-1) if "indices" in prim else np.arange(n_vertices)
    if mode == 4:
        if idx.size % 3:
            raise InvalidMeshError(f"{gl.path}: triangle index count is not a multiple of 3")
        return idx.reshape(-1, 3)
    if mode == 5:  # strip: alternate winding
        k = np.arange(idx.size - 2)
        tri = np.stack([idx[k], idx[k + 1], idx[k + 2]], 1)
        tri[1::2] = tri[1::2][:, [1, 0, 2]]
        return tri
    if mode == 6:  # fan
        k = np.arange(1, idx.size - 1)
        return np.stack([np.full(k.size, idx[0]), idx[k], idx[k + 1]], 1)
    return None  # points and lines are not surfaces


def load_gltf(path: str | Path, *, fps: float, clips: list[str] | None = None, progress=None) -> GltfCharacter:
    """Read a glTF/GLB and bake its clips (all, or the named ones) at ``fps``.

    Each clip is sampled from its first key to its last; the rest pose is posed too.

    Parameters
    ----------
    path : str or Path
        A ``.gltf`` or ``.glb`` file.
    fps : float
        Baking rate, frames per second.
    clips : list of str, optional
        Names of the clips to bake; default all.
    progress : callable, optional
        ``progress(clip_name)`` after each clip.

    Returns
    -------
    GltfCharacter

    Raises
    ------
    InvalidMeshError
        The file is malformed, has no triangle meshes, or lacks a named clip; a document
        that refers to objects it does not have (a missing mesh, node or accessor) names the
        file and the reference.
    """
    try:
        return _load_gltf(path, fps=fps, clips=clips, progress=progress)
    except SurfanimError:
        raise  # already one line naming the file (InvalidMeshError is a ValueError too)
    except (KeyError, IndexError, TypeError, ValueError, OverflowError) as exc:
        # ValueError: arrays the document sizes wrongly (a count that does not match the
        # data's shape); OverflowError: an integer beyond C's (2**63 as a count or offset).
        what = f"no {exc.args[0]!r}" if isinstance(exc, KeyError) and exc.args else f"{type(exc).__name__}: {exc}"
        raise InvalidMeshError(f"{path}: malformed glTF document ({what})") from None


def _load_gltf(path, *, fps, clips, progress) -> GltfCharacter:
    gl = GltfFile(path)
    nodes = gl.doc.get("nodes", [])
    parent, order = _node_tree(gl, nodes)
    rest_pose = _rest_trs(gl, nodes)
    prims = _mesh_primitives(gl, nodes, order)
    offsets, faces = _merged_faces(gl, prims)
    uv, texture, colors = _appearance(gl, prims)
    wanted = _wanted_clips(gl, clips)
    scene = _Scene(gl, nodes, parent, order, rest_pose, prims, offsets, colors)
    sizes = scene.sizes(wanted)
    plan = _clip_plan(gl, wanted, fps)
    clips_shown = _check_bake(scene, sizes, plan, fps)
    baked = []
    for (anim, name, t0, t1, n_frames), in_turn_of in zip(plan, clips_shown, strict=True):
        times = t0 + np.arange(n_frames) / fps
        if in_turn_of is None:  # posed into one array a chunk at a time: no list of chunks to join
            vertices = np.empty((n_frames, int(offsets[-1]), 3), np.float32)
            for i in range(0, n_frames, scene.pose_step):
                scene.pose(times[i : i + scene.pose_step], anim, out=vertices[i : i + scene.pose_step])
            baked.append(BakedClip(name, vertices, t1 - t0))
        else:  # nodes shown in turn (scale 0 hides): 3D video, e.g. this project's own export
            baked.append(BakedClip(name, None, t1 - t0, frames=scene.frames_of(times, anim, in_turn_of)))
        if progress is not None:
            progress(name)
    at_rest = scene.shown(np.zeros(1), None)[0]
    rest = scene.pose(np.zeros(1), None)[0]
    if not at_rest.all() and not baked:  # a still scene with hidden nodes: the shown ones only
        still = scene.frames_of(np.zeros(1), None, scene.visible_of(np.zeros(1), None, "rest"))
        baked.append(BakedClip("rest", None, 0.0, frames=still))
    char = GltfCharacter(faces, baked, uv, texture, colors, rest, {"source": str(gl.path)})
    if len(prims) == 1 and _VERTEX_ATTRIBUTE in prims[0]["prim"]["attributes"]:
        _weld(char, gl.accessor(prims[0]["prim"]["attributes"][_VERTEX_ATTRIBUTE])[:, 0], gl.path)
    return char


def _node_tree(gl: GltfFile, nodes: list[dict]) -> tuple[np.ndarray, list[int]]:
    """Each node's parent (-1 for a root) and the scene's nodes, parents first; cycles refused."""
    doc = gl.doc
    parent = np.full(len(nodes), -1)
    for i, node in enumerate(nodes):
        for c in node.get("children", []):
            if parent[c] >= 0 or c == i:
                raise InvalidMeshError(
                    f"{gl.path}: node {c} ({nodes[c].get('name', 'unnamed')}) has more than one parent "
                    "or is its own child (the node tree has a cycle)"
                )
            parent[c] = i
    scene = (
        doc.get("scenes", [{}])[doc.get("scene", 0)]
        if doc.get("scenes")
        else {"nodes": [i for i in range(len(nodes)) if parent[i] < 0]}
    )
    if nodes and not doc.get("scenes") and (parent >= 0).all():
        raise InvalidMeshError(f"{gl.path}: every node has a parent (the node tree has a cycle)")
    return parent, _tree_order(nodes, scene.get("nodes", []), gl.path)


@dataclass(frozen=True)
class _RestPose:
    """Every node's rest translation (N, 3), rotation (N, 4) x y z w, scale (N, 3), and its
    matrix (4, 4) where the node gives one instead (else None)."""

    t: np.ndarray
    r: np.ndarray
    s: np.ndarray
    m: list[np.ndarray | None]


def _rest_trs(gl: GltfFile, nodes: list[dict]) -> _RestPose:
    """Rest TRS of every node."""
    rest_t = np.zeros((len(nodes), 3))
    rest_r = np.tile([0.0, 0.0, 0.0, 1.0], (len(nodes), 1))
    rest_s = np.ones((len(nodes), 3))
    rest_m: list[np.ndarray | None] = [None] * len(nodes)
    for i, node in enumerate(nodes):
        where = _node_name(nodes, i)
        if "matrix" in node:
            rest_m[i] = _numbers(node["matrix"], 16, f"{where}: matrix", gl.path).reshape(4, 4).T
        if "translation" in node:
            rest_t[i] = _numbers(node["translation"], 3, f"{where}: translation", gl.path)
        if "rotation" in node:
            rotation = _numbers(node["rotation"], 4, f"{where}: rotation", gl.path)
            rest_r[i] = _unit_quaternions(rotation, f"{where}: rotation", gl.path)
        if "scale" in node:
            rest_s[i] = _numbers(node["scale"], 3, f"{where}: scale", gl.path)
    return _RestPose(rest_t, rest_r, rest_s, rest_m)


def _mesh_primitives(gl: GltfFile, nodes: list[dict], order: list[int]) -> list[dict]:
    """Primitives of mesh nodes, in scene order (triangles only); none is refused."""
    doc = gl.doc
    prims = []
    for n in order:
        node = nodes[n]
        if "mesh" not in node:
            continue
        mesh = doc["meshes"][node["mesh"]]
        for prim in mesh["primitives"]:
            if "POSITION" not in prim.get("attributes", {}):
                continue
            pos = gl.accessor(prim["attributes"]["POSITION"]).astype(np.float64)
            faces = _primitive_faces(prim, gl, len(pos))
            if faces is None or faces.size == 0:
                continue
            if faces.max() >= len(pos):  # negative ones are refused as the accessor is read
                raise InvalidMeshError(
                    f"{gl.path}: mesh {mesh.get('name', node['mesh'])!r} has indices beyond its vertices"
                )
            faces = faces.astype(np.int32)  # within its vertices: half the bytes of int64
            # Stacked once (T, V, 3): stacking them at each chunk posed copied them all each time.
            listed = prim.get("targets", [])
            targets = (
                np.stack(
                    [
                        gl.accessor(t["POSITION"]).astype(np.float64) if "POSITION" in t else np.zeros_like(pos)
                        for t in listed
                    ]
                )
                if listed
                else np.zeros((0, len(pos), 3))
            )
            prims.append(
                {
                    "node": n,
                    "mesh": node["mesh"],
                    "pos": pos,
                    "faces": faces,
                    "targets": targets,
                    "skin": node.get("skin"),
                    "prim": prim,
                    "weights": _numbers(
                        node.get("weights", mesh.get("weights", [0.0] * len(targets))),
                        None,
                        f"{_node_name(nodes, n)}: morph weights",
                        gl.path,
                    ),
                }
            )
    if not prims:
        raise InvalidMeshError(f"{gl.path}: no triangle meshes in the scene")
    return prims


def _merged_faces(gl: GltfFile, prims: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Each primitive's first vertex in the merged mesh (P + 1,), and its faces (T, 3) int32."""
    # The faces are written into one int32 array primitive by primitive: concatenating int64
    # copies held 6x the merged faces at once (for 3D video, where every frame is a primitive,
    # the largest array of the read).
    offsets = np.cumsum([0] + [len(p["pos"]) for p in prims])
    if offsets[-1] >= 2**31:
        raise InvalidMeshError(f"{gl.path}: {int(offsets[-1])} vertices in all, beyond int32 indices")
    face_offsets = np.cumsum([0] + [len(p["faces"]) for p in prims])
    faces = np.empty((int(face_offsets[-1]), 3), np.int32)
    for p, o, a, b in zip(prims, offsets[:-1], face_offsets[:-1], face_offsets[1:], strict=True):
        faces[a:b] = p["faces"] + np.int32(o)
    return offsets, faces


def _wanted_clips(gl: GltfFile, clips: list[str] | None) -> list[dict]:
    """The animations to bake (all, or the named ones); a missing name is refused."""
    animations = gl.doc.get("animations", [])
    wanted = [a for a in animations if clips is None or a.get("name") in clips]
    if clips is not None and len(wanted) != len(set(clips)):
        have = [a.get("name") for a in animations]
        missing = sorted(set(clips) - set(have))
        raise InvalidMeshError(f"{gl.path}: no clip named {', '.join(missing)} (clips: {', '.join(map(str, have))})")
    return wanted


class _Scene:
    """The parsed scene (node tree, rest pose, primitives merged at ``offsets``) and its
    posing at any times of a clip (or the rest pose, ``anim`` None)."""

    def __init__(self, gl, nodes, parent, order, rest: _RestPose, prims, offsets, colors):
        self.gl, self.nodes, self.parent, self.order = gl, nodes, parent, order
        self.rest, self.prims, self.offsets, self.colors = rest, prims, offsets, colors
        # Times a chunk: the node matrices (N, K, 4, 4) and the posing temporaries of K times
        # stay within _CHUNK_BYTES, whatever the node count (3D video: a node per frame) or
        # mesh size.
        self.posing = max(_pose_bytes(p["skin"] is not None, len(p["targets"]) > 0) * len(p["pos"]) for p in prims)
        # Finding what is shown is a pass before the bake's own check: one slab, not four.
        self.shown_step = _chunk((_NODE_BYTES * len(nodes) + _SHOWN_BYTES * len(prims)), 256, SLAB_BYTES)
        self.turn_step = _chunk(_NODE_BYTES * len(nodes), 64)
        self.every = np.arange(len(prims))
        self.pose_step = _chunk(_NODE_BYTES * len(nodes) + self.posing, 64)

    def sizes(self, wanted: list[dict]) -> _Sizes:
        """What the memory of baking the clips ``wanted`` depends on."""
        gl, prims = self.gl, self.prims
        return _Sizes(
            vertices=[len(p["pos"]) for p in prims],
            faces=[len(p["faces"]) for p in prims],
            nodes=len(self.nodes),
            colors=self.colors is not None,
            posing=self.posing,
            keys=max(
                (_values_of(gl, smp["output"]) for a in wanted for smp in a.get("samplers", [])),
                default=0,
            ),
            freed=sum(len(b) for b in gl.buffers)
            + sum(len(b) for b in gl._decoded.values())
            + sum(p["pos"].nbytes + p["faces"].nbytes + p["targets"].nbytes for p in prims),
            steps=(self.shown_step, self.pose_step, self.turn_step),
        )

    def channels(self, times: np.ndarray, anim: dict | None):
        """Every node's TRS (K, N, .) at ``times``, the animated morph weights and the nodes
        animated."""
        gl, nodes, rest = self.gl, self.nodes, self.rest
        k = len(times)
        t = np.repeat(rest.t[None], k, 0)
        r = np.repeat(rest.r[None], k, 0)
        s = np.repeat(rest.s[None], k, 0)
        weights = {}
        animated = set()
        clip: dict = anim or {}
        for ch in clip.get("channels", []):
            tgt = ch["target"]
            if "node" not in tgt:
                continue
            smp = clip["samplers"][ch["sampler"]]
            n = tgt["node"]
            keys, values = _sampler_keys(gl, smp, tgt["path"], _node_name(nodes, n))
            val = sample_channel(keys, values, smp.get("interpolation", "LINEAR"), tgt["path"], times)
            animated.add(n)
            if tgt["path"] == "translation":
                t[:, n] = val
            elif tgt["path"] == "rotation":
                r[:, n] = val
            elif tgt["path"] == "scale":
                s[:, n] = val
            elif tgt["path"] == "weights":
                weights[n] = val
        return (t, r, s), weights, animated

    def world_of(self, times: np.ndarray, anim: dict | None) -> tuple[np.ndarray, dict]:
        """Every node's world matrix (N, K, 4, 4) at ``times`` and the animated morph weights."""
        (t, r, s), weights, animated = self.channels(times, anim)
        clip: dict = anim or {}
        k = len(times)
        parent = self.parent
        world = np.zeros((len(self.nodes), k, 4, 4))
        for n in self.order:
            m_rest = self.rest.m[n]
            local = (
                _trs_matrix(t[:, n], r[:, n], s[:, n])
                if (m_rest is None or n in animated)
                else np.repeat(m_rest[None], k, 0)
            )
            world[n] = local if parent[n] < 0 else world[parent[n]] @ local
            # Every value that enters is a float32, so one product cannot overflow float64;
            # a chain of them could (scales of 1e38 at eight levels): each level is bounded.
            reach = max(float(world[n].max(initial=0.0)), -float(world[n].min(initial=0.0)))  # no |world| copy
            if not reach <= _FLOAT32_MAX:
                during = f" in clip {clip.get('name', '?')!r}" if anim else ""
                raise InvalidMeshError(
                    f"{self.gl.path}: {_node_name(self.nodes, n)}'s transform reaches {reach:.3g}{during}, "
                    "beyond float32: the file's transforms are damaged"
                )
        return world, weights

    def posed(self, p: dict, world: np.ndarray, weights: dict) -> np.ndarray:
        """Primitive ``p``'s vertices (K, Vp, 3) under ``world``."""
        k = world.shape[1]
        # Homogeneous positions made in place: no repeated copy of the positions beside them.
        homo = np.ones((k, len(p["pos"]), 4))
        homo[..., :3] = p["pos"]
        if len(p["targets"]):
            w = weights.get(p["node"], np.repeat(p["weights"][None], k, 0))
            homo[..., :3] += np.einsum("kt,tvc->kvc", w[:, : len(p["targets"])], p["targets"])
        if p["skin"] is not None:
            return _skin(self.gl, self.gl.doc["skins"][p["skin"]], p["prim"], world, homo)
        return np.einsum("kij,kvj->kvi", world[p["node"]], homo)[..., :3]

    def float32_of(self, v: np.ndarray, anim: dict | None) -> np.ndarray:
        """Posed vertices as float32, refused where there is none for them (not a cast to inf
        with a warning, then 'not finite' for a file whose values all were)."""
        reach = max(float(v.max(initial=0.0)), -float(v.min(initial=0.0)))  # no |v| copy
        if not reach <= _FLOAT32_MAX:
            during = f"clip {anim.get('name', '?')!r}" if anim else "the rest pose"
            raise InvalidMeshError(
                f"{self.gl.path}: {during} poses vertices at {reach:.3g}, beyond float32: "
                "the file's positions, transforms or weights are damaged"
            )
        return v.astype(np.float32)

    def pose(self, times: np.ndarray, anim: dict | None, out: np.ndarray | None = None) -> np.ndarray:
        """The merged mesh's vertices (K, V, 3) float32 at ``times``, into ``out`` if given."""
        world, weights = self.world_of(times, anim)
        out = np.zeros((len(times), self.offsets[-1], 3), np.float32) if out is None else out
        for p, o in zip(self.prims, self.offsets[:-1], strict=False):
            out[:, o : o + len(p["pos"])] = self.float32_of(self.posed(p, world, weights), anim)
        return out

    def shown(self, times: np.ndarray, anim: dict | None) -> np.ndarray:
        """(K, P) bool: primitive p is shown at time k (its node's world scale is not zero)."""
        world, _ = self.world_of(times, anim)
        det = np.abs(np.linalg.det(world[[p["node"] for p in self.prims], :, :3, :3]))  # (P, K)
        # Skinned primitives follow their joints, not their node: always shown.
        skinned = np.array([p["skin"] is not None for p in self.prims])
        # Hidden means a scale of exactly zero (what a frame-per-node export keys, STEP); a
        # small scale is not hiding: a quantized mesh's node scales by its grid step (1e-5).
        return ((det > 1e-30) | skinned[:, None]).T

    def visible_of(self, times: np.ndarray, anim: dict | None, name: str) -> list[np.ndarray]:
        """Per time, the primitives shown (indices): a chunk of times at a time, kept as
        indices, not as a (times x primitives) mask: 3D video has a primitive per frame."""
        out: list[np.ndarray] = []
        step, every = self.shown_step, self.every
        for i in range(0, len(times), step):
            # A frame that shows everything refers to one array: 4D video allocates nothing.
            out += [every if row.all() else np.flatnonzero(row) for row in self.shown(times[i : i + step], anim)]
        for j, show in enumerate(out):
            if show.size == 0:
                raise InvalidMeshError(f"{self.gl.path}: clip {name!r} shows no mesh at {times[j]:.3f} s")
        return out

    def frames_of(self, times: np.ndarray, anim: dict | None, visible: list[np.ndarray]) -> list:
        """3D video: per time, only the primitives shown then, posed one frame at a time."""
        prims, offsets, colors, turn_step = self.prims, self.offsets, self.colors, self.turn_step
        out = []
        for j in range(len(times)):
            show = visible[j]
            if j % turn_step == 0:  # node matrices a chunk of times at a time; meshes one frame at a time
                world, weights = self.world_of(times[j : j + turn_step], anim)
            at = slice(j % turn_step, j % turn_step + 1)
            w_j = {n: w[at] for n, w in weights.items()}
            verts = [self.float32_of(self.posed(prims[q], world[:, at], w_j)[0], anim) for q in show]
            starts = np.cumsum([0] + [len(v) for v in verts])
            f = np.concatenate([prims[q]["faces"] + o for q, o in zip(show, starts[:-1], strict=False)])
            c = None if colors is None else np.concatenate([colors[offsets[q] : offsets[q + 1]] for q in show])
            out.append((np.concatenate(verts), f.astype(np.int32), c))
        return out


def _clip_plan(gl: GltfFile, wanted: list[dict], fps: float) -> list[tuple[dict, str, float, float, int]]:
    """Each clip's animation, name, first and last key time and frame count at ``fps``."""
    plan = []
    for a_index, anim in enumerate(wanted):
        inputs = [gl.accessor(anim["samplers"][c["sampler"]]["input"]).reshape(-1) for c in anim["channels"]]
        t0 = min(float(x.min()) for x in inputs) if inputs else 0.0
        t1 = max(float(x.max()) for x in inputs) if inputs else 0.0
        n_frames = max(1, int(round((t1 - t0) * fps)) + 1)
        name = anim.get("name") or f"clip{a_index}"
        plan.append((anim, name, t0, t1, n_frames))
    return plan


def _check_bake(scene: _Scene, sizes: _Sizes, plan: list, fps: float) -> list[list[np.ndarray] | None]:
    """What each clip shows per frame (None: every primitive in every frame), with the bake's
    memory checked before and after finding it."""
    gl = scene.gl
    # Each clip's frame times, checked against the least the bake can hold before anything is
    # sampled (a damaged key time asks for billions of frames), then what each frame shows.
    if plan:
        frames = [n for *_, n in plan]
        check_memory(
            sizes.least(sum(frames)),
            f"baking {_clips_text([n for _, n, *_ in plan])} of {gl.path} ({sum(frames)} frames "
            f"over {sum(t1 - t0 for _, _, t0, t1, _ in plan):.3g} s at {fps:g} fps)",
            "give a lower --fps",
        )
    clips_shown = []
    for anim, name, t0, _, n_frames in plan:
        times = t0 + np.arange(n_frames) / fps
        visible = scene.visible_of(times, anim, name)
        # Every primitive in every frame: 4D video, one mesh posed; else nodes shown in turn.
        clips_shown.append(None if all(v is scene.every for v in visible) else visible)
    if plan:
        need, what = sizes.bake([n for *_, n in plan], clips_shown)
        in_turn = [v for v in clips_shown if v is not None]
        check_memory(
            need,
            f"baking {_clips_text([n for _, n, *_ in plan])} of {gl.path} ({what})",
            # Shown in turn, each frame holds its own mesh: fewer frames per file is what
            # lowers it (a --fps below the video's rate would only drop frames of it).
            "free memory or split the video into shorter files" if in_turn else "give a lower --fps",
        )
    return clips_shown


def _weld(char: GltfCharacter, source: np.ndarray, path) -> None:
    """Join the vertices a writer split at texture seams: ``source[i]`` is glTF vertex i's
    position index. Faces move to the positions, uv stays per glTF vertex behind ``uv_faces``."""
    if not (np.abs(source) < 2**31).all():  # before the cast: a huge float would wrap (with a warning)
        raise InvalidMeshError(f"{path}: attribute {_VERTEX_ATTRIBUTE} does not number the positions 0..n-1")
    ids = source.astype(np.int64)
    n = int(ids.max()) + 1 if ids.size else 0
    if not np.array_equal(ids, source) or ids.min(initial=0) < 0 or np.unique(ids).size != n:
        raise InvalidMeshError(f"{path}: attribute {_VERTEX_ATTRIBUTE} does not number the positions 0..n-1")
    first = np.unique(ids, return_index=True)[1]  # the first glTF vertex of each position
    if char.uv is not None:
        char.uv_faces = char.faces.astype(np.int32)
    char.faces = ids[char.faces].astype(np.int32)
    if char.colors is not None:
        char.colors = char.colors[first]
    if char.rest is not None:
        char.rest = char.rest[first]
    for clip in char.clips:
        if clip.vertices is not None:
            clip.vertices = clip.vertices[:, first]


def _tree_order(nodes: list[dict], roots: list[int], path) -> list[int]:
    """The scene's nodes, parents before children (depth first); a cycle is refused."""
    order: list[int] = []
    seen = np.zeros(len(nodes), bool)
    stack = list(reversed(roots))
    while stack:
        n = stack.pop()
        if seen[n]:
            raise InvalidMeshError(
                f"{path}: node {n} ({nodes[n].get('name', 'unnamed')}) is reached twice (the node tree has a cycle)"
            )
        seen[n] = True
        order.append(n)
        stack.extend(reversed(nodes[n].get("children", [])))
    return order


def _skin(gl: GltfFile, skin: dict, prim: dict, world: np.ndarray, homo: np.ndarray) -> np.ndarray:
    joints = skin["joints"]
    ibm = (
        gl.accessor(skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)
        if "inverseBindMatrices" in skin
        else np.repeat(np.eye(4)[None], len(joints), 0)
    )
    jm = np.einsum("jkab,jbc->kjac", world[joints], ibm)  # (K, J, 4, 4)
    attrs = prim["attributes"]
    out = np.zeros(homo.shape[:2] + (3,))
    total = np.zeros(homo.shape[1])
    for set_index in range(4):
        if f"JOINTS_{set_index}" not in attrs:
            break
        ji = gl.integers(attrs[f"JOINTS_{set_index}"], "joints")
        wi = gl.accessor(attrs[f"WEIGHTS_{set_index}"]).astype(np.float64)
        if ji.max(initial=0) >= len(joints):
            raise InvalidMeshError(f"{gl.path}: skin joint index out of range")
        for c in range(ji.shape[1]):  # one influence's (K, V, 4, 4) gather at a time, freed at once
            out += wi[None, :, c, None] * np.einsum("kvij,kvj->kvi", jm[:, ji[:, c]], homo)[..., :3]
            total += wi[:, c]
    total = np.where(total > 0, total, 1.0)
    return out / total[None, :, None]


def _appearance(gl: GltfFile, prims: list[dict]):
    """One texture with per-vertex uv when every primitive uses the same image; otherwise
    per-vertex colours from base colour factors (and textures sampled at the vertices)."""
    doc = gl.doc
    materials = doc.get("materials", [])
    info = []
    for p in prims:
        mat = (
            materials[p["prim"]["material"]]
            if "material" in p["prim"] and p["prim"]["material"] < len(materials)
            else {}
        )
        pbr = mat.get("pbrMetallicRoughness", {})
        factor = _numbers(
            pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0]),
            4,
            f"material {p['prim'].get('material')}: baseColorFactor",
            gl.path,
        )
        image = None
        tex = pbr.get("baseColorTexture")
        if tex is not None and f"TEXCOORD_{tex.get('texCoord', 0)}" in p["prim"]["attributes"]:
            image = doc["textures"][tex["index"]].get("source")
        info.append((factor, image))
    images = {im for _, im in info}
    if len(images) == 1 and None not in images:
        uv_all = []
        for p in prims:
            uv = gl.accessor(p["prim"]["attributes"]["TEXCOORD_0"]).astype(np.float64)
            uv_all.append(np.stack([uv[:, 0], 1.0 - uv[:, 1]], 1))  # glTF origin is top-left
        source = images.pop()
        assert source is not None
        return np.concatenate(uv_all).astype(np.float32), gl.image(source), None
    plain = images == {None} and all(np.allclose(f, 1.0) for f, _ in info)
    if plain and not any("COLOR_0" in p["prim"]["attributes"] for p in prims):
        return None, None, None  # nothing but white: leave the mesh uncoloured
    cols = []
    cache: dict[int, np.ndarray] = {}
    for p, (factor, image) in zip(prims, info, strict=False):
        c = np.ones((len(p["pos"]), 4)) * factor
        if "COLOR_0" in p["prim"]["attributes"]:
            vc = gl.accessor(p["prim"]["attributes"]["COLOR_0"]).astype(np.float64)
            c[:, : vc.shape[1]] *= vc
        if image is not None:
            img = cache.setdefault(image, gl.image(image))
            uv = gl.accessor(p["prim"]["attributes"]["TEXCOORD_0"]).astype(np.float64)
            h, w = img.shape[:2]
            px = np.clip((uv[:, 0] % 1.0) * (w - 1), 0, w - 1).astype(int)
            py = np.clip((uv[:, 1] % 1.0) * (h - 1), 0, h - 1).astype(int)
            texel = img[py, px, :3] / 255.0  # sRGB: to linear before it scales the linear factor
            c[:, :3] *= np.where(texel <= 0.04045, texel / 12.92, ((texel + 0.055) / 1.055) ** 2.4)
        cols.append(c)
    # Base colour factors are linear; store display (sRGB) colours.
    rgb = np.concatenate(cols)[:, :3]
    srgb = np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * np.power(np.clip(rgb, 0, 1), 1 / 2.4) - 0.055)
    return None, None, np.clip(np.round(srgb * 255), 0, 255).astype(np.uint8)
