import numpy as np
import pytest

from surfanim import MeshSequence
from surfanim.io.ingest import read_source
from surfanim.io.usd import read_usd, write_usd

pxr = pytest.importorskip("pxr", reason="the usd extra is not installed")


def test_roundtrip_time_samples(tmp_path, box):
    v, f = box
    frames = np.stack([v + [0.1 * i, 0, 0] for i in range(6)]).astype(np.float32)
    seq = MeshSequence("walk cycle", frames, f, fps=30, uv=np.zeros((36, 2)), uv_faces=np.arange(36).reshape(12, 3))
    write_usd(tmp_path / "w.usdc", seq)
    verts, faces, fps, up, mpu = read_usd(tmp_path / "w.usdc")
    np.testing.assert_allclose(verts, frames, atol=1e-6)
    np.testing.assert_array_equal(faces, f)
    assert fps == 30 and up == "y" and mpu == 1.0


def test_z_up_centimetre_stage_is_converted(tmp_path):
    from pxr import Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateNew(str(tmp_path / "z.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetTimeCodesPerSecond(24)
    mesh = UsdGeom.Mesh.Define(stage, "/quad")
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2, 3]))
    pts = mesh.CreatePointsAttr()
    for t in range(3):
        pts.Set(
            Vt.Vec3fArray.FromNumpy(np.array([[0, 0, 0], [100, 0, 0], [100, 0, 170], [0, 0, 170 + t]], np.float32)), t
        )
    stage.GetRootLayer().Save()
    seq = read_source(tmp_path / "z.usda")[0]
    assert seq.n_frames == 3 and seq.fps == 24 and seq.n_faces == 2
    # 170 cm up the z axis becomes 1.70 m up the y axis.
    assert seq.vertices[0, :, 1].max() == pytest.approx(1.70, abs=1e-5)
    assert seq.vertices[2, 3, 1] == pytest.approx(1.72, abs=1e-5)


def test_not_usd(tmp_path):
    from surfanim.errors import InvalidMeshError

    p = tmp_path / "bad.usda"
    p.write_text("this is not usd")
    with pytest.raises(InvalidMeshError, match="bad.usda"):
        read_usd(p)
