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


def _validation_errors(path):
    """Every error usd-core's own validators (UsdValidation, all registered) report on a stage."""
    from pxr import Usd, UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) >= 20  # the registry really loaded its plugins
    found = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(str(path)))
    return [f"{e.GetName()}: {e.GetMessage()}" for e in found if e.GetType() == UsdValidation.ValidationErrorType.Error]


def test_validators_see_errors_in_a_bare_stage(tmp_path):
    from pxr import Usd

    stage = Usd.Stage.CreateNew(str(tmp_path / "bare.usda"))
    stage.GetRootLayer().Save()
    assert _validation_errors(tmp_path / "bare.usda")  # no upAxis, metersPerUnit, defaultPrim


@pytest.mark.parametrize("suffix", [".usdc", ".usdz"])
def test_textured_export_has_normals_and_a_bound_preview_material(studio_db, tmp_path, suffix):
    from pxr import Usd, UsdGeom, UsdShade

    from surfanim.io.export import export_sequence

    seq = studio_db["jump_high"]
    out, *_ = export_sequence(seq, tmp_path / f"jump{suffix}")
    assert _validation_errors(out) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == (
        ["jump.png", "jump.usdc"] if suffix == ".usdc" else ["jump.usdz"]
    )
    stage = Usd.Stage.Open(str(out))
    (mesh,) = [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(mesh.GetNormalsAttr().GetTimeSamples()) == seq.n_frames
    n = np.asarray(mesh.GetNormalsAttr().Get(7))
    v = seq.vertices[7].astype(np.float64)
    fn = np.cross(v[seq.faces[:, 1]] - v[seq.faces[:, 0]], v[seq.faces[:, 2]] - v[seq.faces[:, 0]])
    want = np.zeros_like(v)
    for c in range(3):
        np.add.at(want, seq.faces[:, c], fn)
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    assert np.min(np.sum(n * want, axis=1)) > 0.9999  # frame 7's own area-weighted normals
    material, _ = UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()
    assert material
    shaders = {
        UsdShade.Shader(p).GetIdAttr().Get(): UsdShade.Shader(p) for p in stage.Traverse() if p.IsA(UsdShade.Shader)
    }
    assert set(shaders) == {"UsdPreviewSurface", "UsdUVTexture", "UsdPrimvarReader_float2"}
    assert shaders["UsdUVTexture"].GetInput("file").Get().path == "./jump.png"
    assert shaders["UsdPrimvarReader_float2"].GetInput("varname").Get() == "st"


def test_untextured_export_has_display_colour(tmp_path, box):
    from pxr import Usd, UsdGeom

    v, f = box
    colors = np.tile(np.array([[255, 0, 128]], np.uint8), (len(v), 1))
    for name, seq in [
        ("plain", MeshSequence("plain", np.stack([v, v + 0.1]), f)),
        ("coloured", MeshSequence("coloured", np.stack([v, v + 0.1]), f, colors=colors)),
    ]:
        write_usd(tmp_path / f"{name}.usda", seq)
        assert _validation_errors(tmp_path / f"{name}.usda") == []
        stage = Usd.Stage.Open(str(tmp_path / f"{name}.usda"))
        (mesh,) = [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
        shown = np.asarray(mesh.GetDisplayColorAttr().Get())
        assert len(shown) == (1 if name == "plain" else len(v)) and shown.max() > 0
