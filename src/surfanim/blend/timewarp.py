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
    """``(Fa, Fb)`` RMS vertex distance between the frames of ``a (Fa, V, 3)`` and
    ``b (Fb, V, 3)`` after moving each frame's centroid to the origin of the ground plane."""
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
    """Monotone alignment ``(K, 2)`` of minimal total cost from (0, 0) to (Fa-1, Fb-1)
    (steps (1,0), (0,1), (1,1)); accumulated by anti-diagonals, vectorised."""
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
    """Warps of every sequence onto normalised time: ``(S, K)`` fractional frame indices.

    Each sequence is aligned to ``sequences[reference]`` by DTW; the warp of sample k
    (t_u = k / (K - 1)) is the mean frame of the path at that point, made strictly increasing.
    K defaults to the reference's frame count.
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
    """Vertices at fractional frame indices ``t (K,)``: linear between neighbouring frames."""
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
    """Time-warped blend of related sequences: ``(F, V, 3)`` with F the weighted mean length,
    so blended timing follows the weights."""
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
        out[k] = blender.blend(meshes, w) if blender is not None else linear_blend(meshes, w)
        if progress is not None:
            progress(k + 1, n_out)
    return out
