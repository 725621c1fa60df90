"""The planner's fast paths give the answers of the slow ones: batched collision checks, the
batched edge validator of RRTConnect, the memo of collision pairs, the IK on the arm model."""

import itertools

import numpy as np
import pytest

from ar601m_grasp.errors import PlanningError
from ar601m_grasp.planning import (
    CollisionMode,
    JointSpacePlanner,
    PlanningScene,
    SceneConfig,
    SceneObject,
    densify,
)
from ar601m_grasp.planning import CollisionTableConfig as TableConfig
from ar601m_grasp.planning.rrt import _bisection_order, edge_states
from ar601m_grasp.robot.arm_model import shared_arm_model

TABLE = TableConfig()
OBJECT = SceneObject.cylinder([0.3, -0.2, TABLE.top_z + 0.08], [0, 0, 1], 0.03, 0.16)
OTHER = SceneObject.box([0.35, -0.1, TABLE.top_z + 0.05], np.eye(3), [0.06, 0.04, 0.1])


@pytest.fixture(scope='module')
def scene(robot_model):
    return PlanningScene(robot_model, SceneConfig(), target_object=OBJECT)


@pytest.fixture(scope='module')
def states(robot_model):
    """Random states, and states near the object and the table (where paddings decide)."""
    rng = np.random.default_rng(17)
    far = [robot_model.random_arm_configuration(rng) for _ in range(600)]
    base = np.array([0.3, -0.4, 0.0, -1.2, 0.0, 0.0, 0.0])
    near = np.clip(base + rng.normal(0.0, 0.5, (600, robot_model.n_arm)),
                   robot_model.arm_lower, robot_model.arm_upper)
    return np.vstack([far, near])


@pytest.mark.parametrize('mode', list(CollisionMode))
@pytest.mark.parametrize('padding_scale', [1.0, 0.5])
def test_batch_checker_agrees_with_the_state_checker(scene, states, mode, padding_scale):
    """Every state gets the verdict of the one-state checker, and the first hit is the first
    state that checker rejects."""
    one = scene.state_checker(mode, padding_scale=padding_scale)
    batch = scene.batch_checker(mode, padding_scale=padding_scale)
    expected = np.array([one(q) for q in states])
    assert 0.1 < expected.mean() < 0.95  # both verdicts occur
    got = np.array([batch.first_collision(q[None, :]) is None for q in states])
    np.testing.assert_array_equal(got, expected)
    first = batch.first_collision(states)
    assert first == int(np.argmin(expected))
    free = states[expected]
    assert batch.first_collision(free) is None and batch.all_free(free)
    assert batch.first_collision(states[:0]) is None


def test_first_invalid_state_stops_at_the_first_limit_or_collision(scene, states, robot_model):
    one = scene.state_checker(CollisionMode.TRANSIT)
    valid = [q for q in states if one(q)]
    outside = valid[0].copy()
    outside[0] = robot_model.arm_upper[0] + 0.1
    colliding = next(q for q in states if not one(q))
    path = np.array([valid[1], outside, colliding])
    np.testing.assert_array_equal(scene.first_invalid_state(path), outside)
    path = np.array([valid[1], colliding, outside])
    np.testing.assert_array_equal(scene.first_invalid_state(path), colliding)
    assert scene.first_invalid_state(np.array(valid[:20])) is None


def test_batch_checker_rejects_a_bad_padding_scale(scene):
    with pytest.raises(ValueError, match=r'padding_scale must be in \(0, 1\]'):
        scene.batch_checker(CollisionMode.TRANSIT, padding_scale=1.5)


def test_scene_with_another_object_has_the_pairs_of_a_new_scene(scene, robot_model):
    """The pair memo shared by with_object copies gives the pairs a fresh scene computes."""
    for obj in (OTHER, OTHER.with_parts([OBJECT]), None):
        fresh = PlanningScene(robot_model, SceneConfig(), target_object=obj)
        assert scene.with_object(obj).pairs == fresh.pairs


@pytest.mark.parametrize('count', [1, 2, 3, 7, 8, 50])
def test_bisection_order_visits_every_step_once_end_first(count):
    order = _bisection_order(count)
    assert order[0] == count
    assert sorted(order.tolist()) == list(range(1, count + 1))
    if count >= 3:
        assert order[1] == (1 + count - 1) // 2  # then the middle, as OMPL's validator


def test_batched_edges_plan_the_paths_of_ompls_validator(scene, robot_model):
    """RRTConnect with the batched edge test plans, state for state, the path it plans with
    OMPL's discrete validator (same seed; shortcutting bounded by passes, not the clock)."""
    lower, upper = robot_model.arm_lower, robot_model.arm_upper
    rng = np.random.default_rng(3)
    check = scene.state_checker(CollisionMode.TRANSIT)
    batch = scene.batch_checker(CollisionMode.TRANSIT)
    free = [q for q in (robot_model.random_arm_configuration(rng) for _ in range(400))
            if check(q)]
    pairs = [(free[2 * k], free[2 * k + 1]) for k in range(4)]
    for start, goal in pairs:
        paths = []
        for motion_valid in (None, batch.all_free):
            planner = JointSpacePlanner(lower, upper, check, resolution=0.04,
                                        planner_range=2.0, motion_valid=motion_valid)
            paths.append(planner.plan(start, goal[None, :], timeout=5.0, simplify_time=5.0,
                                      shortcut_passes=6, seed=11).waypoints)
        np.testing.assert_array_equal(paths[0], paths[1])


def test_ik_arm_model_places_every_frame_as_the_full_model(robot_model):
    """The shared 7-joint model (hand open) puts the palm and the tips where RobotModel does."""
    import pinocchio as pin

    arm = shared_arm_model(robot_model, robot_model.open_hand())
    assert shared_arm_model(robot_model, robot_model.open_hand()) is arm
    data = arm.createData()
    rng = np.random.default_rng(4)
    frames = [robot_model.palm_frame, *(f.tip_frame for f in robot_model.fingers)]
    for _ in range(10):
        q = robot_model.random_arm_configuration(rng)
        pin.framesForwardKinematics(arm, data, q)
        expected = robot_model.frame_poses(q, frames)
        for frame in frames:
            np.testing.assert_allclose(data.oMf[arm.getFrameId(frame)].homogeneous,
                                       expected[frame], atol=1e-12)



def test_a_free_straight_edge_skips_the_search(scene, robot_model):
    """Goals whose straight edge from the start is free (OMPL's states for it, in one batch)
    are reached by that edge, the first such goal; a blocked one is searched for."""
    lower, upper = robot_model.arm_lower, robot_model.arm_upper
    check = scene.state_checker(CollisionMode.TRANSIT)
    batch = scene.batch_checker(CollisionMode.TRANSIT)
    planner = JointSpacePlanner(lower, upper, check, resolution=0.04, planner_range=2.0,
                                motion_valid=batch.all_free)
    rng = np.random.default_rng(5)
    free = [q for q in (robot_model.random_arm_configuration(rng) for _ in range(400))
            if check(q)]
    direct = blocked = None
    for a, b in itertools.combinations(free[:40], 2):
        edge = densify(np.stack([a, b]), 0.01)
        clear = batch.all_free(edge)
        if clear and direct is None:
            direct = (a, b)
        if not clear and blocked is None:
            blocked = (a, b)
    assert direct is not None and blocked is not None
    start, goal = direct
    path = planner.plan(start, np.stack([blocked[1], goal]) if not batch.all_free(
        densify(np.stack([start, blocked[1]]), 0.01)) else goal[None, :], timeout=5.0,
        simplify_time=1.0, seed=3)
    np.testing.assert_array_equal(path.waypoints, np.stack([start, goal]))
    assert path.planning_time == 0.0
    start, goal = blocked
    path = planner.plan(start, goal[None, :], timeout=5.0, simplify_time=1.0, seed=3)
    assert len(path.waypoints) > 2
    assert batch.all_free(densify(path.waypoints, 0.04))


@pytest.mark.parametrize('count', [1, 2, 7, 50])
def test_edge_states_are_ompls_interpolation_in_bisection_order(count):
    a, b = np.linspace(-1.0, 1.0, 7), np.linspace(0.5, -0.3, 7)
    states = edge_states(a, b, count)
    expected = a + (b - a) * (_bisection_order(count)[:, None] / count)
    np.testing.assert_allclose(states, expected, atol=1e-15)
    np.testing.assert_array_equal(states[0], b)


def _thin_wall(states):
    """Valid outside a wall 0.05 rad thick across the whole space at x = 0 (rows of (M, 2))."""
    return np.abs(np.atleast_2d(np.asarray(states, dtype=float))[:, 0]) >= 0.025


def test_a_lazy_search_returns_no_path_that_fails_the_full_test():
    """Edges tested at 3 times the resolution miss a wall thinner than that (a planner at that
    resolution plans through it); the lazy planner tests its path again at the resolution,
    then the tree's path, then searches at the resolution: here there is no path, and it
    says so instead of returning the coarse one."""
    lower, upper = -np.ones(2), np.ones(2)
    start, goal = np.array([-0.5, -0.5]), np.array([0.5, -0.4])

    def is_valid(state):
        return bool(_thin_wall([state[0], state[1]])[0])

    def motion_valid(states):
        return bool(_thin_wall(states).all())

    coarse = JointSpacePlanner(lower, upper, is_valid, resolution=0.12, planner_range=2.0,
                               motion_valid=motion_valid)
    lazy = JointSpacePlanner(lower, upper, is_valid, resolution=0.04, planner_range=2.0,
                             motion_valid=motion_valid, lazy_coarsening=3)
    through = coarse.plan(start, goal[None, :], timeout=1.0, simplify_time=0.1, seed=1)
    assert not _thin_wall(densify(through.waypoints, 0.01)).all()
    with pytest.raises(PlanningError, match='no collision-free path'):
        lazy.plan(start, goal[None, :], timeout=0.2, simplify_time=0.1, seed=1)
    with pytest.raises(ValueError, match='lazy_coarsening must be an integer >= 1'):
        JointSpacePlanner(lower, upper, is_valid, resolution=0.04, planner_range=2.0,
                          motion_valid=motion_valid, lazy_coarsening=0)


@pytest.mark.parametrize('mode', list(CollisionMode))
@pytest.mark.parametrize('padding_scale', [1.0, 0.5])
def test_a_modes_data_has_each_pairs_padding_and_activity(scene, mode, padding_scale):
    """The paddings set in one call (the matrix the batch checkers share, so their agreement
    test would not catch a wrong one) are each pair's, scaled; only the mode's pairs are on."""
    data = scene._mode_data(mode, padding_scale)
    assert len(scene.pairs) == len(scene.geometry_model.collisionPairs) > 0
    for k, pair in enumerate(scene.pairs):
        assert data.collisionRequests[k].security_margin == pytest.approx(
            pair.padding * padding_scale, abs=1e-15)
        assert bool(data.activeCollisionPairs[k]) == (mode in pair.modes)
