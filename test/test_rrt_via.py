"""Via points before RRTConnect (rrt.JointSpacePlanner, via_points): taken where both edges pass
the full test, skipped where one is blocked (then the plan is the search's, unchanged), every
edge of the answer passes the full test, and a bad via point is refused with a reason."""

import numpy as np
import pytest

from ar601m_grasp.planning import ArmPlanner, JointSpacePlanner
from ar601m_grasp.planning.planner import VIA_POINTS
from ar601m_grasp.planning.rrt import edge_states

LOWER, UPPER = -np.ones(2), np.ones(2)
START, GOAL = np.array([-0.5, -0.5]), np.array([0.5, -0.5])
# Over the wall's gap: both edges clear the wall's top corners (y = 0.62 and 0.66 at x = -+0.1).
OVER = np.array([0.0, 0.95])
UNDER = np.array([0.0, -0.9])  # its edges cross the wall
RESOLUTION = 0.04


def _valid(states) -> np.ndarray:
    """A wall 0.2 rad thick at x = 0 with a gap above y = 0.6, and a sliver 0.02 thick inside
    the corner the path over the gap turns (where a shortcut tested coarsely may cross it)."""
    s = np.atleast_2d(np.asarray(states, dtype=float))
    wall = (np.abs(s[:, 0]) <= 0.1) & (s[:, 1] < 0.6)
    sliver = (np.abs(s[:, 0]) <= 0.03) & (np.abs(s[:, 1] - 0.71) <= 0.01)
    return ~(wall | sliver)


class _Counter:
    """The batch test, counting the states it is given."""

    def __init__(self) -> None:
        self.states = 0

    def __call__(self, states: np.ndarray) -> bool:
        self.states += len(states)
        return bool(_valid(states).all())


def _planner(via_points=None, lazy_coarsening=3):
    counter = _Counter()
    planner = JointSpacePlanner(
        LOWER, UPPER, lambda state: bool(_valid([state[0], state[1]])[0]),
        resolution=RESOLUTION, planner_range=2.0, motion_valid=counter,
        lazy_coarsening=lazy_coarsening, via_points=via_points)
    return planner, counter


def _plan(planner):
    return planner.plan(START, GOAL[None, :], timeout=2.0, simplify_time=1.0, seed=5)


def _edges_pass_the_full_test(waypoints: np.ndarray) -> bool:
    """Every edge free at the states OMPL's validator tests at RESOLUTION (L2 pieces)."""
    return all(_valid(edge_states(a, b, max(1, int(np.ceil(np.linalg.norm(b - a)
                                                            / RESOLUTION))))).all()
               for a, b in zip(waypoints[:-1], waypoints[1:]))


def test_a_free_via_point_is_taken_and_costs_fewer_states_than_the_search():
    searched, search_counter = _planner()
    via, via_counter = _planner(np.stack([UNDER, OVER]))
    found = _plan(via)
    path = found.waypoints
    np.testing.assert_array_equal(path[0], START)
    np.testing.assert_array_equal(path[-1], GOAL)
    assert _edges_pass_the_full_test(path)
    assert path[:, 1].max() > 0.6  # over the gap, the way through OVER
    assert found.planning_time < 0.1
    _plan(searched)
    assert via_counter.states < search_counter.states


def test_blocked_via_points_leave_the_search_as_it_was():
    plain = _plan(_planner()[0]).waypoints
    blocked = _plan(_planner(UNDER[None, :])[0]).waypoints
    np.testing.assert_array_equal(blocked, plain)


@pytest.mark.parametrize('coarsening', [1, 2, 3])
def test_a_via_paths_shortcuts_pass_the_full_test(coarsening, monkeypatch):
    """Shortcut coarsely, a via path's corner cut may cross the sliver; the path returned is
    tested again at the resolution and, where that fails, shortcut again at it (at
    coarsening 3 some of these seeds need that: the second shortcutting is counted)."""
    passes = []
    shortcut = JointSpacePlanner._shortcut

    def counted(self, *args):
        passes.append(self._validator.coarsening)
        return shortcut(self, *args)

    monkeypatch.setattr(JointSpacePlanner, '_shortcut', counted)
    for seed in range(6):
        planner, _ = _planner(OVER[None, :], lazy_coarsening=coarsening)
        path = planner.plan(START, GOAL[None, :], timeout=2.0, simplify_time=1.0,
                            seed=seed).waypoints
        assert _edges_pass_the_full_test(path), (coarsening, seed)
    assert passes.count(1) == (len(passes) - 6 if coarsening > 1 else 6)
    if coarsening == 3:
        assert passes.count(1) > 0  # the fallback ran


def test_via_points_outside_the_limits_or_misshaped_are_refused(robot_model):
    with pytest.raises(ValueError, match=r'via points \[1\] lie outside the joint limits'):
        _planner(np.array([OVER, [0.0, 1.5]]))
    with pytest.raises(ValueError, match=r'via_points must have shape \(-1, 2\)'):
        _planner(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r'via points \[0\] lie outside the joint limits'):
        ArmPlanner(robot_model, via_points=np.full((1, robot_model.n_arm), 9.0))
    with pytest.raises(ValueError, match=r'via_points must have shape \(-1, 7\)'):
        ArmPlanner(robot_model, via_points=np.zeros(5))


def test_the_shipped_via_points_lie_inside_the_limits_and_are_used(robot_model):
    """ArmPlanner's default via points are the AR-601M's (VIA_POINTS), inside its limits;
    an empty array turns them off."""
    planner = ArmPlanner(robot_model)
    np.testing.assert_array_equal(planner.via_points, np.array(VIA_POINTS))
    assert np.all(planner.via_points >= robot_model.arm_lower)
    assert np.all(planner.via_points <= robot_model.arm_upper)
    assert ArmPlanner(robot_model, via_points=np.empty((0, 7))).via_points.shape == (0, 7)
