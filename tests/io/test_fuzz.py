"""Every reader against damaged files: seeded random mutations (truncation, flipped bytes,
changed counts) of real files. Each must be read (exit 0) or refused in one line naming the
file (exit 2), with nothing written, no traceback or warning, and within seconds."""

import re
import signal
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_DATA, box_mesh
from surfanim.cli import main
from surfanim.data.sequence import MeshSequence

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


def _seeded_damage(data: bytes, seed: int) -> tuple[str, bytes]:
    """One mutation of a GLB from its seed: the three above, and two that reach the baking:
    float32 values of the binary chunk set to NaN, infinity or beyond a float32's range, and
    numbers of the JSON chunk changed (NaN, Infinity, 1e999, 1e39, ...: Python's json reads
    them all) with the GLB's lengths kept consistent."""
    rng = np.random.default_rng(seed)
    op = rng.integers(5)
    if op == 0:
        return "truncate", data[: rng.integers(0, len(data))]
    if op == 1:
        b = bytearray(data)
        for i in rng.integers(0, len(b), size=rng.integers(1, 9)):
            b[i] = rng.integers(256)
        return "flip", bytes(b)
    if op == 2:
        text = data.decode("latin1")
        for _ in range(rng.integers(1, 4)):
            nums = list(re.finditer(r"\d+", text[:200000]))
            m = nums[rng.integers(len(nums))]
            new = str(rng.choice([0, 1, int(m.group()) + 1, int(m.group()) * 1000, 2**31, 2**63]))
            text = text[: m.start()] + new + text[m.end() :]
        return "count", text.encode("latin1")
    json_length = int.from_bytes(data[12:16], "little")
    if op == 4:
        text = data[20 : 20 + json_length].decode("utf-8")
        for _ in range(rng.integers(1, 4)):
            nums = list(re.finditer(r"-?\d+(\.\d+)?([eE][-+]?\d+)?", text))
            m = nums[rng.integers(len(nums))]
            x = float(m.group())
            choices = ["0", "-1", "1e39", "3e38", "-3e38", "1e308", "1e-320", "NaN", "Infinity", "-Infinity", "1e999"]
            new = str(rng.choice(choices + [str(2**31), str(2**63), repr(x + 1), repr(x * 1000), repr(-x), "0.5"]))
            text = text[: m.start()] + new + text[m.end() :]
        chunk = text.encode("utf-8")
        chunk += b" " * (-len(chunk) % 4)
        body = len(chunk).to_bytes(4, "little") + b"JSON" + chunk + data[20 + json_length :]
        return "json", data[:8] + (12 + len(body)).to_bytes(4, "little") + body
    b = bytearray(data)
    start = 20 + json_length + 8  # the binary chunk's data
    for _ in range(rng.integers(1, 4)):
        i = start + 4 * int(rng.integers(0, (len(b) - start) // 4))
        b[i : i + 4] = np.array([rng.choice([np.nan, np.inf, -np.inf, 3e38, 1e30])], "<f4").tobytes()
    return "float", bytes(b)


def _video(n_frames: int = 6) -> MeshSequence:
    """3D video of boxes, each frame its own mesh (a node per frame in a GLB, shown in turn)."""
    v, f = box_mesh()
    frames = [(v * (1 + 0.1 * i), np.roll(f, i, axis=1)) for i in range(n_frames)]  # other corner orders
    return MeshSequence.from_frames("video", [v for v, _ in frames], [f for _, f in frames])


def _sources(tmp_path) -> dict[str, bytes]:
    from surfanim.io.export import export_sequence
    from surfanim.io.meshfile import write_obj, write_ply

    v, f = box_mesh()
    colors = np.full((8, 3), 200, np.uint8)
    seq = MeshSequence("box", np.stack([v, v * 1.1, v * 1.2]).astype(np.float32), f, colors=colors)
    out = {}
    write_obj(tmp_path / "box.obj", v, f)
    write_ply(tmp_path / "box.ply", v, f, colors=colors)
    export_sequence(seq, tmp_path / "box.glb")
    export_sequence(_video(), tmp_path / "video.glb")
    for name in ("box.obj", "box.ply", "box.glb", "video.glb"):
        out[name] = (tmp_path / name).read_bytes()
    try:
        for name in ("box.usda", "box.usdc"):
            export_sequence(seq, tmp_path / name)
            out[name] = (tmp_path / name).read_bytes()
    except Exception:  # the usd extra is optional
        pass
    for rel in (
        "fox/Fox.glb",
        "robot_expressive/RobotExpressive.glb",
        "vlasic_samba/mesh_0000.obj",
    ):  # real third-party files, when here
        if (SHARED_DATA / rel).is_file():
            out[Path(rel).name] = (SHARED_DATA / rel).read_bytes()
    return out


class _Hang(Exception):
    pass


def _alarm(*_):
    raise _Hang


@pytest.mark.parametrize(
    "source", ["box.obj", "box.ply", "box.glb", "video.glb", "box.usda", "box.usdc", "Fox.glb", "mesh_0000.obj"]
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


#: Seeds of ``_seeded_damage`` that leaked a numpy RuntimeWarning (overflow or invalid value
#: in a cast, multiply, divide, matmul or det) or a traceback before issue 25.6, or read NaN
#: without a word, and the one line each gives now. Found by running all five mutations with
#: 400 seeds on each GLB here (and the project's own studio exports): 27 of 2,800 leaked.
LEAKED = [
    ("box.glb", 32, "node 0 ('box'): scale holds values that are not finite"),  # JSON 1e999: 0 * inf
    ("box.glb", 193, "attribute _SURFANIM_VERTEX does not number the positions"),  # 1e30 cast to int
    ("box.glb", 245, "malformed glTF document (ValueError: strides"),  # was a traceback
    ("video.glb", 138, "clip 'video' poses vertices at 9.83e+42, beyond float32"),  # float32 cast overflowed
    ("video.glb", 385, "node 1 ('frame0000'): scale holds values that are not finite"),  # read, NaN hidden
    ("Fox.glb", 32, "node 15 ('b_Tail01_012'): translation holds values that are not finite"),
    ("Fox.glb", 173, "node 4 ('b_Hip_01'): rotation holds values that are not finite"),  # was read
    ("Fox.glb", 192, "malformed glTF document (ValueError: cannot reshape"),  # was a traceback
    ("RobotExpressive.glb", 18, "malformed glTF document (OverflowError"),  # was a traceback
    ("RobotExpressive.glb", 53, "clip 'Dance' poses vertices at 2.95e+40, beyond float32"),
    ("RobotExpressive.glb", 66, "accessor 36 is malformed"),  # was a traceback
    ("RobotExpressive.glb", 156, "(node 19 ('LowerArm.L')'s rotation keys) holds a rotation of length 0"),
    ("RobotExpressive.glb", 385, "node 1 ('RobotArmature'): rotation holds values that are not finite"),
]


@pytest.mark.parametrize(("source", "seed", "says"), LEAKED, ids=[f"{s}-{n}" for s, n, _ in LEAKED])
def test_damaged_values_are_one_line_without_a_warning(tmp_path, capfd, source, seed, says):
    """Values that are not finite (or that pose beyond float32) are refused where they enter
    (an accessor, a node's TRS, an animation sampler, the posed vertices), naming it: never
    a numpy RuntimeWarning on the terminal, never 'coordinates reach nan m ... --scale'."""
    sources = _sources(tmp_path)
    if source not in sources:
        pytest.skip(f"{source}: shared data not on this machine")
    how, data = _seeded_damage(sources[source], seed)
    case = tmp_path / f"{seed}-{source}"
    case.write_bytes(data)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = main(["ingest", str(case), "-o", str(tmp_path / "db"), "-q"])
    err = capfd.readouterr().err
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in caught]
    assert code == 2 and err.count("\n") == 1 and "Warning" not in err, (how, err)
    assert err.startswith(f"surfanim ingest: error: {case}: ") and says in err, (how, err)
    assert "--scale" not in err and "nan m" not in err
    assert not (tmp_path / "db").exists()
