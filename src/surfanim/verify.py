"""Read back what a writer wrote, before it is renamed over the user's file.

A full disk does not always reach the writer as an error: USD's C++ zip writer, for one,
reports success and leaves a truncated ``.usdz``. So every output is checked from its own
bytes against what its format says it holds (a GLB's declared length, a zip's directory and
CRCs, a USD crate's table of contents, a point cache's header, a PNG's end chunk, an ``.npy``'s
header) and only then renamed; the caller keeps the previous file when the check fails.
"""

from __future__ import annotations

import os
import struct
import zipfile
from pathlib import Path

from surfanim.errors import OutputError

__all__ = ["check_written", "sync_file"]


def sync_file(path: str | Path) -> None:
    """Flush ``path``'s data to the disk (a delayed write error surfaces here as ``OSError``).

    Parameters
    ----------
    path : str or Path
        A file that was just written and closed.
    """
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def check_written(path: str | Path, name: str | None = None) -> None:
    """Check a freshly written file from its own bytes, by the format its name says.

    Parameters
    ----------
    path : str or Path
        The file as written (usually under its temporary name).
    name : str, optional
        The path it will have, named in the error (its suffix picks the check; default
        ``path``).

    Raises
    ------
    OutputError
        The file is shorter than its format says, or its structure does not read back;
        the message names ``name`` and says what is wrong.
    """
    path = Path(path)
    name = name or str(path)
    suffix = Path(name).suffix.lower()
    size = path.stat().st_size
    check = _CHECKS.get(suffix)
    problem = check(path, size) if check is not None else None
    if problem is not None:
        raise OutputError(f"{name}: the file written is damaged ({problem}); is the disk full?")


def _glb(path: Path, size: int) -> str | None:
    with open(path, "rb") as fh:
        head = fh.read(12)
        if len(head) < 12 or head[:4] != b"glTF":
            return "no GLB header"
        (length,) = struct.unpack("<I", head[8:12])
        if length != size:
            return f"{size} bytes where its header says {length}"
        at = 12
        while at < size:
            fh.seek(at)
            chunk = fh.read(8)
            if len(chunk) < 8:
                return f"a chunk header cut at byte {at}"
            (n,) = struct.unpack("<I", chunk[:4])
            at += 8 + n
        if at != size:
            return f"its last chunk runs to byte {at} of {size}"
    return None


def _zip(path: Path, size: int) -> str | None:
    try:
        with zipfile.ZipFile(path) as z:
            if not z.namelist():
                return "an empty archive"
            bad = z.testzip()  # reads every member and checks its CRC
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        return f"not a whole zip archive: {exc}"
    return None if bad is None else f"member {bad} does not match its CRC"


def _usd(path: Path, size: int) -> str | None:
    with open(path, "rb") as fh:
        head = fh.read(24)
        if head.startswith(b"#usda"):
            return None if size > len(b"#usda 1.0") else "a cut text layer"
        if len(head) < 24 or head[:8] != b"PXR-USDC":
            return "no USD crate header"
        (toc,) = struct.unpack("<Q", head[16:24])
        if toc + 8 > size:
            return f"its table of contents at byte {toc} lies past the end ({size} bytes)"
        fh.seek(toc)
        (count,) = struct.unpack("<Q", fh.read(8))
        if toc + 8 + 32 * count > size:
            return "its table of contents is cut"
        for _ in range(count):
            start, length = struct.unpack("<qq", fh.read(32)[16:])
            if start < 0 or length < 0 or start + length > size:
                return "a section runs past the end of the file"
    return None


def _usda(path: Path, size: int) -> str | None:
    with open(path, "rb") as fh:
        return None if fh.read(5) == b"#usda" else "no #usda header"


def _pc2(path: Path, size: int) -> str | None:
    with open(path, "rb") as fh:
        head = fh.read(32)
    if len(head) < 32 or head[:12] != b"POINTCACHE2\0":
        return "no PC2 header"
    points, samples = struct.unpack("<i", head[16:20])[0], struct.unpack("<i", head[28:32])[0]
    want = 32 + 12 * points * samples
    return None if size == want else f"{size} bytes where {points} points x {samples} samples need {want}"


def _mdd(path: Path, size: int) -> str | None:
    with open(path, "rb") as fh:
        head = fh.read(8)
    if len(head) < 8:
        return "no MDD header"
    frames, points = struct.unpack(">ii", head)
    want = 8 + 4 * frames + 12 * frames * points
    return None if size == want else f"{size} bytes where {frames} frames x {points} points need {want}"


def _png(path: Path, size: int) -> str | None:
    with open(path, "rb") as fh:
        if fh.read(8) != b"\x89PNG\r\n\x1a\n":
            return "no PNG signature"
        fh.seek(max(size - 12, 0))
        tail = fh.read(12)
    return None if tail[4:8] == b"IEND" else "no end chunk"


def _npy(path: Path, size: int) -> str | None:
    import numpy as np

    try:
        with open(path, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = read(fh)
            want = fh.tell() + int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    except (ValueError, OSError, EOFError) as exc:
        return f"not a whole .npy: {exc}"
    return None if size == want else f"{size} bytes where its header needs {want}"


def _json(path: Path, size: int) -> str | None:
    import json

    try:
        json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        return f"not whole JSON: {exc}"
    return None


_CHECKS = {
    ".glb": _glb,
    ".usdz": _zip,
    ".zip": _zip,
    ".usdc": _usd,
    ".usd": _usd,
    ".usda": _usda,
    ".pc2": _pc2,
    ".mdd": _mdd,
    ".png": _png,
    ".npy": _npy,
    ".json": _json,
}
