"""Single-frame mesh files: OBJ and PLY, read and written with vectorised numpy.

Parsers work on the whole file at once (regular expressions and ``np.fromstring`` in C),
never a Python loop over vertices, and keep vertex order exactly as in the file: in 4D video
vertex ``i`` is the same surface point in every frame, so order is data.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from surfanim.data.validate import mesh_arrays
from surfanim.errors import InputError, InvalidMeshError

MESH_SUFFIXES = (".obj", ".ply")


@dataclass
class MeshData:
    """One mesh as read from a file, vertex order as in the file.

    Attributes
    ----------
    vertices : (V, 3) float32
        Vertex positions, in the file's units and axes.
    faces : (T, 3) int32
        Triangles (polygons are fan-triangulated).
    uv : (U, 2) float32 or None
        Texture coordinates (OpenGL convention, origin bottom-left).
    uv_faces : (T, 3) int32 or None
        Per-corner indices into ``uv`` (OBJ); None where ``uv`` is per vertex (PLY).
    colors : (V, 3|4) uint8 or None
        Vertex colours.
    texture : (H, W, 3|4) uint8 or None
        The image ``uv`` addresses (OBJ ``map_Kd`` of its material library, PLY
        ``comment TextureFile``).
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    uv_faces: np.ndarray | None = None
    colors: np.ndarray | None = None
    texture: np.ndarray | None = None


def _numbers(text: bytes, path: Path, what: str) -> np.ndarray:
    """Whitespace-separated numbers of ``text`` as float64; a clear error if any is not one."""
    if not text.strip():
        return np.zeros(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            return np.fromstring(text, sep=" ")
        except (ValueError, DeprecationWarning):
            raise InvalidMeshError(f"{path}: malformed {what} (not all values are numbers)") from None


def fan_triangulate(counts: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Triangulate polygons given as a flat corner list.

    Parameters
    ----------
    counts : (P,) int
        Corners per polygon, each >= 3.
    corners : (sum(counts), ...) ndarray
        The corner values, polygon after polygon (indices, or index tuples).

    Returns
    -------
    (sum(counts - 2), 3, ...) ndarray
        Polygon ``p`` gives triangles of its corners ``(0, j, j + 1)``, in order.
    """
    counts = np.asarray(counts, dtype=np.int64)
    if counts.size == 0:
        return corners[:0][:, None].repeat(3, axis=1)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    n_tri = counts - 2
    first = np.repeat(starts, n_tri)
    offset = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri) + 1
    idx = np.stack([first, first + offset, first + offset + 1], axis=1)
    return corners[idx]


# ---------------------------------------------------------------------------------- OBJ
_OBJ_MTLLIB = re.compile(rb"^mtllib[ \t]+([^\r\n]+)", re.M)


def _obj_index(raw: np.ndarray, count: int, path: Path, what: str) -> np.ndarray:
    """OBJ indices are 1-based, negative ones count back from the last element."""
    with np.errstate(invalid="ignore"):  # NaN and Inf are refused below, not warned about
        whole = np.isfinite(raw) & (raw == np.round(raw)) & (np.abs(raw) < 2.0**62)
    if not whole.all():
        raise InvalidMeshError(f"{path}: {what} indices must be integers (found {raw[~whole][0]:g})")
    idx = raw.astype(np.int64)
    if np.any(idx == 0):
        raise InvalidMeshError(f"{path}: {what} index 0 (OBJ indices start at 1)")
    return np.where(idx < 0, idx + count, idx - 1)


class _ObjLines:
    """Line classification of an OBJ file with numpy over its bytes.

    Finds every line's start, end, first two bytes and token count in a few vectorised
    passes, then hands each record kind (``v``, ``vt``, ``f``) to ``np.fromstring`` as the
    contiguous blocks it forms in practice, without a Python loop over lines.
    """

    def __init__(self, data: bytes):
        self.data = data
        buf = np.frombuffer(data, np.uint8)
        n = len(buf)
        nl = np.flatnonzero(buf == 10)
        self.starts = np.concatenate([[0], nl + 1]).astype(np.int64)
        self.ends = np.concatenate([nl, [n]]).astype(np.int64)
        keep = self.starts < self.ends
        self.starts, self.ends = self.starts[keep], self.ends[keep]
        padded = np.concatenate([buf, [10, 10]])
        self.c0 = padded[self.starts]
        self.c1 = padded[self.starts + 1]
        space = buf <= 32  # space, tab, CR, LF (and other control bytes)
        tok_start = np.zeros(n, bool)
        if n:
            tok_start[0] = not space[0]
            np.greater(space[:-1], space[1:], out=tok_start[1:])  # whitespace followed by a token
        cs = np.zeros(n + 1, np.int32)
        np.cumsum(tok_start, dtype=np.int32, out=cs[1:])
        self.tokens = cs[self.ends] - cs[self.starts]

    def select(self, keyword: bytes) -> np.ndarray:
        """Indices of the lines whose first token is exactly ``keyword`` (one or two bytes)."""
        m = self.c0 == keyword[0]
        if len(keyword) == 2:
            m &= self.c1 == keyword[1]
            nxt = np.concatenate([np.frombuffer(self.data, np.uint8), [10, 10, 10]])[self.starts + 2]
        else:
            nxt = self.c1
        return np.flatnonzero(m & ((nxt == 32) | (nxt == 9)))

    def block(self, rows: np.ndarray) -> bytes | None:
        """The selected lines' text without their keyword, or None if they are scattered."""
        if rows.size == 0:
            return b""
        breaks = np.flatnonzero(np.diff(rows) != 1)
        if breaks.size > 64:
            return None
        run_first = np.concatenate([[rows[0]], rows[breaks + 1]])
        run_last = np.concatenate([rows[breaks], [rows[-1]]])
        parts = [self.data[self.starts[a] : self.ends[b]] for a, b in zip(run_first, run_last, strict=False)]
        return b"\n".join(parts)


def _strip_keyword(text: bytes, keyword: bytes) -> bytes:
    # Keywords only start lines; numbers never contain these letters ('nan' has no v, t or f;
    # 'inf' is not a face index).
    return text.replace(b"\n" + keyword, b"\n ")[len(keyword) :] if text.startswith(keyword) else text


def read_obj(path: str | Path, *, load_texture: bool = True) -> MeshData:
    """Read a Wavefront OBJ mesh.

    ``v`` (with optional ``r g b`` colours, 0..1 or 0..255), ``vt`` and ``f`` records are
    read; faces may be polygons with ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn`` corners
    (1-based, negative counting back). Texture coordinates are kept only when the faces
    refer to them.

    Parameters
    ----------
    path : str or Path
        The ``.obj`` file.
    load_texture : bool
        Decode the first ``map_Kd`` image of the ``mtllib`` material library, if there is one.

    Returns
    -------
    MeshData

    Raises
    ------
    InvalidMeshError
        Naming the file (and line): binary content, no vertices or faces, malformed records,
        indices out of range, or an unreadable texture.
    """
    path = Path(path)
    data = path.read_bytes()
    if b"\x00" in data[:4096]:
        raise InvalidMeshError(f"{path}: not an OBJ file (binary content)")
    lines = _ObjLines(data)
    v_rows, f_rows = lines.select(b"v"), lines.select(b"f")
    if not v_rows.size:
        raise InvalidMeshError(f"{path}: no vertices (not an OBJ mesh, or empty)")
    if not f_rows.size:
        raise InvalidMeshError(f"{path}: no faces (a point cloud is not a mesh)")

    v = _obj_table(lines, data, path, v_rows, b"v", "vertex", (3, 4, 6, 7))
    colors = None
    if v.shape[1] in (6, 7):  # x y z r g b (a common extension), w optional
        rgb = v[:, -3:]
        colors = np.clip(np.round(rgb * 255 if rgb.max() <= 1.0 else rgb), 0, 255).astype(np.uint8)
    vertices = v[:, :3]

    vt_rows = lines.select(b"vt")
    uv = _obj_table(lines, data, path, vt_rows, b"vt", "texture coordinate", (1, 2, 3))[:, :2] if vt_rows.size else None

    counts, corners, has_vt = _obj_corners(lines, data, path, f_rows)
    faces = fan_triangulate(counts, _obj_index(corners[:, 0], len(vertices), path, "vertex"))
    uv_faces = None
    if has_vt and uv is not None:
        uv_faces = fan_triangulate(counts, _obj_index(corners[:, 1], len(uv), path, "texture coordinate"))
        if uv_faces.min() < 0 or uv_faces.max() >= len(uv):
            raise InvalidMeshError(f"{path}: texture coordinate index out of range for {len(uv)} coordinates")
    else:
        uv = None

    vertices, faces = mesh_arrays(vertices, faces, where=str(path))
    texture = None
    if uv is not None and load_texture:
        texture = _obj_texture(path, data)
    return MeshData(
        vertices,
        faces,
        None if uv is None else uv.astype(np.float32),
        None if uv_faces is None else uv_faces.astype(np.int32),
        colors,
        texture,
    )


def _obj_table(lines: _ObjLines, data: bytes, path: Path, rows, keyword: bytes, what: str, allowed) -> np.ndarray:
    """The numbers of the ``keyword`` records at line ``rows``, one row each: every record
    with the same count of values, one of ``allowed``."""
    counts = lines.tokens[rows] - 1
    if counts.min() != counts.max() or counts[0] not in allowed:
        bad = int(np.argmax(counts != counts[0])) if counts.min() != counts.max() else 0
        raise InvalidMeshError(
            f"{path}: malformed {what} on line {int(rows[bad]) + 1} "
            f"({int(counts[bad])} values; expected {'/'.join(map(str, allowed))})"
        )
    text = lines.block(rows)
    if text is None:  # interleaved records: fall back to a regular expression
        text = b"\n".join(re.findall(rb"^" + keyword + rb"[ \t]+([^\r\n]*)", data, re.M))
    else:
        text = _strip_keyword(text, keyword)
    values = _numbers(text, path, what)
    if values.size != counts.sum():
        raise InvalidMeshError(f"{path}: malformed {what} lines")
    return values.reshape(len(rows), -1)


def _obj_corners(lines: _ObjLines, data: bytes, path: Path, f_rows) -> tuple[np.ndarray, np.ndarray, bool]:
    """The faces' corner counts (F,), their corners' indices (C, 1|2|3) as written (1-based or
    negative) and whether the second is a texture coordinate's."""
    # Faces: corners "v", "v/vt", "v//vn" or "v/vt/vn"; polygons of any size.
    counts = lines.tokens[f_rows] - 1
    if counts.min() < 3:
        raise InvalidMeshError(
            f"{path}: malformed face on line {int(f_rows[np.argmin(counts)]) + 1} (fewer than 3 corners)"
        )
    text = lines.block(f_rows)
    if text is None:
        text = b"\n".join(re.findall(rb"^f[ \t]+([^\r\n]*)", data, re.M))
    else:
        text = _strip_keyword(text, b"f")
    first = text.split(None, 1)[0]
    slashes = first.count(b"/")
    has_vt = slashes >= 1 and b"//" not in first
    if b"//" in first:
        text = text.replace(b"//", b"/0/")
    numbers = _numbers(text.replace(b"/", b" "), path, "face")
    stride = slashes + 1
    if numbers.size != counts.sum() * stride:
        raise InvalidMeshError(f"{path}: face corners mix index formats (v, v/vt, v//vn, v/vt/vn)")
    return counts, numbers.reshape(-1, stride), has_vt


def _obj_texture(path: Path, data: bytes) -> np.ndarray | None:
    """The first ``map_Kd`` image of the OBJ's material library, if there is one."""
    match = _OBJ_MTLLIB.search(data)
    if not match:
        return None
    mtl = path.parent / match.group(1).decode("utf-8", "replace").strip()
    if not mtl.is_file():
        return None
    for line in mtl.read_text(encoding="utf-8", errors="replace").splitlines():
        parts = line.strip().split()
        if parts and parts[0] == "map_Kd" and len(parts) > 1:
            image = mtl.parent / parts[-1]
            if image.is_file():
                return read_image(image)
    return None


def read_image(path: Path) -> np.ndarray:
    """Read a texture image.

    Parameters
    ----------
    path : Path
        An image file Pillow can read.

    Returns
    -------
    (H, W, 3|4) uint8
        RGBA for images with alpha or a palette, else RGB.

    Raises
    ------
    InvalidMeshError
        The image cannot be read.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            rgb = im.convert("RGBA" if im.mode in ("RGBA", "LA", "P") else "RGB")
            return np.asarray(rgb, dtype=np.uint8).copy()
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, Image.DecompressionBombError) as exc:
        # PIL: SyntaxError for a broken PNG chunk, DecompressionBombError for absurd sizes
        raise InvalidMeshError(f"{path}: texture image cannot be read ({exc})") from None


def _fmt_rows(prefix: str, rows: np.ndarray, fmt: str) -> str:
    if len(rows) == 0:
        return ""
    line = prefix + " " + " ".join([fmt] * rows.shape[1]) + "\n"
    return (line * len(rows)) % tuple(rows.ravel().tolist())


def write_obj(
    path: str | Path, vertices, faces, *, uv=None, uv_faces=None, texture=None, material: str | None = None
) -> None:
    """Write one frame as OBJ, with ``vt`` when there are uvs.

    Parameters
    ----------
    path : str or Path
        The ``.obj`` file.
    vertices : (V, 3) array_like of float
        Vertex positions (written with 6 significant digits).
    faces : (T, 3) array_like of int
        Triangles, 0-based.
    uv : (U, 2) array_like of float, optional
        Texture coordinates (OpenGL convention).
    uv_faces : (T, 3) array_like of int, optional
        Per-corner indices into ``uv``; default ``faces`` (per-vertex uv).
    texture : (H, W, 3|4) uint8, optional
        Writes ``<stem>.mtl`` and ``<stem>.png`` beside the file and refers to them.
    material : str, optional
        Stem of an existing material library to refer to instead (frames of a sequence
        share one texture).
    """
    path = Path(path)
    parts = ["# written by surfanim\n"]
    if texture is not None:
        from PIL import Image

        Image.fromarray(texture).save(path.with_suffix(".png"))
        path.with_suffix(".mtl").write_text(f"newmtl material0\nKd 1 1 1\nmap_Kd {path.stem}.png\n")
        material = path.stem
    if material is not None:
        parts.append(f"mtllib {material}.mtl\nusemtl material0\n")
    parts.append(_fmt_rows("v", np.asarray(vertices, np.float64), "%.6g"))
    if uv is not None:
        parts.append(_fmt_rows("vt", np.asarray(uv, np.float64), "%.6g"))
        uf = np.asarray(uv_faces if uv_faces is not None else faces)
        corners = np.stack([np.asarray(faces) + 1, uf + 1], axis=-1).reshape(len(faces), 6)
        parts.append(("f %d/%d %d/%d %d/%d\n" * len(corners)) % tuple(corners.ravel().tolist()))
    else:
        parts.append(_fmt_rows("f", np.asarray(faces, np.int64) + 1, "%d"))
    path.write_text("".join(parts))


# ---------------------------------------------------------------------------------- PLY
_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


def _ply_header(data: bytes, path: Path):
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise InvalidMeshError(f"{path}: not a PLY file (no 'ply' magic or no end_header)")
    nl = data.find(b"\n", end)
    body_start = nl + 1 if nl >= 0 else len(data)
    fmt = None
    elements: list[dict] = []
    for raw in data[:end].decode("ascii", "replace").splitlines()[1:]:
        tok = raw.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        try:
            if tok[0] == "format":
                fmt = tok[1]
            elif tok[0] == "element":
                count = int(tok[2])
                if count < 0:
                    raise ValueError("negative count")
                elements.append({"name": tok[1], "count": count, "props": []})
            elif tok[0] == "property" and elements:
                if tok[1] == "list":
                    elements[-1]["props"].append((tok[4], _PLY_TYPES[tok[2]], _PLY_TYPES[tok[3]]))
                else:
                    elements[-1]["props"].append((tok[2], _PLY_TYPES[tok[1]], None))
        except (KeyError, IndexError, ValueError):
            raise InvalidMeshError(f"{path}: malformed PLY header line {raw!r}") from None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InvalidMeshError(f"{path}: unknown PLY format {fmt!r}")
    return fmt, elements, body_start


def read_ply(path: str | Path, *, load_texture: bool = True) -> MeshData:
    """Read a PLY mesh (ASCII or binary, either byte order).

    Vertex ``x y z``, colours (``red green blue [alpha]`` or ``r g b [a]``; floats scaled
    from 0..1), per-vertex uv (``s t``, ``u v``, ``texture_u texture_v`` or ``texture_s
    texture_t``) and a face list of any polygon size are read.

    Parameters
    ----------
    path : str or Path
        The ``.ply`` file.
    load_texture : bool
        Decode the image of a MeshLab ``comment TextureFile NAME`` when there is uv.

    Returns
    -------
    MeshData
        With ``uv`` per vertex (``uv_faces`` None), as PLY has it.

    Raises
    ------
    InvalidMeshError
        Naming the file: not PLY, a malformed or truncated header or body, no vertex or face
        element, a face with fewer than 3 corners, indices out of range, or an unreadable
        texture.
    """
    path = Path(path)
    data = path.read_bytes()
    try:
        fmt, elements, start = _ply_header(data, path)
    except ValueError as exc:
        if isinstance(exc, InvalidMeshError):
            raise
        raise InvalidMeshError(f"{path}: malformed PLY header ({exc})") from None
    names = [e["name"] for e in elements]
    if "vertex" not in names:
        raise InvalidMeshError(f"{path}: PLY has no vertex element")
    if "face" not in names:
        raise InvalidMeshError(f"{path}: PLY has no face element (a point cloud is not a mesh)")
    if next(e["count"] for e in elements if e["name"] == "face") == 0:
        raise InvalidMeshError(f"{path}: PLY has no faces (a point cloud is not a mesh)")
    if fmt == "ascii":
        vert, face_counts, face_idx = _ply_ascii(data[start:], elements, path)
    else:
        vert, face_counts, face_idx = _ply_binary(
            data, start, elements, "<" if fmt.endswith("little_endian") else ">", path
        )
    if face_counts.size and face_counts.min() < 3:
        raise InvalidMeshError(f"{path}: a face has fewer than 3 corners")
    if int(face_counts.sum()) != len(face_idx):
        raise InvalidMeshError(
            f"{path}: the faces list {len(face_idx)} corners, their counts say {int(face_counts.sum())}"
        )
    faces = fan_triangulate(face_counts, face_idx)
    props = vert.dtype.names
    if not {"x", "y", "z"} <= set(props):
        raise InvalidMeshError(f"{path}: PLY vertices have no x, y, z")
    vertices = np.stack([vert["x"], vert["y"], vert["z"]], axis=1).astype(np.float64)
    colors = None
    rgb = [n for n in (("red", "green", "blue", "alpha"), ("r", "g", "b", "a")) if set(n[:3]) <= set(props)]
    if rgb:
        chans = [c for c in rgb[0] if c in props]
        cols = np.stack([vert[c] for c in chans], axis=1)
        colors = (np.clip(cols * 255, 0, 255) if cols.dtype.kind == "f" else np.clip(cols, 0, 255)).astype(np.uint8)
    uv = None
    for u_name, v_name in (("s", "t"), ("u", "v"), ("texture_u", "texture_v"), ("texture_s", "texture_t")):
        if u_name in props and v_name in props:
            uv = np.stack([vert[u_name], vert[v_name]], axis=1).astype(np.float32)
            break
    texture = None
    if uv is not None and load_texture:  # MeshLab's convention: "comment TextureFile name.png"
        match = re.search(rb"^comment\s+TextureFile\s+(\S+)", data[:start], re.M)
        if match and (path.parent / match.group(1).decode("utf-8", "replace")).is_file():
            texture = read_image(path.parent / match.group(1).decode("utf-8", "replace"))
    vertices, faces = mesh_arrays(vertices, faces, where=str(path))
    return MeshData(vertices, faces, uv=uv, colors=colors, texture=texture)


def _ply_ascii(body: bytes, elements, path: Path):
    lines = body.split(b"\n")
    pos = 0
    vert = None
    counts = np.zeros(0, np.int64)
    corners = np.zeros(0, np.int64)
    for el in elements:
        block = lines[pos : pos + el["count"]]
        if len(block) < el["count"] or (block and not block[-1].strip()):
            raise InvalidMeshError(f"{path}: PLY is truncated in element {el['name']!r}")
        pos += el["count"]
        if el["name"] == "vertex":
            if any(p[2] is not None for p in el["props"]):
                raise InvalidMeshError(f"{path}: list properties on vertices are not supported")
            values = _numbers(b"\n".join(block), path, "vertex")
            if values.size != el["count"] * len(el["props"]):
                raise InvalidMeshError(f"{path}: PLY vertex rows do not match the header")
            dtype = np.dtype([(p[0], p[1]) for p in el["props"]])  # declared types: uchar colours stay 0..255
            vert = np.zeros(el["count"], dtype)
            table = values.reshape(el["count"], -1)
            for i, p in enumerate(el["props"]):
                vert[p[0]] = table[:, i]
        elif el["name"] == "face":
            if len(el["props"]) != 1 or el["props"][0][2] is None:
                raise InvalidMeshError(f"{path}: PLY face element must hold one list of vertex indices")
            values = _numbers(b"\n".join(block), path, "face").astype(np.int64)
            counts = np.fromiter(map(len, map(bytes.split, block)), np.int64, len(block)) - 1
            heads = np.concatenate([[0], np.cumsum(counts + 1)[:-1]])
            if values.size != (counts + 1).sum() or np.any(values[heads] != counts):
                raise InvalidMeshError(f"{path}: PLY face rows do not match their corner counts")
            keep = np.ones(values.size, bool)
            keep[heads] = False
            corners = values[keep]
    return vert, counts, corners


def _ply_binary(data: bytes, start: int, elements, order: str, path: Path):
    pos = start
    vert = None
    counts = np.zeros(0, np.int64)
    corners = np.zeros(0, np.int64)
    for el in elements:
        lists = [p for p in el["props"] if p[2] is not None]
        if not lists:
            dtype = np.dtype([(p[0], order + p[1]) for p in el["props"]])
            need = dtype.itemsize * el["count"]
            if pos + need > len(data):
                raise InvalidMeshError(f"{path}: PLY is truncated in element {el['name']!r}")
            arr = np.frombuffer(data, dtype, el["count"], pos)
            pos += need
            if el["name"] == "vertex":
                vert = arr
            continue
        if el["name"] != "face" or len(el["props"]) != 1:
            if el["name"] in ("vertex", "face"):
                raise InvalidMeshError(f"{path}: unsupported PLY {el['name']} layout")
            break  # an unknown element with lists after what we need: stop reading
        _, count_t, index_t = el["props"][0]
        counts, corners, pos = _ply_binary_faces(data, pos, el["count"], order + count_t, order + index_t, path)
    if vert is None:
        raise InvalidMeshError(f"{path}: PLY vertex element could not be read")
    return vert, counts, corners


def _ply_binary_faces(data: bytes, pos: int, n: int, count_t: str, index_t: str, path: Path):
    ct, it = np.dtype(count_t), np.dtype(index_t)
    # Every face takes at least a count and 3 indices: a header claiming more faces than the
    # file can hold is refused before anything is allocated for them.
    if pos + n * (ct.itemsize + 3 * it.itemsize) > len(data):
        raise InvalidMeshError(
            f"{path}: PLY header claims {n} faces, more than its {len(data) - pos} bytes of face data can hold"
        )
    first = int(np.frombuffer(data, ct, 1, pos)[0]) if n else 3
    # Fast path: every face has the same corner count (all triangles, or all quads).
    rec = np.dtype([("n", ct), ("i", it, (first,))])
    if pos + rec.itemsize * n <= len(data):
        arr = np.frombuffer(data, rec, n, pos)
        if np.all(arr["n"] == first):
            return np.full(n, first, np.int64), arr["i"].reshape(-1).astype(np.int64), pos + rec.itemsize * n
    # Mixed polygon sizes: the offsets depend on every count, so walk them (rare in captures).
    counts = np.empty(n, np.int64)
    chunks = []
    for k in range(n):
        if pos + ct.itemsize > len(data):
            raise InvalidMeshError(f"{path}: PLY is truncated in element 'face'")
        c = int(np.frombuffer(data, ct, 1, pos)[0])
        pos += ct.itemsize
        if pos + c * it.itemsize > len(data):
            raise InvalidMeshError(f"{path}: PLY is truncated in element 'face'")
        counts[k] = c
        chunks.append(np.frombuffer(data, it, c, pos))
        pos += c * it.itemsize
    return counts, np.concatenate(chunks).astype(np.int64) if chunks else np.zeros(0, np.int64), pos


def write_ply(path: str | Path, vertices, faces, *, colors=None) -> None:
    """Write one frame as binary little-endian PLY.

    Parameters
    ----------
    path : str or Path
        The ``.ply`` file.
    vertices : (V, 3) array_like of float
        Vertex positions (written as float32).
    faces : (T, 3) array_like of int
        Triangles, 0-based (written as int32).
    colors : (V, 3|4) uint8, optional
        Vertex colours (``red green blue [alpha]``).
    """
    vertices = np.asarray(vertices, np.float32)
    faces = np.asarray(faces, np.int32)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    header = [
        "ply",
        "format binary_little_endian 1.0",
        "comment written by surfanim",
        f"element vertex {len(vertices)}",
        "property float x",
        "property float y",
        "property float z",
    ]
    if colors is not None:
        for c in "rgba"[: colors.shape[1]]:
            name = {"r": "red", "g": "green", "b": "blue", "a": "alpha"}[c]
            fields.append((name, "u1"))
            header.append(f"property uchar {name}")
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    vrec = np.zeros(len(vertices), np.dtype(fields))
    vrec["x"], vrec["y"], vrec["z"] = vertices.T
    if colors is not None:
        for i, (name, _) in enumerate(fields[3:]):
            vrec[name] = colors[:, i]
    frec = np.zeros(len(faces), np.dtype([("n", "u1"), ("i", "<i4", (3,))]))
    frec["n"] = 3
    frec["i"] = faces
    with open(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(vrec.tobytes())
        fh.write(frec.tobytes())


def read_mesh(path: str | Path, *, load_texture: bool = True) -> MeshData:
    """Read an OBJ or PLY file; errors name the file.

    Parameters
    ----------
    path : str or Path
        A ``.obj`` or ``.ply`` file (suffix case-insensitive).
    load_texture : bool
        Decode the texture image the file refers to.

    Returns
    -------
    MeshData

    Raises
    ------
    InputError
        No such file, or not a ``.obj``/``.ply`` suffix.
    InvalidMeshError
        The file is malformed (see :func:`read_obj`, :func:`read_ply`).
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".obj":
        return read_obj(path, load_texture=load_texture)
    if suffix == ".ply":
        return read_ply(path, load_texture=load_texture)
    raise InputError(f"{path}: not a mesh file (expected {', '.join(MESH_SUFFIXES)})")
