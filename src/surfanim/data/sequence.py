"""The mesh sequence: one captured motion, one mesh per frame."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from surfanim.data import validate
from surfanim.tolerances import DEFAULT_FPS, SLAB_BYTES


@dataclass(eq=False)
class MeshSequence:
    """One motion of a performer: a mesh per frame.

    Two layouts, told apart by ``vertex_offsets`` (None for 4D video, see
    :attr:`consistent_topology`):

    * 4D video (consistent topology, each vertex the same surface point in every frame):
      ``vertices`` is ``(F, V, 3)`` and one ``faces (T, 3)`` serves every frame.
    * 3D video (each frame reconstructed on its own), packed: ``vertices`` holds every
      frame's vertices one after another, frame ``f`` at rows
      ``vertex_offsets[f]:vertex_offsets[f + 1]``; ``faces`` likewise at
      ``face_offsets[f]:face_offsets[f + 1]``. A frame's faces index its own vertices
      (``0 <= faces < V_f``), so a frame's two slices are a mesh as they stand.

    Read a frame the same way in either layout with :meth:`frame`, :meth:`frame_vertices`,
    :meth:`frame_faces` and :meth:`frame_colors`; :meth:`centroids`, :meth:`bounds`,
    :meth:`frame_bounds`, :attr:`vertex_counts` and :attr:`face_counts` cover all frames at
    once. Code that needs one connectivity (blending, morph targets, texture capture) checks
    :attr:`consistent_topology`, then uses the ``(F, V, 3)`` array as it is.

    Parameters
    ----------
    name : str
        Non-empty; names the sequence in a database and in every error message.
    vertices : (F, V, 3) float32 or (sum V_f, 3) float32
        4D video, or packed 3D video. At construction 3D video may also be a list of
        ``(V_f, 3)`` arrays (then ``faces`` and ``colors`` are lists too and the offsets are
        left out): the frames are checked one by one and packed, as :meth:`from_frames` does.
    faces : (T, 3) int32 or (sum T_f, 3) int32
        Triangles: shared by all frames, or packed per frame with frame-local indices.
    fps : float
        Frames per second, positive.
    uv : (U, 2) float32, optional
        Texture coordinates, OpenGL convention (origin bottom-left). 4D video only.
    uv_faces : (T, 3) int32, optional
        Per face corner indices into ``uv`` (like OBJ ``vt``, which allows seams); without it
        ``U == V`` and ``uv`` is per vertex.
    texture : (H, W, 3|4) uint8, optional
        The image ``uv`` addresses. 4D video only.
    colors : (V, 3|4) uint8 or (sum V_f, 3|4) uint8, optional
        Per-vertex colours: shared by the frames of 4D video, or packed like ``vertices``
        (one channel count for all frames).
    metadata : dict
        Free JSON-serialisable information (the studio's ground truth lives here).
    vertex_offsets : (F + 1,) int64, optional
        3D video only: rises from 0 to ``sum V_f``; ``np.diff`` gives each frame's count.
    face_offsets : (F + 1,) int64, optional
        3D video only: rises from 0 to ``sum T_f``.

    Attributes
    ----------
    name, vertices, faces, fps, uv, uv_faces, texture, colors, metadata, vertex_offsets, face_offsets
        The parameters, validated and normalised: contiguous float32 vertices and uv, int32
        faces and uv_faces, int64 offsets, a float fps; per-frame lists are packed.

    Raises
    ------
    surfanim.InvalidMeshError
        On any invalid field, naming the sequence and the frame.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    fps: float = DEFAULT_FPS
    uv: np.ndarray | None = None
    uv_faces: np.ndarray | None = None
    texture: np.ndarray | None = None
    colors: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    vertex_offsets: np.ndarray | None = None
    face_offsets: np.ndarray | None = None

    def __post_init__(self) -> None:
        validate.sequence_fields(self)

    @classmethod
    def from_frames(
        cls,
        name: str,
        vertices: Sequence[np.ndarray],
        faces: Sequence[np.ndarray],
        *,
        colors: Sequence[np.ndarray] | None = None,
        fps: float = DEFAULT_FPS,
        metadata: dict[str, Any] | None = None,
    ) -> MeshSequence:
        """3D video from per-frame meshes, checked frame by frame and packed.

        Parameters
        ----------
        name : str
            Sequence name, non-empty.
        vertices : sequence of (V_f, 3) float
            Each frame's vertices, metres.
        faces : sequence of (T_f, 3) int
            Each frame's triangles, indexing that frame's vertices.
        colors : sequence of (V_f, 3|4) uint8, optional
            Each frame's vertex colours, one channel count for all frames.
        fps : float
            Frames per second, positive.
        metadata : dict, optional
            Free JSON-serialisable information.

        Returns
        -------
        MeshSequence
            Packed 3D video (``vertex_offsets`` and ``face_offsets`` set), even when every
            frame has the same connectivity.

        Raises
        ------
        InvalidMeshError
            A frame is malformed (naming it), or the lists differ in length.
        """
        # Lists of frames are accepted at construction and packed into arrays by
        # __post_init__ (validate.sequence_fields); the fields hold arrays afterwards.
        return cls(
            name,
            cast(np.ndarray, list(vertices)),
            cast(np.ndarray, list(faces)),
            fps=fps,
            colors=None if colors is None else cast(np.ndarray, list(colors)),
            metadata={} if metadata is None else metadata,
        )

    @classmethod
    def from_trimesh(cls, meshes: Sequence[Any], *, name: str = "trimesh", fps: float = DEFAULT_FPS) -> MeshSequence:
        """A sequence from one ``trimesh.Trimesh`` per frame (needs the ``trimesh`` extra).

        Parameters
        ----------
        meshes : sequence of trimesh.Trimesh
            The frames: one set of faces in all gives 4D video (with the first frame's
            per-vertex uv and texture, or vertex colours), otherwise 3D video.
        name : str
            Sequence name.
        fps : float
            Frames per second.

        Returns
        -------
        MeshSequence

        Raises
        ------
        InvalidMeshError
            No meshes, or one that is not a ``trimesh.Trimesh``.
        """
        from surfanim.data.interop import sequence_from_trimesh

        return sequence_from_trimesh(meshes, name=name, fps=fps, cls=cls)

    def to_trimesh(self, frame: int = 0) -> Any:
        """Frame ``frame`` as a ``trimesh.Trimesh`` (``process=False``; a textured frame has
        its seams split, see :func:`surfanim.data.interop.frame_to_trimesh`)."""
        from surfanim.data.interop import frame_to_trimesh

        return frame_to_trimesh(self, frame)

    # -- layout ---------------------------------------------------------------------------
    @property
    def consistent_topology(self) -> bool:
        """True for 4D video: one connectivity shared by all frames."""
        return self.vertex_offsets is None

    @property
    def n_frames(self) -> int:
        """Number of frames ``F``."""
        return int(self.vertices.shape[0]) if self.vertex_offsets is None else len(self.vertex_offsets) - 1

    @property
    def n_vertices(self) -> int:
        """Vertex count of the first frame."""
        return int(self.frame_vertices(0).shape[0])

    @property
    def n_faces(self) -> int:
        """Face count of the first frame."""
        return int(self.frame_faces(0).shape[0])

    @property
    def vertex_counts(self) -> np.ndarray:
        """``(F,) int64`` vertex count of every frame."""
        if self.vertex_offsets is None:
            return np.full(self.n_frames, self.vertices.shape[1], np.int64)
        return np.diff(self.vertex_offsets)

    @property
    def face_counts(self) -> np.ndarray:
        """``(F,) int64`` face count of every frame."""
        if self.face_offsets is None:
            return np.full(self.n_frames, len(self.faces), np.int64)
        return np.diff(self.face_offsets)

    @property
    def duration(self) -> float:
        """Seconds from the first frame to one frame past the last (``F / fps``)."""
        return self.n_frames / self.fps

    def _frame_index(self, index: int) -> int:
        return range(self.n_frames)[index]  # IndexError out of range; negative counts from the end

    def frame_vertices(self, index: int) -> np.ndarray:
        """Vertices of one frame (a view, not a copy).

        Parameters
        ----------
        index : int
            Frame index; negative counts from the end.

        Returns
        -------
        (V_f, 3) float32
            The frame's vertex positions, metres.

        Raises
        ------
        IndexError
            ``index`` is out of range.
        """
        if self.vertex_offsets is None:
            return self.vertices[index]
        i = self._frame_index(index)
        return self.vertices[self.vertex_offsets[i] : self.vertex_offsets[i + 1]]

    def frame_faces(self, index: int) -> np.ndarray:
        """Faces of frame ``index`` (as :meth:`frame_vertices` counts frames).

        Returns
        -------
        (T_f, 3) int32
            Triangles indexing :meth:`frame_vertices` (the shared ``faces`` of 4D video).

        Raises
        ------
        IndexError
            ``index`` is out of range (3D video; 4D video returns its shared faces for any
            index).
        """
        if self.face_offsets is None:
            return self.faces
        i = self._frame_index(index)
        return self.faces[self.face_offsets[i] : self.face_offsets[i + 1]]

    def frame_colors(self, index: int) -> np.ndarray | None:
        """Vertex colours of frame ``index`` (as :meth:`frame_vertices` counts frames).

        Returns
        -------
        (V_f, 3|4) uint8 or None
            The frame's vertex colours (the shared ``colors`` of 4D video), or None when the
            sequence has none.

        Raises
        ------
        IndexError
            ``index`` is out of range (3D video with colours only).
        """
        if self.colors is None:
            return None
        if self.vertex_offsets is None:
            return self.colors
        i = self._frame_index(index)
        return self.colors[self.vertex_offsets[i] : self.vertex_offsets[i + 1]]

    def frame(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """One frame as a mesh.

        Parameters
        ----------
        index : int
            As :meth:`frame_vertices`.

        Returns
        -------
        vertices : (V_f, 3) float32
            As :meth:`frame_vertices`.
        faces : (T_f, 3) int32
            As :meth:`frame_faces`.

        Raises
        ------
        IndexError
            ``index`` is out of range.
        """
        return self.frame_vertices(index), self.frame_faces(index)

    # -- derived geometry -----------------------------------------------------------------
    def centroids(self) -> np.ndarray:
        """``(F, 3) float64`` area-weighted surface centroid of every frame.

        Area weighting makes it independent of how densely a reconstruction is triangulated,
        so 3D video and 4D video of one motion travel the same distance.
        """
        from surfanim.data.geometry import packed_surface_centroids, surface_centroids

        if self.vertex_offsets is None:
            return surface_centroids(self.vertices, self.faces)
        assert self.face_offsets is not None  # validated together with vertex_offsets
        return packed_surface_centroids(self.vertices, self.faces, self.vertex_offsets, self.face_offsets)

    def bounds(self) -> np.ndarray:
        """``(2, 3) float64``: min and max corner over all frames."""
        per_frame = self.frame_bounds()
        return np.stack([per_frame[:, 0].min(0), per_frame[:, 1].max(0)])

    def frame_bounds(self) -> np.ndarray:
        """``(F, 2, 3) float64``: min and max corner of every frame."""
        if self.vertex_offsets is None:
            v, step = self.vertices, max(1, SLAB_BYTES // (12 * max(1, self.vertices.shape[1])))
            lo, hi = np.empty((v.shape[0], 3), np.float32), np.empty((v.shape[0], 3), np.float32)
            for i in range(0, v.shape[0], step):  # a slab at a time: the frames may be held on disk
                slab = np.asarray(v[i : i + step])
                lo[i : i + step], hi[i : i + step] = slab.min(axis=1), slab.max(axis=1)
        else:
            starts = self.vertex_offsets[:-1]
            lo, hi = np.minimum.reduceat(self.vertices, starts), np.maximum.reduceat(self.vertices, starts)
        return np.stack([lo, hi], axis=1).astype(np.float64)

    def distance_travelled(self) -> float:
        """Metres travelled on the ground by the root trajectory (chapter Eq. 16.3).

        The root is the surface centroid averaged over about one motion cycle
        (:func:`~surfanim.data.geometry.root_steps`), so an in-place clip travels ~0 m
        rather than the length of its sway.
        """
        from surfanim.data.geometry import root_path_length

        return root_path_length(self.centroids(), self.fps)

    @property
    def in_place(self) -> bool:
        """The root moves slower than ``surfanim.tolerances.IN_PLACE_SPEED`` (m/s)."""
        from surfanim.tolerances import IN_PLACE_SPEED

        return self.distance_travelled() / self.duration < IN_PLACE_SPEED

    def __repr__(self) -> str:  # keep the arrays out of the repr
        kind = "4D" if self.consistent_topology else "3D"
        return (
            f"MeshSequence({self.name!r}, {kind} video, frames={self.n_frames}, "
            f"vertices={self.n_vertices}, faces={self.n_faces}, fps={self.fps:g})"
        )
