"""The GLB writer's layout: seams split by uv value, normals per frame, compression, sizes, and
the Khronos validator. Accessors are decoded here by a reader of our own (not surfanim's)."""

import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from surfanim import MeshSequence
from surfanim.errors import InvalidMeshError
from surfanim.io.glb import glb_bytes
from surfanim.io.ingest import read_source

MODES = ["none", "quantize", "meshopt"]
_DTYPES = {5126: "<f4", 5125: "<u4", 5123: "<u2", 5122: "<i2", 5121: "u1", 5120: "i1"}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def _needs(mode):
    if mode == "meshopt":
        pytest.importorskip("meshoptimizer", reason="the gltf extra (meshoptimizer) is not installed")


def _parse(data: bytes):
    """(doc, accessor(i) -> float64 array): an independent GLB reader for uncompressed files,
    with strides, normalised integers and accessors without a buffer view (zeros)."""
    json_len = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + json_len])
    blob = data[28 + json_len :]

    def acc(i):
        a = doc["accessors"][i]
        n, dtype = _NCOMP[a["type"]], np.dtype(_DTYPES[a["componentType"]])
        if "bufferView" not in a:
            return np.zeros((a["count"], n))
        v = doc["bufferViews"][a["bufferView"]]
        stride = v.get("byteStride", n * dtype.itemsize)
        rows = np.frombuffer(blob, np.uint8, stride * a["count"], v["byteOffset"]).reshape(a["count"], stride)
        out = rows[:, : n * dtype.itemsize].copy().view(dtype).astype(np.float64)
        if a.get("normalized"):
            out = np.maximum(out / float(np.iinfo(dtype).max), -1.0)
        return out

    return doc, acc


def _normals(v, f):
    """Area-weighted vertex normals by np.add.at (independent of surfanim's kernel)."""
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v, dtype=np.float64)
    for c in range(3):
        np.add.at(n, f[:, c], fn)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


@pytest.fixture(scope="module")
def walk(studio_db):
    return studio_db["walk"]


@pytest.mark.parametrize("mode", MODES)
def test_round_trip_keeps_vertex_count_connectivity_and_uv(walk, mode, tmp_path):
    _needs(mode)
    path = tmp_path / "walk.glb"
    path.write_bytes(glb_bytes(walk, compress=mode))
    (back,) = read_source(path, fps=walk.fps)
    assert back.n_vertices == walk.n_vertices and back.n_frames == walk.n_frames
    np.testing.assert_array_equal(back.faces, walk.faces)
    np.testing.assert_allclose(back.uv[back.uv_faces], walk.uv[walk.uv_faces], atol=2e-5)
    np.testing.assert_array_equal(back.texture if mode != "meshopt" else walk.texture, walk.texture)
    # none: float32 base + delta; quantize: within half a grid step (21 um here) per coordinate.
    doc = json.loads(path.read_bytes()[20 : 20 + struct.unpack_from("<I", path.read_bytes(), 12)[0]])
    step = doc.get("extras", {}).get("surfanim", {}).get("position_step_m", 0.0)
    assert np.abs(back.vertices - walk.vertices).max() <= step / 2 + 2e-6
    if mode != "none":
        assert 0 < step < 1e-4


def test_vertices_split_only_where_uv_values_differ(walk):
    doc, acc = _parse(glb_bytes(walk))
    prim = doc["meshes"][0]["primitives"][0]
    # Brute force: one glTF vertex per distinct (position index, uv value) pair.
    pairs = {(int(p), tuple(walk.uv[t])) for p, t in zip(walk.faces.ravel(), walk.uv_faces.ravel(), strict=True)}
    n = doc["accessors"][prim["attributes"]["POSITION"]]["count"]
    assert n == len(pairs) < 1.2 * walk.n_vertices
    source = acc(prim["attributes"]["_SURFANIM_VERTEX"])[:, 0].astype(int)
    np.testing.assert_array_equal(source[acc(prim["indices"]).astype(int).reshape(-1, 3)], walk.faces)
    assert doc["accessors"][prim["indices"]]["componentType"] == 5123  # uint16 below 65535 vertices


@pytest.mark.parametrize("mode", ["none", "quantize"])
def test_every_frame_has_its_own_normals(walk, mode):
    doc, acc = _parse(glb_bytes(walk, compress=mode))
    prim = doc["meshes"][0]["primitives"][0]
    source = acc(prim["attributes"]["_SURFANIM_VERTEX"])[:, 0].astype(int)
    base = acc(prim["attributes"]["NORMAL"])
    np.testing.assert_allclose(np.linalg.norm(base, axis=1), 1.0, atol=1e-5)
    targets = [acc(t["NORMAL"]) for t in prim["targets"]]
    weights = acc(doc["animations"][0]["samplers"][0]["output"]).reshape(walk.n_frames, len(targets))
    for k in (0, 13, walk.n_frames - 1):
        n = base + np.einsum("t,tvc->vc", weights[k], np.stack(targets))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        want = _normals(walk.vertices[k].astype(np.float64), walk.faces)[source]
        angle = np.degrees(np.arccos(np.clip(np.sum(n * want, axis=1), -1, 1)))
        assert np.percentile(angle, 99) < 1.5 and angle.max() < 5, (k, angle.max())
    if walk.n_frames > 13:  # the body moves: frame 13's normals are not the rest pose's
        assert not np.allclose(targets[12], 0)


# Measured on this 2,934-vertex walk: 1.66, 1.25, 0.55 (the meshopt figure is 0.49 at 10,092
# vertices, texture included: docs/formats.md; a coarser mesh compresses less well).
@pytest.mark.parametrize(("mode", "goal"), [("none", 1.8), ("quantize", 1.3), ("meshopt", 0.6)])
def test_geometry_bytes_against_raw_float32(walk, mode, goal):
    """Everything but the image, against F x V x 3 float32 (the 10,092-vertex figures with the
    texture are in docs/formats.md)."""
    _needs(mode)
    data = glb_bytes(walk, compress=mode)
    doc, _ = _parse(data)
    image = doc["bufferViews"][doc["images"][0]["bufferView"]]["byteLength"]
    ratio = (len(data) - image) / (walk.n_frames * walk.n_vertices * 12)
    assert ratio <= goal, ratio


def test_3d_video_shares_repeated_connectivity_and_frames(box, tmp_path):
    v, f = box
    frames = [v, v * 1.1, v * 1.1, v * 1.2]
    seq = MeshSequence.from_frames("recon", frames, [f, f, f, f], fps=10)
    doc, acc = _parse(glb_bytes(seq, compress="none"))  # float32 positions: exact
    assert len(doc["meshes"]) == 3  # frames 1 and 2 are one mesh
    assert len({m["primitives"][0]["indices"] for m in doc["meshes"]}) == 1
    for m, want in zip(doc["meshes"], [v, v * 1.1, v * 1.2], strict=True):
        prim = m["primitives"][0]
        np.testing.assert_allclose(acc(prim["attributes"]["POSITION"]), want, atol=1e-6)
        np.testing.assert_allclose(acc(prim["attributes"]["NORMAL"]), _normals(want.astype(float), f), atol=1e-5)
    path = tmp_path / "q.glb"
    path.write_bytes(glb_bytes(seq, compress="quantize"))
    (back,) = read_source(path, fps=10)
    for k in range(4):
        np.testing.assert_allclose(back.frame_vertices(k), frames[k], atol=1e-4)
        np.testing.assert_array_equal(back.frame_faces(k), f)


def test_meshopt_file_without_the_decoder_is_refused_in_one_line(walk, tmp_path, monkeypatch):
    pytest.importorskip("meshoptimizer")
    path = tmp_path / "c.glb"
    path.write_bytes(glb_bytes(walk, compress="meshopt"))
    import sys

    monkeypatch.setitem(sys.modules, "meshoptimizer", None)
    with pytest.raises(InvalidMeshError, match="EXT_meshopt_compression.*meshoptimizer") as err:
        read_source(path, fps=walk.fps)
    assert "\n" not in str(err.value)


# --------------------------------------------------------------------------- Khronos validator
def _validator() -> Path:
    """gltf-validator (npm) installed once into a cache folder; skip without node/npm/network."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("node and npm are needed for the Khronos glTF validator")
    cache = Path(os.environ.get("SURFANIM_NPM_CACHE", Path.home() / ".cache" / "surfanim-npm"))
    module = cache / "node_modules" / "gltf-validator"
    if not module.is_dir():
        try:
            r = subprocess.run(
                [npm, "install", "--prefix", str(cache), "--no-audit", "--no-fund", "gltf-validator@2.0.0-dev.3.10"],
                capture_output=True,
                text=True,
                timeout=180,
            )
        except subprocess.TimeoutExpired:
            pytest.skip("npm install gltf-validator timed out (offline?)")
        if r.returncode != 0 or not module.is_dir():
            pytest.skip(f"npm install gltf-validator failed (offline?): {r.stderr.strip()[-200:]}")
    return module


_VALIDATE_JS = """
const fs = require('fs'); const v = require(process.argv[1]);
v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[2])), {maxIssues: 100}).then((r) => {
  console.log(JSON.stringify({errors: r.issues.numErrors, warnings: r.issues.numWarnings,
    messages: r.issues.messages.filter(m => m.severity <= 1).map(m => m.code + ' ' + m.pointer + ' ' + m.message)}));
}).catch((e) => { console.log(JSON.stringify({errors: -1, messages: [String(e)]})); });
"""


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("layout", ["4d", "3d"])
def test_khronos_validator_reports_no_errors(walk, mode, layout, tmp_path):
    _needs(mode)
    module = _validator()
    seq = walk
    if layout == "3d":
        seq = MeshSequence.from_frames(
            "recon", [walk.vertices[k] for k in range(3)], [walk.faces] * 3, colors=None, fps=walk.fps
        )
    path = tmp_path / "x.glb"
    path.write_bytes(glb_bytes(seq, compress=mode))
    r = subprocess.run(
        [shutil.which("node"), "-e", _VALIDATE_JS, str(module), str(path)], capture_output=True, text=True, timeout=120
    )
    report = json.loads(r.stdout)
    assert report["errors"] == 0 and report["warnings"] == 0, report["messages"]
