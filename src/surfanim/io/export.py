"""Export a sequence: USD (time-sampled points), GLB (playable animation), OBJ/PLY folders."""

from __future__ import annotations

import json
import os
import shutil
import struct
from collections.abc import Iterable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from surfanim.errors import InputError
from surfanim.io.meshfile import write_obj, write_ply
from surfanim.outputs import clean_partials, partial_path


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


def glb_weight_bytes(frames: int) -> float:
    """Bytes of a 4D video GLB's morph weights (and their copy in the file being built): a
    weight per target per key, so they grow with the square of the frame count."""
    return 8.0 * frames * max(frames - 1, 0)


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


class _GlbBuilder:
    """A GLB document whose binary chunk is spooled to a temporary file as it is built, so a
    long sequence is written without its buffer ever being held in memory."""

    def __init__(self):
        import tempfile

        self.bin = tempfile.TemporaryFile()
        self.length = 0
        self.doc = {
            "asset": {"version": "2.0", "generator": "surfanim"},
            "buffers": [],
            "bufferViews": [],
            "accessors": [],
        }

    def _pad(self) -> None:
        if self.length % 4:
            self.bin.write(b"\0" * (-self.length % 4))
            self.length += -self.length % 4

    def view(self, data: bytes | Iterable[bytes], target: int | None = None) -> int:
        """A buffer view of ``data`` (bytes, or pieces written one after another)."""
        self._pad()
        start = self.length
        for piece in [data] if isinstance(data, (bytes, bytearray)) else data:
            self.bin.write(piece)
            self.length += len(piece)
        view = {"buffer": 0, "byteOffset": start, "byteLength": self.length - start}
        if target:
            view["target"] = target
        self.doc["bufferViews"].append(view)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, arr: np.ndarray, *, kind: str, target: int | None = None, normalized=False, minmax=False) -> int:
        comp = {np.dtype("float32"): 5126, np.dtype("uint32"): 5125, np.dtype("uint8"): 5121, np.dtype("uint16"): 5123}[
            arr.dtype
        ]
        acc = {
            "bufferView": self.view(np.ascontiguousarray(arr).tobytes(), target),
            "componentType": comp,
            "count": int(arr.shape[0]),
            "type": kind,
        }
        if normalized:
            acc["normalized"] = True
        if minmax:
            flat = arr.reshape(arr.shape[0], -1)
            acc["min"], acc["max"] = flat.min(0).tolist(), flat.max(0).tolist()
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def finish(self, fh: BinaryIO) -> None:
        """Write the GLB container to ``fh``: header, JSON chunk, then the spooled binary chunk."""
        self._pad()
        self.doc["buffers"] = [{"byteLength": self.length}]
        text = json.dumps(self.doc, separators=(",", ":")).encode()
        text += b" " * (-len(text) % 4)
        fh.write(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text) + 8 + self.length))
        fh.write(struct.pack("<II", len(text), 0x4E4F534A) + text)
        fh.write(struct.pack("<II", self.length, 0x004E4942))
        self.bin.seek(0)
        shutil.copyfileobj(self.bin, fh, 16 << 20)
        self.bin.close()


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    c = c / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def glb_bytes(seq) -> bytes:
    """The GLB :func:`write_glb` writes, as bytes (for small sequences and tests)."""
    import io

    fh = io.BytesIO()
    write_glb(seq, fh)
    return fh.getvalue()


def _slabs(vertices, first: int = 0, rows: int = 64):
    """Frames ``first ..`` of ``vertices`` one at a time, read a slab of ``rows`` at a time
    (frames held on disk are read once, not once per frame)."""
    for start in range(first, vertices.shape[0], rows):
        yield from np.asarray(vertices[start : start + rows])


def write_glb(seq, fh: BinaryIO) -> None:
    """A binary glTF that plays the sequence at its fps in any glTF viewer.

    4D video becomes one mesh whose frames are morph targets (weights keyed per frame,
    linearly interpolated); 3D video becomes one node per frame, shown in turn by a STEP
    scale animation. Textures are embedded as PNG; vertex colours become linear ``COLOR_0``.
    Frames are read a slab at a time and the binary chunk is spooled to disk, so memory does
    not grow with the length (the file does: a 4D video's morph weights are frames x
    (frames - 1) floats).

    Parameters
    ----------
    seq : MeshSequence
        The sequence (metres, y up, as glTF wants); its vertices may be held on disk (zarr).
    fh : binary file
        Written from its current position.
    """
    b = _GlbBuilder()
    times = (np.arange(seq.n_frames) / seq.fps).astype(np.float32)
    material = _material(b, seq)
    if seq.consistent_topology:
        faces, vmap, uv = _split_uv_seams(seq)
        base = seq.vertices[0][vmap]
        prim: dict[str, Any] = {
            "attributes": {"POSITION": b.accessor(base, kind="VEC3", target=34962, minmax=True)},
            "indices": b.accessor(faces.astype(np.uint32).reshape(-1), kind="SCALAR", target=34963),
        }
        if uv is not None:
            prim["attributes"]["TEXCOORD_0"] = b.accessor(
                np.stack([uv[:, 0], 1 - uv[:, 1]], 1).astype(np.float32), kind="VEC2", target=34962
            )
        if seq.colors is not None:
            prim["attributes"]["COLOR_0"] = b.accessor(
                _srgb_to_linear(seq.colors[vmap, :3].astype(np.float64)), kind="VEC3", target=34962
            )
        if material is not None:
            prim["material"] = material
        mesh = {"name": seq.name, "primitives": [prim]}
        b.doc["nodes"] = [{"name": seq.name, "mesh": 0}]
        if seq.n_frames > 1:
            prim["targets"] = [
                {"POSITION": b.accessor((v[vmap] - base).astype(np.float32), kind="VEC3", target=34962, minmax=True)}
                for v in _slabs(seq.vertices, 1)
            ]
            mesh["weights"] = [0.0] * (seq.n_frames - 1)
            b.doc["animations"] = [
                {
                    "name": seq.name,
                    "samplers": [
                        {
                            "input": b.accessor(times, kind="SCALAR", minmax=True),
                            "output": _weights_accessor(b, seq.n_frames),
                            "interpolation": "LINEAR",
                        }
                    ],
                    "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
                }
            ]
        b.doc["meshes"] = [mesh]
        b.doc["scenes"] = [{"nodes": [0]}]
    else:
        b.doc["meshes"], b.doc["nodes"] = [], [{"name": seq.name, "children": list(range(1, seq.n_frames + 1))}]
        samplers, channels = [], []
        dt = np.float32(1.0 / seq.fps)
        for k in range(seq.n_frames):
            v, f = seq.frame_vertices(k), seq.frame_faces(k)
            prim = {
                "attributes": {"POSITION": b.accessor(v, kind="VEC3", target=34962, minmax=True)},
                "indices": b.accessor(f.astype(np.uint32).reshape(-1), kind="SCALAR", target=34963),
            }
            c = seq.frame_colors(k)
            if c is not None:
                prim["attributes"]["COLOR_0"] = b.accessor(
                    _srgb_to_linear(c[:, :3].astype(np.float64)), kind="VEC3", target=34962
                )
            b.doc["meshes"].append({"primitives": [prim]})
            b.doc["nodes"].append(
                {"name": f"frame{k:04d}", "mesh": k, "scale": [1.0, 1.0, 1.0] if k == 0 else [0.0, 0.0, 0.0]}
            )
            t = np.array([0.0, k * dt, (k + 1) * dt], np.float32) if k > 0 else np.array([0.0, dt], np.float32)
            s = (
                np.array([[0, 0, 0], [1, 1, 1], [0, 0, 0]], np.float32)
                if k > 0
                else np.array([[1, 1, 1], [0, 0, 0]], np.float32)
            )
            if k == seq.n_frames - 1:  # the last frame stays until the clip ends
                t, s = t[:-1], s[:-1]
            samplers.append(
                {
                    "input": b.accessor(t, kind="SCALAR", minmax=True),
                    "output": b.accessor(s, kind="VEC3"),
                    "interpolation": "STEP",
                }
            )
            channels.append({"sampler": k, "target": {"node": k + 1, "path": "scale"}})
        if seq.n_frames > 1:
            b.doc["animations"] = [{"name": seq.name, "samplers": samplers, "channels": channels}]
        b.doc["scenes"] = [{"nodes": [0]}]
    b.doc["scene"] = 0
    b.finish(fh)


def _weights_accessor(b: _GlbBuilder, frames: int) -> int:
    """The morph weights of a frame-per-target animation: key k shows target k - 1 alone.
    (frames, frames - 1) float32, written a block of keys at a time."""

    def rows():
        for start in range(0, frames, 256):
            block = np.zeros((min(256, frames - start), frames - 1), np.float32)
            keys = np.arange(start, start + len(block))
            shown = keys >= 1
            block[np.flatnonzero(shown), keys[shown] - 1] = 1.0
            yield block.tobytes()

    b.doc["accessors"].append(
        {"bufferView": b.view(rows()), "componentType": 5126, "count": frames * (frames - 1), "type": "SCALAR"}
    )
    return len(b.doc["accessors"]) - 1


def _split_uv_seams(seq):
    """Faces, vertex map and per-vertex uv after splitting vertices where uv_faces differ."""
    if seq.uv is None:
        return seq.faces, np.arange(seq.n_vertices), None
    if seq.uv_faces is None:
        return seq.faces, np.arange(seq.n_vertices), seq.uv
    key = seq.faces.astype(np.int64).reshape(-1) * len(seq.uv) + seq.uv_faces.reshape(-1)
    uniq, inverse = np.unique(key, return_inverse=True)
    return inverse.reshape(-1, 3), uniq // len(seq.uv), seq.uv[uniq % len(seq.uv)]


def _material(b: _GlbBuilder, seq) -> int | None:
    if seq.texture is None:
        return None
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(seq.texture).save(buf, format="PNG")
    b.doc["images"] = [{"bufferView": b.view(buf.getvalue()), "mimeType": "image/png"}]
    b.doc["samplers"] = [{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["materials"] = [
        {
            "name": "capture",
            "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0, "roughnessFactor": 0.9},
        }
    ]
    return 0
