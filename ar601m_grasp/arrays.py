"""Small array helpers shared by every layer (perception, grasp, planning)."""

from __future__ import annotations

import numpy as np


def frozen_array(array) -> np.ndarray:
    """A read-only float64 copy of ``array``: the frozen dataclasses' array fields are
    immutable values, as their other fields are."""
    out = np.array(array, dtype=np.float64)
    out.setflags(write=False)
    return out
