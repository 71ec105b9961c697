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


def test_every_sequence_format_export_writes_is_one_ingest_reads(tmp_path):
    """The two format tables agree: each sequence file export writes (and a folder of frames)
    has its reader in ingest's SOURCE_READERS, and reads back as the same motion."""
    from surfanim.io.export import EXPORT_FORMATS, FRAME_FORMATS
    from surfanim.io.ingest import SOURCE_READERS
    from surfanim.studio import build_studio

    walk = build_studio(n_vertices=2000, motions=["walk"])["walk"]
    walk = type(walk)(walk.name, walk.vertices[:6], walk.faces, fps=walk.fps)
    outputs = [tmp_path / f"walk{s}" for s, kind in EXPORT_FORMATS.items() if kind != "point cache"]
    outputs += [tmp_path / f"frames_{fmt}" for fmt in FRAME_FORMATS]
    for out in outputs:
        fmt = out.name.removeprefix("frames_") if not out.suffix else None
        try:
            export_sequence(walk, out, fmt=fmt)
        except InputError as exc:  # USD is an optional extra
            assert "usd" in str(exc).lower(), exc
            continue
        assert out.is_dir() or out.suffix in SOURCE_READERS, out
        (back,) = read_source(out)
        assert back.n_frames == walk.n_frames and back.n_vertices == walk.n_vertices, out
        np.testing.assert_allclose(np.asarray(back.vertices), np.asarray(walk.vertices), atol=2e-5, err_msg=str(out))
