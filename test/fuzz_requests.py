"""Hypothesis strategies of every request, goal and message the nodes take (issue 18): a valid
template, then a few of its fields set to hostile values (NaN, inf, 1e308, 1e200, wrong
frames, kinds, lengths and sizes). Used by test_validation (the nodes' callbacks called
directly) and test_fuzz_services (the in-process graph, over DDS)."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from ar601m_grasp_interfaces.msg import Cylinder, HandleArray, ObjectPart
from ar601m_grasp_interfaces.msg import Handle as HandleMsg
from ar601m_grasp_interfaces.srv import (
    ComputeHandTarget,
    DetectHandles,
    GetGroundTruth,
    PlanArm,
    ResetScene,
    SolveFingers,
)
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance
from geometry_msgs.msg import Point, PoseStamped, Quaternion, Vector3
from hypothesis import strategies as st
from sensor_msgs.msg import JointState, PointCloud2
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ar601m_grasp.ros.conversions import cloud_to_msg
from ar601m_grasp.ros.handle_msgs import MAX_SHELLS
from ar601m_grasp.scene import TABLE_TOP_Z_M
from ar601m_grasp.sim.objects import OBJECT_NAMES

# Values that broke nodes in issue 18, and their kin.
HOSTILE_FLOATS = (0.0, -0.0, 5e-324, 1e-7, 0.03, -0.5, 1.0, 3.0, 1e6, 1e200, -1e200, 1e308,
                  -1e308, math.inf, -math.inf, math.nan)
FRAMES = ('', 'base_link', 'world', 'camera_depth_optical_frame', 'r_palm', '/base_link')
UINT32_MAX = 2**32 - 1
INT32_MAX = 2**31 - 1
# A few samples of a cloud: enough for every code path of the detector, cheap to send.
CLOUD_POINTS = 400

floats = st.one_of(st.sampled_from(HOSTILE_FLOATS),
                   st.floats(allow_nan=True, allow_infinity=True),
                   st.floats(-2.0, 2.0))


def mostly(valid: float):
    """``valid`` three times in four, else a hostile float."""
    return st.one_of(st.just(valid), st.just(valid), st.just(valid), floats)


uint32s = st.sampled_from((0, 1, 3, 12, 16, 640, INT32_MAX, UINT32_MAX)) | st.integers(0,
                                                                                        UINT32_MAX)


@dataclass(frozen=True)
class Templates:
    """Valid values the strategies start from (made by the test's fixture)."""

    arm_joints: tuple[str, ...]
    T_target_palm: PoseStamped  # a palm pose the arm_planner can plan to (base_link)
    finger_joints: tuple[str, ...] = ()


def _set(msg, path: str, value) -> None:
    *owners, leaf = path.split('.')
    for name in owners:
        msg = getattr(msg, name)
    setattr(msg, leaf, value)


def _float_paths(prefix: str, names: str, fields: str) -> list[str]:
    return [f'{prefix}{name}.{field}' for name in names.split() for field in fields]


HANDLE_FLOAT_PATHS = (
    _float_paths('', 'center axis box_size', 'xyz') + _float_paths('', 'box_orientation', 'xyzw')
    + ['radius', 'extent', 'score', 'object_span_min', 'object_span_max'])
POSE_FLOAT_PATHS = (_float_paths('pose.', 'position', 'xyz')
                    + _float_paths('pose.', 'orientation', 'xyzw'))


def bottle_handle() -> HandleMsg:
    """A valid upright cylinder in base_link: the bottle at its default pose."""
    msg = HandleMsg(kind=HandleMsg.KIND_CYLINDER,
                    center=Point(x=0.30, y=-0.20, z=TABLE_TOP_Z_M + 0.075),
                    axis=Vector3(z=1.0), radius=0.0325, extent=0.14, score=1.0, cluster_id=0,
                    num_points=100, box_orientation=Quaternion(w=1.0))
    msg.header.frame_id = 'base_link'
    return msg


def box_handle() -> HandleMsg:
    """A valid box handle in base_link (a juice box's size)."""
    msg = bottle_handle()
    msg.kind = HandleMsg.KIND_BOX
    msg.box_size = Vector3(x=0.063, y=0.04, z=0.105)
    msg.radius = 0.02
    return msg


@st.composite
def handles(draw) -> HandleMsg:
    """A handle message: a valid one with up to three hostile fields, shells and parts."""
    msg = draw(st.sampled_from((bottle_handle, box_handle)))()
    for path in draw(st.lists(st.sampled_from(HANDLE_FLOAT_PATHS), max_size=3)):
        _set(msg, path, draw(floats))
    if draw(st.booleans()):
        msg.kind = draw(st.sampled_from((0, 1, 2, 255)))
    if draw(st.integers(0, 9)) == 0:
        msg.header.frame_id = draw(st.sampled_from(FRAMES))
    count = draw(st.sampled_from((0, 0, 1, 3, MAX_SHELLS + 1)))
    shell = Cylinder(center=copy.copy(msg.center), axis=copy.copy(msg.axis), radius=msg.radius,
                     extent=0.01)
    if count <= 3:
        msg.cylinders = [Cylinder(center=Point(x=draw(mostly(shell.center.x)),
                                               y=shell.center.y, z=shell.center.z),
                                  axis=Vector3(x=draw(mostly(0.0)), z=1.0),
                                  radius=draw(mostly(shell.radius)),
                                  extent=draw(mostly(shell.extent))) for _ in range(count)]
    else:
        msg.cylinders = [shell] * count
    if draw(st.integers(0, 3)) == 0:
        part = ObjectPart(size=Vector3(x=draw(mostly(0.05)), y=0.05, z=0.05))
        part.pose.position = Point(x=0.4, y=-0.2, z=draw(mostly(0.0)))
        part.pose.orientation = Quaternion(x=draw(mostly(0.0)), w=1.0)
        msg.object_parts = [part]
    return msg


@st.composite
def joint_states(draw, templates: Templates) -> JointState:
    """A JointState of the arm's joints: zero, or hostile names, lengths and positions."""
    names = list(templates.arm_joints)
    choice = draw(st.integers(0, 5))
    if choice == 1:
        names = names[:draw(st.integers(0, len(names)))]
    elif choice == 2:
        names = names + [names[0]]
    elif choice == 3:
        names = names + [f'joint_{k}' for k in range(300)]
    elif choice == 4:
        names = [draw(st.text(max_size=5)) for _ in names]
    positions = [0.0] * len(names)
    for _ in range(draw(st.integers(0, 2))):
        if positions:
            positions[draw(st.integers(0, len(positions) - 1))] = draw(floats)
    if draw(st.integers(0, 9)) == 0:
        positions = positions[:-1]
    return JointState(name=names, position=positions)


@st.composite
def poses(draw, template: PoseStamped, *, empty_frame_ok: bool) -> PoseStamped:
    """``template`` with up to three hostile fields, or another frame."""
    msg = copy.deepcopy(template)
    for path in draw(st.lists(st.sampled_from(POSE_FLOAT_PATHS), max_size=3)):
        _set(msg, path, draw(floats))
    if draw(st.integers(0, 5)) == 0:
        msg.header.frame_id = draw(st.sampled_from(FRAMES if empty_frame_ok else FRAMES[1:]))
    return msg


def solve_fingers_requests(templates: Templates):
    """SolveFingers requests: handle, friction, palm pose (often the best-prior one)."""
    return st.builds(
        lambda handle, friction, palm: SolveFingers.Request(handle=handle, friction=friction,
                                                            palm_pose=palm),
        handles(), st.just(0.0) | floats,
        st.just(PoseStamped()) | poses(templates.T_target_palm, empty_frame_ok=True))


def hand_target_requests(templates: Templates):
    """ComputeHandTarget requests: a handle and the arm's joint state."""
    return st.builds(lambda handle, joints: ComputeHandTarget.Request(handle=handle,
                                                                      joint_state=joints),
                     handles(), joint_states(templates))


# Planning budgets of the fuzz: a valid request plans for at most 0.2 s.
PLAN_TIMEOUTS = st.sampled_from((0.05, 0.2)) | floats.filter(lambda t: not 0.2 < t)


def plan_arm_requests(templates: Templates):
    """PlanArm requests: target, pre-grasp (none or hostile), start state, budget, lift."""
    return st.builds(
        lambda target, pregrasp, start, timeout, lift: PlanArm.Request(
            target=target, pregrasp=pregrasp, start_state=start, timeout=timeout,
            lift_height=lift),
        poses(templates.T_target_palm, empty_frame_ok=False),
        st.just(PoseStamped()) | poses(templates.T_target_palm, empty_frame_ok=True),
        joint_states(templates), PLAN_TIMEOUTS, st.sampled_from((0.0, 0.1)) | floats)


def _cloud_template(frame: str) -> PointCloud2:
    rng = np.random.default_rng(0)
    points = rng.uniform([-0.3, -0.3, 0.5], [0.3, 0.3, 1.5], (CLOUD_POINTS, 3))
    return cloud_to_msg(points, frame_id=frame, stamp=0.0)


_CLOUDS = {frame: _cloud_template(frame) for frame in ('camera_depth_optical_frame',
                                                       'base_link')}


@st.composite
def clouds(draw) -> PointCloud2:
    """A small cloud with hostile sizes, fields, byte order, data length or frame."""
    msg = copy.deepcopy(_CLOUDS[draw(st.sampled_from(sorted(_CLOUDS)))])
    choice = draw(st.integers(0, 8))
    if choice == 1:
        msg.height, msg.width = draw(uint32s), draw(uint32s)
    elif choice == 2:
        msg.point_step, msg.row_step = draw(uint32s), draw(uint32s)
    elif choice == 3:
        field = msg.fields[draw(st.integers(0, 2))]
        field.datatype = draw(st.integers(0, 255))
        field.offset = draw(uint32s)
        field.count = draw(uint32s)
    elif choice == 4:
        msg.fields = msg.fields[:draw(st.integers(0, 2))]
    elif choice == 5:
        data = bytes(msg.data)
        msg.data = data[:draw(st.integers(0, len(data)))]
    elif choice == 6:
        msg.is_bigendian = True
    elif choice == 7:
        msg.header.frame_id = draw(st.sampled_from(FRAMES))
    elif choice == 8:
        values = np.frombuffer(bytes(msg.data), dtype='<f4').copy()
        values[draw(st.integers(0, values.size - 1))] = draw(
            st.sampled_from((np.nan, np.inf, 3e38)))
        msg.data = values.tobytes()
    return msg


def detect_requests(_templates: Templates):
    """DetectHandles requests: the latest cloud or a hostile one."""
    return st.builds(lambda latest, cloud: DetectHandles.Request(use_latest=latest, cloud=cloud),
                     st.booleans(), clouds())


# Objects a reset may name: the five, and names that are none of them.
RESET_OBJECTS = (*OBJECT_NAMES, '', 'teapot', '/nonexistent.urdf', 'x' * 300, 'a\x00b',
                 '/' + 'y/' * 3000)


def reset_requests(_templates: Templates):
    """ResetScene requests: an object (mostly unknown: a valid reset costs a settle) at a pose
    that is hostile, random or the default."""
    return st.builds(
        lambda name, use_pose, random_pose, seed, x, y, yaw: ResetScene.Request(
            object=name, use_pose=use_pose, random_pose=random_pose, seed=seed, x=x, y=y,
            yaw=yaw),
        st.sampled_from(RESET_OBJECTS[len(OBJECT_NAMES):] * 4 + RESET_OBJECTS[:len(OBJECT_NAMES)]),
        st.booleans(), st.booleans(), uint32s, floats, floats, floats)


def ground_truth_requests(_templates: Templates):
    return st.just(GetGroundTruth.Request())


@st.composite
def trajectories(draw, templates: Templates) -> JointTrajectory:
    """A short arm trajectory with hostile names, points, lengths or times."""
    names = list(templates.arm_joints)
    if draw(st.integers(0, 4)) == 0:
        names = draw(st.sampled_from((names[:3], names + names[:1], ['elbow'], [])))
    count = draw(st.sampled_from((0, 1, 2, 3)))
    points = []
    for k in range(count):
        positions = [0.0] * len(names)
        if positions and draw(st.booleans()):
            positions[0] = draw(floats)
        if draw(st.integers(0, 9)) == 0:
            positions = positions[:-1]
        sec = draw(st.sampled_from((k, k, 0, INT32_MAX, -1)))
        points.append(JointTrajectoryPoint(positions=positions,
                                           time_from_start=Duration(sec=sec, nanosec=100)))
    return JointTrajectory(joint_names=names, points=points)


def joint_tolerances(templates: Templates):
    """control_msgs/JointTolerance lists: known and unknown joints, valid (> 0, 0, -1) and
    invalid (other negatives, NaN) values."""
    values = st.sampled_from((0.0, -1.0, 0.1, -0.5, math.nan, math.inf))
    tolerance = st.builds(JointTolerance,
                          name=st.sampled_from((*templates.arm_joints[:2], 'elbow', '')),
                          position=values, velocity=values, acceleration=values)
    return st.lists(tolerance, max_size=2)


def execute_goals(templates: Templates):
    return st.builds(lambda trajectory, path, goal: FollowJointTrajectory.Goal(
        trajectory=trajectory, path_tolerance=path, goal_tolerance=goal),
        trajectories(templates), joint_tolerances(templates), joint_tolerances(templates))


def handle_arrays(_templates: Templates):
    @st.composite
    def build(draw) -> HandleArray:
        msg = HandleArray(handles=draw(st.lists(handles(), max_size=3)))
        msg.header.frame_id = draw(st.sampled_from(FRAMES))
        return msg

    return build()


# Every kind of input: (kind, name on the graph, type, strategy maker).
SERVICE_INPUTS: dict[str, tuple[str, type, Callable]] = {
    'solve_fingers': ('service', SolveFingers, solve_fingers_requests),
    'compute_hand_target': ('service', ComputeHandTarget, hand_target_requests),
    'plan_arm': ('service', PlanArm, plan_arm_requests),
    'detect_handles': ('service', DetectHandles, detect_requests),
    'reset_scene': ('service', ResetScene, reset_requests),
    'get_ground_truth': ('service', GetGroundTruth, ground_truth_requests),
    'arm_controller/follow_joint_trajectory': ('action', FollowJointTrajectory, execute_goals),
    'camera/depth/points': ('topic', PointCloud2, lambda _t: clouds()),
    'joint_states': ('topic', JointState, joint_states),
    'handles': ('topic', HandleArray, handle_arrays),
}


def inputs(templates: Templates, names=None):
    """(name, message) of every service, action and topic in SERVICE_INPUTS (or ``names``)."""
    return st.one_of([st.tuples(st.just(name), maker(templates))
                      for name, (_kind, _type, maker) in SERVICE_INPUTS.items()
                      if names is None or name in names])

