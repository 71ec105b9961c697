"""Colours of a surface: the one sRGB-to-linear conversion (glTF ``COLOR_0``, USD colour
primvars and three.js vertex colours are all linear, the sequences' vertex colours sRGB) and
the plain colour of a surface with neither texture nor vertex colours."""

from __future__ import annotations

import numpy as np

__all__ = ["PLAIN_COLOR", "srgb_to_linear"]

#: The plain colour of a surface with neither texture nor vertex colours (sRGB, 0-255).
PLAIN_COLOR = (214, 160, 120)


def srgb_to_linear(colors) -> np.ndarray:
    """sRGB 0-255 colours to linear 0-1 (the IEC 61966-2-1 transfer curve).

    Parameters
    ----------
    colors : (V, 3|4) array-like
        sRGB colours, 0-255; an alpha channel is dropped.

    Returns
    -------
    (V, 3) float32
        Linear RGB, computed in float64 (so every writer gives the same bits).
    """
    c = np.asarray(colors, np.float64)[..., :3] / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)
