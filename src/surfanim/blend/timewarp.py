"""Time-warping related sequences onto one normalised time t_u in [0, 1] (Casas et al. 2012).

Frames are compared by their shape after removing the ground-plane position of the centroid
(vertex correspondence is known in 4D video): ``d(a, b) = RMS vertex distance``, all pairs at
once as one matrix product. Dynamic time warping finds the monotone alignment with the least
total distance; the path is resampled into continuous, strictly increasing warps
``t = f_i(t_u)`` so that corresponding poses (foot contacts) coincide.
"""

from __future__ import annotations

import numpy as np

from surfanim.errors import TopologyMismatchError


def pose_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """RMS vertex distance between every frame of ``a`` and every frame of ``b``.

    Each frame's centroid is first moved to the origin of the ground plane (x and z; heights
    are kept).

    Parameters
    ----------
    a : (Fa, V, 3) float
        One sequence's vertices, metres.
    b : (Fb, V, 3) float
        Another's, with the same vertices (4D video of one character).

    Returns
    -------
    (Fa, Fb) float64
        Distances, metres.

    Raises
    ------
    TopologyMismatchError
        The sequences differ in vertex count.
    """
    if a.shape[1:] != b.shape[1:]:
        raise TopologyMismatchError(
            f"sequences with {a.shape[1]} and {b.shape[1]} vertices cannot be time-warped together"
        )

    def centred(x):
        x = np.asarray(x, np.float64).copy()
        x[..., [0, 2]] -= x[..., [0, 2]].mean(axis=1, keepdims=True)
        return x.reshape(len(x), -1)

    xa, xb = centred(a), centred(b)
    d2 = (xa * xa).sum(1)[:, None] + (xb * xb).sum(1)[None, :] - 2 * xa @ xb.T
    return np.sqrt(np.maximum(d2, 0) / a.shape[1])


def dtw_path(cost: np.ndarray) -> np.ndarray:
    """Dynamic time warping: the monotone alignment of minimal total cost.

    Steps (1, 0), (0, 1) and (1, 1); accumulated by anti-diagonals, vectorised.

    Parameters
    ----------
    cost : (Fa, Fb) float
        Cost of matching frame i of one sequence with frame j of the other
        (:func:`pose_distances`).

    Returns
    -------
    (K, 2) int
        The path's ``(i, j)`` pairs, from (0, 0) to (Fa - 1, Fb - 1).
    """
    fa, fb = cost.shape
    acc = np.full((fa + 1, fb + 1), np.inf)
    acc[0, 0] = 0.0
    for s in range(2, fa + fb + 1):  # anti-diagonal i + j = s (1-based)
        i = np.arange(max(1, s - fb), min(fa, s - 1) + 1)
        j = s - i
        acc[i, j] = cost[i - 1, j - 1] + np.minimum(np.minimum(acc[i - 1, j], acc[i, j - 1]), acc[i - 1, j - 1])
    path = [(fa - 1, fb - 1)]
    i, j = fa, fb
    while (i, j) != (1, 1):
        options = [(acc[i - 1, j - 1], i - 1, j - 1), (acc[i - 1, j], i - 1, j), (acc[i, j - 1], i, j - 1)]
        _, i, j = min((o for o in options if o[1] >= 1 and o[2] >= 1), key=lambda o: o[0])
        path.append((i - 1, j - 1))
    return np.array(path[::-1])


def time_warp(sequences: list[np.ndarray], *, reference: int = 0, samples: int | None = None) -> np.ndarray:
    """Warps of every sequence onto normalised time.

    Each sequence is aligned to ``sequences[reference]`` by DTW; the warp of sample k
    (t_u = k / (K - 1)) is the mean frame of the path at that point, made strictly increasing.

    Parameters
    ----------
    sequences : list of (F_s, V, 3) float
        The S sequences' vertices, metres, one vertex count.
    reference : int
        Index of the sequence the others are aligned to; its warp is evenly spaced.
    samples : int, optional
        K, the samples of normalised time; default the reference's frame count.

    Returns
    -------
    (S, K) float64
        Fractional frame indices: row s rises strictly from 0 to ``F_s - 1``.

    Raises
    ------
    TopologyMismatchError
        The sequences differ in vertex count.
    """
    ref = sequences[reference]
    k = samples or len(ref)
    out = np.zeros((len(sequences), k))
    t_ref = np.linspace(0, len(ref) - 1, k)
    for s, seq in enumerate(sequences):
        if s == reference:
            out[s] = t_ref
            continue
        path = dtw_path(pose_distances(ref, seq))
        # For each reference frame, the mean matched frame of the other sequence.
        sums = np.bincount(path[:, 0], weights=path[:, 1], minlength=len(ref))
        counts = np.bincount(path[:, 0], minlength=len(ref))
        matched = sums / np.maximum(counts, 1)
        warp = np.interp(t_ref, np.arange(len(ref)), matched)
        out[s] = _strictly_increasing(warp, len(seq) - 1)
    return out


def _strictly_increasing(x: np.ndarray, last: float) -> np.ndarray:
    eps = 1e-3
    y = np.maximum.accumulate(x + eps * np.arange(len(x)))
    y = y - y[0]
    return y * (last / y[-1]) if y[-1] > 0 else np.linspace(0, last, len(x))


def sample_frames(vertices: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Vertices at fractional frame indices, linear between neighbouring frames.

    Parameters
    ----------
    vertices : (F, V, 3) float
        A sequence's vertices, metres.
    t : (K,) float
        Fractional frames, in [0, F - 1] (later ones give the last frame).

    Returns
    -------
    (K, V, 3) float32
        The interpolated meshes.
    """
    i0 = np.clip(np.floor(t).astype(int), 0, len(vertices) - 1)
    i1 = np.minimum(i0 + 1, len(vertices) - 1)
    a = (t - i0)[:, None, None]
    return ((1 - a) * vertices[i0] + a * vertices[i1]).astype(np.float32)


def blend_sequences(
    sequences: list[np.ndarray],
    faces: np.ndarray,
    weights,
    *,
    method: str = "nonlinear",
    reference_mesh: np.ndarray | None = None,
    progress=None,
) -> np.ndarray:
    """Time-warped blend of related sequences; its length is their weighted mean, so blended
    timing follows the weights.

    The sequences are warped onto the most weighted one (:func:`time_warp`) and blended frame
    by frame.

    Parameters
    ----------
    sequences : list of (F_i, V, 3) float
        The N sequences' vertices, metres, one connectivity.
    faces : (T, 3) int
        That connectivity.
    weights : (N,) float
        Non-negative, not all zero; normalised to sum to 1.
    method : {"nonlinear", "linear"}
        Rotation-aware Poisson blend (:class:`NonlinearBlender`) or vertex average; any other
        value blends linearly.
    reference_mesh : (V, 3) float, optional
        The mesh the non-linear blend measures gradients against; default the first frame
        of the first sequence.
    progress : callable, optional
        ``progress(done, total)`` after each output frame.

    Returns
    -------
    (F, V, 3) float32
        The blend; F is ``round(sum_i w_i F_i)``, at least 2.

    Raises
    ------
    ParameterError
        ``weights`` not one per sequence, negative, non-finite or all zero.
    TopologyMismatchError
        The sequences (or ``reference_mesh``) differ in vertex count.
    """
    from surfanim.blend.nonlinear import NonlinearBlender, _check_weights, linear_blend

    w = _check_weights(weights, len(sequences))
    lead = int(np.argmax(w))
    n_out = max(2, int(round(sum(wi * len(s) for wi, s in zip(w, sequences, strict=False)))))
    warps = time_warp(sequences, reference=lead, samples=n_out)
    posed = [sample_frames(s, warps[i]) for i, s in enumerate(sequences)]
    blender = None
    if method == "nonlinear":
        blender = NonlinearBlender(reference_mesh if reference_mesh is not None else sequences[0][0], faces)
    out = np.empty((n_out,) + sequences[0].shape[1:], np.float32)
    for k in range(n_out):
        meshes = np.stack([p[k] for p in posed])
        if blender is None:
            out[k] = linear_blend(meshes, w)
        else:  # each frame's meshes are new: decomposed here, past blend()'s content cache
            quats, stretch = blender.decompose(meshes)
            out[k] = blender.blend_decomposed(
                quats, stretch, w, linear_blend(meshes, w), volumes=blender.volumes(meshes)
            )
        if progress is not None:
            progress(k + 1, n_out)
    return out
