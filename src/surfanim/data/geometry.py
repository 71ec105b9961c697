"""Small geometric kernels over arrays, shared by every stage."""

from __future__ import annotations

import numpy as np

from surfanim.errors import ParameterError


def _doubled_areas_and_centres(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Twice each triangle's area and three times its centre, for corners ``(..., 3)``: the
    factors cancel in an area-weighted mean."""
    e1, e2 = p1 - p0, p2 - p0
    cx = e1[..., 1] * e2[..., 2] - e1[..., 2] * e2[..., 1]
    cy = e1[..., 2] * e2[..., 0] - e1[..., 0] * e2[..., 2]
    cz = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    return np.sqrt(cx * cx + cy * cy + cz * cz), p0 + p1 + p2


def surface_centroids(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted surface centroid of each frame of 4D video.

    Each face contributes its area times its centre; a degenerate frame (zero area) falls
    back to the mean of its vertices. Computed in float32 on blocks of frames (a relative
    error near 1e-6, a micrometre on a person).

    Parameters
    ----------
    vertices : (F, V, 3) float
        Vertex positions of every frame, metres.
    faces : (T, 3) int
        Triangles shared by all frames.

    Returns
    -------
    (F, 3) float64
        Centroid of each frame, metres.
    """
    out = np.empty((vertices.shape[0], 3))
    step = max(1, int(2e6 // max(1, faces.shape[0] * 3)))  # bound the (f, T, 3) temporaries (8 MB each)
    i0, i1, i2 = faces[:, 0], faces[:, 1], faces[:, 2]
    for start in range(0, vertices.shape[0], step):
        block = np.asarray(vertices[start : start + step], dtype=np.float32)
        areas, centres = _doubled_areas_and_centres(block[:, i0], block[:, i1], block[:, i2])
        total = areas.sum(axis=1, dtype=np.float64)
        weighted = np.matmul(areas[:, None, :], centres)[:, 0].astype(np.float64) / 3.0
        mean = weighted / np.where(total > 0, total, 1.0)[:, None]
        out[start : start + step] = np.where(total[:, None] > 0, mean, block.mean(axis=1, dtype=np.float64))
    return out


def packed_surface_centroids(
    vertices: np.ndarray,
    faces: np.ndarray,
    vertex_offsets: np.ndarray,
    face_offsets: np.ndarray,
    *,
    block_faces: int = 8_000_000 // 3,
) -> np.ndarray:
    """Area-weighted surface centroid of each frame of packed 3D video.

    The per-face areas and centres are those of :func:`surface_centroids` (float32); their
    per-frame sums are taken in float64 with ``np.add.reduceat``. A degenerate frame (zero
    area) falls back to the mean of its vertices.

    Parameters
    ----------
    vertices : (sum V_f, 3) float
        Packed vertices, metres: frame ``f`` at ``vertex_offsets[f]:vertex_offsets[f + 1]``.
    faces : (sum T_f, 3) int
        Packed triangles, frame ``f`` at ``face_offsets[f]:face_offsets[f + 1]``, indexing
        that frame's own vertices.
    vertex_offsets, face_offsets : (F + 1,) int
        Rising from 0; every frame has at least one vertex and one face.
    block_faces : int
        Frames are taken in blocks of at most this many faces (or one frame, if larger),
        which bounds the ``(T, 3)`` temporaries; the default keeps them to 8e6 values, as in
        :func:`surface_centroids`.

    Returns
    -------
    (F, 3) float64
        Centroid of each frame, metres.
    """
    vo = np.asarray(vertex_offsets, dtype=np.int64)
    fo = np.asarray(face_offsets, dtype=np.int64)
    n = len(vo) - 1
    out = np.zeros((n, 3))
    start = 0
    while start < n:
        stop = int(np.searchsorted(fo, fo[start] + block_faces, side="right")) - 1
        stop = min(max(stop, start + 1), n)
        v0, f0 = vo[start], fo[start]
        block = np.asarray(vertices[v0 : vo[stop]], dtype=np.float32)
        shift = np.repeat(vo[start:stop] - v0, np.diff(fo[start : stop + 1]))
        tri = np.asarray(faces[f0 : fo[stop]], dtype=np.int64) + shift[:, None]  # block-global indices
        areas, centres = _doubled_areas_and_centres(block[tri[:, 0]], block[tri[:, 1]], block[tri[:, 2]])
        areas = areas.astype(np.float64)
        face_starts = fo[start:stop] - f0
        total = np.add.reduceat(areas, face_starts)
        weighted = np.add.reduceat(areas[:, None] * centres, face_starts, axis=0) / 3.0
        mean = weighted / np.where(total > 0, total, 1.0)[:, None]
        vertex_mean = (
            np.add.reduceat(block.astype(np.float64), vo[start:stop] - v0, axis=0)
            / np.diff(vo[start : stop + 1])[:, None]
        )
        out[start:stop] = np.where(total[:, None] > 0, mean, vertex_mean)
        start = stop
    return out


def ground_path_length(points: np.ndarray) -> float:
    """Length of the ground-plane (x, z) projection of a y-up trajectory.

    Parameters
    ----------
    points : (F, 3) float
        Positions, metres, y up.

    Returns
    -------
    float
        Path length in metres; 0 for fewer than two points.
    """
    if len(points) < 2:
        return 0.0
    step = np.diff(points[:, [0, 2]], axis=0)
    return float(np.linalg.norm(step, axis=1).sum())


def root_steps(points: np.ndarray, fps: float, window_s: float | None = None) -> np.ndarray:
    """Ground distance frame to frame of the root trajectory: the surface-centroid path
    averaged over about one motion cycle.

    The root is the moving average of the centroid over ``window_s``; its step f -> f + 1 is
    then the ground displacement across that window divided by its length in frames (the
    net displacement per cycle, per frame), so the sway, bob and lean of a cycle cancel and
    an in-place clip travels ~0 m. Near the ends of a clip the window is shifted to lie inside
    it rather than padded (equivalent to continuing the root with its velocity there), so a
    straight walk keeps its full length; a clip shorter than the window gets its net
    displacement spread evenly (a loop whose last frame is its first travels 0 m).

    Parameters
    ----------
    points : (F, 3) float
        Surface centroids, metres, y up.
    fps : float
        Frames per second (the window is in seconds).
    window_s : float, optional
        The averaging window, seconds; default ``surfanim.tolerances.ROOT_WINDOW_S``.

    Returns
    -------
    (F,) float64
        Metres from frame f to f + 1 (x, z only); the last entry is 0.

    Notes
    -----
    Limits: a sway slower than the window (a dance) partly remains; a turn is measured on the
    chord of each window, about 1 % short on the studio's turning walks; a start or stop is
    spread over the window.
    """
    from surfanim.tolerances import ROOT_WINDOW_S

    n = len(points)
    steps = np.zeros(n)
    if n < 2:
        return steps
    window = max(1, min(n - 1, int(round((ROOT_WINDOW_S if window_s is None else window_s) * fps))))
    ground = np.asarray(points, np.float64)[:, [0, 2]]
    f = np.arange(n - 1)
    # The window of `window` steps centred on step f, shifted inside the clip at its ends.
    a = np.clip(f - (window - 1) // 2, 0, n - 1 - window)
    steps[:-1] = np.linalg.norm(ground[a + window] - ground[a], axis=1) / window
    return steps


def root_path_length(points: np.ndarray, fps: float) -> float:
    """Metres travelled by the root trajectory (:func:`root_steps` summed).

    Parameters
    ----------
    points : (F, 3) float
        Surface centroids, metres, y up.
    fps : float
        Frames per second.

    Returns
    -------
    float
        Path length in metres; 0 for fewer than two points.
    """
    return float(root_steps(points, fps).sum())


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals of one mesh.

    Parameters
    ----------
    vertices : (V, 3) float
        Vertex positions.
    faces : (T, 3) int
        Triangles; counter-clockwise winding seen from outside gives outward normals.

    Returns
    -------
    (V, 3) float32
        Unit normals; zero where no face touches a vertex or the face normals cancel.
    """
    v = vertices.astype(np.float64)
    tri = v[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 * area
    normals = np.zeros_like(v)
    for corner in range(3):
        for axis in range(3):
            normals[:, axis] += np.bincount(faces[:, corner], fn[:, axis], minlength=len(v))
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return (normals / np.where(length > 0, length, 1.0)).astype(np.float32)


def split_seams(faces: np.ndarray, uv_faces: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split vertices where one position carries different texture coordinates.

    Parameters
    ----------
    faces : (T, 3) int
        Triangles over the positions.
    uv_faces : (T, 3) int
        The same triangles' corners in ``uv``.
    uv : (U, 2) float32
        Texture coordinates.

    Returns
    -------
    vertex_index : (V',) int64
        Position of each GPU vertex (gather a frame with ``vertices[vertex_index]``).
    uv_split : (V', 2) float32
        Texture coordinate of each GPU vertex.
    faces_split : (T, 3) uint32
        The triangles over the GPU vertices.

    Notes
    -----
    Corners are told apart by position index and uv *value* (not uv index), so a mesh
    whose every corner has its own uv entry, as the studio's has, is split only at its seams.
    """
    uv = np.asarray(uv, np.float32)
    pos = np.asarray(faces, np.int64).reshape(-1)
    corner_uv = uv[np.asarray(uv_faces, np.int64).reshape(-1)]
    # One int64 row per corner (position, u bits, v bits): exact equality, no tolerance.
    keys = np.column_stack([pos, np.ascontiguousarray(corner_uv).view(np.int32).astype(np.int64)])
    unique, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return (
        unique[:, 0].copy(),
        corner_uv[first],
        inverse.reshape(-1).reshape(np.shape(faces)).astype(np.uint32),
    )


def _axis_rotations(angle, rows) -> np.ndarray:
    """``(..., 3, 3)`` matrices from ``rows``: per row, per column, a code (``c``, ``s``,
    ``-s``, ``1`` or ``0``) of cos, sin, -sin, one or zero of the angles."""
    c, s = np.cos(angle), np.sin(angle)
    parts = {"c": c, "s": s, "-s": -s, "1": np.ones_like(c), "0": np.zeros_like(c)}
    return np.stack([np.stack([parts[k] for k in row], -1) for row in rows], -2).astype(np.float64)


def rotation_y(angle) -> np.ndarray:
    """Rotations about the vertical (y) axis.

    Parameters
    ----------
    angle : float or (...,) float
        Radians; positive turns +z towards +x.

    Returns
    -------
    (3, 3) or (..., 3, 3) float64
        Rotation matrices acting on column vectors.
    """
    return _axis_rotations(angle, (("c", "0", "s"), ("0", "1", "0"), ("-s", "0", "c")))


def rotation_x(angle) -> np.ndarray:
    """Rotations about x (positive tips +y towards +z), shaped as :func:`rotation_y`."""
    return _axis_rotations(angle, (("1", "0", "0"), ("0", "c", "-s"), ("0", "s", "c")))


def rotation_z(angle) -> np.ndarray:
    """Rotations about z (positive turns +x towards +y), shaped as :func:`rotation_y`."""
    return _axis_rotations(angle, (("c", "-s", "0"), ("s", "c", "0"), ("0", "0", "1")))


def up_axis_matrix(up: str) -> np.ndarray:
    """Rotation taking a source with the given up axis to y up (right-handed).

    Parameters
    ----------
    up : {"x", "y", "z"}
        The source's up axis.

    Returns
    -------
    (3, 3) float64
        Rotation matrix acting on column vectors.

    Raises
    ------
    ParameterError
        ``up`` is not x, y or z.
    """
    if up == "y":
        return np.eye(3)
    if up == "z":  # z up, y forward -> y up, z towards the viewer
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    if up == "x":  # x up -> y up: a quarter turn about z (x becomes y, y becomes -x)
        return np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    raise ParameterError(f"up axis must be x, y or z, not {up!r}", "up")


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternions of rotation matrices.

    Parameters
    ----------
    r : (..., 3, 3) float
        Rotation matrices.

    Returns
    -------
    (..., 4) float
        Unit quaternions (w, x, y, z), w >= 0.
    """
    m = r
    w = np.sqrt(np.maximum(0.0, 1 + m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2])) / 2
    x = np.sqrt(np.maximum(0.0, 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2])) / 2
    y = np.sqrt(np.maximum(0.0, 1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2])) / 2
    z = np.sqrt(np.maximum(0.0, 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2])) / 2
    x = np.copysign(x, m[..., 2, 1] - m[..., 1, 2])
    y = np.copysign(y, m[..., 0, 2] - m[..., 2, 0])
    z = np.copysign(z, m[..., 1, 0] - m[..., 0, 1])
    q = np.stack([w, x, y, z], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions (the inverse of :func:`matrix_to_quat`).

    Parameters
    ----------
    q : (..., 4) float
        Unit quaternions (w, x, y, z).

    Returns
    -------
    (..., 3, 3) float
        The rotations.
    """
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products ``a b`` of quaternions (the rotation ``b`` then ``a``).

    Parameters
    ----------
    a, b : (..., 4) float
        Quaternions (w, x, y, z), broadcast against each other.

    Returns
    -------
    (..., 4) float64
        The products.
    """
    aw, ax, ay, az = np.moveaxis(np.asarray(a, np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )
