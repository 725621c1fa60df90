"""Small vector and reduction helpers shared by the detector's stages."""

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


def mean_std(values: np.ndarray) -> tuple[float, float]:
    """np.mean and np.std of a 1-D float64 array: the same reductions in the same order, so
    the same bits. numpy's own functions spend about 20 us each on their arguments: most of
    a box fit's time on an object's few thousand points (it calls them 31 times)."""
    count = len(values)
    mean = np.add.reduce(values) / count
    deviation = values - mean
    deviation *= deviation
    return float(mean), float(np.sqrt(np.add.reduce(deviation) / count))


def median(values: np.ndarray) -> float:
    """np.median of a non-empty 1-D float64 array without NaN: the same order statistics
    and the same mean of the middle two (see mean_std for why not numpy's)."""
    half = len(values) // 2
    if len(values) % 2:
        return float(np.partition(values, half)[half])
    middle = np.partition(values, (half - 1, half))
    return float((middle[half - 1] + middle[half]) / 2)


def percentiles(values: np.ndarray, q) -> np.ndarray:
    """np.percentile(values, q) (method 'linear') of a non-empty 1-D float64 array without
    NaN, for percentiles q (K,) [0-100]: the same virtual indices, order statistics and
    interpolation, so the same bits (see mean_std for why not numpy's: its percentile also
    sorts the indices with np.unique, about 100 us a call)."""
    quantiles = np.true_divide(np.asarray(q, dtype=np.float64), 100)
    last = len(values) - 1
    virtual = last * quantiles
    below = np.clip(np.floor(virtual), 0, last).astype(np.intp)
    above = np.where(virtual >= last, last, np.minimum(below + 1, last))
    below = np.where(virtual >= last, last, below)
    ordered = np.partition(values, sorted({*below.tolist(), *above.tolist()}))
    low, high = ordered[below], ordered[above]
    # numpy's gamma is the distance from the lower index before it is clipped to the end
    # (where both bounds are the last value, so the interpolation gives it either way).
    gamma = virtual - np.where(virtual >= last, -1, below)
    step = high - low
    return np.where(gamma >= 0.5, high - step * (1 - gamma), low + step * gamma)
