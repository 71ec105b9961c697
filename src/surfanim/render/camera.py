"""Camera paths as pure functions of the character's trajectory."""

from __future__ import annotations

from typing import Literal

import numpy as np

CameraMode = Literal["follow", "fixed", "orbit"]


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """``(4, 4)`` world-to-camera matrix (OpenGL: camera looks down -z)."""
    f = target - eye
    f = f / np.linalg.norm(f)
    s = np.cross(f, up)
    s = s / np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fovy_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    f = 1.0 / np.tan(np.radians(fovy_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def smooth(points: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing of a ``(F, 3)`` trajectory along time (edges held)."""
    if sigma <= 0 or len(points) < 3:
        return points.copy()
    radius = int(3 * sigma)
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    k /= k.sum()
    padded = np.concatenate([np.repeat(points[:1], radius, 0), points, np.repeat(points[-1:], radius, 0)])
    return np.stack([np.convolve(padded[:, c], k, mode="valid") for c in range(3)], axis=1)


def camera_path(
    centroids: np.ndarray,
    bounds: np.ndarray,
    *,
    mode: CameraMode = "follow",
    fovy: float = 35.0,
    aspect: float = 4 / 3,
    fps: float = 25.0,
    azimuth: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Eye and target positions, each ``(F, 3)``, framing a character.

    centroids : (F, 3) per-frame centroid of the character
    bounds : (2, 3) bounding box of the whole sequence
    azimuth : radians about y of the camera around the character; by default 60° off the
        direction of travel (a three-quarter view that shows the gait), or a fixed
        three-quarter view for motions on the spot.
    """
    n = len(centroids)
    height = float(max(bounds[1, 1] - min(bounds[0, 1], 0.0), 0.5))
    travel = centroids[-1, [0, 2]] - centroids[0, [0, 2]]
    if azimuth is None:
        if np.linalg.norm(travel) > 0.5:
            azimuth = float(np.arctan2(travel[0], travel[1])) + np.radians(60)
        else:
            azimuth = np.radians(35)
    elev = np.radians(12)
    half = np.radians(fovy) / 2
    if mode == "fixed":
        centre = bounds.mean(axis=0)
        extent = bounds[1] - bounds[0]
        radius = 0.5 * float(np.linalg.norm(extent))
        dist = 1.15 * radius / np.sin(min(half, half * aspect))
        target = np.repeat(centre[None], n, 0)
        angles = np.full(n, azimuth)
    else:
        dist = 0.62 * height / np.tan(half) + 0.5
        target = smooth(centroids, sigma=0.4 * fps)
        target[:, 1] = 0.5 * height
        angles = azimuth + (np.linspace(0, 2 * np.pi, n, endpoint=False) if mode == "orbit" else np.zeros(n))
    offset = np.stack([np.sin(angles) * np.cos(elev), np.full(n, np.sin(elev)), np.cos(angles) * np.cos(elev)], 1)
    return target + dist * offset, target
