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
    return _key_of(name, store.hash_of(name))


def _key_of(name: str, sequence_hash: str) -> tuple[str, dict[str, Any], list[str], int]:
    # A capture belongs to one state of its sequence: re-ingesting the sequence orphans it.
    return f"capture-{name}", {}, [sequence_hash], CAPTURE_FORMAT


def write_capture(
    store, name: str, cameras: list[Camera], frames, images, visibility: np.ndarray, *, source: str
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
    images : (C, F, H, W, 3) uint8 or ViewFiles
        One image per camera per captured frame, or the files they are read from one at a
        time (a decoding error then leaves no capture).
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
    kind, params, inputs, version = _key(store, name)
    store.stage(kind, params, inputs, version, _filler(name, cameras, frames, images, visibility, source), replace=True)


def _filler(name: str, cameras: list[Camera], frames, images, visibility: np.ndarray, source: str):
    """The stage's ``compute(group)`` writing one capture (see :func:`write_capture`)."""
    if isinstance(images, ViewFiles):
        shape = (len(images.cameras), images.n_frames, images.cameras[0].height, images.cameras[0].width, 3)
    else:
        shape = images.shape
    C, F = shape[:2]
    if len(cameras) != C or len(frames) != F or visibility.shape[:2] != (F, C):
        raise InputError(f"{name}: capture arrays do not match {C} cameras and {F} frames")

    def fill(g) -> None:
        g.attrs["cameras"] = [c.to_json() for c in cameras]
        g.attrs["frames"] = [int(f) for f in frames]
        g.attrs["source"] = source
        arr = g.create_array("images", shape=shape, dtype="uint8", chunks=(1, 1) + tuple(shape[2:]))
        if isinstance(images, ViewFiles):  # one image at a time: memory does not grow with F
            for c, f, im in images.images():
                arr[c, f] = im
        else:
            arr[...] = images
        g.create_array("visibility", data=np.packbits(visibility, axis=-1))
        g.attrs["vertices"] = int(visibility.shape[-1])

    return fill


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


#: Image files a camera folder may hold, and the videos a camera may be given as.
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")
VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv")


@dataclass
class ViewFiles:
    """Where each camera's images of one sequence are, checked but not yet decoded.

    Attributes
    ----------
    folder : Path
        The sequence's views folder.
    cameras : list of Camera
        The C calibrated cameras, one image size.
    n_frames : int
        F, one image per camera per frame.
    files : list of list of Path or Path
        Per camera its sorted image files, or its video.
    progress : callable, optional
        ``progress()`` after each image read.
    """

    folder: Path
    cameras: list[Camera]
    n_frames: int
    files: list
    progress: Any = None

    def images(self):
        """``(camera, frame, image (H, W, 3) uint8)`` one image at a time (a video is decoded
        once, in order), each checked against its camera's size.

        Raises
        ------
        InputError
            An image or video frame cannot be read or is not the camera's size, or a video
            ends early.
        """
        for c, (cam, where) in enumerate(zip(self.cameras, self.files, strict=True)):
            stream = None if isinstance(where, list) else _video_frames(where)  # decoded once, in order
            try:
                for f in range(self.n_frames):
                    path = where[f] if stream is None else where
                    try:
                        im = _read_image(path, cam) if stream is None else next(stream)
                    except StopIteration:
                        raise InputError(
                            f"{path}: the video ends at frame {f}, {self.n_frames} frames expected"
                        ) from None
                    except Exception as exc:  # noqa: BLE001 - any decoder's failure on a user file is one line
                        raise InputError(
                            f"{path}: frame {f} cannot be read as an image ({type(exc).__name__}: {exc})"
                        ) from None
                    if im.shape[:2] != (cam.height, cam.width):
                        raise InputError(
                            f"{path}: frame {f} is {im.shape[1]}x{im.shape[0]}, camera {cam.name} is calibrated for "
                            f"{cam.width}x{cam.height}"
                        )
                    yield c, f, im
                    if self.progress is not None:
                        self.progress()
                if stream is not None and next(stream, None) is not None:
                    raise InputError(f"{where}: the video has more than the {self.n_frames} frames of its sequence")
            finally:
                if stream is not None:
                    stream.close()  # the decoder, even when the video has frames to spare


def _read_image(path: Path, cam: Camera) -> np.ndarray:
    """One view image as (H, W, 3) uint8: grey becomes RGB, alpha is dropped, 16 bits keep
    their top 8, palettes and other modes are converted. An image of another size than the
    camera's is returned undecoded-size-checked (its header is read, its pixels are not)."""
    from PIL import Image

    with Image.open(path) as im:  # closed on any failure: a decoder must not leak the file
        if im.size != (cam.width, cam.height):
            return np.zeros((im.size[1], im.size[0], 3), np.uint8)  # the caller names the size
        im.load()
        if im.mode.startswith("I;16"):
            a = (np.asarray(im).astype(np.uint16) >> 8).astype(np.uint8)
        elif im.mode in ("L", "RGB"):
            a = np.asarray(im)
        else:
            a = np.asarray(im.convert("RGB"))
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    return np.ascontiguousarray(a[..., :3])


def _ffmpeg(path: Path) -> str:
    try:
        import imageio_ffmpeg
    except ImportError:
        raise InputError(f"{path}: reading videos needs the 'render' extra: pip install 'surfanim[render]'") from None
    return imageio_ffmpeg.get_ffmpeg_exe()


def _video_size(path: Path) -> tuple[int, int]:
    """(width, height) of a video's first video stream, as ffmpeg reports it."""
    import re
    import subprocess

    info = subprocess.run([_ffmpeg(path), "-hide_banner", "-i", str(path)], capture_output=True, text=True).stderr
    found = re.search(r"Stream #.*Video:.*?(\d{2,5})x(\d{2,5})", info)
    if found is None:
        raise InputError(f"{path}: not a readable video (ffmpeg finds no video stream)")
    return int(found.group(1)), int(found.group(2))


def _video_frames(path: Path):
    """The frames of a video as (H, W, 3) uint8, decoded by ffmpeg in one pass.

    A generator over ffmpeg's raw output; closing it (as :meth:`ViewFiles.images` does, also
    when frames are left) stops ffmpeg and closes its pipe.
    """
    import subprocess

    w, h = _video_size(path)
    cmd = [_ffmpeg(path), "-loglevel", "error", "-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    assert proc.stdout is not None  # piped above
    size = w * h * 3
    try:
        while True:
            raw = proc.stdout.read(size)
            if len(raw) < size:
                return
            yield np.frombuffer(raw, np.uint8).reshape(h, w, 3)
    finally:
        proc.stdout.close()
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def find_views(views: str | Path, cameras: list[Camera], n_frames: int, *, where: str = "") -> ViewFiles:
    """The per-camera images or videos of one sequence, checked without decoding them.

    Per camera (by name) a folder ``CAMERA/`` of images (.png, .jpg, .jpeg, .tif, .tiff, .bmp;
    frame order = sorted file names) or a video ``CAMERA.mp4`` (.mov, .avi, .mkv); the folder
    is refused where there are both. One image per frame; grey images become RGB, alpha is dropped.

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
    ViewFiles

    Raises
    ------
    InputError
        ``views`` is not a folder; the cameras differ in image size; a camera has neither a
        folder nor a video; a folder holds another number of images than ``n_frames``, or a
        video fewer frames (where its container says).
    """
    views = Path(views)
    if not views.is_dir():
        raise InputError(f"{views}: not a folder of per-camera images or videos")
    h, w = cameras[0].height, cameras[0].width
    files: list = []
    for cam in cameras:
        if (cam.width, cam.height) != (w, h):
            raise InputError(
                f"camera {cam.name} is {cam.width}x{cam.height}, camera {cameras[0].name} {w}x{h}: "
                "one image size for all cameras expected"
            )
        folder = views / cam.name
        video = next((views / f"{cam.name}{e}" for e in VIDEO_SUFFIXES if (views / f"{cam.name}{e}").exists()), None)
        if folder.is_dir() and video is not None:
            raise InputError(
                f"{views}: camera {cam.name!r} has both a folder {cam.name}/ and a video {video.name}; keep one"
            )
        if folder.is_dir():
            found = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if len(found) != n_frames:
                raise InputError(f"{folder}: {len(found)} images for the {n_frames} frames{where}")
            files.append(found)
        elif video is not None:
            _check_video_length(video, n_frames, where)
            files.append(video)
        else:
            raise InputError(
                f"{views}: no folder or video for camera {cam.name!r} (expected {cam.name}/ or {cam.name}.mp4)"
            )
    return ViewFiles(views, list(cameras), n_frames, files)


def _check_video_length(video: Path, n_frames: int, where: str) -> None:
    """Refuse a video its container says is shorter than the sequence (before anything is
    decoded); where the container does not say, decoding checks it."""
    import imageio_ffmpeg

    _ffmpeg(video)  # the 'render' extra, or a clear line
    try:
        count, _ = imageio_ffmpeg.count_frames_and_secs(str(video))
    except (OSError, RuntimeError) as exc:
        # imageio-ffmpeg puts ffmpeg's whole output in the message (its banner, 15-23 lines):
        # the last line is ffmpeg's reason.
        reason = next((line.strip() for line in reversed(str(exc).splitlines()) if line.strip()), type(exc).__name__)
        raise InputError(f"{video}: not a readable video (ffmpeg: {reason})") from None
    if count > 0 and count != n_frames:
        raise InputError(f"{video}: {count} frames for the {n_frames} frames{where}")


def read_views(views: str | Path, cameras: list[Camera], n_frames: int, *, where: str = "") -> np.ndarray:
    """Multi-view images of one sequence, all in memory (:func:`find_views`, then decoded).

    For large captures use :func:`find_views` and :func:`attach_views`, which stream the
    images into the store one at a time.

    Parameters
    ----------
    views, cameras, n_frames, where
        As :func:`find_views`.

    Returns
    -------
    (C, F, H, W, 3) uint8
        The images, in the order of ``cameras``.

    Raises
    ------
    InputError
        As :func:`find_views` and :meth:`ViewFiles.images`.
    """
    found = find_views(views, cameras, n_frames, where=where)
    images = np.zeros((len(cameras), n_frames, cameras[0].height, cameras[0].width, 3), np.uint8)
    for c, f, im in found.images():
        images[c, f] = im
    return images


def attach_views(store, name: str, cameras: list[Camera], images, *, source: str, progress=None) -> Capture:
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
    images : (C, F, H, W, 3) uint8 or ViewFiles
        One image per camera per frame of the sequence (:func:`read_views`), or its files
        (:func:`find_views`), streamed into the store one image at a time.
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
    w = views_write(store.load_sequence(name), cameras, images, source=source, progress=progress)
    store.stage(w.kind, w.params, w.inputs, w.version, w.compute, replace=True)
    capture = load_capture(store, name)
    assert capture is not None  # just written
    return capture


def views_write(seq, cameras: list[Camera], images, *, source: str, progress=None):
    """The capture of ``seq`` from user views, ready to commit with or after the sequence.

    The visibility is computed now (a depth test of each frame against each camera); the
    images are read when the result is filled, so a file that cannot be decoded then writes
    nothing. :func:`surfanim.io.ingest.ingest` commits it in one step with the sequence
    (all or nothing), :func:`attach_views` onto a stored sequence.

    Parameters
    ----------
    seq : MeshSequence
        The sequence, 4D video.
    cameras, images, source, progress
        As :func:`attach_views`.

    Returns
    -------
    DerivedWrite
        For :meth:`Store.write_sequences` (``derived=``) or :meth:`Store.stage`.

    Raises
    ------
    InputError
        The sequence is not 4D video.
    RenderError
        No OpenGL context for the depth maps.
    """
    from surfanim.appearance.fvv import vertex_visibility
    from surfanim.appearance.views import ViewRenderer
    from surfanim.data.hashing import sequence_hash
    from surfanim.data.store import DerivedWrite

    if not seq.consistent_topology:
        raise InputError(f"{seq.name}: multi-view texturing needs 4D video (one connectivity)")
    F = seq.n_frames
    renderer = ViewRenderer()
    try:
        vis = np.zeros((F, len(cameras), seq.n_vertices), bool)
        for f in range(F):
            depths = renderer.views(seq.vertices[f], seq.faces, cameras, images=False)[1]
            vis[f] = vertex_visibility(seq.vertices[f], cameras, depths)
            if progress is not None:
                progress(f + 1, F)
    finally:
        renderer.release()
    kind, params, inputs, version = _key_of(seq.name, sequence_hash(seq))
    return DerivedWrite(kind, params, inputs, version, _filler(seq.name, cameras, np.arange(F), images, vis, source))
