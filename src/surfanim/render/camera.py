"""Camera paths as pure functions of the character's trajectory."""

from __future__ import annotations

from typing import Literal

import numpy as np

CameraMode = Literal["follow", "fixed", "orbit"]


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """World-to-camera (view) matrix of a camera at ``eye`` looking at ``target``.

    Parameters
    ----------
    eye, target : (3,) float
        Camera position and the point it looks at, metres.
    up : (3,) float
        World direction that appears up; must not be parallel to the view.

    Returns
    -------
    (4, 4) float64
        OpenGL convention: the camera looks down -z, y up.
    """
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
    """OpenGL perspective projection (camera -> clip), as ``gluPerspective``.

    Parameters
    ----------
    fovy_deg : float
        Vertical field of view, degrees.
    aspect : float
        Width over height of the image.
    near, far : float
        Clipping distances, metres.

    Returns
    -------
    (4, 4) float64
        The projection matrix.
    """
    f = 1.0 / np.tan(np.radians(fovy_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def smooth(points: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing of a trajectory along time (edges held).

    Parameters
    ----------
    points : (F, 3) float
        The trajectory, one point per frame.
    sigma : float
        Standard deviation of the kernel, frames; not above 0 (or fewer than 3 points):
        no smoothing.

    Returns
    -------
    (F, 3) float
        The smoothed trajectory (a copy).
    """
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
    """Eye and target positions, per frame, framing a character.

    The camera is 12 degrees above the target. ``"follow"`` keeps it at a fixed offset from
    the smoothed centroid (sigma 0.4 s) at half the character's height; ``"orbit"`` does the
    same while circling the character once over the sequence; ``"fixed"`` frames the whole
    bounding box from one place.

    Parameters
    ----------
    centroids : (F, 3) float
        Per-frame centroid of the character, metres.
    bounds : (2, 3) float
        Bounding box (min, max) of the whole sequence, metres.
    mode : {"follow", "fixed", "orbit"}
        The camera's motion; anything else follows.
    fovy : float
        Vertical field of view, degrees.
    aspect : float
        Width over height of the image.
    fps : float
        Frames per second of the sequence (for the smoothing).
    azimuth : float, optional
        Angle of the camera about +y around the character, radians; by default 60 degrees
        off the direction of travel (a three-quarter view that shows the gait), or a fixed
        three-quarter view (35 degrees) for motions that travel under 0.5 m.

    Returns
    -------
    eyes : (F, 3) float64
        Camera positions, metres.
    targets : (F, 3) float64
        The points looked at, metres.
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


def read_camera_path(path, n_frames: int, fps: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A camera path from a JSON file, one eye and target per frame.

    ``{"fovy_deg": 35, "keys": [{"t": 0.0, "eye": [x, y, z], "target": [x, y, z]}, ...]}``:
    keys at ``t`` (seconds) or ``frame``, in increasing order; between keys eye and target move
    linearly, before the first and after the last they hold. One key is a fixed camera.

    Parameters
    ----------
    path : str or Path
        The JSON file.
    n_frames : int
        Frames of the video.
    fps : float
        Its frame rate (for keys given in seconds).

    Returns
    -------
    eyes, targets : (F, 3) float64
        Metres.
    fovy : float
        Vertical field of view, degrees (default 35).

    Raises
    ------
    InputError
        The file cannot be read, or a key is malformed (naming it): no eye or target of three
        numbers, no time, times not increasing, an eye on its target, a field of view outside
        (1, 170) degrees.
    """
    from surfanim.errors import InputError
    from surfanim.jsonfile import read_json

    d = read_json(path, "camera path")
    where = f"{path}"
    if not isinstance(d, dict) or not isinstance(d.get("keys"), list) or not d["keys"]:
        raise InputError(f'{where}: expected {{"keys": [{{"t": s, "eye": [x, y, z], "target": [x, y, z]}}, ...]}}')
    fovy = d.get("fovy_deg", 35.0)
    if not isinstance(fovy, (int, float)) or not 1 < fovy < 170:
        raise InputError(f"{where}: fovy_deg must be a number of degrees in (1, 170), got {fovy!r}")
    times: list[float] = []
    eyes: list = []
    targets: list = []
    for i, k in enumerate(d["keys"]):
        if not isinstance(k, dict):
            raise InputError(f"{where}: keys.{i} is not an object")
        for name in ("eye", "target"):
            v = k.get(name)
            if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) for x in v)):
                raise InputError(f"{where}: keys.{i}.{name} must be three numbers (metres), got {v!r}")
        if "frame" in k:
            t = k["frame"]
        elif "t" in k:
            t = k["t"] * fps if isinstance(k["t"], (int, float)) else None
        else:
            t = None
        if not isinstance(t, (int, float)) or not np.isfinite(t):
            raise InputError(f'{where}: keys.{i} needs a time: "t" (seconds) or "frame"')
        if times and t <= times[-1]:
            raise InputError(f"{where}: keys.{i}: times must increase")
        if np.allclose(k["eye"], k["target"]):
            raise InputError(f"{where}: keys.{i}: the eye is on its target")
        times.append(float(t))
        eyes.append(k["eye"])
        targets.append(k["target"])
    f = np.arange(n_frames, dtype=np.float64)
    e, g = np.asarray(eyes, np.float64), np.asarray(targets, np.float64)
    # One coordinate at a time: np.interp holds the end keys beyond the ends.
    eye = np.stack([np.interp(f, times, e[:, j]) for j in range(3)], 1)
    target = np.stack([np.interp(f, times, g[:, j]) for j in range(3)], 1)
    return eye, target, float(fovy)


def resolve_camera(camera, centroids: np.ndarray, bounds: np.ndarray, *, aspect: float, fps: float, fovy: float = 35.0):
    """Eyes, targets and field of view for a camera option: a mode of :func:`camera_path` or
    the path of a JSON camera path (:func:`read_camera_path`).

    Parameters
    ----------
    camera : {"follow", "fixed", "orbit"} or path
        As ``--camera`` takes it.
    centroids, bounds
        As :func:`camera_path`.
    aspect : float
        Width over height of the image.
    fps : float
        Frames per second.
    fovy : float
        The field of view of the modes, degrees.

    Returns
    -------
    eyes, targets : (F, 3) float64
    fovy : float
        Degrees.
    """
    if camera in ("follow", "fixed", "orbit"):
        eyes, targets = camera_path(centroids, bounds, mode=camera, fovy=fovy, aspect=aspect, fps=fps)
        return eyes, targets, fovy
    return read_camera_path(camera, len(centroids), fps)
