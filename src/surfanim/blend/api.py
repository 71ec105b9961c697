"""``blend(meshes, weights, method=...)``: one call for every blending method."""

from __future__ import annotations

from typing import Literal

import numpy as np

from surfanim.blend.nonlinear import NonlinearBlender, _check_weights, linear_blend

_CACHE: dict = {}


def blend(meshes, weights, *, faces=None, method: Literal["nonlinear", "linear"] = "nonlinear",
          reference=None) -> np.ndarray:
    """Blend ``meshes (N, V, 3)`` sharing ``faces (T, 3)`` with ``weights (N,)``.

    method : ``"nonlinear"`` (rotation-aware Poisson blend, the default) or ``"linear"``.
    reference : the mesh gradients are measured against (default: the first mesh). The
        factorisation is cached per (reference, faces), so repeated blends on one
        connectivity cost a back-substitution each.
    """
    meshes = np.asarray(meshes, np.float32)
    w = _check_weights(weights, len(meshes))
    if method == "linear":
        return linear_blend(meshes, w)
    if method != "nonlinear":
        raise ValueError(f"method must be 'nonlinear' or 'linear', not {method!r}")
    if faces is None:
        raise ValueError("the non-linear blend needs the shared faces")
    ref = meshes[0] if reference is None else np.asarray(reference, np.float32)
    key = (ref.tobytes().__hash__(), np.asarray(faces).tobytes().__hash__())
    blender = _CACHE.get(key)
    if blender is None:
        _CACHE.clear()  # keep one connectivity: factorisations are large
        blender = _CACHE[key] = NonlinearBlender(ref, faces)
    return blender.blend(meshes, w)
