"""Small vector helpers shared by the detector's stages."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def cross(a: npt.ArrayLike, b: npt.ArrayLike) -> np.ndarray:
    """a x b of 3-vectors (3,) or of rows (..., 3), as np.cross computes it.

    np.cross's generality (axis moves, broadcasting checks) costs 20 us for two 3-vectors
    and 200 us for a few hundred rows; the detector calls it per fit and per level.
    """
    u, v = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if u.ndim == 1 and v.ndim == 1:
        return np.array([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                         u[0] * v[1] - u[1] * v[0]])
    a0, a1, a2 = u[..., 0], u[..., 1], u[..., 2]
    b0, b1, b2 = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
