import json
import struct

import numpy as np
import pytest

from conftest import shared
from surfanim import MeshSequence
from surfanim.errors import InvalidMeshError
from surfanim.io.export import glb_bytes
from surfanim.io.gltf import load_gltf, sample_channel
from surfanim.io.ingest import read_source


def _glb(doc: dict, blob: bytes) -> bytes:
    """A GLB container written by hand (independent of surfanim's exporter)."""
    blob += b"\0" * (-len(blob) % 4)
    doc = dict(doc, buffers=[{"byteLength": len(blob)}])
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    return (
        struct.pack("<III", 0x46546C67, 2, 28 + len(text) + len(blob))
        + struct.pack("<II", len(text), 0x4E4F534A)
        + text
        + struct.pack("<II", len(blob), 0x004E4942)
        + blob
    )


def two_bone_glb(path):
    """A skinned strip (bone 0 at the origin, bone 1 one metre up) plus a rigid triangle
    parented to bone 1; bone 1 turns 90 degrees about z over one second."""
    views, accessors, blob = [], [], bytearray()

    def add(arr, kind, comp):
        nonlocal blob
        while len(blob) % 4:
            blob.append(0)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": arr.nbytes})
        blob += arr.tobytes()
        accessors.append({"bufferView": len(views) - 1, "componentType": comp, "count": len(arr), "type": kind})
        return len(accessors) - 1

    pos = np.array([[-0.1, 0, 0], [0.1, 0, 0], [-0.1, 1, 0], [0.1, 1, 0]], np.float32)
    idx = np.array([0, 1, 2, 1, 3, 2], np.uint16)
    joints = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0]], np.uint8)
    weights = np.array([[1, 0, 0, 0]] * 4, np.float32)
    ibm = np.stack([np.eye(4), np.eye(4)]).astype(np.float32)
    ibm[1, 3, 1] = -1.0  # column-major: translation (0, -1, 0) sits in the last column
    tri = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], np.float32)
    times = np.array([0.0, 1.0], np.float32)
    s = np.sin(np.pi / 4)
    rots = np.array([[0, 0, 0, 1], [0, 0, s, s]], np.float32)
    a = {
        "pos": add(pos, "VEC3", 5126),
        "idx": add(idx, "SCALAR", 5123),
        "j": add(joints, "VEC4", 5121),
        "w": add(weights, "VEC4", 5126),
        "ibm": add(ibm.reshape(2, 16), "MAT4", 5126),
        "tri": add(tri, "VEC3", 5126),
        "t": add(times, "SCALAR", 5126),
        "r": add(rots, "VEC4", 5126),
    }
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 2]}],
        "nodes": [
            {"name": "bone0", "children": [1]},
            {"name": "bone1", "translation": [0, 1, 0], "children": [3]},
            {"name": "strip", "mesh": 0, "skin": 0},
            {"name": "rigid", "mesh": 1, "translation": [0, 0.5, 0]},
        ],
        "meshes": [
            {
                "primitives": [
                    {"attributes": {"POSITION": a["pos"], "JOINTS_0": a["j"], "WEIGHTS_0": a["w"]}, "indices": a["idx"]}
                ]
            },
            {"primitives": [{"attributes": {"POSITION": a["tri"]}}]},
        ],
        "skins": [{"joints": [0, 1], "inverseBindMatrices": a["ibm"]}],
        "animations": [
            {
                "name": "bend",
                "samplers": [{"input": a["t"], "output": a["r"]}],
                "channels": [{"sampler": 0, "target": {"node": 1, "path": "rotation"}}],
            }
        ],
        "accessors": accessors,
        "bufferViews": views,
    }
    path.write_bytes(_glb(doc, bytes(blob)))


def test_skinning_and_rigid_parts_match_hand_computed_pose(tmp_path):
    path = tmp_path / "bones.glb"
    two_bone_glb(path)
    char = load_gltf(path, fps=2.0)
    clip = char.clips[0]
    assert clip.name == "bend" and clip.vertices.shape == (3, 7, 3)
    for k, theta in enumerate([0.0, np.pi / 4, np.pi / 2]):  # slerp of 0 -> 90 degrees
        c, s = np.cos(theta), np.sin(theta)
        rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        top = np.array([[-0.1, 0, 0], [0.1, 0, 0]]) @ rz.T + [0, 1, 0]
        # Primitives merge in scene order: the rigid triangle (under bone 1) comes first.
        rigid = (np.array([[0, 0.5, 0], [0.1, 0.5, 0], [0, 0.6, 0]]) @ rz.T) + [0, 1, 0]
        np.testing.assert_allclose(clip.vertices[k, :3], rigid, atol=1e-5)
        np.testing.assert_allclose(clip.vertices[k, 3:5], [[-0.1, 0, 0], [0.1, 0, 0]], atol=1e-6)
        np.testing.assert_allclose(clip.vertices[k, 5:7], top, atol=1e-5)
    np.testing.assert_array_equal(char.faces, [[0, 1, 2], [3, 4, 5], [4, 6, 5]])


def test_sampler_interpolations():
    times = np.array([0.0, 1.0])
    vals = np.array([[0.0], [2.0]])
    t = np.array([-1.0, 0.0, 0.25, 0.999, 1.0, 3.0])
    np.testing.assert_allclose(sample_channel(times, vals, "LINEAR", "translation", t)[:, 0], [0, 0, 0.5, 1.998, 2, 2])
    np.testing.assert_allclose(sample_channel(times, vals, "STEP", "translation", t)[:, 0], [0, 0, 0, 0, 2, 2])
    # Cubic spline with zero tangents is a smoothstep between the keys.
    cubic = np.array([[0.0], [0.0], [0.0], [0.0], [2.0], [0.0]])
    out = sample_channel(times, cubic, "CUBICSPLINE", "translation", np.array([0.5, 0.25]))[:, 0]
    np.testing.assert_allclose(out, [1.0, 2 * (3 * 0.25**2 - 2 * 0.25**3)])


def test_robot_expressive_gives_14_sequences_of_one_mesh(tmp_path):
    path = shared("robot_expressive", "RobotExpressive.glb")
    seqs = read_source(path, fps=25)
    assert len(seqs) == 14
    assert {s.name for s in seqs} >= {"Walking", "Running", "Idle", "Jump", "Punch", "Wave"}
    assert all(s.n_vertices == 7214 and s.consistent_topology for s in seqs)
    assert all(np.array_equal(s.faces, seqs[0].faces) for s in seqs)
    walk = next(s for s in seqs if s.name == "Walking")
    assert walk.colors is not None  # material colours baked per vertex
    # The rig stands on the ground: its lowest point is near y = 0 in its rest clip.
    idle = next(s for s in seqs if s.name == "Idle")
    assert abs(idle.vertices[0, :, 1].min()) < 0.05


def test_fox_keeps_texture_and_uvs():
    seqs = read_source(shared("fox", "Fox.glb"), fps=30, scale=0.01)
    assert [s.name for s in seqs] == ["Survey", "Walk", "Run"]
    s = seqs[1]
    assert s.texture is not None and s.texture.shape[2] in (3, 4)
    assert s.uv.shape == (s.n_vertices, 2) and 0 <= s.uv.min() and s.uv.max() <= 1
    assert s.n_vertices == 1728


@pytest.mark.parametrize("cut", [10, 100, -50])
def test_truncated_glb_is_reported(tmp_path, cut):
    src = tmp_path / "ok.glb"
    two_bone_glb(src)
    data = src.read_bytes()
    bad = tmp_path / "bad.glb"
    bad.write_bytes(data[:cut] if cut > 0 else data[:cut])
    with pytest.raises(InvalidMeshError, match="bad.glb"):
        load_gltf(bad, fps=25)


def test_not_gltf(tmp_path):
    p = tmp_path / "x.gltf"
    p.write_text('{"hello": 1}')
    with pytest.raises(InvalidMeshError, match="not a glTF"):
        load_gltf(p, fps=25)


def _read_glb(data: bytes):
    json_len = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + json_len])
    blob = data[28 + json_len :]

    def acc(i):
        a = doc["accessors"][i]
        v = doc["bufferViews"][a["bufferView"]]
        dtype = {5126: "<f4", 5125: "<u4"}[a["componentType"]]
        n = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[a["type"]]
        return np.frombuffer(blob, dtype, a["count"] * n, v["byteOffset"]).reshape(a["count"], n)

    return doc, acc


def test_glb_export_morph_targets_reproduce_every_frame(box):
    v, f = box
    rng = np.random.default_rng(0)
    frames = np.stack([v + rng.normal(0, 0.1, v.shape).astype(np.float32) for _ in range(5)])
    seq = MeshSequence("wiggle", frames, f, fps=10)
    doc, acc = _read_glb(glb_bytes(seq, compress="none"))  # the float32 layout
    prim = doc["meshes"][0]["primitives"][0]
    base = acc(prim["attributes"]["POSITION"])
    for k in range(1, 5):
        np.testing.assert_allclose(base + acc(prim["targets"][k - 1]["POSITION"]), frames[k], atol=1e-6)
    times = acc(doc["animations"][0]["samplers"][0]["input"])[:, 0]
    np.testing.assert_allclose(times, np.arange(5) / 10)


def test_glb_export_roundtrip_through_loader(tmp_path):
    seq = read_source(shared("fox", "Fox.glb"), fps=30, scale=0.01)[1]
    out = tmp_path / "fox.glb"
    out.write_bytes(glb_bytes(seq))
    back = load_gltf(out, fps=30)
    np.testing.assert_allclose(back.clips[0].vertices, seq.vertices, atol=1e-5)
    assert back.texture is not None


def test_glb_export_3d_video_one_node_per_frame(box):
    v, f = box
    seq = MeshSequence("recon", [v, v[:6] * 2], [f, f[f.max(1) < 6]], fps=5)
    doc, acc = _read_glb(glb_bytes(seq, compress="none"))  # the float32 layout
    assert len(doc["meshes"]) == 2 and len(doc["nodes"]) == 3
    np.testing.assert_allclose(acc(doc["meshes"][1]["primitives"][0]["attributes"]["POSITION"]), v[:6] * 2)


def test_mixed_materials_bake_exact_display_colours(tmp_path):
    import io

    from PIL import Image

    png = io.BytesIO()
    Image.fromarray(np.full((2, 2, 3), (128, 64, 200), np.uint8)).save(png, format="PNG")
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    uv = np.full((3, 2), 0.5, np.float32)
    blob = tri.tobytes() + uv.tobytes() + png.getvalue()
    views = [
        {"buffer": 0, "byteOffset": 0, "byteLength": 36},
        {"buffer": 0, "byteOffset": 36, "byteLength": 24},
        {"buffer": 0, "byteOffset": 60, "byteLength": len(png.getvalue())},
    ]
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
        {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"},
    ]
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [
            {
                "primitives": [
                    {"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "material": 0},
                    {"attributes": {"POSITION": 0}, "material": 1},
                ]
            }
        ],
        "materials": [
            {"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}},
            {"pbrMetallicRoughness": {"baseColorFactor": [1.0, 0.0, 0.0, 1.0]}},
        ],
        "textures": [{"source": 0}],
        "images": [{"bufferView": 2, "mimeType": "image/png"}],
        "accessors": accessors,
        "bufferViews": views,
    }
    path = tmp_path / "mixed.glb"
    path.write_bytes(_glb(doc, blob))
    char = load_gltf(path, fps=25)
    assert char.texture is None  # two materials, one textured: colours are baked per vertex
    np.testing.assert_allclose(char.colors[:3].astype(int), [[128, 64, 200]] * 3, atol=1)
    np.testing.assert_array_equal(char.colors[3:], [[255, 0, 0]] * 3)


def _triangle_doc(nodes: list[dict]) -> tuple[dict, bytes]:
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": nodes,
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": tri.nbytes}],
    }
    return doc, tri.tobytes()


@pytest.mark.parametrize(
    "nodes",
    [
        [{"name": "a", "mesh": 0, "children": [1]}, {"name": "b", "children": [0]}],  # 0 -> 1 -> 0
        [{"name": "a", "mesh": 0, "children": [0]}],  # its own child
        [{"name": "a", "children": [1, 2]}, {"mesh": 0, "children": [2]}, {"name": "c"}],  # two parents
    ],
)
def test_cyclic_node_tree_is_refused_at_once(tmp_path, nodes):
    import subprocess
    import sys

    doc, blob = _triangle_doc(nodes)
    path = tmp_path / "cycle.glb"
    path.write_bytes(_glb(doc, blob))
    with pytest.raises(InvalidMeshError, match="cycle"):
        load_gltf(path, fps=25)
    doc.pop("scenes"), doc.pop("scene")  # without a scene every node is a candidate root
    path.write_bytes(_glb(doc, blob))
    with pytest.raises(InvalidMeshError, match="cycle"):
        load_gltf(path, fps=25)
    # The command line: one line, exit 2, within seconds (it used to hang, memory growing).
    r = subprocess.run(
        [sys.executable, "-m", "surfanim", "ingest", str(path), "-o", str(tmp_path / "db")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "cycle" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "db").exists()


def test_own_3d_video_glb_reads_back_frame_by_frame(tmp_path):
    rng = np.random.default_rng(3)
    verts = [rng.normal(size=(40 + 5 * k, 3)).astype(np.float32) for k in range(6)]
    faces = [rng.integers(0, 40, size=(60, 3)).astype(np.int32) for _ in range(6)]
    colors = [rng.integers(0, 256, size=(len(v), 3)).astype(np.uint8) for v in verts]
    seq = MeshSequence.from_frames("recon", verts, faces, colors=colors, fps=12.5)
    extent = float(np.ptp(np.concatenate(verts), axis=0).max())
    # float32 positions come back exactly; the default's int16 grid within half a step.
    for mode, atol in (("none", 1e-6), ("quantize", extent / 65535)):
        path = tmp_path / f"recon_{mode}.glb"
        path.write_bytes(glb_bytes(seq, compress=mode))
        (back,) = read_source(path, fps=12.5)
        assert back.name == "recon" and not back.consistent_topology and back.n_frames == 6
        for k in range(6):
            np.testing.assert_allclose(back.frame_vertices(k), verts[k], atol=atol)
            np.testing.assert_array_equal(back.frame_faces(k), faces[k])
            assert np.abs(back.frame_colors(k).astype(int) - colors[k]).max() <= 1  # through linear and back


def test_nodes_hidden_by_scale_zero_are_left_out(tmp_path):
    """Per-frame visibility in general: a second triangle shown only from t = 0.5 s."""
    doc, blob = _triangle_doc([{"children": [1, 2]}, {"mesh": 0}, {"mesh": 0, "translation": [5, 0, 0]}])
    keys = np.array([0.0, 0.5, 1.0], np.float32)
    scales = np.array([[0, 0, 0], [1, 1, 1], [1, 1, 1]], np.float32)
    doc["accessors"] += [
        {"bufferView": 1, "componentType": 5126, "count": 3, "type": "SCALAR", "min": [0.0], "max": [1.0]},
        {"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC3"},
    ]
    doc["bufferViews"] += [
        {"buffer": 0, "byteOffset": len(blob), "byteLength": keys.nbytes},
        {"buffer": 0, "byteOffset": len(blob) + keys.nbytes, "byteLength": scales.nbytes},
    ]
    doc["animations"] = [
        {
            "name": "appear",
            "samplers": [{"input": 1, "output": 2, "interpolation": "STEP"}],
            "channels": [{"sampler": 0, "target": {"node": 2, "path": "scale"}}],
        }
    ]
    path = tmp_path / "appear.glb"
    path.write_bytes(_glb(doc, blob + keys.tobytes() + scales.tobytes()))
    (seq,) = read_source(path, fps=4)
    assert not seq.consistent_topology and seq.n_frames == 5
    assert [len(seq.frame_vertices(k)) for k in range(5)] == [3, 3, 6, 6, 6]
    assert seq.frame_vertices(4)[3:, 0].min() == pytest.approx(5.0)
