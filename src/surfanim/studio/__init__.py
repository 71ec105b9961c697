"""The built-in capture studio: a synthetic performer with exact ground truth.

``build_studio()`` makes the character (one watertight, textured, skinned surface with a
skirt that swings), performs the motion library with it, and returns a
:class:`~surfanim.data.database.Database` whose metadata holds every motion's ground truth.

What else is the studio's, not the library's: its multi-view capture rig and appearance drift
(``studio.capture``), the parametric layout of its motions (``studio.layout``) and the demo's
scripted run (``studio.scripts``).
"""

from __future__ import annotations

import numpy as np

from surfanim.data.database import Database
from surfanim.data.sequence import MeshSequence
from surfanim.errors import InputError

__all__ = ["build_studio", "perform", "remesh_frame"]


def perform(character, motion, fps: float) -> np.ndarray:
    """Vertices of ``character`` performing ``motion``: skinned, plus the skirt's swing.

    Parameters
    ----------
    character : Character
        From :func:`~surfanim.studio.character.build_character`.
    motion : Motion
        From :mod:`surfanim.studio.motions`; its pose has ``F`` frames.
    fps : float
        Frames per second of the motion (drives the skirt's dynamics).

    Returns
    -------
    (F, V, 3) float32
        Vertex positions, metres, y up.
    """
    from surfanim.studio.skeleton import bone_frames, joint_positions
    from surfanim.studio.skinning import linear_blend_skinning, skirt_offsets

    joints, axes = joint_positions(motion.pose)
    rotations, origins = bone_frames(joints, axes)
    verts = linear_blend_skinning(character.vertices, character.bone_index, character.bone_weight, rotations, origins)
    lag = skirt_offsets(motion.pose["pelvis"], fps)
    amount = character.skirt**1.5
    verts += (amount[None, :, None] * lag[:, None, :]).astype(np.float32)
    return verts


def remesh_frame(vertices: np.ndarray, faces: np.ndarray, rng: np.random.Generator, fraction: float = 0.35):
    """An independent triangulation of one frame's surface (for the 3D-video path).

    A random subset of faces is split at a random interior point (the surface is unchanged,
    the connectivity and vertex count are not), then vertex order is shuffled, as if the
    frame had been reconstructed on its own.

    Parameters
    ----------
    vertices : (V, 3) float32
        The frame's vertices, metres.
    faces : (T, 3) int
        Its triangles.
    rng : numpy.random.Generator
        Chooses the faces, the split points and the vertex order.
    fraction : float
        Probability that a face is split in three.

    Returns
    -------
    vertices : (V + k, 3) float32
        ``k`` the number of split faces.
    faces : (T + 2 k, 3) int32
    """
    T = len(faces)
    pick = rng.random(T) < fraction
    bary = rng.dirichlet((2.0, 2.0, 2.0), size=int(pick.sum()))
    new_pts = np.einsum("tk,tkc->tc", bary, vertices[faces[pick]])
    new_idx = len(vertices) + np.arange(len(new_pts))
    f = faces[pick]
    split = np.concatenate(
        [
            np.stack([f[:, 0], f[:, 1], new_idx], 1),
            np.stack([f[:, 1], f[:, 2], new_idx], 1),
            np.stack([f[:, 2], f[:, 0], new_idx], 1),
        ]
    )
    all_v = np.concatenate([vertices, new_pts.astype(np.float32)])
    all_f = np.concatenate([faces[~pick], split])
    perm = rng.permutation(len(all_v))
    inverse = np.empty_like(perm)
    inverse[perm] = np.arange(len(perm))
    return all_v[perm], inverse[all_f].astype(np.int32)


def build_studio(
    *,
    n_vertices: int = 10000,
    seed: int = 0,
    remesh: bool = False,
    fps: float = 25.0,
    motions: list[str] | None = None,
    progress=None,
) -> Database:
    """Generate the studio database.

    Parameters
    ----------
    n_vertices : int
        Approximate vertex count of the character, 2,000 to 60,000.
    seed : int
        Seed of the remeshing (the character and its motions are deterministic).
    remesh : bool
        Give every frame its own triangulation (3D video, untextured) instead of one
        textured mesh (4D video).
    fps : float
        Frames per second.
    motions : list of str, optional
        Names of the motions to perform, kept in library order; default the whole library
        (``motion_library``); the ``extra_motions`` (turning jogs) only when named.
    progress : callable, optional
        ``progress(name)`` after each motion.

    Returns
    -------
    Database
        One sequence per motion (metres, y up), each with its ground truth in
        ``metadata["ground_truth"]``; the database metadata holds ``studio`` (the settings)
        and ``ground_truth`` (per motion).

    Raises
    ------
    InputError
        An unknown motion name, or scikit-image (the ``studio`` extra) is missing.
    ParameterError
        ``n_vertices`` out of range.

    Examples
    --------
    >>> import surfanim
    >>> db = surfanim.build_studio(n_vertices=2000, motions=["stand", "walk"])
    >>> db.names
    ['stand', 'walk']
    >>> db["walk"].metadata["ground_truth"]["speed"]  # m/s, exactly
    1.3
    """
    from surfanim.studio.character import build_character

    character = build_character(n_vertices)
    library = _chosen_motions(fps, motions)
    rng = np.random.default_rng(seed)
    sequences = []
    for motion in library:
        sequences.append(_performed(character, motion, fps, remesh, rng))
        if progress is not None:
            progress(motion.name)
    meta = {
        "studio": {
            "seed": seed,
            "vertices": int(len(character.vertices)),
            "faces": int(len(character.faces)),
            "remesh": remesh,
            "fps": fps,
            "height_m": float(character.vertices[:, 1].max()),
            "motions": [m.name for m in library],
        },
        "ground_truth": {s.name: s.metadata["ground_truth"] for s in sequences},
    }
    return Database(sequences, metadata=meta)


def _chosen_motions(fps: float, motions: list[str] | None) -> list:
    """The library's motions at ``fps`` (the named ones, extras included, in library order)."""
    from surfanim.studio.motions import extra_motions, motion_library

    library = motion_library(fps)
    if motions is not None:
        library += extra_motions(fps)  # performed only when named
        known = {m.name for m in library}
        unknown = [m for m in motions if m not in known]
        if unknown:
            raise InputError(f"unknown studio motion {unknown[0]!r} (known: {', '.join(sorted(known))})")
        library = [m for m in library if m.name in motions]
    return library


def _performed(character, motion, fps: float, remesh: bool, rng: np.random.Generator) -> MeshSequence:
    """One motion performed by ``character``: 4D video on its textured mesh, or 3D video with
    every frame remeshed (drawing from ``rng``)."""
    verts = perform(character, motion, fps)
    truth = dict(motion.truth)
    if remesh:
        frames = [remesh_frame(v, character.faces, rng) for v in verts]
        return MeshSequence.from_frames(
            motion.name,
            [v for v, _ in frames],
            [f for _, f in frames],
            fps=fps,
            metadata={"ground_truth": truth, "source": "surfanim studio", "remeshed": True},
        )
    return MeshSequence(
        motion.name,
        verts,
        character.faces,
        fps=fps,
        uv=character.uv,
        uv_faces=character.uv_faces,
        texture=character.texture,
        metadata={"ground_truth": truth, "source": "surfanim studio"},
    )
