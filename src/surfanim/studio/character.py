"""The studio's character: one watertight, textured, skinned humanoid surface.

The body is an implicit surface: tapered capsules (one or more per bone) joined by a smooth
minimum, plus a flared skirt, polygonised by marching cubes. That gives one closed
manifold surface by construction. Skinning weights come from the same part distances (a
soft-max over parts, so joints blend smoothly); texture coordinates are a cylindrical
projection per part into a procedurally painted atlas (shirt stripes and a chest emblem,
a checked skirt, a face, shoes), indexed per face corner so part seams stay sharp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from surfanim.errors import InputError, ParameterError
from surfanim.studio.skeleton import BONE_NAMES, REST_JOINTS, J

RJ = REST_JOINTS[0]

# Parts: (name, bone, joint a, joint b, radius at a, radius at b, depth scale (z), offset a, offset b)
# Offsets shift the segment ends in rest space (metres).
_Offset = tuple[float, float, float]
_PARTS: list[tuple[str, str, str, str, float, float, float, _Offset, _Offset]] = [
    ("hips", "pelvis", "pelvis", "spine", 0.150, 0.130, 0.72, (0, -0.07, 0), (0, 0.02, 0)),
    ("belly", "spine", "spine", "chest", 0.128, 0.150, 0.70, (0, 0, 0), (0, 0.03, 0)),
    ("chest", "chest", "chest", "neck", 0.150, 0.110, 0.68, (0, 0.02, 0.005), (0, -0.07, 0)),
    ("neck", "head", "neck", "head", 0.052, 0.050, 1.0, (0, -0.02, 0), (0, 0.0, 0)),
    ("head", "head", "head", "head_top", 0.092, 0.086, 1.08, (0, 0.045, 0.01), (0, -0.075, 0.0)),
    ("nose", "head", "head", "head", 0.016, 0.012, 1.0, (0, 0.085, 0.10), (0, 0.06, 0.11)),
]
for _s, _x in (("l", 1.0), ("r", -1.0)):
    _PARTS += [
        (f"shoulder_{_s}", "chest", "chest", f"shoulder_{_s}", 0.060, 0.055, 1.0, (0, 0.12, 0), (0, 0, 0)),
        (
            f"upper_arm_{_s}",
            f"upper_arm_{_s}",
            f"shoulder_{_s}",
            f"elbow_{_s}",
            0.052,
            0.040,
            1.0,
            (0, 0, 0),
            (0, 0, 0),
        ),
        (f"forearm_{_s}", f"forearm_{_s}", f"elbow_{_s}", f"wrist_{_s}", 0.039, 0.029, 1.0, (0, 0, 0), (0, 0, 0)),
        (f"hand_{_s}", f"hand_{_s}", f"wrist_{_s}", f"hand_{_s}", 0.030, 0.024, 0.55, (0, -0.01, 0), (0, 0.02, 0)),
        (f"thigh_{_s}", f"thigh_{_s}", f"hip_{_s}", f"knee_{_s}", 0.084, 0.055, 1.0, (0.012 * _x, 0.0, 0), (0, 0, 0)),
        (f"shin_{_s}", f"shin_{_s}", f"knee_{_s}", f"ankle_{_s}", 0.052, 0.036, 1.0, (0, 0, 0), (0, 0.0, 0)),
        (
            f"foot_{_s}",
            f"foot_{_s}",
            f"ankle_{_s}",
            f"toe_{_s}",
            0.045,
            0.030,
            1.0,
            (0, -0.04, -0.05),
            (0, 0.01, -0.02),
        ),
    ]

PART_NAMES = [p[0] for p in _PARTS] + ["skirt"]
SKIRT_TOP_Y, SKIRT_HEM_Y = 1.00, 0.56
SKIRT_TOP_R, SKIRT_HEM_R = 0.150, 0.290


def _segments():
    a = np.array([RJ[J[p[2]]] + np.array(p[7]) for p in _PARTS])
    b = np.array([RJ[J[p[3]]] + np.array(p[8]) for p in _PARTS])
    r = np.array([(p[4], p[5]) for p in _PARTS])
    depth = np.array([p[6] for p in _PARTS])
    return a, b, r, depth


def part_distances(points: np.ndarray) -> np.ndarray:
    """Signed distance-like value of each point to each body part (negative inside).

    Parameters
    ----------
    points : (N, 3) float
        Rest-space points, metres.

    Returns
    -------
    (N, len(PART_NAMES)) float64
        Metres (depth-scaled for flattened parts); the last column is the skirt.
    """
    a, b, r, depth = _segments()
    out = np.empty((len(points), len(_PARTS) + 1))
    for k in range(len(_PARTS)):
        scale = np.array([1.0, 1.0, 1.0 / depth[k]])
        p = (points - a[k]) * scale
        ba = (b[k] - a[k]) * scale
        h = np.clip(p @ ba / max(ba @ ba, 1e-12), 0.0, 1.0)
        d = np.linalg.norm(p - h[:, None] * ba, axis=1)
        out[:, k] = d - (r[k, 0] + (r[k, 1] - r[k, 0]) * h)
    # Skirt: a flared cone, slightly elliptical, open only where the legs come out below.
    y = points[:, 1]
    t = np.clip((SKIRT_TOP_Y - y) / (SKIRT_TOP_Y - SKIRT_HEM_Y), 0.0, 1.0)
    radius = SKIRT_TOP_R + (SKIRT_HEM_R - SKIRT_TOP_R) * t**0.8
    rad = np.hypot(points[:, 0], (points[:, 2] + 0.005) / 0.82)
    side = rad - radius
    caps = np.maximum(y - SKIRT_TOP_Y - 0.03, SKIRT_HEM_Y - y)
    out[:, -1] = np.maximum(side, caps)
    return out


def smooth_min(d: np.ndarray, k: float) -> np.ndarray:
    """Smooth minimum over the last axis (log-sum-exp with width ``k`` metres).

    Parameters
    ----------
    d : (N, P) float
        Distances, metres.
    k : float
        Blend width, metres; at most ``k * log(P)`` below the true minimum.

    Returns
    -------
    (N,) float64
    """
    m = d.min(axis=1, keepdims=True)
    return (m - k * np.log(np.exp(-(d - m) / k).sum(axis=1, keepdims=True)))[:, 0]


def body_sdf(points: np.ndarray) -> np.ndarray:
    """Signed distance-like field of the whole body: parts joined by a 12 mm smooth minimum.

    Parameters
    ----------
    points : (N, 3) float
        As :func:`part_distances`.

    Returns
    -------
    (N,) float64
        Negative inside, metres (approximately).
    """
    return smooth_min(part_distances(points), 0.012)


@dataclass
class Character:
    """Rest mesh, skinning and appearance of the studio character.

    Attributes
    ----------
    vertices : (V, 3) float32
        Rest pose, metres, y up, facing +z.
    faces : (T, 3) int32
        Triangles, outward winding.
    bone_index : (V, 4) int32
        Indices into ``BONE_NAMES`` of each vertex's four strongest bones.
    bone_weight : (V, 4) float32
        Their weights; rows sum to 1.
    skirt : (V,) float32
        0 off the skirt, rising to 1 at its hem (secondary motion).
    uv : (3T, 2) float32
        Per face corner texture coordinates (OpenGL convention).
    uv_faces : (T, 3) int32
        Indices into ``uv``.
    texture : (H, W, 3) uint8
        The painted atlas.
    part : (V,) int32
        Index into ``PART_NAMES`` of each vertex's dominant part.
    """

    vertices: np.ndarray
    faces: np.ndarray
    bone_index: np.ndarray
    bone_weight: np.ndarray
    skirt: np.ndarray
    uv: np.ndarray
    uv_faces: np.ndarray
    texture: np.ndarray
    part: np.ndarray


def _polygonise(spacing: float):
    try:
        from skimage.measure import marching_cubes
    except ImportError:
        raise InputError("the built-in studio needs the 'studio' extra: pip install 'surfanim[studio]'") from None

    lo = np.array([-0.46, -0.03, -0.30])
    hi = np.array([0.46, 1.80, 0.34])
    shape = np.ceil((hi - lo) / spacing).astype(int) + 1
    axes = [lo[i] + spacing * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    values = np.empty(len(grid), np.float32)
    step = 400_000
    for s in range(0, len(grid), step):
        values[s : s + step] = body_sdf(grid[s : s + step])
    volume = values.reshape(shape)
    volume[[0, -1]] = volume[:, [0, -1]] = volume[:, :, [0, -1]] = 1.0  # close the box
    verts, faces, _, _ = marching_cubes(volume, level=0.0, spacing=(spacing,) * 3, allow_degenerate=False)
    verts = verts + lo
    # Orient outwards: the signed volume of a closed outward surface is positive.
    tri = verts[faces]
    if np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() < 0:
        faces = faces[:, ::-1]
    return verts, faces.astype(np.int64)


def _project_to_surface(verts: np.ndarray, iterations: int = 3) -> np.ndarray:
    """Newton steps onto the zero set (marching cubes interpolates linearly)."""
    eps = 1e-4
    for _ in range(iterations):
        d = body_sdf(verts)
        g = np.stack([(body_sdf(verts + eps * e) - d) / eps for e in np.eye(3)], axis=1)
        g2 = np.maximum((g * g).sum(axis=1), 1e-12)
        verts = verts - (d / g2)[:, None] * g
    return verts


def _weights(verts: np.ndarray):
    d = part_distances(verts)
    part = np.argmin(d, axis=1)
    bone_of_part = [BONE_NAMES.index(p[1]) for p in _PARTS]
    tau = 0.016
    soft = np.exp(-(d[:, :-1] - d[:, :-1].min(axis=1, keepdims=True)) / tau)
    n_bones = len(BONE_NAMES)
    w = np.zeros((len(verts), n_bones))
    for k, b in enumerate(bone_of_part):
        w[:, b] += soft[:, k]
    # Skirt: follows the pelvis at the waist and the thighs more towards the hem.
    y = verts[:, 1]
    t = np.clip((SKIRT_TOP_Y - y) / (SKIRT_TOP_Y - SKIRT_HEM_Y), 0.0, 1.0)
    on_skirt = np.clip((d[:, :-1].min(axis=1) - d[:, -1]) / 0.02, 0.0, 1.0) * (y > SKIRT_HEM_Y - 0.02)
    left = 1.0 / (1.0 + np.exp(-verts[:, 0] / 0.05))
    skirt_w = np.zeros_like(w)
    skirt_w[:, BONE_NAMES.index("pelvis")] = 1.0 - 0.55 * t
    skirt_w[:, BONE_NAMES.index("thigh_l")] = 0.55 * t * left
    skirt_w[:, BONE_NAMES.index("thigh_r")] = 0.55 * t * (1 - left)
    w = w / w.sum(axis=1, keepdims=True)
    w = (1 - on_skirt)[:, None] * w + on_skirt[:, None] * skirt_w
    idx = np.argsort(-w, axis=1)[:, :4]
    top = np.take_along_axis(w, idx, axis=1)
    top /= top.sum(axis=1, keepdims=True)
    part = np.where(on_skirt > 0.5, len(_PARTS), part)
    return idx.astype(np.int32), top.astype(np.float32), (on_skirt * t).astype(np.float32), part.astype(np.int32)


# ------------------------------------------------------------------------ texture atlas
ATLAS_GRID = 6
ATLAS_SIZE = 1536
TILE = ATLAS_SIZE // ATLAS_GRID
MARGIN = 0.08  # fraction of a tile's width kept on each side for corners unwrapped past the seam

SKIN = np.array([222, 178, 150]) / 255
HAIR = np.array([62, 40, 28]) / 255


def _paint_tile(part: str, ang: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Colour of a part's surface at angle ``ang`` (radians, 0 = front) and height
    fraction ``t`` (0 at the part's first joint, 1 at its second)."""
    shape = ang.shape + (3,)
    base = part.split("_")[0]
    if part == "torso":  # y from 0.80 to 1.52 m
        y = 0.80 + 0.72 * t
        stripe = (np.floor((y - 1.0) / 0.045) % 2)[..., None]
        col = np.where(stripe > 0, np.array([40, 90, 170]) / 255, np.array([235, 235, 240]) / 255)
        r = np.hypot(ang / 0.42, (y - 1.29) / 0.085)  # an emblem on the chest: misalignment shows
        ring = ((r > 0.62) & (r < 0.92))[..., None]
        star = (r < 0.45)[..., None] & (np.cos(5 * np.arctan2(y - 1.29, ang * 0.2)) > -0.2)[..., None]
        col = np.where(ring | star, np.array([230, 60, 40]) / 255, col)
        col = np.where((y < 1.0)[..., None], np.array([50, 50, 60]) / 255, col)
        return np.broadcast_to(col, shape)
    if base == "upper":
        stripe = (np.floor(t * 5) % 2)[..., None]
        col = np.where(stripe > 0, np.array([40, 90, 170]) / 255, np.array([235, 235, 240]) / 255)
        return np.where((t > 0.62)[..., None], SKIN, col)
    if base == "forearm" or base == "hand":
        col = np.broadcast_to(SKIN, shape).copy()
        if base == "forearm":  # a watch on the wrist
            col = np.where((np.abs(t - 0.88) < 0.05)[..., None], np.array([30, 30, 30]) / 255, col)
        return col
    if base == "head":  # y from 1.47 to 1.78 m; the face looks along +z (angle 0)
        y = 1.47 + 0.31 * t
        col = np.broadcast_to(SKIN, shape).copy()
        hairline = np.where(np.abs(ang) < 1.3, 1.70, 1.60 - 0.02 * (np.abs(ang) - 1.3))
        col[(y > hairline) & (y > 1.56)] = HAIR
        for side in (-1, 1):  # eyes with pupils, eyebrows
            e = np.hypot((ang - side * 0.38) / 0.17, (y - 1.655) / 0.012)
            col[e < 1] = np.array([250, 250, 250]) / 255
            col[e < 0.5] = np.array([40, 80, 120]) / 255
            brow = (np.abs(ang - side * 0.38) < 0.22) & (np.abs(y - 1.675) < 0.005)
            col[brow] = HAIR
        mouth = (np.abs(ang) < 0.30) & (np.abs(y - 1.595 - 0.02 * ang**2) < 0.0045)
        col[mouth] = np.array([170, 60, 60]) / 255
        return col
    if base == "thigh" or base == "shin":
        col = np.broadcast_to(SKIN * 0.97, shape).copy()
        if base == "shin":  # socks
            col = np.where((t > 0.8)[..., None], np.array([245, 245, 245]) / 255, col)
        return col
    if base == "foot":
        col = np.broadcast_to(np.array([150, 40, 40]) / 255, shape).copy()
        col = np.where((np.abs(ang) > 2.3)[..., None] & (t < 0.5)[..., None], np.array([240, 240, 240]) / 255, col)
        return col
    if part == "skirt":  # tartan
        a = (ang / (2 * np.pi) + 0.5) * 16
        b = t * 6
        band = ((np.floor(a) % 2) + (np.floor(b) % 2))[..., None]
        col = np.array([120, 30, 50]) / 255 * (0.75 + 0.15 * band)
        thin = ((np.abs((a % 1) - 0.5) < 0.06) | (np.abs((b % 1) - 0.5) < 0.06))[..., None]
        return np.where(thin, np.array([230, 200, 90]) / 255, col)
    return np.broadcast_to(np.array([0.7, 0.7, 0.7]), shape)


def _paint_atlas() -> np.ndarray:
    atlas = np.zeros((ATLAS_SIZE, ATLAS_SIZE, 3))
    u = (np.arange(TILE) + 0.5) / TILE
    uu, vv = np.meshgrid(u, u[::-1])  # image row 0 is the top (v = 1)
    ang = ((uu - MARGIN) / (1 - 2 * MARGIN) - 0.5) * 2 * np.pi
    t = vv
    for k, name in enumerate(UV_NAMES):
        r, c = divmod(k, ATLAS_GRID)
        tile = _paint_tile(name, ang, t)
        atlas[ATLAS_SIZE - (r + 1) * TILE : ATLAS_SIZE - r * TILE, c * TILE : (c + 1) * TILE] = tile
    rng = np.random.default_rng(7)  # a little fabric noise so flow and matching have texture
    atlas *= 1.0 + 0.05 * rng.standard_normal(atlas.shape[:2])[..., None]
    return np.clip(atlas * 255, 0, 255).astype(np.uint8)


#: Texture groups: parts painted and projected together, with the cylinder each uses
#: (bottom point, top point); parts not listed use their own segment, radius included.
UV_GROUPS = {
    "torso": (("hips", "belly", "chest", "shoulder_l", "shoulder_r"), (0.0, 0.80, 0.0), (0.0, 1.52, 0.0)),
    "head": (("head", "neck", "nose"), (0.0, 1.47, 0.0), (0.0, 1.78, 0.0)),
}
UV_NAMES = ["torso", "head"] + [n for n in PART_NAMES if not any(n in g[0] for g in UV_GROUPS.values())]


def _uv_axes():
    """Per texture group: origin, unit axis and length of its projection cylinder."""
    a, b, r, _ = _segments()
    out = []
    for name in UV_NAMES:
        if name in UV_GROUPS:
            lo, hi = np.array(UV_GROUPS[name][1]), np.array(UV_GROUPS[name][2])
        elif name == "skirt":
            lo, hi = np.array([0.0, SKIRT_TOP_Y + 0.02, 0.0]), np.array([0.0, SKIRT_HEM_Y, 0.0])
        else:
            k = PART_NAMES.index(name)
            d = (b[k] - a[k]) / np.linalg.norm(b[k] - a[k])
            lo, hi = a[k] - r[k, 0] * d, b[k] + r[k, 1] * d
        d = hi - lo
        out.append((lo, d / np.linalg.norm(d), float(np.linalg.norm(d))))
    return out


def _uv_group_of_part() -> np.ndarray:
    group = np.zeros(len(PART_NAMES), np.int64)
    for k, name in enumerate(PART_NAMES):
        owner = [g for g, (members, _, _) in UV_GROUPS.items() if name in members]
        group[k] = UV_NAMES.index(owner[0] if owner else name)
    return group


def _uv(verts: np.ndarray, faces: np.ndarray, part: np.ndarray):
    """Per-corner uv: each face takes the cylindrical map of its dominant part's group."""
    face_group = _uv_group_of_part()[_face_majority(part[faces])]
    corners = verts[faces]  # (T, 3, 3)
    uv = np.zeros((len(faces), 3, 2))
    for k, (origin, axis, length) in enumerate(_uv_axes()):
        sel = face_group == k
        if not sel.any():
            continue
        fwd = np.array([0.0, 0.0, 1.0])
        if abs(axis @ fwd) > 0.9:  # along the forward axis (the feet): measure angle from "up"
            fwd = np.array([0.0, 1.0, 0.0])
        fwd = fwd - (fwd @ axis) * axis
        fwd /= np.linalg.norm(fwd)
        lat = np.cross(axis, fwd)
        p = corners[sel] - origin
        t = p @ axis / length
        ang = np.arctan2(p @ lat, p @ fwd)
        # Unwrap each face's corners to the first corner so no face spans the seam.
        ang = ang[:, :1] + (ang - ang[:, :1] + np.pi) % (2 * np.pi) - np.pi
        u = (ang / (2 * np.pi) + 0.5) * (1 - 2 * MARGIN) + MARGIN
        r, c = divmod(k, ATLAS_GRID)
        uv[sel, :, 0] = (c + np.clip(u, 0.002, 0.998)) / ATLAS_GRID
        uv[sel, :, 1] = (r + np.clip(t, 0.002, 0.998)) / ATLAS_GRID
    return uv.reshape(-1, 2).astype(np.float32), np.arange(3 * len(faces), dtype=np.int32).reshape(-1, 3)


def _face_majority(labels: np.ndarray) -> np.ndarray:
    """Most common label of each row of ``(T, 3)`` (first corner on a three-way tie)."""
    a, b, c = labels.T
    return np.where((b == c) & (a != b), b, a)


def build_character(n_vertices: int = 10000) -> Character:
    """Polygonise the body at a spacing that gives about ``n_vertices`` vertices.

    Parameters
    ----------
    n_vertices : int
        Approximate vertex count, 2,000 to 60,000.

    Returns
    -------
    Character
        Watertight, skinned and textured.

    Raises
    ------
    ParameterError
        ``n_vertices`` out of range.
    InputError
        scikit-image (the ``studio`` extra) is not installed.
    """
    if not 2000 <= n_vertices <= 60000:
        raise ParameterError(f"vertices must be between 2,000 and 60,000, got {n_vertices}", "vertices")
    probe = 0.03
    v0, _ = _polygonise(probe)
    spacing = probe * np.sqrt(len(v0) / n_vertices)
    verts, faces = _polygonise(spacing)
    verts = _project_to_surface(verts)
    bone_index, bone_weight, skirt, part = _weights(verts)
    uv, uv_faces = _uv(verts, faces, part)
    return Character(
        verts.astype(np.float32),
        faces.astype(np.int32),
        bone_index,
        bone_weight,
        skirt,
        uv,
        uv_faces,
        _paint_atlas(),
        part,
    )
