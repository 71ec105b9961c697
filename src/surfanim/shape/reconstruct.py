"""3D video as a multi-view reconstruction makes it, with exact ground truth.

A studio reconstructs each frame on its own: the performer's volume is sampled on a voxel
grid (visual hull, space carving or a fused depth map), smoothed (Poisson reconstruction,
TSDF fusion) and its surface extracted by marching cubes. :func:`reconstruct_frame` does the
same to a known mesh, so the result has what real 3D video has — its own vertex count and
connectivity every frame, limbs that touch merged, parts thinner than a voxel thickened to
about one, detail below the voxel smoothed away, optional noise and optional holes where no
camera sees — and, for every reconstructed vertex, its exact closest point on the true mesh
(:class:`SurfaceTruth`), against which any registration can be scored.

:func:`reconstruct_sequence` does it to every frame of a sequence; :func:`write_truth` and
:func:`load_truth` keep the truth in a store beside the reconstructed sequence, keyed by its
content hash (as a capture is), so a sequence changed since is never scored against stale
truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from surfanim.errors import InputError, ParameterError

if TYPE_CHECKING:
    from surfanim.data.sequence import MeshSequence

__all__ = [
    "HOLE_RADIUS",
    "SMOOTHING",
    "Reconstruction",
    "SurfaceTruth",
    "load_truth",
    "reconstruct_frame",
    "reconstruct_sequence",
    "write_truth",
]

#: Gaussian smoothing of the occupancy before the surface is extracted, in voxels (standard
#: deviation): the low-pass of Poisson reconstruction or TSDF fusion. Concavities and gaps
#: narrower than about a voxel fill; convex parts keep their partial-volume surface (the
#: smoothed field never drops below the unsmoothed one, as a visual hull never cuts into the
#: body it contains).
SMOOTHING = 0.6

#: Radius of one hole (metres): about a palm, the size of a patch under the chin or an arm
#: that no camera of a ring sees.
HOLE_RADIUS = 0.06

#: A patch's faces turn at most this far from its seed's normal (cosine): a hole under the
#: arm does not go through the arm to its other side.
HOLE_FACING = 0.0

#: Voxels this many times the body's largest extent leave nothing to reconstruct.
MAX_VOXEL_FRACTION = 0.25

#: The coarsest voxel taken, metres: a performer's limbs are 5-15 cm across, a body part
#: about 25 cm; beyond it a "reconstruction" is a few blobs.
MAX_VOXEL = 0.25

#: The store's record of a sequence's truth (kind ``truth-<name>``); bump on a format change.
TRUTH_FORMAT = 1


@dataclass(frozen=True)
class SurfaceTruth:
    """For every reconstructed vertex, the closest point of the true mesh.

    Attributes
    ----------
    triangle : (N,) int32
        The true mesh's triangle holding the point (an index into that frame's faces).
    barycentric : (N, 3) float32
        Its barycentric coordinates there: non-negative, summing to 1.
    vertex_offsets : (F + 1,) int64 or None
        For a sequence, frame ``f``'s vertices at rows ``vertex_offsets[f]:vertex_offsets[f+1]``
        (the reconstructed 3D video's own offsets); None for one frame.
    """

    triangle: np.ndarray
    barycentric: np.ndarray
    vertex_offsets: np.ndarray | None = None

    def frame(self, index: int) -> SurfaceTruth:
        """The truth of frame ``index`` of a sequence's truth."""
        if self.vertex_offsets is None:
            raise InputError("frame() of a one-frame truth")
        a, b = int(self.vertex_offsets[index]), int(self.vertex_offsets[index + 1])
        return SurfaceTruth(self.triangle[a:b], self.barycentric[a:b])

    def points(self, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """The true points, on the true mesh ``vertices``, ``faces`` (one frame).

        Parameters
        ----------
        vertices : (V, 3) float
            The true frame's vertices (or any pose of its connectivity: the same surface
            points, moved with it).
        faces : (T, 3) int
            Its triangles.

        Returns
        -------
        (N, 3) float64
        """
        corners = np.asarray(vertices, np.float64)[np.asarray(faces)[self.triangle]]
        return np.einsum("nc,ncd->nd", self.barycentric.astype(np.float64), corners)


@dataclass(frozen=True)
class Reconstruction:
    """A reconstructed sequence and its truth.

    Attributes
    ----------
    sequence : MeshSequence
        3D video: every frame its own mesh; ``metadata["reconstruction"]`` says how it was
        made (``voxel``, ``noise``, ``holes``, ``seed``, ``of``: the true sequence).
    truth : SurfaceTruth
        Per reconstructed vertex its closest point on the true sequence's frame, packed with
        the sequence's ``vertex_offsets``.
    """

    sequence: MeshSequence
    truth: SurfaceTruth


def check_options(
    voxel: float, noise: float = 0.0, holes: int = 0, extent: float | None = None, *, voxel_name: str = "voxel"
) -> None:
    """Refuse reconstruction options that cannot be met, naming the parameter.

    Parameters
    ----------
    voxel : float
        Voxel edge, metres: in (0, :data:`MAX_VOXEL`], and (with ``extent``) at most a
        quarter of it.
    noise : float
        Noise standard deviation, metres, 0 to ``voxel`` (more folds the surface over itself).
    holes : int
        Hole count, non-negative.
    extent : float, optional
        The body's largest extent, metres.
    voxel_name : str
        What the caller calls ``voxel`` (named in the message).

    Raises
    ------
    ParameterError
        Naming ``voxel`` (as ``voxel_name``), ``noise`` or ``holes``.
    """
    if not np.isfinite(voxel) or voxel <= 0 or voxel > MAX_VOXEL:
        raise ParameterError(f"{voxel_name} must be a voxel size in (0, {MAX_VOXEL}] metres, got {voxel}", voxel_name)
    if extent is not None and voxel > MAX_VOXEL_FRACTION * extent:
        raise ParameterError(
            f"{voxel_name} {voxel} m is over a quarter of the body ({extent:.2f} m): nothing would be left", voxel_name
        )
    if not np.isfinite(noise) or noise < 0 or noise > voxel:
        raise ParameterError(f"noise must be 0 to one voxel ({voxel} m), got {noise}", "noise")
    if int(holes) != holes or holes < 0:
        raise ParameterError(f"holes must be a count, 0 or more, got {holes}", "holes")


def reconstruct_frame(
    vertices: np.ndarray,
    faces: np.ndarray,
    voxel: float,
    *,
    noise: float = 0.0,
    holes: int = 0,
    rng: np.random.Generator | None = None,
    smoothing: float = SMOOTHING,
    hole_radius: float = HOLE_RADIUS,
) -> tuple[np.ndarray, np.ndarray, SurfaceTruth]:
    """One frame as a volumetric multi-view reconstruction would make it, and its truth.

    The frame's partial-volume occupancy (:func:`surfanim.shape.voxel.occupancy`: open and
    interpenetrating meshes are fine) on a world-fixed grid of ``voxel`` edges, smoothed
    (:data:`SMOOTHING`), is polygonised by marching cubes at half occupancy; each vertex's
    closest point on the true mesh is found exactly (:func:`~surfanim.shape.proximity.closest_points`)
    before noise moves it, so the truth is the surface point the vertex stands for.

    Parameters
    ----------
    vertices : (V, 3) float
        The true frame, metres.
    faces : (T, 3) int
        Its triangles.
    voxel : float
        Voxel edge, metres (1 cm: a good studio; 2-3 cm: a coarse one).
    noise : float
        Standard deviation of a Gaussian displacement of every vertex along its normal, metres.
    holes : int
        Patches of :data:`HOLE_RADIUS` removed where no camera of a ring sees: around
        vertices facing the ground (under the chin, arms, skirt), else anywhere.
    rng : numpy.random.Generator, optional
        Draws the noise and the holes' seeds (default: seeded 0).
    smoothing : float
        Gaussian smoothing of the occupancy, voxels (0: none).
    hole_radius : float
        Radius of each hole, metres.

    Returns
    -------
    vertices : (N, 3) float32
        The reconstructed vertices.
    faces : (M, 3) int32
        Their triangles, oriented outwards; open where there are holes.
    truth : SurfaceTruth
        Per vertex its closest point on the true mesh.

    Raises
    ------
    ParameterError
        ``voxel``, ``noise`` or ``holes`` out of range (:func:`check_options`).
    InputError
        scikit-image (the ``studio`` extra) is missing.
    """
    from surfanim.shape.proximity import closest_points

    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    check_options(voxel, noise, holes, float(np.ptp(v, axis=0).max()))
    rng = np.random.default_rng(0) if rng is None else rng
    verts, tris, normals = _extract(v, f, float(voxel), smoothing)
    triangle, bary, _ = closest_points(verts, v, f)
    if noise > 0:
        verts = verts + normals * rng.normal(0.0, noise, size=(len(verts), 1))
    if holes:
        verts, tris, keep = _cut_holes(verts, tris, normals, int(holes), hole_radius, rng)
        triangle, bary = triangle[keep], bary[keep]
    truth = SurfaceTruth(triangle.astype(np.int32), bary.astype(np.float32))
    return verts.astype(np.float32), tris.astype(np.int32), truth


def _extract(v: np.ndarray, f: np.ndarray, voxel: float, smoothing: float):
    """Marching cubes of the smoothed occupancy: vertices (float64), outward faces and unit
    normals, on a grid with a corner at the world origin (a studio's grid does not follow
    the performer)."""
    from scipy.ndimage import gaussian_filter

    from surfanim.shape.voxel import grid_for, occupancy

    try:
        from skimage.measure import marching_cubes
    except ImportError:
        raise InputError("reconstruction needs the 'studio' extra: pip install 'surfanim[studio]'") from None
    pad = 2 + int(np.ceil(3 * smoothing))  # the smoothed field is zero on the border: closed surfaces
    origin, shape = grid_for(v, voxel, pad=pad, anchor=np.zeros(3))
    fraction, origin = occupancy(v, f, voxel, origin, shape)
    field = np.maximum(gaussian_filter(fraction, smoothing), fraction) if smoothing > 0 else fraction
    if field.max() <= 0.5:
        raise ParameterError(f"voxel {voxel} m: no voxel is half inside the body, nothing to reconstruct", "voxel")
    verts, tris, normals, _ = marching_cubes(field, 0.5, spacing=(voxel,) * 3, allow_degenerate=False)
    # Values rise inwards: scikit-image's normals (the field's descent) point outwards; its
    # winding is made to agree by the enclosed volume's sign.
    verts = verts.astype(np.float64) + origin + 0.5 * voxel  # voxel centres at origin + (i + 1/2) voxel
    normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return verts, _outward(verts, tris.astype(np.int64)), normals.astype(np.float64)


def _outward(verts: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Faces wound so that the enclosed signed volume is positive (normals point out)."""
    t = verts[tris]
    signed = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum()
    return tris if signed > 0 else tris[:, ::-1].copy()


def _cut_holes(verts, tris, normals, holes: int, radius: float, rng: np.random.Generator):
    """Remove ``holes`` patches of faces (within ``radius`` of a seed vertex and facing its
    way), seeds drawn among downward-facing vertices where there are any; the vertices no
    face uses go too. Returns the vertices, the faces re-indexed, and the kept vertex rows."""
    from scipy.spatial import cKDTree

    down = np.flatnonzero(normals[:, 1] < -0.7)
    pool = down if len(down) >= holes else np.arange(len(verts))
    seeds = rng.choice(pool, size=min(holes, len(pool)), replace=False)
    centres = verts[tris].mean(axis=1)
    face_normal = normals[tris].sum(axis=1)
    gone = np.zeros(len(tris), bool)
    tree = cKDTree(centres)
    for s in seeds:  # a few patches: the loop is over holes, the work in each is vectorised
        near = np.asarray(tree.query_ball_point(verts[s], radius), np.int64)
        gone[near[face_normal[near] @ normals[s] > HOLE_FACING]] = True
    kept_faces = tris[~gone]
    keep = np.unique(kept_faces)
    index = np.full(len(verts), -1, np.int64)
    index[keep] = np.arange(len(keep))
    return verts[keep], index[kept_faces], keep


def reconstruct_sequence(
    seq,
    voxel: float,
    *,
    noise: float = 0.0,
    holes: int = 0,
    seed: int = 0,
    name: str | None = None,
    progress=None,
) -> Reconstruction:
    """Every frame of ``seq`` reconstructed on its own (:func:`reconstruct_frame`): 3D video
    with its truth.

    Parameters
    ----------
    seq : MeshSequence
        The true sequence (4D or 3D video); its metadata is kept.
    voxel, noise, holes
        As :func:`reconstruct_frame`.
    seed : int
        Seeds the noise and holes (one generator for the whole sequence).
    name : str, optional
        The reconstruction's name (default ``seq.name``).
    progress : callable, optional
        ``progress()`` after each frame.

    Returns
    -------
    Reconstruction
        ``sequence`` (3D video, ``metadata["reconstruction"]`` recording the options and
        ``of``: ``seq.name``) and ``truth``: per vertex the closest point on ``seq``'s frame
        (a triangle of ``seq.frame_faces(f)``).

    Raises
    ------
    ParameterError
        An option out of range, checked before any frame is made.
    """
    from surfanim.data.sequence import MeshSequence

    check_options(voxel, noise, holes, float(np.ptp(seq.bounds(), axis=0).max()))
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(seq.n_frames):
        frames.append(
            reconstruct_frame(seq.frame_vertices(i), seq.frame_faces(i), voxel, noise=noise, holes=holes, rng=rng)
        )
        if progress is not None:
            progress()
    record = {"voxel": float(voxel), "noise": float(noise), "holes": int(holes), "seed": int(seed), "of": seq.name}
    out = MeshSequence.from_frames(
        name or seq.name,
        [v for v, _, _ in frames],
        [f for _, f, _ in frames],
        fps=seq.fps,
        metadata={**seq.metadata, "reconstruction": record},
    )
    truth = SurfaceTruth(
        np.concatenate([t.triangle for _, _, t in frames]),
        np.concatenate([t.barycentric for _, _, t in frames]),
        out.vertex_offsets,
    )
    return Reconstruction(out, truth)


def _truth_key(store, name: str):
    # The truth belongs to one state of its sequence: rewriting the sequence orphans it.
    return f"truth-{name}", {}, [store.hash_of(name)], TRUTH_FORMAT


def write_truth(store, name: str, truth: SurfaceTruth) -> None:
    """Store the truth of the stored 3D-video sequence ``name``, replacing any earlier one.

    Parameters
    ----------
    store : Store
        Holds sequence ``name``.
    name : str
        The reconstructed sequence.
    truth : SurfaceTruth
        Its truth, packed with its ``vertex_offsets``.

    Raises
    ------
    InputError
        The truth's offsets are not the stored sequence's frame count.
    UnknownSequenceError
        ``name`` is not stored.
    """
    kind, params, inputs, version = _truth_key(store, name)
    frames = next(e.frames for e in store.entries if e.name == name)
    if truth.vertex_offsets is None or len(truth.vertex_offsets) != frames + 1:
        raise InputError(f"{name}: the truth does not cover the sequence's {frames} frames")

    def fill(g) -> None:
        g.create_array("triangle", data=np.asarray(truth.triangle, np.int32))
        g.create_array("barycentric", data=np.asarray(truth.barycentric, np.float32))
        g.create_array("vertex_offsets", data=np.asarray(truth.vertex_offsets, np.int64))

    store.stage(kind, params, inputs, version, fill, replace=True)


def load_truth(store, name: str) -> SurfaceTruth | None:
    """The stored truth of sequence ``name``, or None (none stored, or the sequence changed since).

    Parameters
    ----------
    store : Store
    name : str
        A stored sequence.

    Returns
    -------
    SurfaceTruth or None

    Raises
    ------
    UnknownSequenceError
        ``name`` is not stored.
    StoreError
        The stored truth is damaged.
    """
    g = store.cached(*_truth_key(store, name))
    if g is None:
        return None
    return SurfaceTruth(np.asarray(g["triangle"]), np.asarray(g["barycentric"]), np.asarray(g["vertex_offsets"]))
