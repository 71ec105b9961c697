"""The mesh sequence: one captured motion, one mesh per frame."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from surfanim.data import validate
from surfanim.tolerances import DEFAULT_FPS


@dataclass(eq=False)
class MeshSequence:
    """One motion of a performer: a mesh per frame.

    Two layouts, told apart by the type of ``vertices``:

    * 4D video (consistent topology): ``vertices : (F, V, 3) float32`` and one
      ``faces : (T, 3) int32`` shared by every frame; vertex ``i`` is the same surface
      point in every frame.
    * 3D video (each frame reconstructed on its own): ``vertices`` is a list of
      ``(V_f, 3) float32`` and ``faces`` a list of ``(T_f, 3) int32``, one per frame.

    Appearance (optional):

    * ``uv : (U, 2) float32`` texture coordinates, OpenGL convention (origin bottom-left).
      With ``uv_faces : (T, 3) int32`` they are indexed per face corner (like OBJ ``vt``,
      which allows seams); without it ``U == V`` and they are per vertex.
      ``texture : (H, W, 3|4) uint8`` is the image they address. 4D video only.
    * ``colors``: per-vertex colours, ``(V, 3|4) uint8`` for 4D video or a list of
      ``(V_f, 3|4) uint8`` for 3D video.

    ``metadata`` is free JSON-serialisable information (the studio's ground truth lives here).
    Construction validates everything and raises :class:`surfanim.InvalidMeshError`
    naming the sequence and frame.
    """

    name: str
    vertices: np.ndarray | list[np.ndarray]
    faces: np.ndarray | list[np.ndarray]
    fps: float = DEFAULT_FPS
    uv: np.ndarray | None = None
    uv_faces: np.ndarray | None = None
    texture: np.ndarray | None = None
    colors: np.ndarray | list[np.ndarray] | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        validate.sequence_fields(self)

    # -- layout ---------------------------------------------------------------------------
    @property
    def consistent_topology(self) -> bool:
        """True for 4D video: one connectivity shared by all frames."""
        return isinstance(self.vertices, np.ndarray)

    @property
    def n_frames(self) -> int:
        return len(self.vertices)

    @property
    def n_vertices(self) -> int:
        """Vertex count of the first frame."""
        return int(self.frame_vertices(0).shape[0])

    @property
    def n_faces(self) -> int:
        """Face count of the first frame."""
        return int(self.frame_faces(0).shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first frame to one frame past the last (``F / fps``)."""
        return self.n_frames / self.fps

    def frame_vertices(self, index: int) -> np.ndarray:
        """``(V_f, 3) float32`` vertices of frame ``index``."""
        return self.vertices[index]

    def frame_faces(self, index: int) -> np.ndarray:
        """``(T_f, 3) int32`` faces of frame ``index``."""
        return self.faces if self.consistent_topology else self.faces[index]

    def frame_colors(self, index: int) -> np.ndarray | None:
        if self.colors is None:
            return None
        return self.colors if self.consistent_topology else self.colors[index]

    # -- derived geometry -----------------------------------------------------------------
    def centroids(self) -> np.ndarray:
        """``(F, 3) float64`` area-weighted surface centroid of every frame.

        Area weighting makes it independent of how densely a reconstruction is triangulated,
        so 3D video and 4D video of one motion travel the same distance.
        """
        from surfanim.data.geometry import surface_centroids

        if self.consistent_topology:
            return surface_centroids(self.vertices, self.faces)
        return np.stack(
            [surface_centroids(v[None], f)[0] for v, f in zip(self.vertices, self.faces)]
        )

    def bounds(self) -> np.ndarray:
        """``(2, 3) float64``: min and max corner over all frames."""
        if self.consistent_topology:
            flat = self.vertices.reshape(-1, 3)
            return np.stack([flat.min(0), flat.max(0)]).astype(np.float64)
        lo = np.min([v.min(0) for v in self.vertices], axis=0)
        hi = np.max([v.max(0) for v in self.vertices], axis=0)
        return np.stack([lo, hi]).astype(np.float64)

    def distance_travelled(self) -> float:
        """Path length in metres of the centroid's ground projection (chapter Eq. 16.3)."""
        from surfanim.data.geometry import ground_path_length

        return ground_path_length(self.centroids())

    def __repr__(self) -> str:  # keep the arrays out of the repr
        kind = "4D" if self.consistent_topology else "3D"
        return (
            f"MeshSequence({self.name!r}, {kind} video, frames={self.n_frames}, "
            f"vertices={self.n_vertices}, faces={self.n_faces}, fps={self.fps:g})"
        )
