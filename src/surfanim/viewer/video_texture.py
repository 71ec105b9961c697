"""The interactive character's 4D Video Textures, rendered at each page's own viewpoint.

The server renders (``appearance.projective.ProjectiveTexturer``, one GL pass per source) from
the camera each page reports, and sends the image as the page's background with its depth, so
the ground grid in the scene is hidden behind the character where it should be and drawn over
the backdrop elsewhere. The page then only shows a picture: nothing of the capture goes to the
browser, which would otherwise need every source frame's multi-view images (a studio walk's
27 frames x 8 cameras at 384 px are 32 MB) and a shader of its own.

Image size: ``size`` x ``size`` pixels in all, shaped like the page's canvas (a 16:9 page
gets 512 x 288 at 384), so the picture lies on the canvas without distortion.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from surfanim.appearance.cameras import Camera

if TYPE_CHECKING:
    from surfanim.parametric.controller import Status

#: JPEG quality of the streamed images.
JPEG_QUALITY = 85


def page_camera(position, wxyz, fov: float, aspect: float, size: int) -> Camera:
    """The calibrated camera a page's view is (viser's camera: OpenCV axes, vertical fov).

    Parameters
    ----------
    position : (3,) float
        The page camera's position, metres.
    wxyz : (4,) float
        Its orientation, a unit quaternion whose rotation takes camera axes (x right, y down,
        z forward) to the world.
    fov : float
        Vertical field of view, radians.
    aspect : float
        Canvas width / height.
    size : int
        The image holds about ``size ** 2`` pixels (sides even).

    Returns
    -------
    Camera
        Named ``"page"``, square pixels, principal point at the image centre.
    """
    w, x, y, z = (float(c) for c in wxyz)
    to_world = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    aspect = float(np.clip(aspect, 0.2, 5.0))
    width = max(2, int(round(size * np.sqrt(aspect) / 2)) * 2)
    height = max(2, int(round(size / np.sqrt(aspect) / 2)) * 2)
    f = 0.5 * height / np.tan(fov / 2)
    K = np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])
    R = to_world.T
    return Camera("page", K, R, -R @ np.asarray(position, np.float64), width, height)


class PageTextures:
    """4D Video Textures of the controller's character for the viewer's pages.

    Parameters
    ----------
    graph : ParametricGraph
        The graph the controller runs (its spaces name the sources of every tick).
    captures : dict
        Source name -> ``Capture`` of every source of the graph.
    sequences : dict
        Source name -> MeshSequence the captures are of.
    faces : (T, 3) int
        The character's connectivity.
    size : int
        Pixels of each image, about ``size ** 2`` (see the module docstring).

    Notes
    -----
    The GL context is made on first use, in the thread that renders (the viewer's loop).
    """

    def __init__(self, graph, captures: dict, sequences: dict, faces, *, size: int = 384):
        self.graph, self.captures, self.sequences = graph, captures, sequences
        self.faces = np.asarray(faces)
        self.size = int(size)
        self._texturer: Any = None  # a ProjectiveTexturer, made in the rendering thread
        self.frames = 0  # images rendered
        self.seconds = 0.0  # spent rendering them

    def sources(self, status: Status) -> list:
        """The source frames a controller tick shows (``status`` of ``Controller.tick``), in
        the weights the controller computed for it."""
        from surfanim.appearance.texture import source_views

        sp = self.graph.spaces[status.node]
        return source_views(
            self.captures,
            self.sequences,
            list(status.sources),
            np.asarray(sp.frames_at(status.k)),
            status.weights,
        )

    def render(self, mesh: np.ndarray, status: Status, view: Camera) -> tuple[np.ndarray, np.ndarray]:
        """The character at ``mesh`` in its 4D Video Texture, seen by ``view``, on the backdrop.

        Parameters
        ----------
        mesh : (V, 3) float32
            The tick's mesh, metres.
        status : Status
            The tick's status (its space, sample and weights).
        view : Camera
            The page's camera (:func:`page_camera`).

        Returns
        -------
        image : (H, W, 3) uint8
            The character on the videos' backdrop (``texture.BACKDROP``).
        depth : (H, W) float32
            Camera depth of the character, metres; 1000 m (past every scene object) elsewhere.
        """
        return self.collect(self.queue(mesh, status, view))

    def queue(self, mesh: np.ndarray, status: Status, view: Camera) -> tuple:
        """Start :meth:`render`'s GL passes; :meth:`collect` finishes it (CPU work in between,
        such as sending the previous image, runs while they rasterise)."""
        from surfanim.appearance.projective import ProjectiveTexturer

        t0 = time.perf_counter()
        if self._texturer is None:
            self._texturer = ProjectiveTexturer(self.faces)
        pending = self._texturer.queue(mesh, view, self.sources(status))
        self.seconds += time.perf_counter() - t0
        return pending, view

    def collect(self, queued: tuple) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`render`'s result for what :meth:`queue` started."""
        from surfanim.appearance.texture import on_backdrop

        t0 = time.perf_counter()
        pending, view = queued
        image, mask, _ = self._texturer.collect(pending)
        depth = self._texturer.depth(view)
        self.frames += 1
        self.seconds += time.perf_counter() - t0
        return on_backdrop(image, mask), np.where(mask, depth, np.float32(1000.0)).astype(np.float32)

    def release(self) -> None:
        """Release the GL context (from the thread that rendered)."""
        if self._texturer is not None:
            self._texturer.release()
            self._texturer = None
