"""Free-viewpoint rendering from multi-view images, 4D Video Textures, and image-quality figures.

A view is rendered from its triangle/barycentric map (``ViewRenderer.barycentric``): every
pixel is a point of a triangle of the mesh. Given the geometry of a *captured* frame with the
same connectivity (the frame itself, or, for 4D Video Textures, the source frame that
corresponds to a new pose), the pixel's point on that frame is projected into every capture
camera and coloured by bilinear sampling of the camera's image where the camera sees it
(per-vertex visibility from the capture's depth test: all three corners visible). Cameras are
blended with unstructured-lumigraph weights (Buehler et al. 2001): with a_c the angle at the
point between the camera's ray and the view's, and a_k the k-th smallest angle among the cameras
that see it, w_c = max(0, 1 - a_c / a_(k+1)) / a_c, normalised, so the nearest cameras dominate
and weights fall smoothly to zero: no seams where the set of cameras changes.

4D Video Textures (chapter Eq. 16.16, Casas et al. 2014): the proxy M(t, w) is rendered once per
source i with non-zero weight, textured from source i's own images at its time-warped frame,
giving R_i; the R_i are aligned to one another by dense optical flow (OpenCV's DIS), each
warped part of the way by the weights, and their colours blended by w.
"""

from __future__ import annotations

import numpy as np

from surfanim.appearance.cameras import Camera


def vertex_visibility(
    vertices: np.ndarray, cameras: list[Camera], depths: np.ndarray, *, tolerance: float = 0.01
) -> np.ndarray:
    """Which vertices each camera sees, by a depth test against the camera's depth map.

    Vertex v is seen by camera c where it projects inside the image, in front of the camera,
    and its depth matches the depth map at its (nearest) pixel within
    ``tolerance * max(depth, 1 m)``.

    Parameters
    ----------
    vertices : (V, 3) float
        The mesh's vertices, metres.
    cameras : list of Camera
        The C cameras.
    depths : (C, H, W) float32
        Each camera's depth map of the same mesh, metres, inf on the background
        (``ViewRenderer.positions``).
    tolerance : float
        Allowed depth difference, as a fraction of the depth (of 1 m below 1 m).

    Returns
    -------
    (C, V) bool
        True where camera c sees vertex v.
    """
    vis = np.zeros((len(cameras), len(vertices)), bool)
    for c, cam in enumerate(cameras):
        uv, z = cam.project(vertices)
        x, y = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        inside = (z > 0) & (x >= 0) & (y >= 0) & (x < cam.width) & (y < cam.height)
        d = np.full(len(vertices), np.inf, np.float32)
        d[inside] = depths[c][y[inside], x[inside]]
        vis[c] = inside & (np.abs(z - d) <= tolerance * np.maximum(z, 1.0))
    return vis


def sample_bilinear(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples of an image at fractional pixel coordinates, edges clamped.

    Parameters
    ----------
    image : (H, W, K) array
        Any numeric dtype (uint8 images stay uint8 until gathered); H and W at least 2.
    uv : (N, 2) float
        Pixel coordinates (x right, y down; pixel centres at integers).

    Returns
    -------
    (N, K) float32
        The interpolated values.
    """
    h, w = image.shape[:2]
    x = np.clip(uv[:, 0], 0, w - 1)
    y = np.clip(uv[:, 1], 0, h - 1)
    x0 = np.minimum(np.floor(x).astype(int), w - 2)
    y0 = np.minimum(np.floor(y).astype(int), h - 2)
    ax, ay = (x - x0).astype(np.float32)[:, None], (y - y0).astype(np.float32)[:, None]
    # Gather first, convert after: the image itself stays uint8.
    p00, p01 = image[y0, x0].astype(np.float32), image[y0, x0 + 1].astype(np.float32)
    p10, p11 = image[y0 + 1, x0].astype(np.float32), image[y0 + 1, x0 + 1].astype(np.float32)
    top = p00 + ax * (p01 - p00)
    bot = p10 + ax * (p11 - p10)
    return top + ay * (bot - top)


def lumigraph_weights(angles: np.ndarray, k: int = 3) -> np.ndarray:
    """Unstructured-lumigraph weights of C cameras at N points (see the module docstring).

    Parameters
    ----------
    angles : (C, N) float
        Angle at each point between each camera's ray and the view's, radians; inf where the
        camera does not see the point.
    k : int
        At most ``k`` cameras per point have a non-zero weight. Where fewer than ``k + 1``
        see a point, every camera that sees it does.

    Returns
    -------
    (C, N) float
        Non-negative weights; each point's sum to 1, or are all 0 where no camera sees it.
    """
    C = len(angles)
    finite = np.isfinite(angles)
    safe = np.where(finite, angles, 0.0)
    order = np.sort(angles, axis=0)
    thresh = order[min(k, C - 1)].copy()
    fewer = ~np.isfinite(thresh)
    if fewer.any():  # fewer than k + 1 cameras see the point: widen past the largest seen
        largest = np.where(finite, angles, -np.inf).max(0)
        thresh[fewer] = largest[fewer] * 1.5 + 1e-3
    w = np.where(finite, np.clip(1 - safe / thresh[None], 0, None) / (safe + 1e-4), 0.0)
    total = w.sum(0)
    w = np.divide(w, total[None], out=np.zeros_like(w), where=total[None] > 0)
    return w


def render_view(
    tri: np.ndarray,
    bary: np.ndarray,
    faces: np.ndarray,
    vertices: np.ndarray,
    eye: np.ndarray,
    cameras: list[Camera],
    images: np.ndarray,
    visibility: np.ndarray,
    *,
    k: int = 3,
    background=(0, 0, 0),
) -> tuple[np.ndarray, np.ndarray]:
    """Colour a view's triangle/barycentric map from the multi-view capture of one frame.

    Angles (and so weights) need only the cameras' positions, so they come first; a camera is
    then projected and sampled only at the pixels where its weight is not zero (at most k of
    them per pixel).

    Parameters
    ----------
    tri : (H, W) int32
        Triangle seen at each pixel, -1 on the background (``ViewRenderer.barycentric``).
    bary : (H, W, 3) float32
        Barycentric weights of that triangle's corners at each pixel.
    faces : (T, 3) int
        The connectivity shared by the view's mesh and the captured frame.
    vertices : (V, 3) float
        The captured frame's vertices, metres.
    eye : (3,) float
        The view's centre in the captured frame's coordinates, metres.
    cameras : list of Camera
        The capture's C cameras.
    images : (C, H', W', 3) uint8
        The frame's image in each camera.
    visibility : (C, V) bool
        Which vertices each camera sees in the frame.
    k : int
        Cameras blended per pixel, at most (:func:`lumigraph_weights`).
    background : (3,) int
        RGB of the pixels no camera colours.

    Returns
    -------
    image : (H, W, 3) uint8
        The view.
    covered : (H, W) bool
        The pixels some camera coloured.
    """
    mask = tri >= 0
    ys, xs = np.nonzero(mask)
    tris = tri[mask]
    corners = faces[tris]  # (N, 3)
    points = np.einsum("nk,nkj->nj", bary[mask], np.asarray(vertices, np.float32)[corners])
    face_seen = np.asarray(visibility[:, faces].all(-1))  # (C, T): a camera sees a triangle when it sees its corners
    to_eye = np.asarray(eye, np.float32)[None] - points
    to_eye /= np.linalg.norm(to_eye, axis=1, keepdims=True) + 1e-12
    angles = _camera_angles(cameras, face_seen, tris, points, to_eye)
    w = lumigraph_weights(angles, k)
    colour = _weighted_colours(cameras, images, points, w)
    total = w.sum(0)
    covered_pts = total > 0
    colour[covered_pts] /= total[covered_pts, None]
    out = np.empty(tri.shape + (3,), np.uint8)
    out[:] = background
    out[ys[covered_pts], xs[covered_pts]] = np.clip(np.rint(colour[covered_pts]), 0, 255).astype(np.uint8)
    covered = np.zeros(tri.shape, bool)
    covered[ys[covered_pts], xs[covered_pts]] = True
    return out, covered


def _camera_angles(cameras: list[Camera], face_seen: np.ndarray, tris: np.ndarray, points: np.ndarray, to_eye):
    """(C, N) float32: the angle at each of the N points between the ray to each camera and
    the ray to the view's eye (``to_eye``, unit), inf where the camera does not see it."""
    C, n = len(cameras), len(points)
    angles = np.full((C, n), np.inf, np.float32)
    for c, cam in enumerate(cameras):
        seen = face_seen[c][tris]
        if not seen.any():
            continue
        ray = cam.centre.astype(np.float32)[None] - points[seen]
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        angles[c, seen] = np.arccos(np.clip((ray * to_eye[seen]).sum(1), -1.0, 1.0))
    return angles


def _weighted_colours(cameras: list[Camera], images: np.ndarray, points: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(N, 3) float32: the cameras' colours at the N points summed by the weights ``w``
    (C, N), each camera projected only where its weight is not zero; a weight whose point
    falls outside its camera's image is set to 0 in ``w``."""
    n = len(points)
    colour = np.zeros((n, 3), np.float32)
    for c, cam in enumerate(cameras):
        idx = np.flatnonzero(w[c] > 0)
        if not len(idx):
            continue
        uv, z = cam.project(points[idx])
        ok = (
            (z > 0)
            & (uv[:, 0] >= -0.5)
            & (uv[:, 1] >= -0.5)
            & (uv[:, 0] <= cam.width - 0.5)
            & (uv[:, 1] <= cam.height - 0.5)
        )
        colour[idx[ok]] += w[c, idx[ok], None] * sample_bilinear(images[c], uv[ok])
        w[c, idx[~ok]] = 0.0  # outside its image after all (visibility said otherwise): no say
    return colour


#: DIS optical-flow preset (OpenCV): "medium" aligns the studio's drifted details about twice as
#: well as "fast" (SSIM gain 0.045-0.054 against 0.016-0.029 at 384 px); "fast" and
#: "ultrafast" trade that for speed.
FLOW_PRESET = "medium"


#: Optical flow is computed on images at most this many pixels across.
FLOW_SIZE = 512
_DIS: dict = {}


def _dis(preset: str):
    import cv2

    if preset not in _DIS:
        presets = {
            "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
            "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
            "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
        }
        _DIS[preset] = cv2.DISOpticalFlow_create(presets[preset])  # type: ignore[attr-defined]
    return _DIS[preset]


def _upscaled(flow: np.ndarray, scale: int, w: int, h: int) -> np.ndarray:
    import cv2

    return flow if scale == 1 else cv2.resize(flow, (w, h), interpolation=cv2.INTER_LINEAR) * np.float32(scale)


def align_by_flow(
    images: list[np.ndarray], weights: np.ndarray, preset: str | None = None, *, size: int | None = None
) -> list[np.ndarray]:
    """Warp renders of one view so that their details meet at the weighted position.

    With F_ij the flow from R_i to R_j (DIS: R_j(x + F_ij(x)) ~ R_i(x)), R_i is sampled at
    x - sum_j w_j F_ij(x), so each detail moves towards the others by their weights (two
    renders: each moves the other's share of the way). For two renders one flow serves both
    (F_ji ~ -F_ij, the displacements being small and smooth). Flow is computed on images at
    most ``FLOW_SIZE`` pixels across and scaled back up.

    Parameters
    ----------
    images : list of (H, W, 3) uint8
        The n RGB renders R_i, of one size.
    weights : (n,) float
        Their blend weights, summing to 1; a pair with both weights 0 gets no flow.
    preset : {"ultrafast", "fast", "medium"}, optional
        DIS preset; default ``FLOW_PRESET``.
    size : int, optional
        Flow on images at most this many pixels across; default ``FLOW_SIZE``.

    Returns
    -------
    list of (H, W, 3) uint8
        The warped renders, in order.
    """
    import cv2

    dis = _dis(preset or FLOW_PRESET)
    h, w_ = images[0].shape[:2]
    # Flow at most `size` pixels across (the drift is smooth), scaled back up.
    scale = max(1, int(np.ceil(max(h, w_) / (size or FLOW_SIZE))))
    grey = [cv2.cvtColor(im, cv2.COLOR_RGB2GRAY) for im in images]
    if scale > 1:
        grey = [cv2.resize(g, (w_ // scale, h // scale), interpolation=cv2.INTER_AREA) for g in grey]
    gx, gy = np.meshgrid(np.arange(w_, dtype=np.float32), np.arange(h, dtype=np.float32))
    n = len(images)
    flows = {}
    for i in range(n):
        for j in range(n):
            if i < j and (weights[i] > 0 or weights[j] > 0):
                flows[(i, j)] = _upscaled(dis.calc(grey[i], grey[j], None), scale, w_, h)
                flows[(j, i)] = -flows[(i, j)] if n == 2 else _upscaled(dis.calc(grey[j], grey[i], None), scale, w_, h)
    out = []
    for i, im in enumerate(images):
        shift = np.zeros((h, w_, 2), np.float32)
        for j in range(n):
            if j != i and weights[j] > 0:
                shift += weights[j] * flows[(i, j)]
        out.append(
            cv2.remap(im, gx - shift[..., 0], gy - shift[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        )
    return out


def blend_renders(
    renders: list[np.ndarray],
    weights,
    masks: list[np.ndarray],
    *,
    flow: bool = True,
    preset: str | None = None,
    flow_size: int | None = None,
) -> np.ndarray:
    """Blend per-source renders by weight, after optical-flow alignment unless ``flow`` is False.

    Each pixel averages the colours of the renders that cover it, weighted; renders with
    weight 0 are left out. Flow runs only over the bounding box of the covered pixels (16-pixel
    margin).

    Parameters
    ----------
    renders : list of (H, W, 3) uint8
        One render per source.
    weights : (N,) float
        Non-negative, at least one positive; normalised here.
    masks : list of (H, W) bool
        The pixels each render covers.
    flow : bool
        Align the renders by :func:`align_by_flow` first (where two or more have weight).
    preset, flow_size : optional
        :func:`align_by_flow`'s ``preset`` and ``size``.

    Returns
    -------
    (H, W, 3) uint8
        The blend; black where no weighted render covers a pixel.
    """
    w = np.asarray(weights, np.float64)
    w = w / w.sum()
    live = [i for i in range(len(renders)) if w[i] > 0]
    ims = [renders[i] for i in live]
    ww = w[live] / w[live].sum()
    ms = [masks[i] for i in live]
    if flow and len(ims) > 1:
        # Flow only where the character is: its bounding box with a margin.
        union = np.logical_or.reduce(ms)
        if union.any():
            ys, xs = np.nonzero(union)
            y0, y1 = max(ys.min() - 16, 0), min(ys.max() + 17, union.shape[0])
            x0, x1 = max(xs.min() - 16, 0), min(xs.max() + 17, union.shape[1])
            crops = align_by_flow([np.ascontiguousarray(im[y0:y1, x0:x1]) for im in ims], ww, preset, size=flow_size)
            ims = [im.copy() for im in ims]
            for im, crop in zip(ims, crops, strict=False):
                im[y0:y1, x0:x1] = crop
    return _weighted_mean(np.stack(ims), np.stack(ms), ww.astype(np.float32))


def _weighted_mean_numpy(images: np.ndarray, masks: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The per-pixel weighted mean of ``images (n, H, W, 3) uint8`` over the ``masks (n, H, W)``
    that cover each pixel, ``weights (n,) float32``, rounded; 0 where none covers. The reference
    of the fused kernel below (float32 throughout, the same order of operations)."""
    acc = np.zeros(images.shape[1:], np.float32)
    tot = np.zeros(images.shape[1:3], np.float32)
    for im, m, wi in zip(images, masks, weights, strict=True):
        wm = np.float32(wi) * m
        acc += wm[..., None] * im
        tot += wm
    out = np.divide(acc, tot[..., None], out=np.zeros_like(acc), where=tot[..., None] > 0)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _weighted_mean(images: np.ndarray, masks: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """:func:`_weighted_mean_numpy` in one pass over the pixels (numba), where numba is there:
    the numpy version walks the frame eight times (4-5 ms at 384², a tenth of a real-time
    4D Video Texture frame's budget)."""
    kernel = _blend_kernel()
    if kernel is None:
        return _weighted_mean_numpy(images, masks, weights)
    out = np.empty(images.shape[1:], np.uint8)
    kernel(images, masks, weights, out)
    return out


_BLEND_KERNEL: list = []


def _blend_kernel():
    if not _BLEND_KERNEL:
        try:
            import numba as nb
        except ImportError:  # numba is a core dependency; this keeps the module importable without it
            _BLEND_KERNEL.append(None)
            return None

        @nb.njit(cache=True, nogil=True)
        def kernel(images, masks, weights, out):
            n, h, w = masks.shape
            for y in range(h):
                for x in range(w):
                    tot = np.float32(0.0)
                    a0 = a1 = a2 = np.float32(0.0)
                    for i in range(n):
                        if masks[i, y, x]:
                            wi = weights[i]
                            a0 += wi * np.float32(images[i, y, x, 0])
                            a1 += wi * np.float32(images[i, y, x, 1])
                            a2 += wi * np.float32(images[i, y, x, 2])
                            tot += wi
                    if tot > 0:
                        out[y, x, 0] = min(max(np.rint(a0 / tot), 0.0), 255.0)
                        out[y, x, 1] = min(max(np.rint(a1 / tot), 0.0), 255.0)
                        out[y, x, 2] = min(max(np.rint(a2 / tot), 0.0), 255.0)
                    else:
                        out[y, x, 0] = out[y, x, 1] = out[y, x, 2] = 0

        _BLEND_KERNEL.append(kernel)
    return _BLEND_KERNEL[0]


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """Peak signal-to-noise ratio over the masked pixels of two uint8 images.

    Parameters
    ----------
    a, b : (H, W, 3) uint8
        The images.
    mask : (H, W) bool
        The pixels compared.

    Returns
    -------
    float
        PSNR, dB (peak 255); inf where the masked pixels are equal or the mask is empty.
    """
    d = a[mask].astype(np.float64) - b[mask].astype(np.float64)
    mse = float((d * d).mean()) if d.size else 0.0
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray, sigma: float = 1.5) -> float:
    """Structural similarity (Wang et al. 2004) on luminance, averaged over the masked pixels.

    Parameters
    ----------
    a, b : (H, W, 3) uint8
        RGB images (luminance by the Rec. 601 weights).
    mask : (H, W) bool
        The pixels averaged.
    sigma : float
        Standard deviation of the Gaussian window, pixels (truncated at 3.5 sigma).

    Returns
    -------
    float
        Mean SSIM, at most 1; nan where the mask is empty.
    """
    from scipy.ndimage import gaussian_filter

    def lum(x):
        x = x.astype(np.float64)
        return 0.299 * x[..., 0] + 0.587 * x[..., 1] + 0.114 * x[..., 2]

    x, y = lum(a), lum(b)
    c1, c2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2
    g = lambda z: gaussian_filter(z, sigma, truncate=3.5)  # noqa: E731
    mx, my = g(x), g(y)
    vx, vy, cxy = g(x * x) - mx * mx, g(y * y) - my * my, g(x * y) - mx * my
    s = ((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2))
    return float(s[mask].mean()) if mask.any() else float("nan")
