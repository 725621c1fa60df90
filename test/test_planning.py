"""The arm planner end to end: collision-free by an independent dense check, from the start to an
IK solution of the goal, within the limits at every sample; clear and prompt failures."""

import time

import numpy as np
import pytest
from test_planning_oracle import PybulletOracle, dense

from ar601m_grasp.errors import InvalidInputError, PlanningError
from ar601m_grasp.planning import (
    ArmPlanner,
    CollisionMode,
    JointSpacePlanner,
    PlannerConfig,
    SceneConfig,
    SceneObject,
    limit_violations,
)

TABLE_TOP = SceneConfig().table.top_z
LIFT = 0.1
# The independent check steps every joint by at most this [rad] (the 0.01 rad).
DENSE_STEP = 0.01
IK_POSITION_TOLERANCE = 1e-4  # IkConfig's default [m]
IK_ORIENTATION_TOLERANCE = 1e-3  # [rad]


def hand_axes(planner: ArmPlanner) -> np.ndarray:
    """R_palm_G: the grasp frame's axes in the palm frame (x fingers, z palm normal)."""
    model = planner.model
    q = np.zeros(model.n_arm)
    tips = [f.tip_frame for f in model.fingers if f.name in SceneConfig().palm_hull_fingers]
    poses = model.frame_poses(q, [model.palm_frame, *tips])
    T = poses[model.palm_frame]
    along = T[:3, :3].T @ (np.mean([poses[t][:3, 3] for t in tips], axis=0) - T[:3, 3])
    z = planner.palm_normal
    x = along - (along @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def grasp_pose(planner: ArmPlanner, center, R_base_grasp: np.ndarray) -> np.ndarray:
    """The palm pose whose grasp frame is R_base_grasp with the pinch point on ``center``."""
    R = R_base_grasp @ hand_axes(planner).T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(center) - R @ planner.pinch_palm
    return T


def top_grasp(planner, center, psi):
    """From above: palm normal down, the handle axis along (cos psi, sin psi, 0)."""
    y = np.array([np.cos(psi), np.sin(psi), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return grasp_pose(planner, center, np.column_stack([np.cross(y, z), y, z]))


def side_grasp(planner, center, yaw):
    """From the side: palm normal horizontal at ``yaw``, the handle axis vertical (pinky down)."""
    z = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    y = np.array([0.0, 0.0, -1.0])
    return grasp_pose(planner, center, np.column_stack([np.cross(y, z), y, z]))


@pytest.fixture(scope='module')
def planner(robot_model):
    return ArmPlanner(robot_model)


@pytest.fixture(scope='module')
def problems(planner):
    """(name, start, T_target, object, lift) of reachable table-top grasps."""
    handle_top = np.array([0.25, -0.06, TABLE_TOP + 0.08])
    psi = np.radians(-30.0)
    upright = np.array([0.35, -0.30, TABLE_TOP + 0.10])
    start = np.zeros(planner.model.n_arm)  # the arm hanging beside the table
    return [
        ('ladle from above', start, top_grasp(planner, handle_top, psi),
         SceneObject.cylinder(handle_top, [np.cos(psi), np.sin(psi), 0.0], 0.009, 0.2), LIFT),
        ('upright handle from the side', start, side_grasp(planner, upright, np.radians(60.0)),
         SceneObject.cylinder(upright, [0, 0, 1], 0.012, 0.2), 0.0),
    ]


@pytest.fixture(scope='module')
def plans(planner, problems):
    return [planner.plan_to_pose(start, T, lift_height=lift, target_object=obj)
            for _, start, T, obj, lift in problems]


def test_plans_succeed(plans, problems):
    for plan, (name, *_) in zip(plans, problems):
        assert plan.success, f'{name}: {plan.message}'
        assert plan.planning_time < PlannerConfig().timeout + 0.5


def test_trajectory_is_collision_free_by_independent_dense_check(robot_model, plans, problems):
    for plan, (name, _, _, obj, _) in zip(plans, problems):
        oracle = PybulletOracle(robot_model, SceneConfig().table, obj)
        try:
            for segment in plan.segments:
                samples = plan.trajectory.positions[segment.first_sample:
                                                    segment.last_sample + 1]
                states = dense(samples, DENSE_STEP)
                hit = oracle.first_collision(states, segment.mode.value)
                assert hit is None, f'{name}, {segment.name}: {hit}'
        finally:
            oracle.close()


def test_trajectory_starts_at_the_start_and_reaches_the_goal(robot_model, plans, problems):
    for plan, (_, start, T_target, _, lift) in zip(plans, problems):
        trajectory = plan.trajectory
        np.testing.assert_allclose(trajectory.positions[0], start, atol=1e-12)
        assert [s.name for s in plan.segments] == ['transit', 'approach'] + (['lift'] if lift
                                                                              else [])
        approach = next(s for s in plan.segments if s.name == 'approach')
        np.testing.assert_allclose(trajectory.positions[approach.last_sample], plan.goal_q,
                                   atol=1e-12)
        T_goal = robot_model.forward_kinematics(plan.goal_q)
        assert np.linalg.norm(T_goal[:3, 3] - T_target[:3, 3]) < IK_POSITION_TOLERANCE
        R_error = T_goal[:3, :3].T @ T_target[:3, :3]
        angle = np.arccos(np.clip((np.trace(R_error) - 1) / 2, -1, 1))
        assert angle < IK_ORIENTATION_TOLERANCE
        # At rest where each segment ends: the hand closes at the grasp.
        for segment in plan.segments:
            assert not trajectory.velocities[segment.last_sample].any()
        T_end = robot_model.forward_kinematics(trajectory.positions[-1])
        expected = T_target[:3, 3] + [0.0, 0.0, lift]
        assert np.linalg.norm(T_end[:3, 3] - expected) < IK_POSITION_TOLERANCE + 1e-6


def test_trajectory_respects_the_limits_at_every_sample(robot_model, plans, planner):
    for plan in plans:
        problems = limit_violations(
            plan.trajectory, lower=robot_model.arm_lower, upper=robot_model.arm_upper,
            velocity_limits=robot_model.arm_velocity_limit,
            acceleration_limits=np.array(planner.config.acceleration_limits))
        assert problems == []
        steps = np.diff(plan.trajectory.times)
        assert np.all(steps > 0.0) and steps.max() <= 1.5 * planner.config.sample_period


def test_approach_is_straight_and_lift_goes_up(robot_model, plans, problems, planner):
    for plan, (_, _, T_target, _, lift) in zip(plans, problems):
        for segment in plan.segments[1:]:
            samples = plan.trajectory.positions[segment.first_sample:segment.last_sample + 1]
            points = np.array([robot_model.forward_kinematics(q)[:3, 3] for q in samples])
            line = points[-1] - points[0]
            offsets = points - points[0]
            across = offsets - np.outer(offsets @ line / (line @ line), line)
            assert np.linalg.norm(across, axis=1).max() < 0.002, segment.name  # [m]
            if segment.name == 'approach':
                assert np.linalg.norm(line) == pytest.approx(planner.config.approach_distance,
                                                             abs=1e-3)
                # Backed off against the palm normal: the approach moves along it.
                normal = T_target[:3, :3] @ planner.palm_normal
                assert line @ normal / np.linalg.norm(line) > 0.999
            else:
                np.testing.assert_allclose(line, [0.0, 0.0, lift], atol=1e-3)


def test_unreachable_goal_fails_clearly_and_promptly(planner):
    T = np.eye(4)
    T[:3, 3] = [1.5, -0.2, 0.0]  # three arm lengths away
    began = time.perf_counter()
    result = planner.plan_to_pose(np.zeros(7), T, timeout=0.5)
    assert time.perf_counter() - began < 0.5 + 0.1
    assert not result.success and 'unreachable' in result.message
    assert result.trajectory is None and result.goal_q is None


def test_a_tiny_timeout_fails_clearly_and_promptly(planner, problems):
    _, start, T, obj, _ = problems[0]
    began = time.perf_counter()
    result = planner.plan_to_pose(start, T, target_object=obj, timeout=1e-4)
    assert time.perf_counter() - began < 0.05
    assert not result.success and 'timeout' in result.message


def test_goal_in_collision_fails_clearly(planner, problems):
    # The ladle's grasp lowered until the palm is inside the table top.
    T = problems[0][2].copy()
    T[2, 3] = TABLE_TOP - 0.01
    began = time.perf_counter()
    result = planner.plan_to_pose(np.zeros(7), T, timeout=0.5)
    assert time.perf_counter() - began < 0.5 + 0.1
    assert not result.success
    assert 'collision' in result.message or 'unreachable' in result.message
    # A goal the object's padding makes infeasible: a huge box around the target.
    _, start, T_ladle, _, _ = problems[0]
    box = SceneObject.box(T_ladle[:3, 3], np.eye(3), [0.4, 0.4, 0.3])
    result = planner.plan_to_pose(start, T_ladle, target_object=box, timeout=0.5)
    assert not result.success and 'object' in result.message


def test_start_in_collision_fails_clearly(planner):
    start = np.zeros(7)
    start[3] = 0.8  # the forearm raised into the table's near edge
    result = planner.plan_to_pose(start, np.eye(4), timeout=0.5)
    assert not result.success
    assert result.message.startswith('start state in collision') and 'table' in result.message


@pytest.mark.parametrize('change, match', [
    (dict(T_target=np.full((4, 4), np.nan)), 'NaN'),
    (dict(T_target=np.diag([1.0, 1.0, -1.0, 1.0])), 'rigid'),
    (dict(start_q=np.full(7, 3.0)), 'outside the joint limits'),
    (dict(start_q=np.zeros(6)), 'shape'),
    (dict(start_q=[0.0, 0.0, np.inf, 0.0, 0.0, 0.0, 0.0]), 'NaN or infinite'),
    (dict(timeout=0.0), 'timeout'),
    (dict(timeout=-1.0), 'timeout'),
    (dict(timeout=float('nan')), 'timeout'),
    (dict(lift_height=-0.1), 'lift_height'),
])
def test_bad_input_raises(planner, problems, change, match):
    _, start, T, _, _ = problems[0]
    arguments = dict(start_q=start, T_target=T) | change
    start_q, T_target = arguments.pop('start_q'), arguments.pop('T_target')
    with pytest.raises(InvalidInputError, match=match):
        planner.plan_to_pose(start_q, T_target, **arguments)


def test_start_just_outside_a_limit_is_clipped(planner, problems):
    _, start, T, obj, _ = problems[1]
    start = start.copy()
    start[3] = planner.model.arm_lower[3] - 0.5 * planner.config.start_tolerance
    result = planner.plan_to_pose(start, T, target_object=obj)
    assert result.success, result.message
    assert result.trajectory.positions[0][3] == planner.model.arm_lower[3]


def test_rrt_gives_up_at_its_timeout(robot_model):
    """A wall in joint space between start and goal: no path, a PlanningError on time."""
    def blocked(state):
        return abs(state[0]) > 0.1  # no state with |shoulder pitch| <= 0.1 rad is valid

    rrt = JointSpacePlanner(robot_model.arm_lower, robot_model.arm_upper, blocked,
                            resolution=0.05, planner_range=1.0)
    start, goal = np.zeros(7), np.zeros(7)
    start[0], goal[0] = -0.5, 0.5
    began = time.perf_counter()
    with pytest.raises(PlanningError, match='no collision-free path'):
        rrt.plan(start, goal[None], timeout=0.2, simplify_time=0.0)
    # It gives up at about its timeout, neither at once nor much later: OMPL's clock ended
    # it 0.3 ms short once, and a shared machine may add some delay.
    assert 0.19 <= time.perf_counter() - began < 0.2 + 0.8


def test_nearest_object_picks_the_handle_at_the_pinch_point(planner, problems):
    _, _, T, obj, _ = problems[0]
    far = SceneObject.cylinder(obj.center + [0.3, 0.0, 0.0], [0, 0, 1], 0.03, 0.1)
    assert planner.nearest_object([far, obj], T, max_distance=0.05) is obj
    assert planner.nearest_object([far], T, max_distance=0.05) is None
    assert planner.nearest_object([], T, max_distance=0.05) is None


def test_segments_use_their_collision_modes(plans):
    modes = {s.name: s.mode for plan in plans for s in plan.segments}
    assert modes == {'transit': CollisionMode.TRANSIT, 'approach': CollisionMode.APPROACH,
                     'lift': CollisionMode.LIFT}


def test_hand_measures_face_the_object(planner):
    """The palm normal is a unit vector the fingertips move along as the fingers close, and
    the open hand's pinch point lies in front of the palm, on that side."""
    model = planner.model
    normal = planner.palm_normal
    assert np.linalg.norm(normal) == pytest.approx(1.0)
    assert planner.pinch_palm @ normal > 0.02  # [m], ROBOT.md: B ~0.04 m in front
    q = np.zeros(model.n_arm)
    flexed = model.open_hand() + 0.3
    for finger in model.fingers[1:]:
        before = model.frame_poses(q, [model.palm_frame, finger.tip_frame])
        after = model.frame_poses(q, [finger.tip_frame], flexed)
        R_palm = before[model.palm_frame][:3, :3]
        moved = R_palm.T @ (after[finger.tip_frame][:3, 3] - before[finger.tip_frame][:3, 3])
        assert moved @ normal > 0.0, finger.name


def test_an_approach_the_arm_cannot_make_whole_starts_nearer_the_grasp(planner, problems):
    name, start, T, obj, lift = problems[0]
    T_pregrasp = T.copy()
    T_pregrasp[2, 3] += 0.5  # straight up from the grasp, beyond the arm's reach
    plan = planner.plan_to_pose(start, T, T_pregrasp=T_pregrasp, lift_height=lift,
                                target_object=obj)
    assert plan.success, f'{name}: {plan.message}'
    approach = next(s for s in plan.segments if s.name == 'approach')
    model = planner.model
    begin = model.forward_kinematics(plan.trajectory.positions[approach.first_sample])[:3, 3]
    end = model.forward_kinematics(plan.trajectory.positions[approach.last_sample])[:3, 3]
    np.testing.assert_allclose(end, T[:3, 3], atol=1e-3)
    height = begin[2] - T[2, 3]
    assert PlannerConfig().min_approach_distance - 1e-3 <= height < 0.5
    np.testing.assert_allclose(begin[:2], T[:2, 3], atol=1e-3)  # on the approach line


def test_the_callers_ik_solution_is_the_goal_when_feasible(planner, problems, plans):
    """A seed that solves the grasp pose (a hand target's solution) is tried before any other:
    the plan grasps with it, even where a solution nearer to the start exists (the unseeded
    plan's), and its collision-free trajectory ends there."""
    _, start, T, obj, lift = problems[0]
    nearest = plans[0].goal_q
    scene = planner.scene.with_object(obj)
    rng = np.random.default_rng(21)
    seeded = []
    for _ in range(40):
        result = planner.ik.solve(T, seed=planner.model.random_arm_configuration(rng), rng=rng)
        q = result.q
        if not result.success or np.linalg.norm(q - nearest) < planner.config.goal_separation \
                or not scene.is_valid(q, CollisionMode.APPROACH) \
                or np.linalg.norm(q - start) <= np.linalg.norm(nearest - start):
            continue
        plan = planner.plan_to_pose(start, T, lift_height=lift, target_object=obj,
                                    ik_seeds=(q,))
        assert plan.success, plan.message
        seeded.append(np.abs(plan.goal_q - q).max() < 1e-9)
        if len(seeded) == 3:
            break
    assert seeded and any(seeded), 'no farther collision-free solution was taken as the goal'
