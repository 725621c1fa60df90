"""errors.check_rigid: the one check of a rigid transform the fingers, the planner, the
simulated Kinect and the perception frames share."""

import numpy as np
import pytest

from ar601m_grasp.errors import RIGID_TOLERANCE, InvalidInputError, check_rigid


def _turned(angle: float) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(angle), np.sin(angle)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (0.4, -0.2, 0.1)
    return T


def test_a_rigid_transform_passes_within_the_tolerance():
    T = _turned(0.7)
    T[:3, :3] += RIGID_TOLERANCE / 10.0
    np.testing.assert_array_equal(check_rigid('T', T), T)


@pytest.mark.parametrize('broken', ['reflection', 'scaled', 'last row'])
def test_what_is_not_rigid_is_refused_by_name(broken):
    T = _turned(0.7)
    if broken == 'reflection':
        T[:3, 2] *= -1.0
    elif broken == 'scaled':
        T[:3, :3] *= 1.01
    else:
        T[3, 0] = 0.5
    with pytest.raises(InvalidInputError, match='T_palm must be a rigid transform'):
        check_rigid('T_palm', T)


def test_nan_and_shape_are_refused_before_the_rotation_test():
    with pytest.raises(InvalidInputError, match='shape'):
        check_rigid('T', np.eye(3))
    T = np.eye(4)
    T[0, 3] = np.nan
    with pytest.raises(InvalidInputError, match='NaN'):
        check_rigid('T', T)
