import numpy as np
import pytest

from surfanim.errors import InputError
from surfanim.io.export import export_sequence
from surfanim.io.ingest import read_source


def test_obj_folder_roundtrip_keeps_order_uv_and_texture(studio_db, tmp_path):
    seq = studio_db["hit"]
    out, *_ = export_sequence(seq, tmp_path / "frames", fmt="obj")
    back = read_source(out, fps=seq.fps)[0]
    assert back.consistent_topology and back.n_frames == seq.n_frames
    np.testing.assert_allclose(back.vertices, seq.vertices, atol=5e-5)
    np.testing.assert_array_equal(back.faces, seq.faces)
    np.testing.assert_allclose(back.uv[back.uv_faces], seq.uv[seq.uv_faces], atol=1e-5)
    np.testing.assert_array_equal(back.texture, seq.texture)


def test_ply_folder_of_3d_video(tmp_path):
    from surfanim.studio import build_studio

    seq = build_studio(n_vertices=2000, motions=["hit"], remesh=True)["hit"]
    out, *_ = export_sequence(seq, tmp_path / "recon", fmt="ply")
    back = read_source(out, fps=seq.fps, topology="per-frame")[0]
    assert not back.consistent_topology
    for i in (0, seq.n_frames - 1):
        np.testing.assert_array_equal(back.frame_vertices(i), seq.frame_vertices(i))
        np.testing.assert_array_equal(back.frame_faces(i), seq.frame_faces(i))


def test_usd_export_roundtrip(studio_db, tmp_path):
    pytest.importorskip("pxr")
    seq = studio_db["jump_high"]
    out, *_ = export_sequence(seq, tmp_path / "jump.usdc")
    back = read_source(out)[0]
    np.testing.assert_allclose(back.vertices, seq.vertices, atol=1e-6)
    assert back.fps == seq.fps


def test_refuses_non_empty_folder_and_unknown_format(studio_db, tmp_path):
    seq = studio_db["stand"]
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "keep.txt").write_text("mine")
    with pytest.raises(InputError, match="not an empty folder"):
        export_sequence(seq, tmp_path / "busy")
    assert [p.name for p in (tmp_path / "busy").iterdir()] == ["keep.txt"]
    with pytest.raises(InputError, match=".fbx"):
        export_sequence(seq, tmp_path / "x.fbx")
    assert not list(tmp_path.glob(".partial*"))
