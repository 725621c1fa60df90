"""Where the robot stands and where the table is: the facts every layer shares.

OBJECTS.md puts the table top about 0.72 m above the floor. Where base_link (the torso's
bottom) stands is ours to choose: at 0.85 m the shoulder is 1.105 m above the floor, a
1.44 m humanoid's, and the table top lies 0.385 m below the shoulder. Standing higher
(0.90 m) left the wrist without the range to take the cup from the side with the fingers
horizontal (no reachable cell on the table), so we stand at 0.85 m.

Objects stand on the table: the detector fits only part of an upright object's side
(measured: the bottle's handle ended 45-50 mm above the table, the cup's 50-60 mm), and
``down_to_floor`` continues such a handle's axis segment to the table top, for the planner's
collision object and the fingers' surface.
"""

import numpy as np

TABLE_HEIGHT_ABOVE_FLOOR_M = 0.72  # OBJECTS.md
BASE_HEIGHT_M = 0.85               # base_link above the floor (our choice, see above)
TABLE_TOP_Z_M = round(TABLE_HEIGHT_ABOVE_FLOOR_M - BASE_HEIGHT_M, 6)  # in base_link: -0.13
# The table top in base_link: in front of the robot, reaching across to the right arm's side.
TABLE_X_MIN_M, TABLE_X_MAX_M = 0.15, 0.75
TABLE_Y_MIN_M, TABLE_Y_MAX_M = -0.6, 0.3
TABLE_THICKNESS_M = 0.04

# A handle counts as upright (its object standing, taken from the side) within 45 deg of
# vertical.
UPRIGHT_COSINE = float(np.cos(np.pi / 4))


def is_upright(axis: np.ndarray) -> bool:
    """Whether a handle along ``axis`` (3,) (any length) is upright (UPRIGHT_COSINE)."""
    unit = np.asarray(axis, dtype=float)
    return abs(float(unit[2])) >= UPRIGHT_COSINE * max(float(np.linalg.norm(unit)), 1e-12)


def down_to_floor(center: np.ndarray, axis: np.ndarray, extent: float, floor: float
                  ) -> tuple[np.ndarray, float]:
    """An upright axis segment (centre (3,) [m], axis (3,), extent [m]) continued down to
    height ``floor`` [m]: its new centre and extent. A segment that is not upright, or
    already reaches the floor, is returned as it is."""
    center = np.asarray(center, dtype=float)
    unit = np.asarray(axis, dtype=float) / max(float(np.linalg.norm(axis)), 1e-12)
    up = abs(float(unit[2]))
    low = float(center[2]) - 0.5 * extent * up
    if not is_upright(unit) or low <= floor:
        return center, float(extent)
    grow = (low - floor) / up
    return center - 0.5 * grow * np.sign(unit[2]) * unit, float(extent) + grow
