"""Linear blend skinning and the skirt's secondary motion."""

from __future__ import annotations

import numpy as np

from surfanim.studio.skeleton import BONE_REST_ORIGINS


def linear_blend_skinning(
    rest: np.ndarray,
    bone_index: np.ndarray,
    bone_weight: np.ndarray,
    rotations: np.ndarray,
    origins: np.ndarray,
    *,
    chunk: int = 16,
) -> np.ndarray:
    """Pose a rest mesh by per-frame bone transforms.

    Each bone maps ``x`` to ``R (x - rest_origin) + origin`` (``rest_origin`` from
    ``BONE_REST_ORIGINS``); a vertex takes the weighted sum.

    Parameters
    ----------
    rest : (V, 3) float
        Rest-pose vertices, metres.
    bone_index : (V, K) int
        Bones of each vertex.
    bone_weight : (V, K) float
        Their weights, rows summing to 1.
    rotations : (F, B, 3, 3) float
        Bone rotations (:func:`~surfanim.studio.skeleton.bone_frames`).
    origins : (F, B, 3) float
        Bone origins, metres.
    chunk : int
        Frames per chunk, bounding the ``(chunk, V, K, 3, 3)`` temporaries.

    Returns
    -------
    (F, V, 3) float32
        Posed vertices, metres.
    """
    F = rotations.shape[0]
    out = np.empty((F, rest.shape[0], 3), np.float32)
    local = (rest[:, None, :] - BONE_REST_ORIGINS[bone_index]).astype(np.float32)  # (V, K, 3)
    w = bone_weight.astype(np.float32)
    rot32 = rotations.astype(np.float32)
    org32 = origins.astype(np.float32)
    for s in range(0, F, chunk):
        r = rot32[s : s + chunk][:, bone_index]  # (f, V, K, 3, 3)
        o = org32[s : s + chunk][:, bone_index]  # (f, V, K, 3)
        posed = np.einsum("fvkij,vkj->fvki", r, local) + o
        out[s : s + chunk] = np.einsum("fvki,vk->fvi", posed, w)
    return out


def skirt_offsets(
    pelvis: np.ndarray, fps: float, *, freq: float = 1.7, damping: float = 0.22, limit: float = 0.10, substeps: int = 8
) -> np.ndarray:
    """Lag of the skirt hem behind the pelvis: a damped spring driven by the pelvis's
    acceleration. Starts at rest.

    Parameters
    ----------
    pelvis : (F, 3) float
        Pelvis positions, metres.
    fps : float
        Frames per second.
    freq : float
        The spring's natural frequency, Hz.
    damping : float
        Damping ratio (1 is critical).
    limit : float
        Largest lag, metres; longer ones are scaled down to it.
    substeps : int
        Integration steps per frame.

    Returns
    -------
    (F, 3) float64
        Offset of the hem, metres (world space).
    """
    acc = np.gradient(np.gradient(pelvis, axis=0), axis=0) * fps * fps
    w0 = 2 * np.pi * freq
    x = np.zeros(3)
    v = np.zeros(3)
    out = np.zeros_like(pelvis)
    dt = 1.0 / (fps * substeps)
    # Settle on the initial acceleration so a cyclic clip does not start with a jolt.
    x = -acc[0] / (w0 * w0)
    for f in range(len(pelvis)):
        for _ in range(substeps):
            a = -w0 * w0 * x - 2 * damping * w0 * v - acc[f]
            v = v + a * dt
            x = x + v * dt
        out[f] = x
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return out * np.minimum(1.0, limit / np.maximum(norm, 1e-9))
