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

from dataclasses import dataclass

import numpy as np

from ar601m_grasp.config_fields import check_ranges, param
from ar601m_grasp.errors import InvalidInputError

TABLE_HEIGHT_ABOVE_FLOOR_M = 0.72  # OBJECTS.md
BASE_HEIGHT_M = 0.85               # base_link above the floor (our choice, see above)
TABLE_TOP_Z_M = round(TABLE_HEIGHT_ABOVE_FLOOR_M - BASE_HEIGHT_M, 6)  # in base_link: -0.13
# The table top in base_link: in front of the robot, reaching across to the right arm's side.
TABLE_X_MIN_M, TABLE_X_MAX_M = 0.15, 0.75
TABLE_Y_MIN_M, TABLE_Y_MAX_M = -0.6, 0.3
TABLE_THICKNESS_M = 0.04



@dataclass(frozen=True)
class TableConfig:
    """The table top, an axis-aligned slab in base_link: the one definition of where the table
    is. The simulator builds it (sim.config.PhysicalTableConfig adds its legs and friction),
    the planner avoids it (planning.config.CollisionTableConfig adds whether it does)."""

    x_min: float = param(TABLE_X_MIN_M, 'near edge of the table top along base_link x [m]',
                         -3.0, 3.0)
    x_max: float = param(TABLE_X_MAX_M, 'far edge of the table top along base_link x [m]',
                         -3.0, 3.0)
    y_min: float = param(TABLE_Y_MIN_M, 'right edge of the table top along base_link y [m]',
                         -3.0, 3.0)
    y_max: float = param(TABLE_Y_MAX_M, 'left edge of the table top along base_link y [m]',
                         -3.0, 3.0)
    top_z: float = param(TABLE_TOP_Z_M, 'height of the table top in base_link [m]', -2.0, 1.0)
    thickness: float = param(TABLE_THICKNESS_M, 'thickness of the table top [m]', 0.001, 1.0)

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.x_min >= self.x_max or self.y_min >= self.y_max:
            raise InvalidInputError(
                f'{type(self).__name__} needs x_min < x_max and y_min < y_max, got x '
                f'[{self.x_min}, {self.x_max}], y [{self.y_min}, {self.y_max}]')

    @property
    def centre(self) -> np.ndarray:
        """Centre of the table top's upper face in base_link (3,) [m]."""
        return np.array([(self.x_min + self.x_max) / 2, (self.y_min + self.y_max) / 2,
                         self.top_z])

    @property
    def size(self) -> np.ndarray:
        """Extent of the top along x, y, z (3,) [m]."""
        return np.array([self.x_max - self.x_min, self.y_max - self.y_min, self.thickness])

    def contains(self, points_xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Which points (N, 2) [m] (base_link x, y) lie on the top, ``margin`` [m] inside."""
        xy = np.atleast_2d(np.asarray(points_xy, dtype=np.float64))
        return ((xy[:, 0] >= self.x_min + margin) & (xy[:, 0] <= self.x_max - margin)
                & (xy[:, 1] >= self.y_min + margin) & (xy[:, 1] <= self.y_max - margin))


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
