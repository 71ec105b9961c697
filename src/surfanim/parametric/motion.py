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

from surfanim.blend.align import align_rigid_y, apply_rigid_y
from surfanim.blend.timewarp import pose_distances
from surfanim.data.geometry import rotation_y


def headings(vertices: np.ndarray, canonical: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Heading of each frame relative to a canonical pose.

    The least-squares rotation about +y taking the centred canonical pose onto the centred
    frame (x, z only), unwrapped along the sequence.

    Parameters
    ----------
    vertices : (F, V, 3) float
        The frames, y up.
    canonical : (V, 3) float
        The reference pose, in vertex correspondence with the frames.
    weights : (V,) float, optional
        Non-negative per-vertex weights of the fit (e.g. :func:`trunk_weights`); default uniform.

    Returns
    -------
    (F,) float64
        Radians about +y.
    """
    v = np.asarray(vertices, np.float64)
    w = np.ones(v.shape[1]) if weights is None else np.asarray(weights, np.float64)
    w = w / w.sum()
    a = np.asarray(canonical, np.float64)[:, [0, 2]]
    a = a - (w[:, None] * a).sum(0)
    b = v[..., [0, 2]] - (w[None, :, None] * v[..., [0, 2]]).sum(1, keepdims=True)
    # rotation about +y maps (x, z) -> (x cos + z sin, -x sin + z cos)
    num = (w * (a[None, :, 1] * b[..., 0] - a[None, :, 0] * b[..., 1])).sum(1)
    den = (w * (a[None, :, 0] * b[..., 0] + a[None, :, 1] * b[..., 1])).sum(1)
    return np.unwrap(np.arctan2(num, den))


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
    return np.einsum("fvj,fij->fvi", v, rotation_y(-np.asarray(heading))).astype(np.float32)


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
    out = local @ rotation_y(np.float64(heading)).T.astype(np.float32)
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

    The second cycle is the first moved by the cycle's rigid displacement about y
    (:func:`cycle_motion`), so a one-cycle walk goes on walking.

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
    v = np.asarray(vertices, np.float64)
    P = int(round(period))
    angle, trans = cycle_motion(v, P)
    landing = v[P] if P < len(v) else apply_rigid_y(v[0], angle, trans).astype(np.float64)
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


#: Harmonics of the cycle in the periodic part of a heading (:func:`root_headings`): a run's
#: torso twists at the stride and at twice it; four leave the root's own turn to the trend.
TWIST_HARMONICS = 4


def root_headings(heading: np.ndarray, period: float | None) -> tuple[np.ndarray, float]:
    """A cyclic motion's root heading: its frames' heading less the cycle's own twist.

    A body's heading (:func:`headings`, fitted on every vertex) swings with the gait: a run's
    torso and arms twist by several degrees each stride. Where the clip repeats with period
    P the swing is periodic, so the heading is fitted by least squares as a straight line
    (the root's turn) plus ``TWIST_HARMONICS`` harmonics of period P (the twist), and the
    twist is removed; what is neither (a turn that changes) stays in the root. A clip of one
    cycle (P = F - 1 or F) works the same way. Without a period the heading is the root.

    Parameters
    ----------
    heading : (F,) float
        Each frame's heading, radians, unwrapped.
    period : float or None
        The cycle in frames (:func:`find_cycle`); None or shorter than 2 frames: no cycle.

    Returns
    -------
    root : (F,) float64
        The root's heading per frame, radians.
    rate : float
        The root's mean turn, radians per frame (the line's slope).
    """
    h = np.asarray(heading, np.float64)
    f = np.arange(len(h), dtype=np.float64)
    if period is None or period < 2 or len(h) < 3:
        rate = float((h[-1] - h[0]) / max(len(h) - 1, 1)) if len(h) > 1 else 0.0
        return h.copy(), rate
    phase = 2 * np.pi * f / float(period)
    k = np.arange(1, TWIST_HARMONICS + 1)
    # Harmonics a clip this short cannot tell apart (above the frames' Nyquist) are left out.
    k = k[k < float(period) / 2]
    wave = np.concatenate([np.cos(np.outer(phase, k)), np.sin(np.outer(phase, k))], axis=1)
    design = np.concatenate([np.ones((len(h), 1)), f[:, None], wave], axis=1)
    coef = np.linalg.lstsq(design, h, rcond=None)[0]
    return h - wave @ coef[2:], float(coef[1])


#: The trunk: this fraction of the vertices, those that move least about the body's centroid
#: over a clip (:func:`trunk_weights`). Limbs swing, the trunk carries the heading.
TRUNK_FRACTION = 0.2
#: The end-to-start seam of a one-cycle clip whose last frame is one step before its first is
#: closed by the turn with the smallest differences of this order across it (:func:`seam_turn`):
#: 4 measured best on RobotExpressive's and the Fox's cycles (0.2 degree or less against 0.9
#: for a step extrapolated on the whole body).
SEAM_ORDER = 4


def trunk_weights(vertices) -> np.ndarray:
    """Per-vertex weights that keep the trunk: 1 on the ``TRUNK_FRACTION`` of vertices that
    move least in the body's own frame, 0 elsewhere.

    A vertex's motion is its spread about its mean position relative to the centroid, over
    each clip's frames, summed over the clips: a clip turned or moved as a whole picks the same
    trunk (a clip that turns spreads its outer vertices more, which keeps the trunk there too). A heading fitted on every vertex turns with the swinging arms
    and legs (a run's by 55 degrees over a stride on RobotExpressive); one fitted on the trunk,
    by 11.

    Parameters
    ----------
    vertices : (F, V, 3) float, or a list of them
        The frames of one clip, or of several clips of one connectivity.

    Returns
    -------
    (V,) float64
    """
    clips = [vertices] if isinstance(vertices, np.ndarray) and vertices.ndim == 3 else list(vertices)
    spread = 0.0
    for clip in clips:
        c = np.asarray(clip, np.float64)
        c = c - c.mean(1, keepdims=True)
        spread = spread + ((c - c.mean(0)) ** 2).sum(-1).mean(0)  # each clip about its own mean
    return (spread <= np.quantile(spread, TRUNK_FRACTION)).astype(np.float64)


def seam_turn(heading: np.ndarray, order: int = SEAM_ORDER) -> float:
    """The turn over one cycle of a clip whose last frame is one step before its first.

    Frame F does not exist, so the heading it would have is the one that makes the cycle
    played twice smoothest at its seam: the least-squares turn d over the order-th
    differences of ``h_0 .. h_{F-1}, h_0 + d, h_1 + d, ...`` that span the seam (closed form:
    the differences are linear in d).

    Parameters
    ----------
    heading : (F,) float
        The clip's headings, radians, unwrapped.
    order : int
        Order of the differences.

    Returns
    -------
    float
        Radians per cycle.
    """
    from math import comb

    h = np.asarray(heading, np.float64)
    k = min(order, len(h) - 1)
    ext = np.concatenate([h, h[: k + 1]])  # played on with no turn ...
    on = np.concatenate([np.zeros(len(h)), np.ones(k + 1)])  # ... and where the turn adds
    c = np.array([(-1) ** (k - i) * comb(k, i) for i in range(k + 1)], np.float64)
    d, dm = np.convolve(ext, c[::-1], "valid"), np.convolve(on, c[::-1], "valid")
    span = dm != 0
    return -float((d[span] * dm[span]).sum() / (dm[span] ** 2).sum())


def cycle_turn(heading: np.ndarray, period: float) -> float:
    """The root's turn over one cycle, radians.

    A clip of one cycle whose last frame repeats the first (P = F - 1): the heading from the
    first frame to the last, exactly. One whose last frame is one step before the first
    (P = F): :func:`seam_turn`. Several cycles: the trend of :func:`root_headings` over P.

    Parameters
    ----------
    heading : (F,) float
        The clip's headings (:func:`headings`, best on :func:`trunk_weights`), radians.
    period : float
        The cycle in frames (:func:`find_cycle`).

    Returns
    -------
    float
    """
    h = np.asarray(heading, np.float64)
    F = len(h)
    if abs(period - (F - 1)) < 1e-9:
        return float(h[-1] - h[0])
    if abs(period - F) < 1e-9:
        return seam_turn(h)
    return root_headings(h, period)[1] * float(period)


def cycle_motion(vertices: np.ndarray, period: int) -> tuple[float, np.ndarray]:
    """The rigid motion about y that one cycle of a one-cycle clip moves its body by.

    P = F - 1 (the last frame repeats the first): the fit of frame 0 onto frame P, exact as
    the poses are one. P = F: the turn is :func:`cycle_turn` on the trunk's headings, and the
    trunk's centroid lands on the last frame's extrapolated one step (a step's extrapolation
    of the whole body, fitted, would turn with the swinging limbs).

    Parameters
    ----------
    vertices : (F, V, 3) float
        The clip, y up.
    period : int
        F - 1 or F frames.

    Returns
    -------
    angle : float
        Radians about +y.
    translation : (3,) float64
        Metres, y 0; ``apply_rigid_y(frame 0, angle, translation)`` is frame P.
    """
    v = np.asarray(vertices, np.float64)
    if period < len(v):
        return align_rigid_y(v[0], v[period])
    w = trunk_weights(v)
    w = w / w.sum()
    angle = cycle_turn(headings(v, v[0], w), float(period))
    c0, c1, c2 = ((w[:, None] * v[f]).sum(0) for f in (0, -1, -2))
    trans = (2 * c1 - c2) - rotation_y(angle) @ c0
    trans[1] = 0.0
    return angle, trans


#: Vertices the cycle of :func:`gait_twist` is found on (evenly spaced in the vertex order): the
#: period needs the body's shape, not every vertex.
CYCLE_VERTICES = 500
#: ... and frames: a cycle is at most 2 s (:func:`find_cycle`), which a clip's first frames
#: hold as well as all of them (the cost of the search grows with the square of the frames).
CYCLE_FRAMES = 400


def gait_twist(vertices: np.ndarray, fps: float, weights: np.ndarray) -> np.ndarray:
    """Per frame, how far the gait has twisted the trunk's heading away from the root's.

    The periodic part of :func:`root_headings` on the trunk's heading when the clip repeats
    (:func:`find_cycle`, and its frames a period apart differ by less than ``REPEAT_FACTOR``
    adjacent-frame steps); zeros for a clip that does not (a dance, a jump): its heading is
    its root's.

    Parameters
    ----------
    vertices : (F, V, 3) float
        The clip, y up.
    fps : float
        Frames per second.
    weights : (V,) float
        The trunk (:func:`trunk_weights`), the weights its heading is fitted with.

    Returns
    -------
    (F,) float64
        Radians; heading = root + twist.
    """
    v = np.asarray(vertices, np.float64)
    h = headings(v, v[0], weights)
    few = v[:, :: max(1, v.shape[1] // CYCLE_VERTICES)]
    g, hh = root_motion(few, few[0])
    local = local_poses(few, g, hh)
    try:
        period = find_cycle(local[:CYCLE_FRAMES], fps)
    except ValueError:
        return np.zeros(len(v))
    P = int(round(period))
    if P >= len(v) - 1:  # one cycle: it repeats when its last frame leads back to its first
        repeats = True
    else:
        d = np.sqrt(((local[P:] - local[:-P]) ** 2).sum(-1).mean(-1)).mean()
        step = np.median(np.sqrt(((local[1:] - local[:-1]) ** 2).sum(-1).mean(-1)))
        repeats = bool(d <= REPEAT_FACTOR * step)
    if not repeats:
        return np.zeros(len(v))
    return h - root_headings(h, period)[0]
