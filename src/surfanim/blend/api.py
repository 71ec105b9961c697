"""``blend(meshes, weights, method=...)``: one call for every blending method."""

from __future__ import annotations

import hashlib
from typing import Literal

import numpy as np

from surfanim.blend.nonlinear import HybridBlender, NonlinearBlender, _check_weights, linear_blend
from surfanim.errors import InputError, ParameterError

_CACHE: dict = {}


def _digest(*arrays: np.ndarray) -> bytes:
    """blake2b of the arrays' shapes, dtypes and bytes: a cache key that cannot go stale."""
    h = hashlib.blake2b(digest_size=16)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.shape}{a.dtype.str}".encode())
        h.update(a.reshape(-1).view(np.uint8).data)
    return h.digest()


def blend(
    meshes,
    weights,
    *,
    faces=None,
    method: Literal["nonlinear", "linear", "hybrid"] = "nonlinear",
    reference=None,
    samples: int = 9,
) -> np.ndarray:
    """Blend meshes of one connectivity with weights, by any of the blending methods.

    The factorisation (and the hybrid's samples) are cached for the last connectivity and mesh
    pair, and the non-linear blend's per-triangle decompositions for the last few mesh sets
    (:meth:`NonlinearBlender.blend`), all keyed by content hashes: repeated blends of the same
    meshes, at any weights, cost a back-substitution (or a lerp) each.

    Parameters
    ----------
    meshes : (N, V, 3) float
        The meshes, metres.
    weights : (N,) float
        Non-negative, not all zero; normalised to sum to 1.
    faces : (T, 3) int, optional
        The shared triangles; needed by every method but ``"linear"``.
    method : {"nonlinear", "linear", "hybrid"}
        ``"nonlinear"``: rotation-aware Poisson blend (the default; on a closed surface it
        keeps the inputs' weighted mean volume, :meth:`NonlinearBlender.keep_volume`). ``"linear"``: weighted
        vertex average. ``"hybrid"``: two meshes only, ``samples`` non-linear blends
        precomputed on first use, then linear interpolation between the nearest two (for
        real-time use).
    reference : (V, 3) float, optional
        The mesh gradients are measured against; default the first mesh.
    samples : int
        Precomputed blends of the hybrid method, at least 2.

    Returns
    -------
    (V, 3) float32
        The blended mesh, metres, by ``method``.

    Raises
    ------
    ParameterError
        ``weights`` as :meth:`NonlinearBlender.blend`; an unknown ``method``; ``samples``
        below 2.
    InputError
        No ``faces`` for the non-linear or hybrid blend; not two meshes for the hybrid one.
    TopologyMismatchError
        As :meth:`NonlinearBlender.blend`.

    Examples
    --------
    >>> import surfanim
    >>> walk = surfanim.build_studio(n_vertices=2000, motions=["walk"])["walk"]
    >>> mesh = surfanim.blend(walk.vertices[[0, 10]], [0.3, 0.7], faces=walk.faces)
    >>> mesh.shape == walk.vertices[0].shape, mesh.dtype
    (True, dtype('float32'))
    >>> bool(abs(surfanim.blend(walk.vertices[[0, 10]], [1.0, 0.0], faces=walk.faces) - walk.vertices[0]).max() < 1e-3)
    True
    """
    meshes = np.asarray(meshes, np.float32)
    w = _check_weights(weights, len(meshes))
    if method == "linear":
        return linear_blend(meshes, w)
    if method not in ("nonlinear", "hybrid"):
        raise ParameterError(f"method must be 'nonlinear', 'linear' or 'hybrid', not {method!r}", "method")
    if faces is None:
        raise InputError("the non-linear blend needs the shared faces")
    ref = meshes[0] if reference is None else np.asarray(reference, np.float32)
    key, blender = _cached_blender(ref, faces)
    if method == "nonlinear":
        return blender.blend(meshes, w)
    if len(meshes) != 2:
        raise InputError("the hybrid blend interpolates between two meshes")
    return _cached_hybrid(key, blender, meshes, samples).blend(w[1])


def _cached_blender(ref: np.ndarray, faces) -> tuple:
    """The content key of ``ref`` and ``faces`` and their NonlinearBlender, from the cache
    when it holds them."""
    key = _digest(ref, np.asarray(faces))
    blender = _CACHE.get(key)
    if blender is None:
        _CACHE.clear()  # keep one connectivity: factorisations are large
        blender = _CACHE[key] = NonlinearBlender(ref, faces)
    return key, blender


def _cached_hybrid(key, blender, meshes: np.ndarray, samples: int):
    """The HybridBlender of the two ``meshes`` on ``blender`` (content key ``key``), from the
    cache when it holds it (one mesh pair is kept)."""
    hkey = ("hybrid", key, _digest(meshes), samples)
    hybrid = _CACHE.get(hkey)
    if hybrid is None:
        for k in [k for k in _CACHE if isinstance(k, tuple)]:
            del _CACHE[k]
        hybrid = _CACHE[hkey] = HybridBlender(blender, meshes, samples=samples)
    return hybrid
