"""PC2 and MDD point caches, read back by readers written here from the formats' layout."""

import struct

import numpy as np
import pytest

from surfanim import MeshSequence
from surfanim.cli import main
from surfanim.errors import InputError
from surfanim.io.export import export_sequence
from surfanim.io.meshfile import read_obj


def read_pc2(path):
    """PC2: 'POINTCACHE2\\0', int version, int points, float start, float rate, int samples,
    then little-endian float32 xyz."""
    data = path.read_bytes()
    magic, version, points, start, rate, samples = struct.unpack_from("<12siiffi", data, 0)
    assert magic == b"POINTCACHE2\0" and version == 1
    frames = np.frombuffer(data, "<f4", samples * points * 3, 32).reshape(samples, points, 3)
    assert len(data) == 32 + frames.nbytes
    return frames, start, rate


def read_mdd(path):
    """MDD: big-endian int frames, int points, float32 time per frame, float32 xyz per frame."""
    data = path.read_bytes()
    frames, points = struct.unpack_from(">ii", data, 0)
    times = np.frombuffer(data, ">f4", frames, 8)
    xyz = np.frombuffer(data, ">f4", frames * points * 3, 8 + 4 * frames).reshape(frames, points, 3)
    assert len(data) == 8 + 4 * frames + xyz.nbytes
    return xyz, times


@pytest.mark.parametrize("fmt", ["pc2", "mdd"])
def test_point_cache_reads_back_with_its_rest_mesh(studio_db, tmp_path, fmt):
    seq = studio_db["jump_high"]
    out, *_ = export_sequence(seq, tmp_path / "jump", fmt=fmt)
    assert out == tmp_path / f"jump.{fmt}"
    if fmt == "pc2":
        frames, start, rate = read_pc2(out)
        assert (start, rate) == (0.0, 1.0)
    else:
        frames, times = read_mdd(out)
        np.testing.assert_allclose(times, np.arange(seq.n_frames) / seq.fps, rtol=1e-6)
    np.testing.assert_array_equal(frames, seq.vertices)  # y up, metres: the sequence's own
    rest = read_obj(tmp_path / "jump.obj")
    assert len(rest.vertices) == frames.shape[1] == seq.n_vertices
    np.testing.assert_array_equal(rest.faces, seq.faces)
    assert (tmp_path / "jump.png").is_file() and (tmp_path / "jump.mtl").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["jump.obj", "jump.mtl", "jump.png", f"jump.{fmt}"])


def test_point_cache_refuses_3d_video_and_a_wrong_suffix(box, tmp_path):
    v, f = box
    recon = MeshSequence.from_frames("recon", [v, v[:6]], [f, f[f.max(1) < 6]], fps=5)
    with pytest.raises(InputError, match="3D video"):
        export_sequence(recon, tmp_path / "r.pc2")
    four = MeshSequence("box", np.stack([v, v + 1]), f)
    with pytest.raises(InputError, match="writes a .mdd"):
        export_sequence(four, tmp_path / "r.pc2", fmt="mdd")
    assert not list(tmp_path.iterdir())


def test_cli_exports_pc2_and_a_compressed_glb(small_db_path, tmp_path, capsys):
    assert main(["export", str(small_db_path), "--sequence", "walk", "-o", str(tmp_path / "w"), "--format", "pc2"]) == 0
    assert (tmp_path / "w.pc2").is_file() and (tmp_path / "w.obj").is_file()
    code = main(
        ["export", str(small_db_path), "--sequence", "walk", "-o", str(tmp_path / "w.glb"), "--compress", "quantize"]
    )
    assert code == 0
    assert main(["export", str(small_db_path), "--sequence", "walk", "-o", str(tmp_path / "w.usdc"), "--compress"]) == 2
    assert "GLB output only" in capsys.readouterr().err


@pytest.fixture
def small_db_path(studio_db, tmp_path):
    from surfanim.data.database import Database
    from surfanim.data.store import save_database

    save_database(Database([studio_db["walk"]]), tmp_path / "db")
    return tmp_path / "db"
