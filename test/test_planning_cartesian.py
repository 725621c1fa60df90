"""Straight palm motions (pose interpolation, IK-followed paths) and RRTConnect on its own."""

import time

import numpy as np
import pinocchio as pin
import pytest

from ar601m_grasp.errors import InvalidInputError, PlanningError
from ar601m_grasp.planning import (
    CollisionMode,
    JointSpacePlanner,
    PlanningScene,
    cartesian_path,
    densify,
    interpolate_poses,
)
from ar601m_grasp.robot.ik import IkSolver

STEP, ROTATION_STEP = 0.01, 0.05
# The arm reaching over a table whose top is at z = -0.18, the palm 13 cm above it: room for
# straight moves. (The default table stands higher; this test keeps a scene of its own.)
Q_OVER_TABLE = np.array([0.179, 0.554, 0.798, 1.311, 1.015, -0.43, -0.504])
TABLE_TOP_Z = -0.18


@pytest.fixture(scope='module')
def scene(robot_model):
    from ar601m_grasp.planning.config import CollisionTableConfig as TableConfig
    from ar601m_grasp.planning.config import SceneConfig

    return PlanningScene(robot_model, SceneConfig(table=TableConfig(top_z=TABLE_TOP_Z)))


@pytest.fixture(scope='module')
def ik(robot_model):
    return IkSolver(robot_model)


def test_interpolated_poses_move_straight_in_bounded_steps():
    rng = np.random.default_rng(0)
    for _ in range(10):
        T_a, T_b = np.eye(4), np.eye(4)
        T_a[:3, :3] = pin.exp3(rng.uniform(-1, 1, 3))
        T_b[:3, :3] = pin.exp3(rng.uniform(-1, 1, 3))
        T_a[:3, 3], T_b[:3, 3] = rng.uniform(-0.2, 0.2, (2, 3))
        poses = interpolate_poses(T_a, T_b, step=STEP, rotation_step=ROTATION_STEP)
        np.testing.assert_allclose(poses[0], T_a, atol=1e-12)
        np.testing.assert_allclose(poses[-1], T_b, atol=1e-12)
        positions = poses[:, :3, 3]
        steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
        assert steps.max() <= STEP + 1e-12
        # On the segment, evenly.
        line = T_b[:3, 3] - T_a[:3, 3]
        across = np.cross(positions - T_a[:3, 3], line / np.linalg.norm(line))
        assert np.abs(across).max() < 1e-12
        turns = [np.linalg.norm(pin.log3(a[:3, :3].T @ b[:3, :3]))
                 for a, b in zip(poses[:-1], poses[1:])]
        assert max(turns) <= ROTATION_STEP + 1e-9
        assert np.ptp(turns) < 1e-9  # one fixed axis, at a constant rate
        for T in poses:
            R = T[:3, :3]
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_interpolation_rejects_bad_steps():
    with pytest.raises(InvalidInputError):
        interpolate_poses(np.eye(4), np.eye(4), step=0.0, rotation_step=0.1)
    with pytest.raises(InvalidInputError):
        interpolate_poses(np.full((4, 4), np.nan), np.eye(4), step=0.01, rotation_step=0.1)


def test_cartesian_path_follows_the_line(robot_model, scene, ik):
    T_start = robot_model.forward_kinematics(Q_OVER_TABLE)
    T_goal = T_start.copy()
    T_goal[:3, 3] += [0.0, 0.0, 0.08]  # 8 cm up
    path = cartesian_path(ik, scene, Q_OVER_TABLE, T_goal, mode=CollisionMode.LIFT, step=STEP,
                          rotation_step=ROTATION_STEP, max_joint_jump=0.15, resolution=0.02,
                          deadline=time.perf_counter() + 1.0)
    assert len(path) >= 9
    np.testing.assert_array_equal(path[0], Q_OVER_TABLE)
    for q in densify(path, 0.005):  # between waypoints, too, the palm stays on the line
        p = robot_model.forward_kinematics(q)[:3, 3]
        assert np.linalg.norm(p[:2] - T_start[:2, 3]) < 1e-3
    T_end = robot_model.forward_kinematics(path[-1])
    assert np.linalg.norm(T_end[:3, 3] - T_goal[:3, 3]) <= ik.config.position_tolerance
    assert np.linalg.norm(pin.log3(T_end[:3, :3].T @ T_goal[:3, :3])) <= \
        ik.config.orientation_tolerance
    assert np.abs(np.diff(path, axis=0)).max() <= 0.15
    assert scene.first_invalid(path, CollisionMode.LIFT, resolution=0.01) is None


def test_cartesian_path_stops_at_a_collision(robot_model, scene, ik):
    T_start = robot_model.forward_kinematics(Q_OVER_TABLE)
    T_down = T_start.copy()
    T_down[2, 3] = scene.config.table.top_z - 0.05  # through the table top
    with pytest.raises(PlanningError, match='table'):
        cartesian_path(ik, scene, Q_OVER_TABLE, T_down, mode=CollisionMode.APPROACH, step=STEP,
                       rotation_step=ROTATION_STEP, max_joint_jump=0.15, resolution=0.02,
                       deadline=time.perf_counter() + 1.0)


def test_cartesian_path_reports_a_jump_or_no_solution(robot_model, scene, ik):
    T_start = robot_model.forward_kinematics(Q_OVER_TABLE)
    T_far = T_start.copy()
    T_far[:3, 3] += [0.6, 0.0, 0.0]  # beyond the reach
    with pytest.raises(PlanningError, match='no IK solution|jump'):
        cartesian_path(ik, scene, Q_OVER_TABLE, T_far, mode=CollisionMode.LIFT, step=STEP,
                       rotation_step=ROTATION_STEP, max_joint_jump=0.15, resolution=0.02,
                       deadline=time.perf_counter() + 1.0)
    with pytest.raises(PlanningError, match='out of time'):
        cartesian_path(ik, scene, Q_OVER_TABLE, T_far, mode=CollisionMode.LIFT, step=STEP,
                       rotation_step=ROTATION_STEP, max_joint_jump=0.15, resolution=0.02,
                       deadline=time.perf_counter() - 1.0)


def test_a_cartesian_path_given_a_minimum_distance_ends_where_the_arm_cannot_go_on(
        robot_model, scene, ik):
    T_start = robot_model.forward_kinematics(Q_OVER_TABLE)
    T_far = T_start.copy()
    T_far[:3, 3] += [0.6, 0.0, 0.0]  # beyond the reach
    kwargs = dict(mode=CollisionMode.LIFT, step=STEP, rotation_step=ROTATION_STEP,
                  max_joint_jump=0.15, resolution=0.02)
    path = cartesian_path(ik, scene, Q_OVER_TABLE, T_far, min_distance=0.05,
                          deadline=time.perf_counter() + 2.0, **kwargs)
    ends = [robot_model.forward_kinematics(q)[:3, 3] for q in (path[0], path[-1])]
    gone = float(np.linalg.norm(ends[1] - ends[0]))
    assert 0.05 <= gone < 0.6
    # On the line, in bounded joint steps, collision-free: a straight motion cut short.
    assert np.linalg.norm(np.cross(ends[1] - T_start[:3, 3], [1.0, 0.0, 0.0])) < 1e-3
    assert np.abs(np.diff(path, axis=0)).max() <= 0.15
    assert scene.first_invalid(path, CollisionMode.LIFT, resolution=0.01) is None
    # Further than the arm goes before it stops: the motion fails as without a minimum.
    with pytest.raises(PlanningError, match='no IK solution|jump'):
        cartesian_path(ik, scene, Q_OVER_TABLE, T_far, min_distance=gone + 0.02,
                       deadline=time.perf_counter() + 2.0, **kwargs)
    # A collision is no place to stop.
    T_down = T_start.copy()
    T_down[2, 3] = scene.config.table.top_z - 0.05
    with pytest.raises(PlanningError, match='table'):
        cartesian_path(ik, scene, Q_OVER_TABLE, T_down, min_distance=0.01,
                       deadline=time.perf_counter() + 2.0,
                       **{**kwargs, 'mode': CollisionMode.APPROACH})


def test_rrt_path_is_valid_and_ends_exactly_at_a_goal(robot_model, scene):
    rng = np.random.default_rng(2)
    checker = scene.state_checker(CollisionMode.TRANSIT)
    rrt = JointSpacePlanner(robot_model.arm_lower, robot_model.arm_upper, checker,
                            resolution=0.04, planner_range=2.0)
    valid = [q for q in (robot_model.random_arm_configuration(rng) for _ in range(200))
             if scene.is_valid(q)]
    for start, goal in zip(valid[0:6:2], valid[1:6:2]):
        # The second goal is in collision-free space too; the path may end at either.
        goals = np.stack([goal, valid[-1]])
        path = rrt.plan(start, goals, timeout=1.0, simplify_time=0.01)
        np.testing.assert_array_equal(path.waypoints[0], start)
        np.testing.assert_array_equal(path.waypoints[-1], goals[path.goal_index])
        # Edges checked every 0.04 rad (L2) keep at least half the padding between checks.
        assert scene.first_invalid_state(densify(path.waypoints, 0.01),
                                         padding_scale=0.5) is None
        assert path.planning_time > 0.0


def test_a_seeded_rrt_plans_the_same_path_whatever_ran_before(robot_model, scene):
    rrt = JointSpacePlanner(robot_model.arm_lower, robot_model.arm_upper,
                            scene.state_checker(CollisionMode.TRANSIT), resolution=0.04,
                            planner_range=2.0)
    rng = np.random.default_rng(5)
    valid = [q for q in (robot_model.random_arm_configuration(rng) for _ in range(200))
             if scene.is_valid(q)]
    # Two configurations the straight edge between cannot join: the search must sample.
    start, goal = next((a, b) for a, b in zip(valid[0::2], valid[1::2])
                       if scene.first_invalid_state(densify(np.stack([a, b]), 0.02)) is not None)

    def plan(seed):
        return rrt.plan(start, goal[None], timeout=2.0, simplify_time=0.02, seed=seed).waypoints

    first = plan(seed=3)
    unseeded = [plan(seed=None) for _ in range(2)]  # moves OMPL's process-wide sequence on
    np.testing.assert_array_equal(plan(seed=3), first)
    # Without a seed the samples differ, so the paths do.
    assert not all(len(p) == len(unseeded[0]) and np.array_equal(p, unseeded[0])
                   for p in (first, unseeded[1]))
    with pytest.raises(InvalidInputError):
        plan(seed=-1)


def test_rrt_rejects_bad_input(robot_model):
    def free(state):
        return True

    with pytest.raises(InvalidInputError):
        JointSpacePlanner(robot_model.arm_upper, robot_model.arm_lower, free, resolution=0.05,
                          planner_range=1.0)
    rrt = JointSpacePlanner(robot_model.arm_lower, robot_model.arm_upper, free,
                            resolution=0.05, planner_range=1.0)
    with pytest.raises(InvalidInputError):
        rrt.plan(np.zeros(7), np.zeros((0, 7)), timeout=1.0, simplify_time=0.0)
    with pytest.raises(InvalidInputError):
        rrt.plan(np.zeros(7), np.zeros((1, 7)), timeout=0.0, simplify_time=0.0)
    with pytest.raises(InvalidInputError):
        rrt.plan(np.zeros(6), np.zeros((1, 7)), timeout=1.0, simplify_time=0.0)


# An arm pose over the default table whose straight 0.13 m lift fails (found by sampling random
# valid poses with the palm low over the table: 3 of 6,000; the pose found first before the
# step solver held joints on their limits lifts straight up now, a wrist joint on its limit).
Q_STRAIGHT_LIFT_BLOCKED = np.array([-0.3576, 0.0283, -1.2498, 1.5951, 0.8662, 0.782, 0.2022])


def test_where_the_straight_lift_meets_a_limit_another_shape_raises_the_palm(robot_model,
                                                                            scene):
    from ar601m_grasp.planning.cartesian import (
        LIFT_MAX_TURN_RAD,
        LIFT_MIN_RISE_FRACTION,
        lift_path,
    )
    from ar601m_grasp.planning.config import PlannerConfig, SceneConfig

    table_scene = scene  # the module's, its table lower: room for a free lift
    scene, ik, config = PlanningScene(robot_model, SceneConfig()), IkSolver(robot_model), \
        PlannerConfig()
    q, height = Q_STRAIGHT_LIFT_BLOCKED, 0.13
    settings = dict(mode=CollisionMode.LIFT, step=config.cartesian_step,
                    rotation_step=config.cartesian_rotation_step,
                    max_joint_jump=config.max_joint_jump,
                    resolution=config.collision_resolution)
    T_grasp = robot_model.forward_kinematics(q, ik.frame)
    T_up = T_grasp.copy()
    T_up[2, 3] += height
    with pytest.raises(PlanningError, match='jump|no IK'):
        cartesian_path(ik, scene, q, T_up, deadline=time.perf_counter() + 5.0,
                       rng=np.random.default_rng(0), **settings)
    path, shape = lift_path(ik, scene, q, height=height, deadline=time.perf_counter() + 5.0,
                            rng=np.random.default_rng(0), **settings)
    assert shape != 'straight up'
    np.testing.assert_allclose(path[0], q)
    T_end = robot_model.forward_kinematics(path[-1], ik.frame)
    assert T_end[2, 3] - T_grasp[2, 3] >= LIFT_MIN_RISE_FRACTION * height - 1e-6
    assert np.linalg.norm(pin.log3(T_grasp[:3, :3].T @ T_end[:3, :3])) <= LIFT_MAX_TURN_RAD
    assert scene.first_invalid(path, CollisionMode.LIFT,
                               resolution=config.collision_resolution) is None
    # Where the straight lift is free it is the one taken, unchanged.
    free, taken = lift_path(ik, table_scene, Q_OVER_TABLE, height=0.05,
                            deadline=time.perf_counter() + 5.0, rng=np.random.default_rng(0),
                            **settings)
    assert taken == 'straight up'
    rise = robot_model.forward_kinematics(free[-1], ik.frame)[:3, 3] \
        - robot_model.forward_kinematics(Q_OVER_TABLE, ik.frame)[:3, 3]
    np.testing.assert_allclose(rise, [0.0, 0.0, 0.05], atol=1e-3)
    with pytest.raises(InvalidInputError, match='lift height'):
        lift_path(ik, scene, q, height=-0.1, deadline=time.perf_counter() + 1.0, **settings)


@pytest.mark.parametrize('joint', [0, 2, 6])
def test_the_step_solver_converges_with_a_joint_held_at_its_limit(robot_model, scene, ik,
                                                                  monkeypatch, joint):
    """A step that would carry a joint past its limit is made by the other joints, fast: with
    the limit clipped away after each iteration the error falls by only a third per iteration
    (a 1 cm step then needs more than three); held on its limit, three suffice. (Not the
    elbow: it alone sets the wrist's distance from the shoulder, the others cannot stand in.)"""
    from ar601m_grasp.planning import cartesian

    monkeypatch.setattr(cartesian, 'STEP_ITERATIONS', 3)
    q = Q_OVER_TABLE.copy()
    q[joint] = robot_model.arm_upper[joint]
    beyond = q.copy()
    beyond[joint] += 0.05  # the pose the joint alone would reach past its limit
    T_goal = robot_model.forward_kinematics(beyond)
    T_goal[:3, 3] += 0.01 * np.array([0.6, 0.0, 0.8])  # and 1 cm farther
    stepper = cartesian._StepSolver(ik, scene)
    assert stepper.solve(q, T_goal) is None  # clipped: not within three iterations
    solved = stepper.solve(q, T_goal, hold_limits=True)
    assert solved is not None
    assert np.all(solved >= robot_model.arm_lower) and np.all(solved <= robot_model.arm_upper)
    T = robot_model.forward_kinematics(solved)
    assert np.linalg.norm(T[:3, 3] - T_goal[:3, 3]) <= ik.config.position_tolerance
    assert np.linalg.norm(pin.log3(T[:3, :3].T @ T_goal[:3, :3])) <= \
        ik.config.orientation_tolerance
