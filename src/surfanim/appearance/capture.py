"""Multi-view capture data: C calibrated cameras and one image per camera per frame.

Stored with the database, per sequence, as derived data of that sequence (``capture-NAME``,
keyed by its content hash): ``images (C, F, H, W, 3) uint8`` chunked per image, the per-vertex
``visibility (F, C, V)`` from a depth test against each camera's depth map (what texturing
needs, computed once), the calibration and the captured frame indices as attributes.

A capture comes from the user (``read_views`` + ``attach_views``: per-camera images or videos
with their calibration) or from the built-in studio (``surfanim.studio.capture``, which renders
its textured sequences from a ring of cameras with a deliberate appearance drift).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from surfanim.appearance.cameras import Camera
from surfanim.errors import InputError


@dataclass
class Capture:
    """The multi-view capture of one sequence, as :func:`load_capture` reads it.

    Attributes
    ----------
    name : str
        The captured sequence.
    cameras : list of Camera
        The C calibrated cameras.
    frames : (F,) int
        The sequence frames captured, increasing.
    images : (C, F, H, W, 3) uint8 array-like
        One image per camera per captured frame: a zarr array in the store (read per view as
        it is asked for) or a numpy array.
    visibility : (F, C, V) bool
        Whether each vertex is seen by each camera in each captured frame.
    """

    name: str
    cameras: list[Camera]
    frames: np.ndarray  # (F,) indices into the sequence
    images: Any  # (C, F, H, W, 3) uint8 array-like (zarr or numpy)
    visibility: np.ndarray  # (F, C, V) bool

    def frame_index(self, frame: int) -> int:
        """Position in :attr:`frames` of the captured frame nearest sequence frame ``frame``.

        Parameters
        ----------
        frame : int
            A frame of the sequence.

        Returns
        -------
        int
            Index into the capture's F axis (the first one on a tie).
        """
        return int(np.argmin(np.abs(self.frames - frame)))

    def views(self, frame: int) -> tuple[np.ndarray, np.ndarray, int]:
        """The captured views nearest sequence frame ``frame``.

        Parameters
        ----------
        frame : int
            As :meth:`frame_index`.

        Returns
        -------
        images : (C, H, W, 3) uint8
            That captured frame's image in every camera (read from the store now).
        visibility : (C, V) bool
            Which vertices each camera sees in it.
        captured : int
            The sequence frame actually captured.
        """
        j = self.frame_index(frame)
        return np.asarray(self.images[:, j]), self.visibility[j], int(self.frames[j])


# Bump when the stored layout changes: older captures are then not read.
CAPTURE_FORMAT = 1


def _key(store, name: str) -> tuple[str, dict[str, Any], list[str], int]:
    # A capture belongs to one state of its sequence: re-ingesting the sequence orphans it.
    return f"capture-{name}", {}, [store.hash_of(name)], CAPTURE_FORMAT


def write_capture(
    store, name: str, cameras: list[Camera], frames, images: np.ndarray, visibility: np.ndarray, *, source: str
) -> None:
    """Store a capture of sequence ``name``, replacing any earlier one.

    Parameters
    ----------
    store : Store
        Holds sequence ``name``.
    name : str
        The captured sequence.
    cameras : list of Camera
        The C calibrated cameras.
    frames : (F,) int
        The sequence frames captured, in order.
    images : (C, F, H, W, 3) uint8
        One image per camera per captured frame.
    visibility : (F, C, V) bool
        Whether each vertex is seen by each camera in each captured frame.
    source : str
        Where the images came from (a path, or "studio"), kept as an attribute.

    Raises
    ------
    InputError
        When the arrays do not agree on C and F.
    UnknownSequenceError
        ``name`` is not a sequence of ``store``.
    """
    C, F = images.shape[:2]
    if len(cameras) != C or len(frames) != F or visibility.shape[:2] != (F, C):
        raise InputError(f"{name}: capture arrays do not match {C} cameras and {F} frames")

    def fill(g) -> None:
        g.attrs["cameras"] = [c.to_json() for c in cameras]
        g.attrs["frames"] = [int(f) for f in frames]
        g.attrs["source"] = source
        arr = g.create_array("images", shape=images.shape, dtype="uint8", chunks=(1, 1) + images.shape[2:])
        arr[...] = images
        g.create_array("visibility", data=np.packbits(visibility, axis=-1))
        g.attrs["vertices"] = int(visibility.shape[-1])

    kind, params, inputs, version = _key(store, name)
    store.stage(kind, params, inputs, version, fill, replace=True)


def load_capture(store, name: str) -> Capture | None:
    """The stored capture of sequence ``name``.

    Images stay in the store, read per view as they are asked for.

    Parameters
    ----------
    store, name : Store, str
        As :func:`write_capture`.

    Returns
    -------
    Capture or None
        None when the sequence has no capture, or has changed since it was captured.

    Raises
    ------
    UnknownSequenceError
        ``name`` is not a sequence of ``store``.
    """
    found = store.cached(*_key(store, name))
    if found is None:
        return None
    from surfanim.appearance.cameras import Camera

    cams = [
        Camera(
            c["name"],
            np.asarray(c["K"]),
            np.asarray(c["R"]),
            np.asarray(c["t"]),
            c["width"],
            c["height"],
            np.asarray(c.get("dist", [0.0] * 5)),
        )
        for c in found.attrs["cameras"]
    ]
    vis = np.unpackbits(np.asarray(found["visibility"][...]), axis=-1, count=int(found.attrs["vertices"])).astype(bool)
    return Capture(name, cams, np.asarray(found.attrs["frames"]), found["images"], vis)


def read_views(views: str | Path, cameras: list[Camera], n_frames: int, *, where: str = "") -> np.ndarray:
    """Multi-view images from a folder holding, per calibrated camera, its images or its video.

    Per camera (by name) a folder ``CAMERA/`` of images (.png, .jpg, .jpeg, .tif, .tiff, .bmp;
    frame order = sorted file names) or a video ``CAMERA.mp4`` (.mov, .avi, .mkv); the folder
    wins where there are both. One image per frame; grey images become RGB, alpha is dropped.
    Everything is checked before anything is returned.

    Parameters
    ----------
    views : str or Path
        The folder.
    cameras : list of Camera
        The C calibrated cameras, at least one, all of one image size.
    n_frames : int
        F, the frames of the sequence the views are of.
    where : str
        Appended to the frame-count message (such as ``" of walk"``).

    Returns
    -------
    (C, F, H, W, 3) uint8
        The images, in the order of ``cameras``; H and W the cameras' image size.

    Raises
    ------
    InputError
        ``views`` is not a folder; the cameras differ in image size; a camera has neither a
        folder nor a video; a folder holds another number of images than ``n_frames``; an
        image or video frame cannot be read or is not the camera's size.
    """
    import imageio.v3 as iio

    views = Path(views)
    if not views.is_dir():
        raise InputError(f"{views}: not a folder of per-camera images or videos")
    h, w = cameras[0].height, cameras[0].width
    images = np.zeros((len(cameras), n_frames, h, w, 3), np.uint8)
    for c, cam in enumerate(cameras):
        if (cam.width, cam.height) != (w, h):
            raise InputError(
                f"camera {cam.name} is {cam.width}x{cam.height}, camera {cameras[0].name} {w}x{h}: "
                "one image size for all cameras expected"
            )
        folder = views / cam.name
        video = next(
            (views / f"{cam.name}{e}" for e in (".mp4", ".mov", ".avi", ".mkv") if (views / f"{cam.name}{e}").exists()),
            None,
        )
        if folder.is_dir():
            files = sorted(
                p for p in folder.iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")
            )
            if len(files) != n_frames:
                raise InputError(f"{folder}: {len(files)} images for the {n_frames} frames{where}")
            frames_c: list[tuple[Path, int | None]] = [(p, None) for p in files]
        elif video is not None:
            frames_c = [(video, i) for i in range(n_frames)]
        else:
            raise InputError(
                f"{views}: no folder or video for camera {cam.name!r} (expected {cam.name}/ or {cam.name}.mp4)"
            )
        for f, (path, index) in enumerate(frames_c):
            try:
                im = np.asarray(iio.imread(path, index=index) if index is not None else iio.imread(path))
            except (OSError, ValueError, IndexError, StopIteration) as exc:
                raise InputError(f"{path}: frame {f} cannot be read ({type(exc).__name__}: {exc})") from None
            if im.ndim == 2:
                im = np.repeat(im[..., None], 3, axis=2)
            if im.shape[:2] != (h, w):
                raise InputError(
                    f"{path}: frame {f} is {im.shape[1]}x{im.shape[0]}, camera {cam.name} is calibrated for {w}x{h}"
                )
            images[c, f] = im[..., :3]
    return images


def attach_views(store, name: str, cameras: list[Camera], images: np.ndarray, *, source: str, progress=None) -> Capture:
    """Store user multi-view images of sequence ``name``, with per-vertex visibility.

    Visibility comes from the sequence's own geometry: a depth test against each camera's
    depth map of the stored mesh (:func:`surfanim.appearance.fvv.vertex_visibility`). Any
    earlier capture of the sequence is replaced.

    Parameters
    ----------
    store : Store
        Holds sequence ``name``.
    name : str
        The sequence, 4D video (one connectivity).
    cameras : list of Camera
        The C calibrated cameras.
    images : (C, F, H, W, 3) uint8
        One image per camera per frame of the sequence (:func:`read_views`).
    source : str
        Where the images came from, kept as an attribute.
    progress : callable, optional
        ``progress(done, total)`` after each frame's visibility.

    Returns
    -------
    Capture
        The stored capture, read back.

    Raises
    ------
    InputError
        The sequence is not 4D video, or ``images`` does not match the cameras and frames.
    UnknownSequenceError
        ``name`` is not a sequence of ``store``.
    StoreError
        The sequence cannot be read.
    RenderError
        No OpenGL context for the depth maps.
    """
    from surfanim.appearance.fvv import vertex_visibility
    from surfanim.appearance.views import ViewRenderer

    seq = store.load_sequence(name)
    if not seq.consistent_topology:
        raise InputError(f"{name}: multi-view texturing needs 4D video (one connectivity)")
    F = seq.n_frames
    renderer = ViewRenderer()
    try:
        vis = np.zeros((F, len(cameras), seq.n_vertices), bool)
        for f in range(F):
            depths = np.stack([renderer.positions(seq.vertices[f], seq.faces, cam)[1] for cam in cameras])
            vis[f] = vertex_visibility(seq.vertices[f], cameras, depths)
            if progress is not None:
                progress(f + 1, F)
    finally:
        renderer.release()
    write_capture(store, name, cameras, np.arange(F), images, vis, source=source)
    capture = load_capture(store, name)
    assert capture is not None  # just written
    return capture
