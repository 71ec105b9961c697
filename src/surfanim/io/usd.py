"""USD import and export of time-sampled meshes (needs the ``usd`` extra: usd-core)."""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import numpy as np

from surfanim.data.colors import srgb_to_linear
from surfanim.errors import InputError, InvalidMeshError, OutputError
from surfanim.io.meshfile import fan_triangulate

USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")


def _first_line(exc: BaseException) -> str:
    """The first non-empty line of an exception's message; pxr's may not even decode."""
    try:
        text = str(exc)
    except Exception:  # a Tf error holding bytes that are not UTF-8
        text = ""
    line = next((line.strip() for line in text.splitlines() if line.strip()), "")
    # "Error in 'pxr...::CrateFile::_Read' at line N in file crateFile.cpp : 'what went wrong'"
    return line.split(" : ", 1)[-1].strip("'") if line.startswith("Error in ") else line


@contextlib.contextmanager
def _captured_stderr():
    """Collect what is written to file descriptor 2 (C++ diagnostics) instead of showing it;
    yields a list that holds its error lines once the block has run."""
    import tempfile

    lines: list[str] = []
    sys.stderr.flush()
    saved, python_stderr = os.dup(2), sys.stderr
    with tempfile.TemporaryFile() as tmp, open(os.dup(tmp.fileno()), "w", encoding="utf-8") as text_out:
        os.dup2(tmp.fileno(), 2)
        sys.stderr = text_out  # what pxr's Python layer prints, too
        try:
            yield lines
        finally:
            sys.stderr = python_stderr
            text_out.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read().decode("utf-8", "replace")
    # "Runtime Error: in _ReadX at line N of crateFile.cpp -- Encountered: what went wrong"
    for line in text.splitlines():
        if "Error" in line:
            lines.append(line.split(" -- ", 1)[-1].removeprefix("Encountered: ").strip())


def _pxr():
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, Vt  # noqa: F401
    except ImportError:
        raise InputError("USD support needs the 'usd' extra: pip install 'surfanim[usd]'") from None
    import pxr

    return pxr


def read_usd(path: str | Path, *, fps: float | None = None):
    """All meshes of a USD stage, merged, at each time sample.

    Points are taken in world space (each prim's transform applied) at every time code from
    the stage's start to its end, in the stage's own units and up axis; polygons are
    fan-triangulated. A mesh whose topology changes over time gives per-frame lists (3D
    video). A stage without time samples gives one frame.

    Parameters
    ----------
    path : str or Path
        A ``.usd``, ``.usda``, ``.usdc`` or ``.usdz`` file.
    fps : float, optional
        Sampling rate, frames per second; default one frame per time code.

    Returns
    -------
    vertices : (F, V, 3) float64 or list of (V_f, 3) float64
        Shared-topology frames stacked, or one array per frame.
    faces : (T, 3) int64 or list of (T_f, 3) int64
        One connectivity, or one per frame.
    fps : float
        ``fps``, or the stage's time codes per second (24 if it gives none).
    up_axis : str
        The stage's up axis, lower case (``"y"`` or ``"z"``).
    meters_per_unit : float
        The stage's metres per unit (1 if it gives none).

    Raises
    ------
    InputError
        usd-core (the ``usd`` extra) is not installed.
    InvalidMeshError
        The file cannot be opened, has no meshes or no points at a time, or a face has
        fewer than 3 corners.
    """
    pxr = _pxr()
    path = Path(path)
    raised = ""
    with _captured_stderr() as said:  # the C++ library writes its diagnostics to fd 2
        try:
            stage = pxr.Usd.Stage.Open(str(path))
        except Exception as exc:  # pxr raises Tf errors of its own type
            stage, raised = None, _first_line(exc)
    if stage is None:
        reason = next((line for line in [*said, raised] if line), "")
        raise InvalidMeshError(f"{path}: not a readable USD file" + (f" ({reason[:200]})" if reason else ""))
    try:
        with _captured_stderr():  # pxr also prints conversion errors of corrupt values
            return _read_stage(stage, path, fps)
    except pxr.Tf.ErrorException as exc:  # corrupt values surface only when they are read
        raise InvalidMeshError(f"{path}: corrupt USD data ({_first_line(exc)[:200]})") from None


def _read_stage(stage, path: Path, fps: float | None):
    pxr = _pxr()
    Usd, UsdGeom = pxr.Usd, pxr.UsdGeom
    meshes = [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    if not meshes:
        raise InvalidMeshError(f"{path}: no meshes in the USD stage")
    tps = stage.GetTimeCodesPerSecond() or 24.0
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    sampled = sorted({t for m in meshes for t in m.GetPointsAttr().GetTimeSamples()})
    if sampled:
        start, end = (start, end) if end > start else (sampled[0], sampled[-1])
        step = tps / fps if fps else 1.0
        times = np.arange(start, end + 1e-9, step)
    else:
        times = np.array([Usd.TimeCode.Default()])
    out_fps = fps or tps
    cache = UsdGeom.XformCache()
    frames_v, frames_f = [], []
    for t in times:
        code = Usd.TimeCode(float(t)) if sampled else Usd.TimeCode.Default()
        cache.SetTime(code)
        vs, fs, offset = [], [], 0
        for m in meshes:
            pts = m.GetPointsAttr().Get(code)
            counts = m.GetFaceVertexCountsAttr().Get(code)
            idx = m.GetFaceVertexIndicesAttr().Get(code)
            if pts is None or counts is None or idx is None or len(pts) == 0:
                continue
            p = np.asarray(pts, dtype=np.float64)
            xf = np.asarray(cache.GetLocalToWorldTransform(m.GetPrim()), dtype=np.float64)  # row-vector convention
            p = p @ xf[:3, :3] + xf[3, :3]
            counts = np.asarray(counts, dtype=np.int64)
            if counts.size == 0 or counts.min() < 3:
                raise InvalidMeshError(f"{path}: mesh {m.GetPath()} has faces with fewer than 3 corners")
            if int(counts.sum()) != len(idx):
                raise InvalidMeshError(
                    f"{path}: mesh {m.GetPath()} lists {len(idx)} corner indices, its face counts say {int(counts.sum())}"
                )
            tri = fan_triangulate(counts, np.asarray(idx, dtype=np.int64))
            if m.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
                tri = tri[:, [0, 2, 1]]
            vs.append(p)
            fs.append(tri + offset)
            offset += len(p)
        if not vs:
            raise InvalidMeshError(f"{path}: no mesh points at time {t}")
        frames_v.append(np.concatenate(vs))
        frames_f.append(np.concatenate(fs))
    up = UsdGeom.GetStageUpAxis(stage).lower()
    mpu = UsdGeom.GetStageMetersPerUnit(stage) or 1.0
    same = all(f.shape == frames_f[0].shape and np.array_equal(f, frames_f[0]) for f in frames_f)
    if same:
        return np.stack(frames_v), frames_f[0], out_fps, up, mpu
    return frames_v, frames_f, out_fps, up, mpu


def write_usd(path: str | Path, seq) -> None:
    """Write a sequence as one ``UsdGeom.Mesh`` with time-sampled points and normals (y up,
    metres).

    One time code per frame at the sequence's fps; 4D video writes its connectivity once,
    3D video per time code. Normals are area-weighted vertex normals of each frame. ``uv``
    becomes the ``st`` primvar and the texture a ``UsdPreviewSurface`` material bound to the
    mesh (its ``UsdUVTexture`` reads ``STEM.png``, written beside the stage, or packaged
    inside a ``.usdz``); without a texture, vertex colours (4D video) or the plain surface
    colour become ``displayColor``.

    Parameters
    ----------
    path : str or Path
        The file to create (``.usd``, ``.usda``, ``.usdc`` or ``.usdz``).
    seq : MeshSequence
        The sequence.

    Raises
    ------
    InputError
        usd-core (the ``usd`` extra) is not installed.
    """
    path = Path(path)
    if path.suffix.lower() != ".usdz":
        _write_stage(path, seq)
        return
    import tempfile

    pxr = _pxr()
    from pxr import UsdUtils

    with tempfile.TemporaryDirectory() as tmp:
        stage = Path(tmp) / f"{path.stem}.usdc"
        _write_stage(stage, seq)
        with _captured_stderr():
            ok = UsdUtils.CreateNewUsdzPackage(pxr.Sdf.AssetPath(str(stage)), str(path))
    if not ok:
        raise OutputError(f"{path}: USD could not package the stage as .usdz")


def _write_stage(path: Path, seq) -> None:
    from surfanim.data.geometry import vertex_normals

    pxr = _pxr()
    Usd, UsdGeom, Vt, Sdf = pxr.Usd, pxr.UsdGeom, pxr.Vt, pxr.Sdf
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(seq.fps)
    stage.SetFramesPerSecond(seq.fps)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(seq.n_frames - 1)
    root = UsdGeom.Xform.Define(stage, "/Character")
    stage.SetDefaultPrim(root.GetPrim())
    prim_name = "".join(c if c.isalnum() else "_" for c in seq.name).lstrip("0123456789_") or "mesh"
    mesh = UsdGeom.Mesh.Define(stage, f"/Character/{prim_name}")
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    points = mesh.CreatePointsAttr()
    normals = mesh.CreateNormalsAttr()
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    counts = mesh.CreateFaceVertexCountsAttr()
    indices = mesh.CreateFaceVertexIndicesAttr()
    extent = mesh.CreateExtentAttr()
    static = seq.consistent_topology  # one connectivity: written once, not per time code
    if static:
        counts.Set(Vt.IntArray.FromNumpy(np.full(seq.n_faces, 3, np.int32)))
        indices.Set(Vt.IntArray.FromNumpy(seq.faces.reshape(-1)))
    extents = seq.frame_bounds().astype(np.float32)
    for i in range(seq.n_frames):
        v, f = seq.frame(i)
        code = Usd.TimeCode(i)
        points.Set(Vt.Vec3fArray.FromNumpy(v), code)
        normals.Set(Vt.Vec3fArray.FromNumpy(vertex_normals(v, f)), code)
        extent.Set(Vt.Vec3fArray.FromNumpy(extents[i]), code)
        if not static:
            counts.Set(Vt.IntArray.FromNumpy(np.full(len(f), 3, np.int32)), code)
            indices.Set(Vt.IntArray.FromNumpy(f.reshape(-1)), code)
    api = UsdGeom.PrimvarsAPI(mesh)
    if seq.uv is not None:
        if seq.uv_faces is not None:
            st = api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
            st.Set(Vt.Vec2fArray.FromNumpy(seq.uv))
            st.SetIndices(Vt.IntArray.FromNumpy(seq.uv_faces.reshape(-1)))
        else:
            st = api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
            st.Set(Vt.Vec2fArray.FromNumpy(seq.uv))
    if seq.texture is not None and seq.uv is not None:
        from PIL import Image

        texture = f"{path.stem}.png"
        Image.fromarray(seq.texture).save(path.parent / texture)
        _bind_texture(stage, mesh, f"./{texture}")
    elif seq.colors is not None and static:  # per-vertex colours of a changing mesh are not written
        col = api.CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.vertex)
        col.Set(Vt.Vec3fArray.FromNumpy(srgb_to_linear(seq.colors)))
    else:
        from surfanim.data.colors import PLAIN_COLOR

        col = api.CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.constant)
        col.Set(Vt.Vec3fArray.FromNumpy(srgb_to_linear(np.array([PLAIN_COLOR]))))
    raised = ""
    with _captured_stderr() as said:  # a failed save prints a page of C++ errors to fd 2
        try:
            saved = stage.GetRootLayer().Save()
        except pxr.Tf.ErrorException as exc:
            saved, raised = False, _first_line(exc)
    if not saved:
        reason = next((line for line in [raised, *said] if line), "")
        raise OutputError(f"{path}: USD could not save the stage" + (f" ({reason[:200]})" if reason else ""))


def _bind_texture(stage, mesh, texture: str) -> None:
    """A ``UsdPreviewSurface`` whose diffuse colour is ``texture`` read at the ``st`` primvar,
    bound to ``mesh``: the network every USD renderer (Hydra Storm, usdview, Omniverse,
    Blender, Maya) reads."""
    pxr = _pxr()
    Sdf, UsdShade = pxr.Sdf, pxr.UsdShade
    material = UsdShade.Material.Define(stage, "/Character/Looks/capture")
    surface = UsdShade.Shader.Define(stage, "/Character/Looks/capture/surface")
    surface.CreateIdAttr("UsdPreviewSurface")
    surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.9)
    surface.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    reader = UsdShade.Shader.Define(stage, "/Character/Looks/capture/st")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    image = UsdShade.Shader.Define(stage, "/Character/Looks/capture/texture")
    image.CreateIdAttr("UsdUVTexture")
    image.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(texture)
    image.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    image.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
    rgb = image.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(rgb)
    material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
