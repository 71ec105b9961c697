"""Calibrated cameras, OpenCV conventions: a world point X maps to camera coordinates
x = R X + t (the camera looks down +z, image y points down) and to pixel K x / x_z, pixel
centres at integer coordinates, (0, 0) the centre of the top-left pixel.

Calibration files are JSON::

    {"cameras": [{"name": "cam00", "width": 512, "height": 512,
                  "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]],
                  "R": [[...], [...], [...]], "t": [tx, ty, tz],
                  "dist": [k1, k2, p1, p2, k3]}]}       # dist optional (zero)

in metres, the world y up like everything else in surfanim.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from surfanim.errors import InputError


@dataclass
class Camera:
    """A calibrated pinhole camera, OpenCV conventions (see the module docstring).

    Attributes
    ----------
    name : str
        Unique within a rig; names the camera's images in a views folder.
    K : (3, 3) float64
        Intrinsics, in pixels: focal lengths ``fx, fy``, skew ``K[0, 1]``, principal point
        ``cx, cy``.
    R : (3, 3) float64
        World-to-camera rotation.
    t : (3,) float64
        World-to-camera translation, metres (the camera sits at ``-R^T t``).
    width, height : int
        Image size, pixels.
    dist : (5,) float64
        Lens distortion ``k1, k2, p1, p2, k3`` (OpenCV); zero by default.
    """

    name: str
    K: np.ndarray  # (3, 3)
    R: np.ndarray  # (3, 3) world -> camera rotation
    t: np.ndarray  # (3,)
    width: int
    height: int
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))

    @property
    def centre(self) -> np.ndarray:
        """The camera's position in the world, -R^T t."""
        return -self.R.T @ self.t

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """Camera coordinates ``R X + t`` of world points.

        Parameters
        ----------
        points : (N, 3) float
            World points, metres.

        Returns
        -------
        (N, 3) float64
            The points in camera coordinates (x right, y down, z forward), metres.
        """
        return np.asarray(points, np.float64) @ self.R.T + self.t

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points into the image; lens distortion applied when the camera has any.

        Parameters
        ----------
        points : (N, 3) float
            As :meth:`to_camera`.

        Returns
        -------
        uv : (N, 2) float64
            Pixel coordinates (x right, y down; pixel centres at integers).
        depth : (N,) float64
            Camera z, metres; not positive behind the camera (where ``uv`` is meaningless).
        """
        x = self.to_camera(points)
        z = x[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = x[:, 0] / z, x[:, 1] / z
        if np.any(self.dist):
            k1, k2, p1, p2, k3 = (list(self.dist) + [0.0] * 5)[:5]
            r2 = a * a + b * b
            radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2**3
            a, b = (
                a * radial + 2 * p1 * a * b + p2 * (r2 + 2 * a * a),
                b * radial + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b,
            )
        uv = np.stack([self.K[0, 0] * a + self.K[0, 1] * b + self.K[0, 2], self.K[1, 1] * b + self.K[1, 2]], axis=1)
        return uv, z

    def gl_projection(self, near: float = 0.05, far: float = 100.0) -> np.ndarray:
        """OpenGL clip matrix (world -> clip) rendering exactly this camera's pinhole image.

        Row 0 of the image is at the top once the framebuffer is read bottom-up and flipped.
        Lens distortion is not modelled.

        Parameters
        ----------
        near, far : float
            Clipping distances along the camera's z, metres.

        Returns
        -------
        (4, 4) float64
            Row-major clip matrix.
        """
        fx, fy, cx, cy, s = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2], self.K[0, 1]
        w, h = self.width, self.height
        # Camera coordinates (OpenCV) to GL eye coordinates: flip y and z.
        flip = np.diag([1.0, -1.0, -1.0, 1.0])
        view = np.eye(4)
        view[:3, :3], view[:3, 3] = self.R, self.t
        # Pixel centre (0, 0) is at NDC -1 + 1/w: the half-pixel offsets below.
        proj = np.array(
            [
                [2 * fx / w, -2 * s / w, 1 - 2 * (cx + 0.5) / w, 0.0],
                [0.0, 2 * fy / h, 2 * (cy + 0.5) / h - 1, 0.0],
                [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
                [0.0, 0.0, -1.0, 0.0],
            ]
        )
        return proj @ flip @ view

    def to_json(self) -> dict:
        """The camera as one entry of a calibration file's ``"cameras"`` list (plain lists)."""
        return {
            "name": self.name,
            "width": int(self.width),
            "height": int(self.height),
            "K": self.K.tolist(),
            "R": self.R.tolist(),
            "t": self.t.tolist(),
            "dist": np.asarray(self.dist).tolist(),
        }


def look_at_camera(name: str, eye, target, *, width: int, height: int, fovy_deg: float, up=(0.0, 1.0, 0.0)) -> Camera:
    """A pinhole camera at ``eye`` looking at ``target`` (square pixels, centred principal point).

    Parameters
    ----------
    name : str
        The camera's name.
    eye, target : (3,) float
        Camera position and the point it looks at, world coordinates, metres.
    width, height : int
        Image size, pixels.
    fovy_deg : float
        Vertical field of view, degrees.
    up : (3,) float
        World direction that appears up in the image; must not be parallel to the view.

    Returns
    -------
    Camera
        Without lens distortion.
    """
    eye, target, up = (np.asarray(v, np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)  # right: with y down and z forward, x = z cross (-y) ... = z x up
    x /= np.linalg.norm(x)
    y = np.cross(z, x)  # down
    R = np.stack([x, y, z])
    f = 0.5 * height / np.tan(np.radians(fovy_deg) / 2)
    K = np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])
    return Camera(name, K, R, -R @ eye, int(width), int(height))


def camera_ring(
    n: int = 8,
    *,
    radius: float = 3.6,
    height: float = 1.5,
    target=(0.0, 0.9, 0.0),
    width: int = 512,
    image_height: int = 512,
    fovy_deg: float = 40.0,
    centre=(0.0, 0.0),
) -> list[Camera]:
    """``n`` cameras evenly around a vertical axis, all looking at one point: the studio's rig.

    Parameters
    ----------
    n : int
        Number of cameras, at least 2; camera i sits at angle ``2 pi i / n`` about +y from +z.
    radius : float
        Distance of the cameras from the axis, metres.
    height : float
        Height of the cameras above the ground, metres.
    target : (3,) float
        The point looked at, metres; x and z relative to ``centre``, y absolute.
    width, image_height : int
        Image size, pixels.
    fovy_deg : float
        Vertical field of view, degrees.
    centre : (2,) float
        Ground position (x, z) of the axis, metres.

    Returns
    -------
    list of Camera
        Named ``cam00``, ``cam01``, ...

    Raises
    ------
    InputError
        Where ``n`` is less than 2.
    """
    if n < 2:
        raise InputError(f"a camera ring needs at least 2 cameras, got {n}")
    cams = []
    for i in range(n):
        a = 2 * np.pi * i / n
        eye = (centre[0] + radius * np.sin(a), height, centre[1] + radius * np.cos(a))
        tgt = (centre[0] + target[0], target[1], centre[1] + target[2])
        cams.append(look_at_camera(f"cam{i:02d}", eye, tgt, width=width, height=image_height, fovy_deg=fovy_deg))
    return cams


def convert_cameras(cameras: list[Camera], up: str = "y", scale: float = 1.0) -> list[Camera]:
    """Cameras calibrated in a source's world, moved into surfanim's (y up, metres) the way
    ``ingest --up/--scale`` moves the meshes.

    The meshes become X' = scale M X (M = ``up_axis_matrix(up)``). A camera's coordinates of a
    point, R X + t = R M^T X' / scale + t, project like their multiple by ``scale`` (a pinhole
    and its distortion see only x/z, y/z), so the same camera is R' = R M^T, t' = scale t, with
    K and the distortion unchanged.

    Parameters
    ----------
    cameras : list of Camera
        As calibrated, in the source's units and axes.
    up : {"x", "y", "z"}
        The source's up axis.
    scale : float
        What multiplies the source's coordinates to give metres.

    Returns
    -------
    list of Camera
        New cameras; the same images project the converted meshes where they projected the
        source's.
    """
    from surfanim.data.geometry import up_axis_matrix

    m = up_axis_matrix(up)
    return [
        Camera(c.name, c.K.copy(), c.R @ m.T, float(scale) * c.t, c.width, c.height, c.dist.copy()) for c in cameras
    ]


def write_calibration(path: str | Path, cameras: list[Camera]) -> None:
    """Write ``cameras`` to a calibration JSON (the format of the module docstring), atomically.

    Parameters
    ----------
    path : str or Path
        The file to write (replaced if it exists, only once the new one is complete).
    cameras : list of Camera
        The cameras, in order.
    """
    from surfanim.files import atomic_file

    with atomic_file(path) as tmp:
        tmp.write_text(json.dumps({"cameras": [c.to_json() for c in cameras]}, indent=1))


#: Plausible calibration values (docs/formats.md, "Calibration files"): past these a value is a
#: typo, a unit slip or a corrupt file, never a camera. Image sides in pixels; focal lengths in
#: pixels per pixel of the image's larger side (0.05: a 169-degree view, 100: a 0.6-degree one);
#: OpenCV's distortion terms k1, k2, p1, p2, k3 (the rational and thin-prism terms past them are
#: not modelled, so they must be zero).
MAX_IMAGE_SIDE = 16384
FOCAL_PER_SIDE = (0.05, 100.0)
MAX_DISTORTION = 100.0
MAX_DISTORTION_TERMS = 14
#: The least a camera must see of a sequence: its vertices in the image spanning this many pixels.
MIN_SEEN_PIXELS = 4.0


def _integer(value, where: str, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not float(value).is_integer():
        raise InputError(f"{where}: {name} must be a whole number of pixels, got {value!r}")
    if not 1 <= value <= MAX_IMAGE_SIDE:
        raise InputError(f"{where}: {name} {value:g} is outside 1-{MAX_IMAGE_SIDE} pixels")
    return int(value)


def check_camera(cam: Camera, where: str) -> None:
    """Refuse values no real camera has, in one line naming the camera and the value.

    Parameters
    ----------
    cam : Camera
        As read.
    where : str
        The camera, for the message (``"calib.json: camera 2 (cam02)"``).

    Raises
    ------
    InputError
        A value that is not finite; a K whose last row is not [0, 0, 1] or with a lower
        entry; focal lengths outside ``FOCAL_PER_SIDE`` of the larger image side; a principal
        point more than one image away from the image; a skew larger than the focal length;
        an R that is not a rotation; a distortion term past ``MAX_DISTORTION``, more than
        ``MAX_DISTORTION_TERMS`` terms, or non-zero terms past k3.
    """
    K, R, t, dist = cam.K, cam.R, cam.t, cam.dist
    for name, value in (("K", K), ("R", R), ("t", t), ("dist", dist)):
        if not np.isfinite(value).all():
            raise InputError(f"{where}: {name} holds a value that is not finite ({np.asarray(value).tolist()})")
    if np.abs(K[2] - [0.0, 0.0, 1.0]).max() > 1e-9 or abs(K[1, 0]) > 1e-9:
        raise InputError(f"{where}: K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got rows {K.tolist()}")
    side = max(cam.width, cam.height)
    lo, hi = FOCAL_PER_SIDE[0] * side, FOCAL_PER_SIDE[1] * side
    for name, f in (("fx", K[0, 0]), ("fy", K[1, 1])):
        if not lo <= f <= hi:
            raise InputError(
                f"{where}: focal length {name} = {f:.6g} pixels is outside {lo:g}-{hi:g} for a {cam.width}x{cam.height} "
                "image (a field of view of 0.6-169 degrees); K is in pixels"
            )
    for name, c, n in (("cx", K[0, 2], cam.width), ("cy", K[1, 2], cam.height)):
        if not -n <= c <= 2 * n:
            raise InputError(
                f"{where}: principal point {name} = {c:.6g} is more than one image from the {n}-pixel side"
            )
    if abs(K[0, 1]) > K[0, 0]:
        raise InputError(f"{where}: skew K[0][1] = {K[0, 1]:.6g} is larger than the focal length {K[0, 0]:.6g}")
    if abs(np.linalg.det(R) - 1) > 1e-3 or np.abs(R @ R.T - np.eye(3)).max() > 1e-3:
        raise InputError(f"{where}: R is not a rotation (det {np.linalg.det(R):.4f}); OpenCV world-to-camera expected")
    if dist.size > MAX_DISTORTION_TERMS:
        raise InputError(f"{where}: dist has {dist.size} terms; OpenCV's models have at most {MAX_DISTORTION_TERMS}")
    if np.abs(dist).max(initial=0.0) > MAX_DISTORTION:
        raise InputError(f"{where}: distortion term {np.abs(dist).max():.6g} is beyond {MAX_DISTORTION:g}: not a lens")
    if np.any(dist[5:]):
        raise InputError(
            f"{where}: dist terms past k1, k2, p1, p2, k3 (OpenCV's rational and thin-prism models) are not modelled; "
            "calibrate with the 5-term model"
        )


def check_cameras_see(cameras: list[Camera], seq, *, samples: int = 2000) -> None:
    """Refuse a camera that sees none of a sequence: its calibration does not belong to the
    meshes (another world, unit or up axis; a wrong R or t).

    A camera sees the sequence when its vertices, in some frame (up to 20 frames and
    ``samples`` vertices looked at), project inside its image in front of it, spanning at
    least ``MIN_SEEN_PIXELS``.

    Parameters
    ----------
    cameras : list of Camera
        In the meshes' world (after :func:`convert_cameras`).
    seq : MeshSequence
        One of the sequences the cameras filmed.
    samples : int
        Vertices per frame looked at.

    Raises
    ------
    InputError
        Naming the camera, the sequence and where the mesh lands.
    """
    frames = np.unique(np.linspace(0, seq.n_frames - 1, min(seq.n_frames, 20)).round().astype(int))
    for cam in cameras:
        seen = False
        for f in frames:
            v = np.asarray(seq.frame(int(f))[0], np.float64)
            v = v[:: max(1, len(v) // samples)]
            with np.errstate(all="ignore"):
                uv, z = cam.project(v)
            inside = (z > 0) & (uv[:, 0] >= -0.5) & (uv[:, 0] < cam.width - 0.5)
            inside &= (uv[:, 1] >= -0.5) & (uv[:, 1] < cam.height - 0.5)
            # A few pixels at least: a camera 1e300 m away sees every vertex at its centre.
            if inside.sum() > 1 and np.ptp(uv[inside], axis=0).max() >= MIN_SEEN_PIXELS:
                seen = True
                break
        if not seen:
            with np.errstate(all="ignore"):
                uv, z = cam.project(np.asarray(seq.bounds().mean(axis=0), np.float64)[None])
            where = "behind it" if not z[0] > 0 else f"at pixel ({uv[0, 0]:.4g}, {uv[0, 1]:.4g}), {z[0]:.3g} m away"
            raise InputError(
                f"camera {cam.name} sees none of {seq.name} (its centre lands {where}; the image is "
                f"{cam.width}x{cam.height}): the calibration is not of these meshes; check R, t and --up/--scale"
            )


def read_calibration(path: str | Path) -> list[Camera]:
    """Cameras from a calibration JSON (see the module docstring); one clear line on any problem.

    Parameters
    ----------
    path : str or Path
        The calibration file.

    Returns
    -------
    list of Camera
        In file order; unnamed cameras are called ``camNN`` by position.

    Raises
    ------
    InputError
        Where the file cannot be read or parsed, has no ``"cameras"`` list, or a camera lacks
        a field, has a non-3x3 ``K`` or ``R``, an image side that is not a whole number in
        1-``MAX_IMAGE_SIDE``, or a value :func:`check_camera` refuses; or where two cameras
        share a name.
    """
    from surfanim.jsonfile import read_json

    path = Path(path)
    data = read_json(path, "calibration")
    cams = data.get("cameras") if isinstance(data, dict) else None
    if not isinstance(cams, list) or not cams:
        raise InputError(f'{path}: expected {{"cameras": [{{"name", "width", "height", "K", "R", "t"}}, ...]}}')
    out = []
    for i, c in enumerate(cams):
        where = f"{path}: camera {i} ({c.get('name', '?') if isinstance(c, dict) else '?'})"
        try:
            K = np.asarray(c["K"], np.float64)
            R = np.asarray(c["R"], np.float64)
            t = np.asarray(c["t"], np.float64).reshape(3)
            w, h = _integer(c["width"], where, "width"), _integer(c["height"], where, "height")
            dist = np.asarray(c.get("dist", [0.0] * 5), np.float64).reshape(-1)
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(
                f"{where}: {exc.__class__.__name__} {exc}: needs K (3x3), R (3x3), t (3), width, height"
            ) from None
        if K.shape != (3, 3) or R.shape != (3, 3):
            raise InputError(f"{where}: K and R must be 3x3 matrices")
        cam = Camera(str(c.get("name", f"cam{i:02d}")), K, R, t, w, h, dist)
        check_camera(cam, where)
        out.append(cam)
    names = [c.name for c in out]
    if len(set(names)) != len(names):
        raise InputError(f"{path}: camera names must be unique")
    return out
