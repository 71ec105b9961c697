"""trimesh interop: a list of ``trimesh.Trimesh`` to a sequence and a frame back (needs the
``trimesh`` extra).

trimesh keeps one texture coordinate per vertex, so a textured frame goes out with its seams
split (:func:`~surfanim.data.geometry.split_seams`); meshes are built with
``process=False``, so trimesh neither merges nor reorders vertices and a frame's vertex order
is the sequence's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from surfanim.errors import InputError, InvalidMeshError


def _trimesh():
    try:
        import trimesh
    except ImportError:
        raise InputError("trimesh interop needs the trimesh package: pip install 'surfanim[trimesh]'") from None
    return trimesh


def sequence_from_trimesh(meshes: Sequence, *, name: str, fps: float, cls):
    """A sequence from one ``trimesh.Trimesh`` per frame.

    Parameters
    ----------
    meshes : sequence of trimesh.Trimesh
        The frames; the same faces in every frame give 4D video, otherwise 3D video.
    name : str
        Sequence name.
    fps : float
        Frames per second.
    cls : type
        ``MeshSequence`` (or a subclass): passed in by
        :meth:`~surfanim.data.sequence.MeshSequence.from_trimesh`, so that this module need
        not import the one that calls it.

    Returns
    -------
    MeshSequence
        4D video keeps the first frame's per-vertex uv and texture image (``TextureVisuals``)
        or vertex colours (``ColorVisuals``); 3D video keeps per-frame vertex colours.

    Raises
    ------
    InvalidMeshError
        ``meshes`` is empty or holds something that is not a ``trimesh.Trimesh``.
    """
    trimesh = _trimesh()
    meshes = list(meshes)
    if not meshes:
        raise InvalidMeshError(f"{name}: no meshes given")
    for i, m in enumerate(meshes):
        if not isinstance(m, trimesh.Trimesh):
            raise InvalidMeshError(f"{name}: frame {i} is a {type(m).__name__}, not a trimesh.Trimesh")
    faces = [np.asarray(m.faces) for m in meshes]
    colors = [_vertex_colors(m) for m in meshes]
    shared = all(f.shape == faces[0].shape and np.array_equal(f, faces[0]) for f in faces)
    if not shared:
        return cls.from_frames(
            name,
            [np.asarray(m.vertices, np.float32) for m in meshes],
            faces,
            colors=None if any(c is None for c in colors) else colors,
            fps=fps,
        )
    uv, texture = _texture(meshes[0])
    return cls(
        name,
        np.stack([np.asarray(m.vertices, np.float32) for m in meshes]),
        faces[0],
        fps=fps,
        uv=uv,
        texture=texture,
        colors=None if texture is not None else colors[0],
    )


def _vertex_colors(mesh) -> np.ndarray | None:
    visual = mesh.visual
    if getattr(visual, "kind", None) != "vertex":
        return None
    return np.asarray(visual.vertex_colors, np.uint8)[:, :3]


def _texture(mesh) -> tuple[np.ndarray | None, np.ndarray | None]:
    visual = mesh.visual
    uv = getattr(visual, "uv", None)
    image = getattr(getattr(visual, "material", None), "image", None)
    if uv is None or image is None or len(uv) != len(mesh.vertices):
        return None, None
    tex = np.asarray(image.convert("RGBA" if "A" in image.mode else "RGB"), np.uint8)
    return np.asarray(uv, np.float32), tex


def frame_to_trimesh(seq, index: int):
    """One frame as a ``trimesh.Trimesh`` (``process=False``).

    Parameters
    ----------
    seq : MeshSequence
        The sequence.
    index : int
        Frame index; negative counts from the end.

    Returns
    -------
    trimesh.Trimesh
        The frame's vertices and faces; a textured 4D frame has its seams split (more
        vertices than the sequence, ``metadata["vertex_index"]`` maps them back) and
        ``TextureVisuals``; vertex colours become ``ColorVisuals``.
    """
    trimesh = _trimesh()
    v, f = seq.frame(index)
    if seq.texture is not None and seq.uv is not None:
        from PIL import Image

        from surfanim.data.geometry import split_seams

        if seq.uv_faces is not None:
            vertex_index, uv, faces = split_seams(f, seq.uv_faces, seq.uv)
        else:
            vertex_index, uv, faces = np.arange(len(v)), np.asarray(seq.uv, np.float32), f
        visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(seq.texture))
        mesh = trimesh.Trimesh(v[vertex_index], np.asarray(faces, np.int64), visual=visual, process=False)
        mesh.metadata["vertex_index"] = vertex_index
        return mesh
    colors = seq.frame_colors(index)
    return trimesh.Trimesh(np.asarray(v), np.asarray(f, np.int64), vertex_colors=colors, process=False)
