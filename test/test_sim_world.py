"""The PyBullet world: placement of robot and table, servos, mimic joints, object placement,
the reachable region, trajectory checks and execution, ground truth."""

import math

import numpy as np
import pybullet as pb
import pytest

from ar601m_grasp.errors import InvalidInputError, SimulationError, UnreachableError
from ar601m_grasp.robot.hand_frame import measure_hand_frame
from ar601m_grasp.scene import BASE_HEIGHT_M
from ar601m_grasp.sim.config import ExecutionConfig, RegionConfig, SceneConfig
from ar601m_grasp.sim.config import PhysicalTableConfig as TableConfig
from ar601m_grasp.sim.execution import Trajectory, TrajectoryFollower, execute, start_following
from ar601m_grasp.sim.lift import ground_truth
from ar601m_grasp.sim.objects import object_info
from ar601m_grasp.sim.placement import DEFAULT_POSES, TablePose, check_on_table, random_pose
from ar601m_grasp.sim.reachability import find_grasp, grasp_spec, reachable_region
from ar601m_grasp.sim.scene import SceneRequest, reset_scene
from ar601m_grasp.sim.world import SimWorld

TWO_BODY_URDF = """<?xml version="1.0"?>
<robot name="two">
  <link name="a"><inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4"
    ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.05 0.05 0.05"/></geometry></collision></link>
  <link name="b"><inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4"
    ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.05 0.05 0.05"/></geometry></collision></link>
  <joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>
</robot>
"""


@pytest.fixture(scope='module')
def world(robot_model):
    with SimWorld(robot_model) as sim:
        yield sim


@pytest.fixture
def fresh(world):
    """The shared world with the robot at home, hand open, no trajectories, no object."""
    world.hooks.clear()
    world.remove_object()
    world.reset_robot()
    return world


# --- scene geometry --------------------------------------------------------------------------

def test_scene_config_is_the_leads_placement():
    scene = SceneConfig()
    assert scene.base_height == pytest.approx(BASE_HEIGHT_M)
    assert scene.table_top_above_floor == pytest.approx(0.72)
    assert (scene.table.x_min, scene.table.x_max) == (0.15, 0.75)
    with pytest.raises(InvalidInputError, match='x_min < x_max'):
        TableConfig(x_min=0.5, x_max=0.4)
    with pytest.raises(InvalidInputError, match='thickness'):
        TableConfig(thickness=-1.0)


def test_table_top_and_floor_are_where_the_config_says(fresh):
    scene = fresh.scene
    top_world = scene.base_height + scene.table.top_z
    centre = scene.table.centre
    hit = pb.rayTest([centre[0], centre[1], 2.0], [centre[0], centre[1], -1.0],
                     physicsClientId=fresh.client)[0]
    assert hit[0] == fresh.table
    assert hit[3][2] == pytest.approx(top_world, abs=1e-4)
    # Beside the table the ray falls to the floor (world z = 0).
    hit = pb.rayTest([1.5, 1.5, 2.0], [1.5, 1.5, -1.0], physicsClientId=fresh.client)[0]
    assert hit[0] == fresh.floor and hit[3][2] == pytest.approx(0.0, abs=1e-4)
    # The robot's base_link is the world origin lifted by base_height, and base_link poses
    # are what the API returns.
    np.testing.assert_allclose(fresh.link_pose('base_link'), np.eye(4), atol=1e-6)


def test_palm_pose_matches_the_kinematic_model(fresh, robot_model):
    q = np.array([0.3, 0.2, -0.4, 1.2, 0.3, -0.2, 0.1])
    fresh.reset_robot(q)
    np.testing.assert_allclose(fresh.palm_pose(), robot_model.forward_kinematics(q),
                               atol=1e-6)


# --- servos and mimic joints -----------------------------------------------------------------

def test_commanded_finger_closes_and_its_mimic_joints_follow(fresh, robot_model):
    target = robot_model.open_hand()
    index = robot_model.finger_names.index('index')
    target[index] = 1.0
    fresh.command_fingers(target)
    fresh.run(1.0)
    measured = fresh.finger_positions()
    expected = robot_model.expand_fingers(target)
    np.testing.assert_allclose(measured, expected, atol=0.02)
    joints = robot_model.fingers[index].joints
    moved = [robot_model.finger_joint_names.index(j) for j in joints]
    assert np.all(measured[moved] > 0.6)  # all three index joints flexed...
    others = np.setdiff1d(np.arange(len(measured)), moved)
    assert np.all(np.abs(measured[others]) < 0.02)  # ...and no other finger
    assert np.abs(fresh.mimic.errors()).max() < 0.02


def test_arm_servo_respects_the_urdf_velocity_limit(fresh, robot_model):
    start = fresh.arm_positions()
    jump = start.copy()
    jump[0] -= 0.7  # shoulder back, away from the table
    fresh.command_arm(jump)
    duration = 0.2
    fresh.run(duration)
    moved = abs(fresh.arm_positions()[0] - start[0])
    limit = robot_model.arm_velocity_limit[0]
    assert 0.5 * limit * duration < moved <= 1.05 * limit * duration


# --- object placement ------------------------------------------------------------------------

def test_default_poses_lie_on_the_table_and_objects_rest_there(fresh):
    for name, pose in DEFAULT_POSES.items():
        info = fresh.place_object(name, pose)
        check_on_table(info, pose, fresh.scene.table)
        truth = ground_truth(fresh)
        assert truth.on_table and not truth.in_hand
        np.testing.assert_allclose(truth.T_base_object[:2, 3], [pose.x, pose.y], atol=0.01)
        assert truth.T_base_object[2, 3] == pytest.approx(fresh.scene.table.top_z, abs=0.005)
        assert abs(truth.lift_height) < 1e-3 and math.isnan(truth.slip)


def test_pose_off_the_table_is_rejected_and_the_scene_kept(fresh):
    reset_scene(fresh, SceneRequest('bottle'))
    before = fresh.object_pose()
    for pose in (TablePose(0.9, -0.2), TablePose(0.3, 0.5), TablePose(0.16, -0.2)):
        with pytest.raises(InvalidInputError, match='off the table'):
            reset_scene(fresh, SceneRequest('bottle', pose=pose))
    assert fresh.object_source == 'bottle'
    np.testing.assert_allclose(fresh.object_pose(), before, atol=1e-6)


def test_bad_objects_are_rejected_with_a_reason(fresh, tmp_path):
    reset_scene(fresh, SceneRequest('bottle'))
    with pytest.raises(SimulationError, match='unknown object.*bottle'):
        reset_scene(fresh, SceneRequest('teapot'))
    broken = tmp_path / 'broken.urdf'
    broken.write_text('<robot name="x"><link name="a">')
    with pytest.raises(SimulationError, match='not well-formed'):
        reset_scene(fresh, SceneRequest(str(broken), pose=TablePose(0.3, -0.2)))
    two = tmp_path / 'two.urdf'
    two.write_text(TWO_BODY_URDF)
    with pytest.raises(SimulationError, match='single rigid body'):
        reset_scene(fresh, SceneRequest(str(two), pose=TablePose(0.3, -0.2)))
    with pytest.raises(InvalidInputError, match='no object'):
        reset_scene(fresh, SceneRequest(''))
    assert fresh.object_source == 'bottle'


def test_user_urdf_needs_a_pose_and_then_loads(fresh, tmp_path):
    one = tmp_path / 'block.urdf'
    one.write_text(_one_body_urdf())
    with pytest.raises(InvalidInputError, match='no default pose'):
        reset_scene(fresh, SceneRequest(str(one)))
    placed = reset_scene(fresh, SceneRequest(str(one), pose=TablePose(0.4, -0.1, 0.3)))
    assert placed.info.name == 'block'
    assert fresh.object_source == str(one)
    assert ground_truth(fresh).on_table


def _one_body_urdf() -> str:
    return ("""<?xml version="1.0"?>
<robot name="block">
  <link name="block"><inertial><origin xyz="0 0 0.03"/><mass value="0.1"/>
    <inertia ixx="6e-5" iyy="6e-5" izz="6e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.03"/><geometry><box size="0.06 0.06 0.06"/></geometry></visual>
    <collision><origin xyz="0 0 0.03"/><geometry><box size="0.06 0.06 0.06"/></geometry>
    </collision></link>
</robot>
""")


# --- the reachable region --------------------------------------------------------------------

@pytest.fixture(scope='module')
def bottle_region():
    return reachable_region(object_info('bottle'), table=TableConfig(), config=RegionConfig())


def test_reachable_region_holds_the_default_poses(bottle_region):
    assert bottle_region.count > 0
    pose = DEFAULT_POSES['bottle']
    assert bottle_region.contains(pose.x, pose.y, pose.yaw)
    # The far edge of the table is out of reach, and so is the near right corner.
    assert not bottle_region.contains(0.72, -0.55)
    ladle = reachable_region(object_info('ladle'), table=TableConfig(), config=RegionConfig())
    pose = DEFAULT_POSES['ladle']
    assert ladle.contains(pose.x, pose.y, pose.yaw)


def test_random_poses_are_seeded_on_the_table_and_graspable(robot_model, bottle_region):
    info, table = object_info('bottle'), TableConfig()
    poses = [random_pose(info, np.random.default_rng(seed), table=table) for seed in range(6)]
    again = random_pose(info, np.random.default_rng(3), table=table)
    assert again == poses[3]
    assert len({(p.x, p.y) for p in poses}) == len(poses)
    hand = measure_hand_frame(robot_model)
    heights = [table.top_z + point[2] for point in grasp_spec(info).points]
    for pose in poses:
        check_on_table(info, pose, table)
        assert bottle_region.contains(pose.x, pose.y)
        grasp = find_grasp(info, pose.x, pose.y, pose.yaw, table=table, config=RegionConfig())
        assert grasp is not None, pose
        # Checked independently of the IK: the configuration puts the palm where a side
        # grasp of the bottle at this pose wants it (B on its axis at one of the region's
        # heights, pinky down), within the limits, and the lifted configuration 0.10 m higher.
        assert robot_model.within_limits(grasp.q) and robot_model.within_limits(grasp.q_lifted)
        T_palm = robot_model.forward_kinematics(grasp.q)
        np.testing.assert_allclose(T_palm, grasp.T_base_palm, atol=1e-3)
        pinch = T_palm[:3, :3] @ hand.R_palm_grasp @ hand.pinch_grasp + T_palm[:3, 3]
        np.testing.assert_allclose(pinch[:2], [pose.x, pose.y], atol=1e-3)
        assert min(abs(pinch[2] - h) for h in heights) < 1e-3, (pinch, heights)
        y_axis = T_palm[:3, :3] @ hand.R_palm_grasp[:, 1]
        np.testing.assert_allclose(y_axis, [0.0, 0.0, -1.0], atol=1e-3)
        lifted = robot_model.forward_kinematics(grasp.q_lifted)
        np.testing.assert_allclose(lifted[:3, 3] - T_palm[:3, 3], [0.0, 0.0, 0.10], atol=1e-3)


def test_an_empty_region_raises_unreachable():
    far = TableConfig(x_min=1.5, x_max=2.0)
    with pytest.raises(UnreachableError, match='empty'):
        random_pose(object_info('bottle'), np.random.default_rng(0), table=far)


# --- trajectories ----------------------------------------------------------------------------

def _arm_trajectory(robot_model, start, goal, duration=1.0) -> Trajectory:
    return Trajectory(robot_model.arm_joint_names, np.array([duration]), goal[None, :])


def test_bad_trajectories_are_rejected_with_a_reason(fresh, robot_model):
    arm = robot_model.arm_joint_names
    with pytest.raises(InvalidInputError, match='increase strictly'):
        Trajectory(arm, np.array([0.5, 0.4]), np.zeros((2, 7)))
    with pytest.raises(InvalidInputError, match='repeat'):
        Trajectory((arm[0], arm[0]), np.array([1.0]), np.zeros((1, 2)))
    cases = {
        'unknown joint name': Trajectory(('r_elbow', *arm[1:]), np.array([1.0]),
                                         np.zeros((1, 7))),
        'outside its limits': Trajectory(arm, np.array([1.0]), np.full((1, 7), 3.0)),
        'velocity limit': Trajectory(arm[:1], np.array([0.05]), np.array([[-0.8]])),
        'first point is at t = 0': Trajectory(arm[:1], np.array([0.0]), np.array([[-0.5]])),
        'without its master': Trajectory(('r_index_middle',), np.array([1.0]),
                                         np.array([[0.5]])),
        'rule': Trajectory(('r_index_proximal', 'r_index_middle'), np.array([1.0]),
                           np.array([[0.5, 0.2]])),
    }
    for reason, trajectory in cases.items():
        with pytest.raises(InvalidInputError, match=reason):
            TrajectoryFollower(fresh, trajectory)


def test_a_start_slightly_off_the_current_state_is_reached_within_the_speed_limits(
        fresh, robot_model):
    # The arm lies a little (within start_tolerance) off a trajectory's first point at t = 0,
    # and the second point follows 10 ms later: absorbing the difference into the first
    # 10 ms would exceed the wrist's speed limit (a lift after a close raised that).
    start = fresh.arm_positions()
    offset = np.zeros(7)
    offset[6] = 0.8 * ExecutionConfig().start_tolerance
    first = start + offset
    times = np.array([0.0, 0.01, 0.5])
    positions = np.vstack([first, first, first + 0.05])
    follower = TrajectoryFollower(fresh, Trajectory(robot_model.arm_joint_names, times,
                                                    positions))
    assert follower.duration > times[-1]  # the first point is reached first, then on
    result = execute(fresh, Trajectory(robot_model.arm_joint_names, times, positions))
    assert result.success, result.message


def test_all_thirteen_hand_joints_are_accepted_when_consistent(fresh, robot_model):
    active = robot_model.open_hand() + 0.3
    positions = robot_model.expand_fingers(active)
    result = execute(fresh, Trajectory(robot_model.finger_joint_names, np.array([0.5]),
                                       positions[None, :]))
    assert result.success, result.message
    np.testing.assert_allclose(fresh.finger_positions(), positions, atol=0.02)


def test_arm_trajectory_is_followed_to_its_goal(fresh, robot_model):
    start = fresh.arm_positions()
    goal = start + np.array([-0.4, 0.3, 0.2, 0.5, 0.0, 0.0, 0.0])
    middle = (start + goal) / 2
    velocities = np.vstack([(goal - start) / 1.5, np.zeros(7)])
    trajectory = Trajectory(robot_model.arm_joint_names, np.array([0.75, 1.5]),
                            np.vstack([middle, goal]), velocities)
    seen = []
    result = execute(fresh, trajectory, feedback=lambda f: seen.append(f.progress))
    assert result.success, result.message
    assert result.outcome == 'done'
    assert result.max_tracking_error < 0.05
    np.testing.assert_allclose(fresh.arm_positions(), goal,
                               atol=ExecutionConfig().goal_tolerance)
    assert seen == sorted(seen) and seen[-1] == 1.0


def test_overlapping_trajectories_are_refused(fresh, robot_model):
    goal = fresh.arm_positions()
    goal[0] -= 0.2
    first = TrajectoryFollower(fresh, _arm_trajectory(robot_model, None, goal))
    start_following(fresh, first)
    with pytest.raises(InvalidInputError, match='already follow'):
        start_following(fresh, TrajectoryFollower(fresh, _arm_trajectory(robot_model, None,
                                                                          goal)))
    # A hand trajectory may run beside the arm's.
    hand = Trajectory(robot_model.finger_active_names, np.array([0.5]),
                      (robot_model.open_hand() + 0.2)[None, :])
    start_following(fresh, TrajectoryFollower(fresh, hand))
    first.cancel()
    fresh.step()
    assert first.result is not None and first.result.outcome == 'cancelled'


def test_a_trajectory_into_the_table_stops_on_collision(fresh, robot_model):
    # Swing the hanging arm forward: the hand meets the table's near edge.
    goal = fresh.arm_positions()
    goal[0] = 1.2
    result = execute(fresh, _arm_trajectory(robot_model, None, goal, duration=1.5))
    assert not result.success
    assert result.outcome == 'collision', result.message
    assert 'table' in result.message
