"""Whether a sequence's frames follow one another like a motion, or jump like unrelated poses.

A folder of unrelated shapes ingests as well as a capture, and a motion graph then loops it
and joins it to real motions. Real motion, however fast or coarsely sampled, is continuous:
consecutive frames are closer than frames put in a random order. Unrelated poses are not:
their file order is as good as any other. The test (docs/formats.md, "Frames that are not a
motion") is a permutation test of that, against the sequence's own frames:

* ``D`` is the matrix of distances between frames (RMS vertex distance for 4D video, a
  symmetric Chamfer distance on sampled points for 3D video) over a window of at most
  ``WINDOW`` frames;
* the statistic is the mean distance between consecutive frames; its null distribution is the
  same mean along ``N_ORDERS`` random orders of those frames;
* ``p`` is the share of random orders whose mean is as small as the file's order.

The frames look unrelated when ``p >= P_UNRELATED`` and the median jump between consecutive
frames is at least ``MIN_JUMP`` of the body's size (its radius of gyration: the RMS distance
of a frame's vertices from their centroid, the median over frames), so a performer standing still, whose frames differ by noise alone, is not flagged.
Sequences of fewer than ``MIN_FRAMES`` frames are not tested: with 5 frames there are only
60 orders and even a real motion's is not rare among them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Frames a sequence needs before its order is tested.
MIN_FRAMES = 10
#: Share of random orders at least as continuous as the file's order from which the frames
#: look unrelated. Unrelated poses give a p uniform in (0, 1], so 95% of them are flagged;
#: measured real motion stays below (docs/formats.md): p = 0.0005, the floor, for the samba,
#: every studio motion at 10 fps and 10 of its 14 at 5 fps (the hops' 0.018 and 0.030 at most),
#: at most 0.004 for the RobotExpressive and Fox clips of 10 frames or more baked at 10 fps.
P_UNRELATED = 0.05
#: Median consecutive-frame jump, as a fraction of the body's size (radius of gyration, about
#: 0.5 m for a person), below which frames are never flagged (they differ by noise, not poses).
MIN_JUMP = 0.05
#: Frames (a contiguous window in the middle of a longer sequence) and random orders tested.
WINDOW, N_ORDERS = 256, 2000
#: Vertices (4D video) or sampled points (3D video, and a smaller window) compared per frame.
N_POINTS, N_POINTS_3D, WINDOW_3D = 1024, 256, 64


@dataclass(frozen=True)
class Continuity:
    """What :func:`frame_continuity` measured.

    Attributes
    ----------
    frames : int
        Frames tested (the window).
    p : float
        Share of random orders of those frames whose mean consecutive distance is at most the
        file order's (1 / (N_ORDERS + 1) at the least).
    jump : float
        Median distance between consecutive frames, metres (the RMS vertex distance for 4D
        video, a Chamfer distance for 3D video).
    size : float
        The body's size: the median radius of gyration of a frame (RMS distance of its
        vertices from their centroid), metres.
    ratio : float
        Median consecutive distance over the median distance between any two frames of the
        window: near 1 for unrelated poses, well below for motion.
    """

    frames: int
    p: float
    jump: float
    size: float
    ratio: float

    @property
    def unrelated(self) -> bool:
        """The frames jump like unrelated poses (the module docstring's test)."""
        return self.p >= P_UNRELATED and self.jump >= MIN_JUMP * self.size


def order_p_value(d: np.ndarray, n_orders: int = N_ORDERS, seed: int = 0) -> float:
    """Share of random frame orders at least as continuous as the given order.

    Parameters
    ----------
    d : (W, W) float
        Symmetric distances between the frames, in their order.
    n_orders : int
        Random permutations drawn.
    seed : int
        Seed of the permutations (the test is deterministic).

    Returns
    -------
    float
        ``(1 + #{orders with mean consecutive distance <= the given one}) / (1 + n_orders)``.
    """
    w = len(d)
    observed = np.diagonal(d, 1).mean()
    orders = np.argsort(np.random.default_rng(seed).random((n_orders, w)), axis=1)
    null = d[orders[:, :-1], orders[:, 1:]].mean(axis=1)
    # A tolerance for ties (a sequence whose frames are all equal).
    return float((1 + np.count_nonzero(null <= observed * (1 + 1e-9))) / (1 + n_orders))


def rms_distances(vertices: np.ndarray) -> np.ndarray:
    """RMS vertex distance between every two frames of 4D video, by one Gram matrix.

    Parameters
    ----------
    vertices : (W, P, 3) float
        The frames (or the same sample of each frame's vertices).

    Returns
    -------
    (W, W) float64
    """
    x = vertices.reshape(len(vertices), -1).astype(np.float64)
    sq = np.einsum("ij,ij->i", x, x)
    d2 = (sq[:, None] + sq[None, :] - 2.0 * (x @ x.T)) / vertices.shape[1]
    d = np.sqrt(np.maximum(d2, 0.0))
    np.fill_diagonal(d, 0.0)
    return d


def chamfer_distances(points: list[np.ndarray]) -> np.ndarray:
    """Symmetric Chamfer distance (mean nearest-neighbour distance both ways, averaged)
    between every two point sets: frames of 3D video, which share no vertices.

    Parameters
    ----------
    points : list of (P_f, 3) float
        One point sample per frame.

    Returns
    -------
    (W, W) float64
    """
    from scipy.spatial import cKDTree

    trees = [cKDTree(p) for p in points]
    w = len(points)
    d = np.zeros((w, w))
    for i in range(w):  # W <= WINDOW_3D: a few thousand tree queries of N_POINTS_3D points
        for j in range(i + 1, w):
            d[i, j] = d[j, i] = 0.5 * (trees[j].query(points[i])[0].mean() + trees[i].query(points[j])[0].mean())
    return d


def _gyration(v: np.ndarray) -> np.ndarray:
    """``(F,)`` radius of gyration of each frame of ``v (F, V, 3)``: rotation invariant."""
    v = v.astype(np.float64)
    return np.sqrt(((v - v.mean(axis=1, keepdims=True)) ** 2).sum(-1).mean(-1))


def frame_continuity(seq) -> Continuity | None:
    """Test whether ``seq``'s frames follow one another like a motion (module docstring).

    Parameters
    ----------
    seq : MeshSequence
        4D or 3D video, metres.

    Returns
    -------
    Continuity or None
        None for fewer than ``MIN_FRAMES`` frames.
    """
    n = seq.n_frames
    if n < MIN_FRAMES:
        return None
    rng = np.random.default_rng(0)
    window = WINDOW if seq.consistent_topology else WINDOW_3D
    start = max(0, (n - window) // 2)
    frames = range(start, min(n, start + window))
    if seq.consistent_topology:
        v = np.asarray(seq.vertices[frames.start : frames.stop])
        pick = rng.choice(v.shape[1], min(v.shape[1], N_POINTS), replace=False)
        d = rms_distances(v[:, np.sort(pick)])
        size = float(np.median(_gyration(v)))
    else:
        frame_vertices = [seq.frame_vertices(i) for i in frames]
        d = chamfer_distances(
            [f[rng.choice(len(f), min(len(f), N_POINTS_3D), replace=False)].astype(np.float64) for f in frame_vertices]
        )
        size = float(np.median([_gyration(f[None])[0] for f in frame_vertices]))
    jump = float(np.median(np.diagonal(d, 1)))
    pairs = d[np.triu_indices(len(d), 1)]
    return Continuity(len(d), order_p_value(d), jump, size, jump / max(float(np.median(pairs)), 1e-12))
