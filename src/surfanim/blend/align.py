"""Rigid alignment restricted to what concatenation needs: a rotation about the vertical (y)
axis and a translation in the ground plane, so that position and heading continue."""

from __future__ import annotations

import numpy as np

from surfanim.data.geometry import rotation_y


def align_rigid_y(
    source: np.ndarray, target: np.ndarray, weights: np.ndarray | None = None
) -> tuple[float, np.ndarray]:
    """Least-squares ``(angle, translation)`` taking ``source`` onto ``target``.

    Only a rotation about y and a translation in x and z are allowed (2-D Procrustes on the
    ground plane); the vertical offset is left alone, as the ground stays where it is.

    Parameters
    ----------
    source, target : (V, 3) float
        Corresponding points, metres.
    weights : (V,) float, optional
        Non-negative, not all zero; default uniform.

    Returns
    -------
    angle : float
        Rotation about +y, radians.
    translation : (3,) float64
        Metres, y component 0; ``apply_rigid_y(source, angle, translation) ~ target``.
    """
    s = np.asarray(source, np.float64)
    t = np.asarray(target, np.float64)
    w = np.ones(len(s)) if weights is None else np.asarray(weights, np.float64)
    w = w / w.sum()
    cs = (w[:, None] * s).sum(0)
    ct = (w[:, None] * t).sum(0)
    a = s[:, [0, 2]] - cs[[0, 2]]
    b = t[:, [0, 2]] - ct[[0, 2]]
    # rotation about +y maps (x, z) -> (x cos + z sin, -x sin + z cos)
    num = np.sum(w * (a[:, 1] * b[:, 0] - a[:, 0] * b[:, 1]))
    den = np.sum(w * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    angle = float(np.arctan2(num, den))
    r = rotation_y(angle)
    trans = ct - r @ cs
    trans[1] = 0.0
    return angle, trans


def apply_rigid_y(vertices: np.ndarray, angle: float, translation: np.ndarray) -> np.ndarray:
    """``vertices @ R_y(angle).T + translation``: a rigid motion about the vertical axis.

    Parameters
    ----------
    vertices : (..., 3) float
        Points, any leading shape, metres.
    angle : float
        Rotation about +y, radians.
    translation : (3,) float
        Metres.

    Returns
    -------
    (..., 3) float32
        The moved points.
    """
    r = rotation_y(angle)
    return (np.asarray(vertices, np.float64) @ r.T + np.asarray(translation, np.float64)).astype(np.float32)


def align_from_angle(source: np.ndarray, angle: float, anchor_source: np.ndarray, anchor_target: np.ndarray):
    """Rotate ``source`` by ``angle`` about y around ``anchor_source`` and move that anchor's
    ground position onto ``anchor_target``'s (the histogram's best rotation gives the angle).

    Parameters
    ----------
    source : (..., 3) float
        Points to move, metres.
    angle : float
        Rotation about +y, radians.
    anchor_source, anchor_target : (3,) float
        The point of ``source`` that is carried (in the ground plane) onto the target point,
        metres; heights are left alone.

    Returns
    -------
    moved : (..., 3) float32
        The moved points.
    translation : (3,) float64
        The translation applied after the rotation (y component 0), metres.
    """
    r = rotation_y(angle)
    t = np.asarray(anchor_target, np.float64) - r @ np.asarray(anchor_source, np.float64)
    t[1] = 0.0
    return apply_rigid_y(source, angle, t), t
