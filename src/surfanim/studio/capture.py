"""The studio's multi-view capture: its camera rig, its appearance drift, its renders.

The studio captures its own sequences (``studio_capture``) from a ring of cameras around each
motion's path (``capture_rig``) and stores them in the general capture format
(``surfanim.appearance.capture``). Like a real reconstruction, whose tracked surface drifts
against the cloth it follows, each studio sequence's appearance is offset from its vertices by
a smooth, sequence-specific field in texture space (``drift``): the same surface point carries
slightly different texture in a walk and a run. Blending two sequences' appearance by vertex
correspondence alone then ghosts; 4D Video Textures' optical-flow alignment removes it. The
studio knows the fields, so the exact appearance of any blend (the offset blended by the
weights) is ground truth.
"""

from __future__ import annotations

import hashlib

import numpy as np

from surfanim.appearance.cameras import Camera, camera_ring
from surfanim.appearance.capture import load_capture, write_capture
from surfanim.errors import InputError
from surfanim.wording import plural

__all__ = ["DRIFT_AMPLITUDE", "drift", "exact_appearance", "capture_rig", "render_capture", "studio_capture"]

#: Texture-space amplitude of the studio's appearance drift (fraction of the texture).
DRIFT_AMPLITUDE = 0.004


def drift(name: str, uv: np.ndarray, amplitude: float = DRIFT_AMPLITUDE) -> np.ndarray:
    """The studio's appearance offset of sequence ``name``: a smooth field with a phase from
    the name, so every sequence drifts its own way.

    Parameters
    ----------
    name : str
        The sequence; its SHA-256 gives the field's two phases.
    uv : (N, 2) float
        Texture coordinates (fractions of the texture).
    amplitude : float
        The field's largest offset per axis, a fraction of the texture.

    Returns
    -------
    (N, 2) float32
        The offset to add to ``uv``.
    """
    h = hashlib.sha256(name.encode()).digest()
    p, q = (h[0] / 255.0) * 2 * np.pi, (h[1] / 255.0) * 2 * np.pi
    u, v = uv[:, 0], uv[:, 1]
    return amplitude * np.stack([np.sin(2 * np.pi * 3 * v + p), np.cos(2 * np.pi * 2 * u + q)], axis=1).astype(
        np.float32
    )


def exact_appearance(renderer, vertices: np.ndarray, seq, view, weights: dict[str, float]):
    """The ground truth of a blend's 4D Video Texture: the studio surface at ``vertices`` with
    its sources' appearance drifts blended by the weights, as ``view`` sees it.

    Parameters
    ----------
    renderer : surfanim.appearance.views.ViewRenderer
        Its texture is set to the studio's (``seq.texture``) by the caller.
    vertices : (V, 3) float
        The blend's mesh, metres, with ``seq``'s connectivity.
    seq : MeshSequence
        A studio sequence of that connectivity (its faces, uv and uv faces).
    view : Camera
        The viewpoint.
    weights : dict
        Source name -> weight (the drift of each source, :func:`drift`, blended by them).

    Returns
    -------
    image : (H, W, 3) uint8
    mask : (H, W) bool
        As ``ViewRenderer.image``.
    """
    offset = sum(w * drift(name, seq.uv) for name, w in weights.items())
    return renderer.image(vertices, seq.faces, view, uv=seq.uv + offset, uv_faces=seq.uv_faces)


def capture_rig(vertices: np.ndarray, *, cameras: int = 8, size: int = 512) -> list[Camera]:
    """A ring of cameras around the capture volume, 1.6 m outside it, with a field of view that
    keeps the performer in every image wherever in the volume they are.

    Parameters
    ----------
    vertices : (..., V, 3) float
        All the frames to capture (metres, y up): their ground extent is the capture volume.
    cameras : int
        Cameras in the ring.
    size : int
        Square image size, pixels.

    Returns
    -------
    list of Camera
        ``cameras`` cameras of ``size`` x ``size`` pixels; field of view 30 to 80 degrees.
    """
    ground = vertices[..., [0, 2]].reshape(-1, 2)
    lo, hi = ground.min(0), ground.max(0)
    centre = (lo + hi) / 2
    extent = float(np.linalg.norm(hi - lo)) / 2 + 0.4
    top = float(vertices[..., 1].max())
    radius = extent + 1.6
    near = radius - extent  # the closest the performer comes to a camera
    fov = float(np.clip(2 * np.degrees(np.arctan(max(0.58 * top, 0.8 * extent) / near)), 30.0, 80.0))
    return camera_ring(
        cameras,
        radius=radius,
        height=0.55 * top + 0.3,
        target=(0.0, 0.5 * top, 0.0),
        width=size,
        image_height=size,
        fovy_deg=fov,
        centre=tuple(centre),
    )


def render_capture(
    seq, cameras: list[Camera], renderer, *, frames=None, uv_offset: np.ndarray | None = None, progress=None
) -> tuple[np.ndarray, np.ndarray]:
    """What ``cameras`` see of ``seq``'s textured frames, and which vertices each sees.

    Parameters
    ----------
    seq : MeshSequence
        Textured 4D video (one connectivity, ``uv``, ``texture``).
    cameras : list of Camera
        All of one image size.
    renderer : surfanim.appearance.views.ViewRenderer
        Its texture is set to ``seq.texture``.
    frames : (F,) int, optional
        Frame indices to render (default all).
    uv_offset : (U, 2) float, optional
        Added to the texture coordinates (the studio's ``drift``).
    progress : callable, optional
        ``progress(done, total)`` after each frame.

    Returns
    -------
    images : (C, F, H, W, 3) uint8
    visibility : (F, C, V) bool
        Per-vertex visibility from a depth test against each camera's depth map.

    Raises
    ------
    InputError
        Where ``seq`` is not textured 4D video.
    """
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
        pictures, depths = renderer.views(v, seq.faces, cameras, uv=uv, uv_faces=seq.uv_faces)
        images[:, j] = pictures
        vis[j] = vertex_visibility(v, cameras, depths)
        if progress is not None:
            progress(j + 1, F)
    return images, vis


def is_studio(seq) -> bool:
    """Whether ``seq`` is one of the built-in studio's own sequences (``surfanim studio``).

    Parameters
    ----------
    seq : MeshSequence

    Returns
    -------
    bool
    """
    return seq.metadata.get("source") == "surfanim studio"


def studio_capture(
    store,
    names: list[str],
    *,
    cameras: int = 8,
    size: int = 512,
    frames: dict | None = None,
    drift_amplitude: float = DRIFT_AMPLITUDE,
    sequences: dict | None = None,
    bar=None,
    log=None,
) -> dict:
    """Render and store the studio capture of sequences ``names``, their appearance drifted.

    Parameters
    ----------
    store : Store
        Where the sequences are and the captures go (replacing earlier ones).
    names : list of str
        Textured 4D-video sequences of ``store``.
    cameras, size : int
        The rig (``capture_rig``): cameras in the ring, square image size in pixels.
    frames : dict, optional
        Per name the frame indices to capture (default all).
    drift_amplitude : float
        The appearance drift (``drift``), a fraction of the texture: for the studio's own
        sequences only (:func:`is_studio`); others are captured without drift.
    sequences : dict, optional
        Name -> MeshSequence already loaded from ``store``.
    bar : callable, optional
        A progress-bar factory like ``surfanim.progress.bar`` (the default).
    log : callable, optional
        ``log(message)`` after each sequence.

    Returns
    -------
    dict
        Name -> ``Capture``, as stored.

    Raises
    ------
    InputError
        Where a sequence is not textured 4D video.
    UnknownSequenceError, StoreError
        A name is not stored, or its sequence cannot be read.
    RenderError
        Where no headless OpenGL context can be made.
    """
    from surfanim.appearance.views import ViewRenderer

    if bar is None:
        from surfanim.progress import bar
    _check_capturable(store, names)
    renderer = ViewRenderer()
    out = {}
    try:
        for name in names:
            seq = sequences[name] if sequences and name in sequences else store.load_sequence(name)
            chosen = None if frames is None or name not in frames else frames[name]
            n_cameras, n_frames = _capture_sequence(
                store, name, seq, renderer, chosen, cameras=cameras, size=size, drift_amplitude=drift_amplitude, bar=bar
            )
            out[name] = load_capture(store, name)
            if log:
                log(f"captured {name}: {plural(n_cameras, 'camera')} x {plural(n_frames, 'frame')} at {size}x{size}")
    finally:
        renderer.release()
    return out


def _check_capturable(store, names: list[str]) -> None:
    """Refuse 3D video (no one connectivity to texture) before anything is rendered or
    written: the manifest says which sequences are, so no array is read."""
    entries = {e.name: e for e in store.entries}
    for name in names:
        e = entries.get(name)
        if e is None:
            continue  # load_sequence names the unknown sequence
        if not e.consistent_topology:
            raise InputError(
                f"capture renders 4D video (one textured connectivity): {name} is 3D video; register it first"
            )


def _capture_sequence(store, name: str, seq, renderer, chosen, *, cameras: int, size: int, drift_amplitude, bar):
    """Render sequence ``name`` (its frames ``chosen``, or all) from its rig and write the
    capture to ``store``; returns the rig's camera count and the frames captured."""
    rig = capture_rig(
        seq.vertices if chosen is None else seq.vertices[np.asarray(chosen, int)], cameras=cameras, size=size
    )
    if seq.uv is None or seq.texture is None:  # before the drift, which reads the uv
        raise InputError(f"capture renders textured 4D video: {name} has no texture")
    # The drift stands for the changes a real capture has; it belongs to the studio's
    # own sequences only: a user's textured sequence is captured as it is.
    amplitude = drift_amplitude if is_studio(seq) else 0.0
    offset = drift(name, seq.uv, amplitude)
    with bar(None, f"capture {name}", unit="frame") as step:
        images, vis = render_capture(seq, rig, renderer, frames=chosen, uv_offset=offset, progress=step)
    idx = np.arange(seq.n_frames) if chosen is None else np.asarray(chosen, int)
    write_capture(
        store,
        name,
        rig,
        idx,
        images,
        vis,
        source=f"surfanim studio rig (appearance drift {amplitude} of the texture)",
    )
    return len(rig), len(idx)
