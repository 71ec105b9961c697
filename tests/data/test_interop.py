"""trimesh interop: MeshSequence.from_trimesh / to_trimesh."""

import numpy as np
import pytest

from surfanim import MeshSequence
from surfanim.errors import InvalidMeshError

trimesh = pytest.importorskip("trimesh", reason="the trimesh extra is not installed")


def test_textured_frame_round_trips_through_trimesh(studio_db):
    seq = studio_db["hit"]
    mesh = seq.to_trimesh(5)
    assert isinstance(mesh, trimesh.Trimesh)
    index = mesh.metadata["vertex_index"]
    np.testing.assert_array_equal(np.asarray(mesh.vertices)[np.asarray(mesh.faces)], seq.vertices[5][seq.faces])
    np.testing.assert_allclose(mesh.visual.uv[np.asarray(mesh.faces)], seq.uv[seq.uv_faces], atol=1e-6)
    assert len(index) < 1.3 * seq.n_vertices  # split at the seams only
    back = MeshSequence.from_trimesh([seq.to_trimesh(k) for k in range(3)], name="hit", fps=seq.fps)
    assert back.consistent_topology and back.n_frames == 3
    np.testing.assert_array_equal(back.vertices[2][back.faces], seq.vertices[2][seq.faces])
    np.testing.assert_array_equal(back.texture, seq.texture)


def test_vertex_order_is_kept_and_differing_faces_give_3d_video(box):
    v, f = box
    colors = np.tile(np.array([[10, 20, 30]], np.uint8), (len(v), 1))
    meshes = [trimesh.Trimesh(v + 0.1 * k, f, vertex_colors=colors, process=False) for k in range(3)]
    seq = MeshSequence.from_trimesh(meshes, name="box", fps=12)
    assert seq.consistent_topology and seq.fps == 12
    np.testing.assert_array_equal(seq.vertices[2], v + np.float32(0.2))
    np.testing.assert_array_equal(seq.colors, colors)
    np.testing.assert_array_equal(seq.to_trimesh(1).vertices, v + np.float32(0.1))
    recon = MeshSequence.from_trimesh([meshes[0], trimesh.Trimesh(v[:6], f[f.max(1) < 6], process=False)])
    assert not recon.consistent_topology and recon.vertex_counts.tolist() == [8, 6]
    with pytest.raises(InvalidMeshError, match="frame 1"):
        MeshSequence.from_trimesh([meshes[0], "not a mesh"])
