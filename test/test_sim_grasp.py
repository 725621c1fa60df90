"""A scripted grasp in PyBullet: the bottle is lifted and held; an open hand lifts nothing.

The joint targets come from the known object pose, not from the pipeline: IK for palm poses
beside the bottle (thumb-index midpoint B of the open hand on the bottle's axis, the paper's
hand target), reached along Cartesian lines, fingers closed by position targets.
"""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from ar601m_grasp.robot.hand_frame import measure_hand_frame
from ar601m_grasp.robot.ik import IkConfig, IkSolver
from ar601m_grasp.scene import TABLE_TOP_Z_M
from ar601m_grasp.sim.execution import Trajectory, execute
from ar601m_grasp.sim.lift import ground_truth, lift_check
from ar601m_grasp.sim.placement import TablePose
from ar601m_grasp.sim.reachability import palm_target
from ar601m_grasp.sim.world import SimWorld

pytestmark = pytest.mark.slow

BOTTLE_POSE = TablePose(0.30, -0.20, 0.0)
GRASP_HEIGHT = 0.135  # B on the bottle's body, 15 mm below where its shoulder starts [m]
APPROACH = 0.08  # the hand slides in along its fingers from this far back [m]
ABOVE = 0.12  # and comes down to the approach start from this much higher [m]
LIFT = 0.13  # [m], more than OBJECTS.md's 0.10
PINCH = 0.8  # thumb and index targets [rad]: past contact, so they squeeze
# Out of the table's way from the hanging pose: shoulder back, then elbow and wrist up.
RETRACT = np.array([-0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
RAISED = np.array([-0.8, 0.0, 0.0, 2.2, 0.0, 1.2, 0.0])
SPEED_FRACTION = 0.4  # of the URDF's velocity limits
MIN_SEGMENT = 0.05  # [s]
CARTESIAN_STEPS = 10


@pytest.fixture(scope='module')
def solver(robot_model):
    return IkSolver(robot_model, config=IkConfig(time_budget=0.05))


@pytest.fixture
def world(robot_model):
    with SimWorld(robot_model) as sim:
        sim.place_object('bottle', BOTTLE_POSE)
        yield sim


def _side_grasp(robot_model, back: float = 0.0, up: float = 0.0) -> np.ndarray:
    """Palm pose: palm facing +y beside the bottle, pinky down, B on the axis (+offsets)."""
    z_axis, y_axis = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0])
    x_axis = np.cross(y_axis, z_axis)  # fingers forward
    T_grasp = np.eye(4)
    T_grasp[:3, :3] = np.column_stack([x_axis, y_axis, z_axis])
    T_grasp[:3, 3] = [BOTTLE_POSE.x, BOTTLE_POSE.y, TABLE_TOP_Z_M + GRASP_HEIGHT]
    T_grasp[:3, 3] += -back * x_axis + [0.0, 0.0, up]
    return palm_target(measure_hand_frame(robot_model), T_grasp)


def _cartesian(robot_model, solver, q_start, T_goal) -> list[np.ndarray]:
    """Joint waypoints that move the palm along a straight line (and a slerp) to T_goal."""
    T_start = robot_model.forward_kinematics(q_start)
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix([T_start[:3, :3], T_goal[:3, :3]]))
    waypoints, q = [], q_start
    for s in np.linspace(0.0, 1.0, CARTESIAN_STEPS + 1)[1:]:
        T = np.eye(4)
        T[:3, :3] = slerp(s).as_matrix()
        T[:3, 3] = (1 - s) * T_start[:3, 3] + s * T_goal[:3, 3]
        q = solver.solve_or_raise(T, seed=q)
        waypoints.append(q)
    return waypoints


def _run_arm(world, waypoints) -> None:
    """Execute arm waypoints timed at SPEED_FRACTION of the velocity limits; assert success."""
    model = world.model
    previous = [world.arm_positions(), *waypoints[:-1]]
    durations = [max(MIN_SEGMENT, float(np.max(np.abs(b - a) / (
        SPEED_FRACTION * model.arm_velocity_limit)))) for a, b in zip(previous, waypoints)]
    result = execute(world, Trajectory(model.arm_joint_names, np.cumsum(durations),
                                       np.array(waypoints)))
    assert result.success, result.message


def _reach_beside_bottle(world, solver) -> np.ndarray:
    """From the hanging pose to the grasp pose; returns the grasp configuration."""
    model = world.model
    _run_arm(world, [RETRACT, RAISED])
    _run_arm(world, _cartesian(model, solver, RAISED, _side_grasp(model, APPROACH, ABOVE)))
    _run_arm(world, _cartesian(model, solver, world.arm_positions(),
                               _side_grasp(model, APPROACH)))
    _run_arm(world, _cartesian(model, solver, world.arm_positions(), _side_grasp(model)))
    return world.arm_positions()


def _lift(world, solver, q_grasp) -> None:
    lifted = _side_grasp(world.model, up=LIFT)
    _run_arm(world, _cartesian(world.model, solver, q_grasp, lifted))


def test_scripted_pinch_lifts_the_bottle_and_the_lift_check_passes(world, solver):
    model = world.model
    rest = ground_truth(world)
    q_grasp = _reach_beside_bottle(world, solver)
    # The approach did not push the bottle.
    np.testing.assert_allclose(world.object_pose()[:3, 3], rest.T_base_object[:3, 3],
                               atol=0.005)
    close = model.open_hand()
    thumb, index = model.finger_names.index('thumb'), model.finger_names.index('index')
    close[[thumb, index]] = PINCH
    result = execute(world, Trajectory(model.finger_active_names, np.array([1.0]),
                                       close[None, :]))
    assert result.success, result.message
    truth = ground_truth(world)
    assert truth.in_hand and world.T_palm_object_grasp is not None
    _lift(world, solver, q_grasp)
    check = lift_check(world)
    assert check.success, check.message
    assert check.min_lift_height >= 0.10
    assert check.max_slip <= 0.02
    assert check.held_time >= 2.0 - world.time_step
    assert check.final.lifted and not check.final.on_table
    # Ground truth agrees with the physics: the object rose with the palm.
    rise = check.final.T_base_object[2, 3] - rest.T_base_object[2, 3]
    assert math.isclose(rise, check.final.lift_height, abs_tol=1e-9)
    assert rise > 0.10


def test_open_hand_lifted_past_the_bottle_fails_the_lift_check(world, solver):
    q_grasp = _reach_beside_bottle(world, solver)
    _lift(world, solver, q_grasp)
    check = lift_check(world)
    assert not check.success
    assert 'lift height' in check.message
    assert check.final.lift_height < 0.01
    assert check.final.on_table and not check.final.in_hand
