"""Every reader against damaged files: seeded random mutations (truncation, flipped bytes,
changed counts) of real files. Each must be read (exit 0) or refused in one line naming the
file (exit 2), with nothing written, no traceback or warning, and within seconds."""

import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_DATA, box_mesh
from surfanim.cli import main

CASES = 24  # per source file
SECONDS = 30  # per case: a reader that hangs fails the test instead of stalling the suite


def _mutations(data: bytes, rng: np.random.Generator):
    for _ in range(CASES):
        op = rng.integers(3)
        if op == 0:  # truncated anywhere, the header included
            yield "truncate", data[: rng.integers(0, len(data))]
        elif op == 1:  # a few bytes flipped
            b = bytearray(data)
            for i in rng.integers(0, len(b), size=rng.integers(1, 9)):
                b[i] = rng.integers(256)
            yield "flip", bytes(b)
        else:  # numbers (counts, indices, offsets, lengths) changed to odd values
            text = data.decode("latin1")
            for _ in range(rng.integers(1, 4)):
                nums = list(re.finditer(r"\d+", text))
                m = nums[rng.integers(len(nums))]
                new = str(rng.choice([0, 1, int(m.group()) + 1, int(m.group()) * 1000, 2**31, 2**63]))
                text = text[: m.start()] + new + text[m.end() :]
            yield "count", text.encode("latin1")


def _sources(tmp_path) -> dict[str, bytes]:
    from surfanim.data.sequence import MeshSequence
    from surfanim.io.export import export_sequence
    from surfanim.io.meshfile import write_obj, write_ply

    v, f = box_mesh()
    colors = np.full((8, 3), 200, np.uint8)
    seq = MeshSequence("box", np.stack([v, v * 1.1, v * 1.2]).astype(np.float32), f, colors=colors)
    out = {}
    write_obj(tmp_path / "box.obj", v, f)
    write_ply(tmp_path / "box.ply", v, f, colors=colors)
    export_sequence(seq, tmp_path / "box.glb")
    for name in ("box.obj", "box.ply", "box.glb"):
        out[name] = (tmp_path / name).read_bytes()
    try:
        for name in ("box.usda", "box.usdc"):
            export_sequence(seq, tmp_path / name)
            out[name] = (tmp_path / name).read_bytes()
    except Exception:  # the usd extra is optional
        pass
    for rel in ("fox/Fox.glb", "vlasic_samba/mesh_0000.obj"):  # real third-party files, when here
        if (SHARED_DATA / rel).is_file():
            out[Path(rel).name] = (SHARED_DATA / rel).read_bytes()
    return out


class _Hang(Exception):
    pass


def _alarm(*_):
    raise _Hang


@pytest.mark.parametrize(
    "source", ["box.obj", "box.ply", "box.glb", "box.usda", "box.usdc", "Fox.glb", "mesh_0000.obj"]
)
def test_damaged_files_are_read_or_refused_in_one_line(tmp_path, capfd, source):
    sources = _sources(tmp_path)
    if source not in sources:
        pytest.skip(f"{source}: not on this machine (shared data or the usd extra)")
    rng = np.random.default_rng(sum(source.encode()))
    previous = signal.signal(signal.SIGALRM, _alarm)
    try:
        for i, (how, data) in enumerate(_mutations(sources[source], rng)):
            case = tmp_path / f"case{i}{Path(source).suffix}"
            case.write_bytes(data)
            db = tmp_path / f"db{i}"
            capfd.readouterr()
            t = time.perf_counter()
            signal.alarm(SECONDS)
            try:
                code = main(["ingest", str(case), "-o", str(db), "-q"])
            except _Hang:
                pytest.fail(f"{source} case {i} ({how}): no answer in {SECONDS} s")
            finally:
                signal.alarm(0)
            out, err = capfd.readouterr()
            lines = err.strip().splitlines()
            where = f"{source} case {i} ({how}), {time.perf_counter() - t:.1f} s: {err[-500:]}"
            assert code in (0, 2), where
            assert "Traceback" not in err and "Warning" not in err, where
            if code == 2:
                assert len(lines) == 1 and lines[0].startswith("surfanim ingest: error: "), where
                assert str(case) in lines[0], where
                assert not db.exists(), where
    finally:
        signal.signal(signal.SIGALRM, previous)
