import struct

import numpy as np
import pytest

from surfanim.errors import InputError, InvalidMeshError
from surfanim.io.meshfile import fan_triangulate, read_mesh, read_obj, read_ply, write_obj, write_ply

QUAD_OBJ = """# a unit square as one quad, and a triangle using negative indices
mtllib none.mtl
o square
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 1
f 1/1/1 2/2/1 3/3/1 4/4/1
f -4/1/1 -2/3/1 -1/4/1
"""


def test_obj_polygons_uvs_and_negative_indices(tmp_path):
    p = tmp_path / "q.obj"
    p.write_text(QUAD_OBJ)
    m = read_obj(p)
    np.testing.assert_array_equal(m.vertices, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    np.testing.assert_array_equal(m.faces, [[0, 1, 2], [0, 2, 3], [0, 2, 3]])
    np.testing.assert_array_equal(m.uv_faces, [[0, 1, 2], [0, 2, 3], [0, 2, 3]])
    assert m.uv.shape == (4, 2)


def test_obj_v_vn_faces_and_vertex_colours(tmp_path):
    p = tmp_path / "c.obj"
    p.write_text("v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nvn 0 0 1\nf 1//1 2//1 3//1\n")
    m = read_obj(p)
    np.testing.assert_array_equal(m.faces, [[0, 1, 2]])
    np.testing.assert_array_equal(m.colors, [[255, 0, 0], [0, 255, 0], [0, 0, 255]])
    assert m.uv is None


def test_fan_triangulation_of_mixed_polygons():
    counts = np.array([3, 5, 4])
    corners = np.arange(12)
    tri = fan_triangulate(counts, corners)
    expected = [[0, 1, 2], [3, 4, 5], [3, 5, 6], [3, 6, 7], [8, 9, 10], [8, 10, 11]]
    np.testing.assert_array_equal(tri, expected)


def test_obj_roundtrip_with_seam_uvs(tmp_path, box):
    v, f = box
    uv = np.random.default_rng(0).random((36, 2)).astype(np.float32)
    uvf = np.arange(36).reshape(12, 3)
    tex = np.full((4, 4, 3), 200, np.uint8)
    write_obj(tmp_path / "b.obj", v, f, uv=uv, uv_faces=uvf, texture=tex)
    m = read_obj(tmp_path / "b.obj")
    np.testing.assert_allclose(m.vertices, v, atol=1e-6)
    np.testing.assert_array_equal(m.faces, f)
    np.testing.assert_allclose(m.uv[m.uv_faces], uv[uvf], atol=1e-6)
    np.testing.assert_array_equal(m.texture, tex)


def _ascii_ply(v, f, extra_header="", color=None):
    lines = [
        "ply",
        "format ascii 1.0",
        f"element vertex {len(v)}",
        "property float x",
        "property float y",
        "property float z",
    ]
    if color is not None:
        lines += ["property uchar red", "property uchar green", "property uchar blue"]
    lines += [f"element face {len(f)}", "property list uchar int vertex_indices", extra_header, "end_header"]
    body = [" ".join(map(str, list(p) + ([] if color is None else list(color[i])))) for i, p in enumerate(v)]
    body += [" ".join(map(str, [len(t)] + list(t))) for t in f]
    return "\n".join([line for line in lines if line] + body) + "\n"


def test_ply_ascii_with_quads_and_colours(tmp_path):
    v = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]]
    f = [[0, 1, 2, 3], [0, 1, 4]]
    c = [[10, 20, 30]] * 5
    p = tmp_path / "a.ply"
    p.write_text(_ascii_ply(v, f, color=c))
    m = read_ply(p)
    np.testing.assert_array_equal(m.faces, [[0, 1, 2], [0, 2, 3], [0, 1, 4]])
    np.testing.assert_array_equal(m.colors, np.array(c, np.uint8))


@pytest.mark.parametrize("order", ["<", ">"])
def test_ply_binary_written_independently(tmp_path, box, order):
    v, f = box
    name = "binary_little_endian" if order == "<" else "binary_big_endian"
    header = (
        f"ply\nformat {name} 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    body = b"".join(struct.pack(order + "3f", *p) for p in v) + b"".join(struct.pack(order + "B3i", 3, *t) for t in f)
    p = tmp_path / "b.ply"
    p.write_bytes(header + body)
    m = read_ply(p)
    np.testing.assert_array_equal(m.vertices, v)
    np.testing.assert_array_equal(m.faces, f)


def test_ply_roundtrip(tmp_path, box):
    v, f = box
    c = np.random.default_rng(1).integers(0, 255, (8, 3), dtype=np.uint8)
    write_ply(tmp_path / "r.ply", v, f, colors=c)
    m = read_ply(tmp_path / "r.ply")
    np.testing.assert_array_equal(m.vertices, v)
    np.testing.assert_array_equal(m.faces, f)
    np.testing.assert_array_equal(m.colors, c)


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("trunc.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\nf 1 2 4\n", "out of range"),
        ("half.obj", "v 0 0 0\nv 1 0 0\nv 1 1\nf 1 2 3\n", "malformed vertex"),
        ("word.obj", "v 0 0 zero\nv 1 0 0\nv 1 1 0\nf 1 2 3\n", "malformed vertex"),
        ("points.obj", "v 0 0 0\nv 1 0 0\n", "no faces"),
        ("empty.obj", "", "no vertices"),
        ("nan.obj", "v 0 0 0\nv nan 0 0\nv 1 1 0\nf 1 2 3\n", "NaN"),
        ("zero.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 0 1 2\n", "index 0"),
        ("notply.ply", "hello\n", "not a PLY"),
        ("binary.obj", "\x00\x01\x02garbage", "binary"),
    ],
)
def test_malformed_files_name_the_file(tmp_path, name, content, message):
    p = tmp_path / name
    p.write_text(content)
    with pytest.raises(InvalidMeshError, match=message) as err:
        read_mesh(p)
    assert str(p) in str(err.value)


def test_truncated_binary_ply(tmp_path, box):
    v, f = box
    write_ply(tmp_path / "t.ply", v, f)
    data = (tmp_path / "t.ply").read_bytes()
    (tmp_path / "t.ply").write_bytes(data[:-20])
    with pytest.raises(InvalidMeshError, match="truncated"):
        read_mesh(tmp_path / "t.ply")


def test_ascii_ply_truncated(tmp_path):
    text = _ascii_ply([[0, 0, 0], [1, 0, 0], [1, 1, 0]], [[0, 1, 2], [0, 2, 1]])
    p = tmp_path / "t.ply"
    p.write_text(text.rsplit("\n", 2)[0] + "\n")
    with pytest.raises(InvalidMeshError, match="truncated"):
        read_ply(p)


def test_unknown_suffix_and_missing_file(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(InputError, match="not a mesh file"):
        read_mesh(tmp_path / "notes.txt")
    with pytest.raises(InputError, match="no such file"):
        read_mesh(tmp_path / "nope.obj")


def test_ply_texture_coordinates_and_texture_file(tmp_path):
    from PIL import Image

    Image.fromarray(np.full((4, 4, 3), 90, np.uint8)).save(tmp_path / "skin.png")
    text = (
        "ply\nformat ascii 1.0\ncomment TextureFile skin.png\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nproperty float s\nproperty float t\nelement face 1\nproperty list uchar int vertex_indices\n"
        "end_header\n0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n3 0 1 2\n"
    )
    (tmp_path / "t.ply").write_text(text)
    m = read_ply(tmp_path / "t.ply")
    np.testing.assert_array_equal(m.uv, [[0, 0], [1, 0], [0, 1]])
    assert m.texture is not None and m.texture[0, 0, 0] == 90
