"""Multi-view capture data: C calibrated cameras and one image per camera per frame.

Stored with the database, per sequence, as derived data of that sequence (``capture-NAME``,
keyed by its content hash): ``images (C, F, H, W, 3) uint8`` chunked per image, the per-vertex
``visibility (F, C, V)`` from a depth test against each camera's depth map (what texturing
needs, computed once), the calibration and the captured frame indices as attributes.

The studio captures its own sequences (``studio_capture``) from a ring of cameras around each
motion's path. Like a real reconstruction, whose tracked surface drifts against the cloth it
follows, each studio sequence's appearance is offset from its vertices by a smooth,
sequence-specific field in texture space (``drift``): the same surface point carries slightly
different texture in a walk and a run. Blending two sequences' appearance by vertex
correspondence alone then ghosts; 4D Video Textures' optical-flow alignment removes it. The
studio knows the fields, so the exact appearance of any blend (the offset blended by the
weights) is ground truth.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from surfanim.appearance.cameras import Camera, camera_ring
from surfanim.errors import InputError

#: Texture-space amplitude of the studio's appearance drift (fraction of the texture).
DRIFT_AMPLITUDE = 0.004


@dataclass
class Capture:
    name: str
    cameras: list[Camera]
    frames: np.ndarray  # (F,) indices into the sequence
    images: object  # (C, F, H, W, 3) uint8 array-like (zarr or numpy)
    visibility: np.ndarray  # (F, C, V) bool

    def frame_index(self, frame: int) -> int:
        """Position of sequence frame ``frame`` in the capture (the nearest captured one)."""
        return int(np.argmin(np.abs(self.frames - frame)))

    def views(self, frame: int) -> tuple[np.ndarray, np.ndarray, int]:
        """(images (C, H, W, 3), visibility (C, V), captured frame) nearest ``frame``."""
        j = self.frame_index(frame)
        return np.asarray(self.images[:, j]), self.visibility[j], int(self.frames[j])


def drift(name: str, uv: np.ndarray, amplitude: float = DRIFT_AMPLITUDE) -> np.ndarray:
    """The studio's appearance offset of sequence ``name`` at texture coordinates ``uv (N, 2)``:
    a smooth field with a phase from the name, so every sequence drifts its own way."""
    h = hashlib.sha256(name.encode()).digest()
    p, q = (h[0] / 255.0) * 2 * np.pi, (h[1] / 255.0) * 2 * np.pi
    u, v = uv[:, 0], uv[:, 1]
    return amplitude * np.stack([np.sin(2 * np.pi * 3 * v + p), np.cos(2 * np.pi * 2 * u + q)], axis=1).astype(np.float32)


def capture_rig(vertices: np.ndarray, *, cameras: int = 8, size: int = 512) -> list[Camera]:
    """A ring of cameras around the capture volume (the ground extent of ``vertices``, all
    the frames to capture), 1.6 m outside it, with a field of view that keeps the performer in
    every image wherever in the volume they are."""
    ground = vertices[..., [0, 2]].reshape(-1, 2)
    lo, hi = ground.min(0), ground.max(0)
    centre = (lo + hi) / 2
    extent = float(np.linalg.norm(hi - lo)) / 2 + 0.4
    top = float(vertices[..., 1].max())
    radius = extent + 1.6
    near = radius - extent  # the closest the performer comes to a camera
    fov = float(np.clip(2 * np.degrees(np.arctan(max(0.58 * top, 0.8 * extent) / near)), 30.0, 80.0))
    return camera_ring(cameras, radius=radius, height=0.55 * top + 0.3, target=(0.0, 0.5 * top, 0.0),
                       width=size, image_height=size, fovy_deg=fov, centre=tuple(centre))


def render_capture(seq, cameras: list[Camera], renderer, *, frames=None, uv_offset: np.ndarray | None = None,
                   progress=None) -> tuple[np.ndarray, np.ndarray]:
    """Images ``(C, F, H, W, 3)`` and per-vertex visibility ``(F, C, V)`` of ``seq``'s frames
    (default all) seen by ``cameras``; ``uv_offset (U, 2)`` moves the texture coordinates."""
    from surfanim.appearance.fvv import vertex_visibility

    if not seq.consistent_topology or seq.texture is None or seq.uv is None:
        raise InputError(f"{seq.name}: the studio capture renders textured 4D video (one connectivity, uv and texture)")
    frames = np.arange(seq.n_frames) if frames is None else np.asarray(frames, int)
    uv = seq.uv if uv_offset is None else seq.uv + uv_offset
    renderer.set_texture(seq.texture)
    C, F = len(cameras), len(frames)
    images = np.zeros((C, F, cameras[0].height, cameras[0].width, 3), np.uint8)
    vis = np.zeros((F, C, seq.n_vertices), bool)
    for j, f in enumerate(frames):
        v = seq.vertices[f]
        depths = []
        for c, cam in enumerate(cameras):
            images[c, j] = renderer.image(v, seq.faces, cam, uv=uv, uv_faces=seq.uv_faces)[0]
            depths.append(renderer.positions(v, seq.faces, cam)[1])
        vis[j] = vertex_visibility(v, cameras, np.stack(depths))
        if progress is not None:
            progress(j + 1, F)
    return images, vis


def _key(store, name: str):
    return f"capture-{name}", {"format": 1}, [store.hash_of(name)]


def write_capture(store, name: str, cameras: list[Camera], frames, images: np.ndarray, visibility: np.ndarray,
                  *, source: str) -> None:
    """Store a capture of sequence ``name`` (replacing any earlier one)."""
    C, F = images.shape[:2]
    if len(cameras) != C or len(frames) != F or visibility.shape[:2] != (F, C):
        raise InputError(f"{name}: capture arrays do not match {C} cameras and {F} frames")
    with store.write_derived(*_key(store, name)) as g:
        g.attrs["cameras"] = [c.to_json() for c in cameras]
        g.attrs["frames"] = [int(f) for f in frames]
        g.attrs["source"] = source
        arr = g.create_array("images", shape=images.shape, dtype="uint8", chunks=(1, 1) + images.shape[2:])
        arr[...] = images
        g.create_array("visibility", data=np.packbits(visibility, axis=-1))
        g.attrs["vertices"] = int(visibility.shape[-1])


def load_capture(store, name: str) -> Capture | None:
    found = store.find_derived(*_key(store, name))
    if found is None:
        return None
    from surfanim.appearance.cameras import Camera

    cams = [Camera(c["name"], np.asarray(c["K"]), np.asarray(c["R"]), np.asarray(c["t"]), c["width"], c["height"],
                   np.asarray(c.get("dist", [0.0] * 5))) for c in found.attrs["cameras"]]
    vis = np.unpackbits(np.asarray(found["visibility"][...]), axis=-1, count=int(found.attrs["vertices"])).astype(bool)
    return Capture(name, cams, np.asarray(found.attrs["frames"]), found["images"], vis)


def studio_capture(store, names: list[str], *, cameras: int = 8, size: int = 512, frames: dict | None = None,
                   drift_amplitude: float = DRIFT_AMPLITUDE, sequences: dict | None = None, bar=None,
                   log=None) -> dict:
    """Render and store the studio capture of sequences ``names`` (their appearance drifted by
    ``drift_amplitude``); ``frames``: per name the frame indices to capture (default all);
    ``sequences``: those already loaded from the store. Returns name -> Capture."""
    from surfanim.appearance.views import ViewRenderer

    if bar is None:
        from surfanim.progress import bar
    renderer = ViewRenderer()
    out = {}
    try:
        for name in names:
            seq = sequences[name] if sequences and name in sequences else store.load_sequence(name)
            chosen = None if frames is None or name not in frames else frames[name]
            rig = capture_rig(seq.vertices if chosen is None else seq.vertices[np.asarray(chosen, int)], cameras=cameras,
                              size=size)
            offset = drift(name, seq.uv, drift_amplitude)
            with bar(None, f"capture {name}", unit="frame") as step:
                images, vis = render_capture(seq, rig, renderer, frames=chosen, uv_offset=offset, progress=step)
            idx = np.arange(seq.n_frames) if chosen is None else np.asarray(chosen, int)
            write_capture(store, name, rig, idx, images, vis, source="surfanim studio (appearance drift "
                          f"{drift_amplitude} of the texture)")
            out[name] = load_capture(store, name)
            if log:
                log(f"captured {name}: {len(rig)} cameras x {len(idx)} frames at {size}x{size}")
    finally:
        renderer.release()
    return out


def read_views(views: str | Path, cameras: list[Camera], n_frames: int, *, where: str = "") -> np.ndarray:
    """Images ``(C, F, H, W, 3) uint8`` from ``views``: per calibrated camera (by name) a folder
    of images (frame order = sorted file names) or a video ``CAMERA.mp4`` (.mov, .avi, .mkv);
    one image per frame. Everything is checked before anything is returned."""
    import imageio.v3 as iio

    views = Path(views)
    if not views.is_dir():
        raise InputError(f"{views}: not a folder of per-camera images or videos")
    h, w = cameras[0].height, cameras[0].width
    images = np.zeros((len(cameras), n_frames, h, w, 3), np.uint8)
    for c, cam in enumerate(cameras):
        if (cam.width, cam.height) != (w, h):
            raise InputError(f"camera {cam.name} is {cam.width}x{cam.height}, camera {cameras[0].name} {w}x{h}: "
                             "one image size for all cameras expected")
        folder = views / cam.name
        video = next((views / f"{cam.name}{e}" for e in (".mp4", ".mov", ".avi", ".mkv") if (views / f"{cam.name}{e}").exists()),
                     None)
        if folder.is_dir():
            files = sorted(p for p in folder.iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp"))
            if len(files) != n_frames:
                raise InputError(f"{folder}: {len(files)} images for the {n_frames} frames{where}")
            frames_c = [(p, None) for p in files]
        elif video is not None:
            frames_c = [(video, i) for i in range(n_frames)]
        else:
            raise InputError(f"{views}: no folder or video for camera {cam.name!r} (expected {cam.name}/ or {cam.name}.mp4)")
        for f, (path, index) in enumerate(frames_c):
            try:
                im = np.asarray(iio.imread(path, index=index) if index is not None else iio.imread(path))
            except (OSError, ValueError, IndexError, StopIteration) as exc:
                raise InputError(f"{path}: frame {f} cannot be read ({type(exc).__name__}: {exc})") from None
            if im.ndim == 2:
                im = np.repeat(im[..., None], 3, axis=2)
            if im.shape[:2] != (h, w):
                raise InputError(f"{path}: frame {f} is {im.shape[1]}x{im.shape[0]}, camera {cam.name} is calibrated for "
                                 f"{w}x{h}")
            images[c, f] = im[..., :3]
    return images


def attach_views(store, name: str, cameras: list[Camera], images: np.ndarray, *, source: str, progress=None) -> Capture:
    """Store user multi-view images of sequence ``name``, with per-vertex visibility from its
    own geometry (a depth test against each camera's depth map of the stored mesh)."""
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
    return load_capture(store, name)
