"""The surface's GPU layout: seams split once, frames gathered, colours in linear light."""

import numpy as np
import pytest

from surfanim.data.colors import srgb_to_linear
from surfanim.viewer.surface import appearance_of, split_seams


def test_split_seams_gives_every_corner_its_position_and_uv():
    # Two triangles over a square; vertex 2 sits on a seam (two uv values), vertex 0 does not
    # (its two corners have separate uv entries of one value).
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 0], [0.5, 0.5], [0, 1]], np.float32)
    uv_faces = np.array([[0, 1, 2], [3, 4, 5]])
    index, uv_split, split = split_seams(faces, uv_faces, uv)
    # Each corner's GPU vertex has that corner's position and texture coordinate ...
    np.testing.assert_array_equal(index[split], faces)
    np.testing.assert_array_equal(uv_split[split], uv[uv_faces])
    # ... and there are as many GPU vertices as distinct (position, uv value) pairs, by brute force.
    pairs = {(int(p), tuple(uv[t])) for p, t in zip(faces.ravel(), uv_faces.ravel(), strict=True)}
    assert len(index) == len(pairs) == 5
    assert split.dtype == np.uint32


def test_the_studio_surface_is_textured_and_gathered_per_frame(parametric_studio):
    seq = parametric_studio["stand"]
    a = appearance_of(seq)
    assert a.kind == "texture" and a.texture is seq.texture
    frame = a.gather(seq.vertices[7])
    assert frame.shape == (len(a.uv), 3) and frame.dtype == np.float32
    np.testing.assert_array_equal(frame[a.faces], seq.vertices[7][seq.faces])  # the same triangles
    # Split at the seams only: far fewer GPU vertices than face corners.
    assert seq.n_vertices <= len(a.uv) < 0.5 * seq.faces.size


def test_vertex_colours_and_plain_surfaces(box):
    from surfanim.data.sequence import MeshSequence

    v, f = box
    colors = np.tile(np.array([[255, 0, 128]], np.uint8), (len(v), 1))
    coloured = appearance_of(MeshSequence("box", v[None], f, colors=colors))
    assert coloured.kind == "colors" and coloured.vertex_index is None
    # sRGB 128 is 0.2158 linear (IEC 61966-2-1: ((128/255 + 0.055) / 1.055) ** 2.4).
    np.testing.assert_allclose(coloured.colors[0], [1.0, 0.0, 0.2158], atol=1e-4)
    assert appearance_of(MeshSequence("box", v[None], f)).kind == "plain"
    # Another connectivity than the sequence's own: its colours would not fit.
    assert appearance_of(MeshSequence("box", v[None], f, colors=colors), faces=f[::-1]).kind == "plain"
    assert srgb_to_linear(np.array([[0, 255, 10, 7]], np.uint8)).shape == (1, 3)


@pytest.mark.parametrize("n", [1, 3])
def test_split_seams_without_seams_keeps_the_vertices(n):
    faces = np.array([[0, 1, 2]] * n)
    uv = np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    index, _, split = split_seams(faces, faces, uv)
    np.testing.assert_array_equal(index, [0, 1, 2])
    np.testing.assert_array_equal(split, faces)
