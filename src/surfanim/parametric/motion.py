"""Root motion and local poses of a 4D-video sequence, and its locomotion cycle.

A frame's *root* is its vertex centroid on the ground plane (x, z) and its heading: the rotation
about the vertical axis that best takes a canonical pose onto it (2-D Procrustes over all
vertices, vectorised over frames; vertex correspondence is what 4D video gives). The *local*
pose is the frame with its root removed, so poses of different sequences (walks turning left
and right, a walk and a run) can be compared and blended, and a controller can put the blended
pose back on any root it integrates.
"""

from __future__ import annotations

import numpy as np

from surfanim.blend.timewarp import pose_distances


def headings(vertices: np.ndarray, canonical: np.ndarray) -> np.ndarray:
    """Heading of each frame relative to a canonical pose.

    The least-squares rotation about +y taking the centred canonical pose onto the centred
    frame (x, z only), unwrapped along the sequence.

    Parameters
    ----------
    vertices : (F, V, 3) float
        The frames, y up.
    canonical : (V, 3) float
        The reference pose, in vertex correspondence with the frames.

    Returns
    -------
    (F,) float64
        Radians about +y.
    """
    v = np.asarray(vertices, np.float64)
    a = np.asarray(canonical, np.float64)[:, [0, 2]]
    a = a - a.mean(0)
    b = v[..., [0, 2]] - v[..., [0, 2]].mean(1, keepdims=True)
    # rotation about +y maps (x, z) -> (x cos + z sin, -x sin + z cos)
    num = (a[None, :, 1] * b[..., 0] - a[None, :, 0] * b[..., 1]).sum(1)
    den = (a[None, :, 0] * b[..., 0] + a[None, :, 1] * b[..., 1]).sum(1)
    return np.unwrap(np.arctan2(num, den))


def _rot_y(angle: np.ndarray | float) -> np.ndarray:
    """``(..., 3, 3)`` rotations about +y."""
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros(np.shape(angle) + (3, 3))
    r[..., 0, 0], r[..., 0, 2], r[..., 1, 1], r[..., 2, 0], r[..., 2, 2] = c, s, 1.0, -s, c
    return r


def root_motion(vertices: np.ndarray, canonical: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The root of every frame: ground position and heading.

    Parameters
    ----------
    vertices : (F, V, 3) float
        The frames, metres, y up.
    canonical : (V, 3) float
        The reference pose of :func:`headings`.

    Returns
    -------
    ground : (F, 2) float64
        x, z of the vertex centroid, metres.
    heading : (F,) float64
        Radians about +y.
    """
    v = np.asarray(vertices, np.float64)
    return v[..., [0, 2]].mean(1), headings(v, canonical)


def local_poses(vertices: np.ndarray, ground: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Frames with their root removed: ``R_y(-heading) (v - (x, 0, z))``.

    Parameters
    ----------
    vertices : (F, V, 3) float
        The frames, metres.
    ground : (F, 2) float
        x, z of each frame's root, metres.
    heading : (F,) float
        Each frame's heading, radians about +y.

    Returns
    -------
    (F, V, 3) float32
    """
    v = np.asarray(vertices, np.float64).copy()
    v[..., 0] -= ground[:, None, 0]
    v[..., 2] -= ground[:, None, 1]
    # v @ R(-h).T row-wise: R(-h).T = R(h)
    return np.einsum("fvj,fij->fvi", v, _rot_y(-np.asarray(heading))).astype(np.float32)


def place(local: np.ndarray, x: float, z: float, heading: float) -> np.ndarray:
    """Put a local pose back on a root: ``R_y(heading) v + (x, 0, z)``.

    Parameters
    ----------
    local : (V, 3) float32
        The pose, root removed, metres.
    x, z : float
        The root's ground position, metres.
    heading : float
        The root's heading, radians about +y.

    Returns
    -------
    (V, 3) float32
        The placed pose (a new array).
    """
    out = local @ _rot_y(np.float64(heading)).T.astype(np.float32)
    out[:, 0] += np.float32(x)
    out[:, 2] += np.float32(z)
    return out


def find_cycle(local: np.ndarray, fps: float, *, shortest_s: float = 0.4, longest_s: float = 2.0) -> float:
    """Period of a cyclic motion given as local poses.

    The shortest lag whose frames match about as well as the best lag (multiples of the
    period match too), refined by a parabola through its neighbours. A clip that holds
    exactly one cycle (most game and mocap loops) has no such lag inside it; it is recognised
    by its wrap: when no lag repeats the poses (their distance stays above
    ``REPEAT_FACTOR`` x the adjacent-frame distance) but the last frame leads back to the first
    (within ``WRAP_FACTOR`` steps), the period is the clip: F - 1 frames when the last frame
    repeats the first (a loop baked with both ends), else F.

    Parameters
    ----------
    local : (F, V, 3) float
        Local poses (:func:`local_poses`).
    fps : float
        Frame rate, frames per second.
    shortest_s, longest_s : float
        The range of periods searched, seconds (lags beyond F / 2 frames are not tried).

    Returns
    -------
    float
        The period in frames (fractional).

    Raises
    ------
    ValueError
        The sequence is too short to hold two periods of ``shortest_s`` and does not lead
        back to its first frame either.
    """
    n = len(local)
    lo = max(2, int(shortest_s * fps))
    hi = min(int(longest_s * fps), n // 2)
    d = pose_distances(local, local)
    step = float(np.median(np.diag(d, 1))) if n > 1 else 0.0
    wrap = float(d[n - 1, 0])
    one_cycle = None
    if n >= 3 and wrap <= WRAP_FACTOR * step:  # the last frame leads back to the first
        one_cycle = float(n - 1) if wrap <= 0.5 * step else float(n)
    if hi <= lo:
        if one_cycle is not None:
            return one_cycle
        raise ValueError(f"{n} frames are too few to find a cycle of {shortest_s}-{longest_s} s at {fps:g} fps")
    lags = np.arange(lo - 1, hi + 2)
    idx = np.arange(n)
    score = np.array([d[idx[: n - L], idx[L:]].mean() for L in lags])  # one diagonal per lag
    inner = score[1:-1]
    best = inner.min()
    # Local minima within 25 % of the best, the shortest first.
    minima = [i + 1 for i in range(len(inner)) if score[i] >= score[i + 1] <= score[i + 2]]
    good = [i for i in minima if score[i] <= best + 0.25 * (np.median(inner) - best)]
    j = good[0] if good else int(np.argmin(inner)) + 1
    if one_cycle is not None and score[j] > REPEAT_FACTOR * step:  # nothing inside repeats: one cycle
        return one_cycle
    y0, y1, y2 = score[j - 1], score[j], score[j + 1]
    den = y0 - 2 * y1 + y2
    off = 0.5 * (y0 - y2) / den if den > 0 else 0.0
    return float(lags[j] + np.clip(off, -0.5, 0.5))


#: A lag repeats a motion when its poses differ by less than this many adjacent-frame steps
#: (measured: true periods 0.1-0.4, half cycles and gestures of one-cycle clips 4-18).
REPEAT_FACTOR = 2.0
#: A clip leads back to its first frame when its last is within this many steps of it.
WRAP_FACTOR = 1.5


def unroll_cycle(vertices: np.ndarray, period: float) -> np.ndarray:
    """A clip of exactly one cycle played twice, so any cycle start lies inside it.

    The second cycle is the first moved by the cycle's rigid displacement about y: the motion
    taking frame 0 onto frame P (P = F - 1: the last frame repeats the first) or onto the last
    frame extrapolated one step (P = F), so a one-cycle walk goes on walking.

    Parameters
    ----------
    vertices : (F, V, 3) float
        The clip, metres, y up.
    period : float
        Its period from :func:`find_cycle`: F - 1 or F frames.

    Returns
    -------
    (2P + 1, V, 3) float64
        Frames 0 .. 2P.
    """
    from surfanim.blend.align import align_rigid_y, apply_rigid_y

    v = np.asarray(vertices, np.float64)
    P = int(round(period))
    landing = v[P] if P < len(v) else 2 * v[-1] - v[-2]
    angle, trans = align_rigid_y(v[0], landing)
    one = np.concatenate([v[:P], landing[None]])  # frames 0 .. P
    return np.concatenate([v[:P], apply_rigid_y(one, angle, trans)]).astype(np.float64)  # P .. 2P moved on


def interp_frames(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of a per-frame array at fractional frames.

    Parameters
    ----------
    x : (F, ...) array
        One entry per frame.
    t : (T,) float
        Fractional frames; beyond F - 1 the last frame is held.

    Returns
    -------
    (T, ...) array
    """
    i0 = np.clip(np.floor(t).astype(int), 0, len(x) - 1)
    i1 = np.minimum(i0 + 1, len(x) - 1)
    a = (t - i0).reshape((-1,) + (1,) * (x.ndim - 1))
    return (1 - a) * x[i0] + a * x[i1]


def resample(
    vertices: np.ndarray, canonical: np.ndarray, samples: int, *, start: float = 0.0, period: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local poses, root steps and centroid heights of a sequence at K samples.

    One period from ``start`` (a cycle: sample K is sample 0 one period later) or, with
    ``period=None``, the whole clip (the last step is zero). A root step k is
    (dx, dz, dheading) from sample k to k + 1, (dx, dz) in sample k's local frame, so a
    controller can integrate it from any root.

    Parameters
    ----------
    vertices, canonical : (F, V, 3) float, (V, 3) float
        As :func:`root_motion`.
    samples : int
        K.
    start : float
        The cycle's first frame (fractional); ignored for a clip.
    period : float, optional
        Frames of one cycle; None samples the whole clip evenly.

    Returns
    -------
    local : (K, V, 3) float32
        Local poses, metres.
    steps : (K, 3) float64
        dx, dz (metres) and dheading (radians) per sample.
    heights : (K,) float32
        Centroid height of each local pose, metres.

    Raises
    ------
    ValueError
        The period from ``start`` runs past the last frame.
    """
    v = np.asarray(vertices, np.float64)
    ground, heading = root_motion(v, canonical)
    if period is None:
        t = np.linspace(0.0, len(v) - 1, samples)
        t_next = np.append(t[1:], t[-1])
    else:
        if start + period > len(v) - 1 + 1e-9:
            raise ValueError(
                f"a period of {period:.1f} frames from frame {start:.1f} runs past the last frame {len(v) - 1}"
            )
        t = start + period * np.arange(samples) / samples
        t_next = start + period * np.arange(1, samples + 1) / samples
    g0, g1 = interp_frames(ground, t), interp_frames(ground, t_next)
    h0, h1 = interp_frames(heading, t), interp_frames(heading, t_next)
    d = g1 - g0
    c, s = np.cos(h0), np.sin(h0)
    # world (dx, dz) into the sample's frame: R(-h) applied to (dx, 0, dz)
    steps = np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1], h1 - h0], axis=1)
    local = local_poses(interp_frames(v, t), g0, h0)
    return local, steps, local[..., 1].mean(1)
