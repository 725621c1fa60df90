"""The hand_target and finger_solver nodes: services answered in-process, failures answered
with success = false while the node keeps serving; and their parameter files."""

import math
from dataclasses import replace

import numpy as np
import pytest
import rclpy
from ar601m_grasp_interfaces.msg import Cylinder
from ar601m_grasp_interfaces.msg import Handle as HandleMsg
from ar601m_grasp_interfaces.srv import ComputeHandTarget, SolveFingers
from conftest import spin_until
from geometry_msgs.msg import Point, Quaternion, Vector3
from rclpy.parameter import Parameter
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.grasp.config import FingerSolverNodeConfig
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.target import default_palm_pose
from ar601m_grasp.paths import config_path, urdf_path
from ar601m_grasp.perception.handles import ObjectPart
from ar601m_grasp.ros.conversions import (
    matrix_to_pose_stamped,
    pose_stamped_to_matrix,
    vector3_to_array,
)
from ar601m_grasp.ros.finger_solver_node import FingerSolverNode
from ar601m_grasp.ros.hand_target_node import HandTargetNode, HandTargetParameters
from ar601m_grasp.ros.handle_msgs import handle_from_msg
from ar601m_grasp.ros.parameter_schema import load_yaml_config
from ar601m_grasp.scene import TABLE_TOP_Z_M

TABLE_Z = TABLE_TOP_Z_M
TIMEOUT = 10.0  # [s] for discovery and each call


def handle_msg(center, axis, radius, extent=0.14, *, kind=HandleMsg.KIND_CYLINDER,
               frame='base_link', cylinders=()) -> HandleMsg:
    msg = HandleMsg(kind=kind, center=Point(x=center[0], y=center[1], z=center[2]),
                    axis=Vector3(x=axis[0], y=axis[1], z=axis[2]), radius=radius,
                    extent=extent, score=1.0, cylinders=list(cylinders), cluster_id=0,
                    num_points=100, box_orientation=Quaternion(w=1.0))
    msg.header.frame_id = frame
    return msg


# A handle lying 6 cm above the table (with the pipeline's table clearance, 4 cm leaves no
# palm orientation at this spot).
LADLE = ((0.40, -0.25, TABLE_Z + 0.06), (0.0, 1.0, 0.0), 0.009, 0.20)
BOTTLE = ((0.30, -0.25, TABLE_Z + 0.075), (0.0, 0.0, 1.0), 0.0325, 0.14)


def call(executor, client, request):
    assert spin_until(executor, client.service_is_ready, TIMEOUT), 'service not available'
    future = client.call_async(request)
    assert spin_until(executor, future.done, TIMEOUT), 'no answer'
    return future.result()


@pytest.fixture
def client_node(ros_context, ros_executor):
    node = rclpy.create_node('grasp_test_client', context=ros_context)
    ros_executor.add_node(node)
    return node


def joint_state(model, q) -> JointState:
    return JointState(name=list(model.arm_joint_names), position=[float(v) for v in q])


def test_parameter_files_load_and_match_the_defaults():
    assert load_yaml_config(config_path('hand_target.yaml'), 'hand_target',
                            HandTargetParameters) == HandTargetParameters()
    assert load_yaml_config(config_path('finger_solver.yaml'), 'finger_solver',
                            FingerSolverNodeConfig) == FingerSolverNodeConfig()


def test_handle_conversion():
    shells = [Cylinder(center=Point(x=0.3, y=-0.25, z=-0.12 + 0.01 * k),
                       axis=Vector3(z=1.0), radius=0.03 + 0.001 * k, extent=0.01)
              for k in range(4)]
    handle = handle_from_msg(handle_msg(*BOTTLE, cylinders=shells), base_frame='base_link')
    assert handle.kind == 'cylinder' and handle.box_rotation is None
    np.testing.assert_allclose(handle.shells.radius, [0.03, 0.031, 0.032, 0.033])
    box = handle_msg(*BOTTLE, kind=HandleMsg.KIND_BOX)
    box.box_size = Vector3(x=0.063, y=0.04, z=0.105)
    box.box_orientation = Quaternion(z=math.sin(0.25), w=math.cos(0.25))
    converted = handle_from_msg(box, base_frame='base_link')
    assert converted.kind == 'box' and converted.object_span is None  # 0, 0: unknown
    np.testing.assert_allclose(converted.box_rotation[:2, :2],
                               [[math.cos(0.5), -math.sin(0.5)],
                                [math.sin(0.5), math.cos(0.5)]], atol=1e-12)


@pytest.mark.parametrize('span', [(0.01, 0.2), (-0.1, -0.01), (-math.inf, 0.1),
                                  (-0.1, math.nan)])
def test_a_handle_whose_object_span_leaves_out_its_centre_is_refused(span):
    msg = handle_msg(*BOTTLE)
    msg.object_span_min, msg.object_span_max = span
    with pytest.raises(InvalidInputError, match='object_span'):
        handle_from_msg(msg, base_frame='base_link')


def test_handle_message_round_trip():
    # The detector's handle_to_msg and our handle_from_msg are inverses.
    from std_msgs.msg import Header

    from ar601m_grasp.ros.handle_msgs import handle_to_msg

    shells = handle_from_msg(handle_msg(*BOTTLE, cylinders=[
        Cylinder(center=Point(x=0.3, y=-0.25, z=z), axis=Vector3(z=1.0), radius=0.0325,
                 extent=0.02) for z in (-0.13, -0.11, -0.09)]), base_frame='base_link').shells
    box = handle_msg(*BOTTLE, kind=HandleMsg.KIND_BOX)
    box.box_size = Vector3(x=0.063, y=0.04, z=0.105)
    box.box_orientation = Quaternion(z=math.sin(0.3), w=math.cos(0.3))
    for original in (handle_from_msg(handle_msg(*BOTTLE), base_frame='base_link'),
                     handle_from_msg(box, base_frame='base_link')):
        if original.kind == 'cylinder':
            bowl = ObjectPart(center=np.array([0.42, -0.25, -0.1]),
                              rotation=Rotation.from_euler('z', 0.4).as_matrix(),
                              size=np.array([0.07, 0.085, 0.033]))
            original = replace(original, shells=shells, object_span=(-0.07, 0.135),
                               object_parts=(bowl,))
        again = handle_from_msg(handle_to_msg(original, Header(frame_id='base_link')),
                                base_frame='base_link')
        assert again.kind == original.kind
        for name in ('center', 'axis', 'radius', 'extent', 'box_size', 'box_rotation',
                     'object_span'):
            a, b = getattr(original, name), getattr(again, name)
            assert (a is None and b is None) or np.allclose(a, b, atol=1e-12), name
        np.testing.assert_allclose(again.shells.center, original.shells.center)
        np.testing.assert_allclose(again.shells.radius, original.shells.radius)
        assert len(again.object_parts) == len(original.object_parts)
        for a, b in zip(original.object_parts, again.object_parts):
            for name in ('center', 'rotation', 'size'):
                np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-12)


@pytest.mark.parametrize('size', [(0.0, 0.08, 0.03), (0.07, -0.01, 0.03),
                                  (0.07, 0.08, math.nan)])
def test_a_handle_part_without_a_positive_size_is_refused(size):
    from ar601m_grasp_interfaces.msg import ObjectPart as ObjectPartMsg

    msg = handle_msg(*BOTTLE)
    msg.object_parts = [ObjectPartMsg(size=Vector3(x=size[0], y=size[1], z=size[2]))]
    msg.object_parts[0].pose.orientation.w = 1.0
    with pytest.raises(InvalidInputError, match='object_parts'):
        handle_from_msg(msg, base_frame='base_link')


def test_finger_solver_node_takes_another_hand(ros_context, ros_executor, client_node):
    node = FingerSolverNode(context=ros_context, parameter_overrides=[
        Parameter('robot.urdf_path', value=str(urdf_path('test_hands/three_finger_hand.urdf'))),
        Parameter('robot.palm_frame', value='palm'),
        Parameter('robot.tip_frames', value=['thumb_tip', 'index_tip', 'middle_tip'])])
    ros_executor.add_node(node)
    client = client_node.create_client(SolveFingers, 'solve_fingers')
    response = call(ros_executor, client, SolveFingers.Request(
        handle=handle_msg((0.1, 0.0, 0.3), (0.0, 0.0, 1.0), 0.03, 0.12)))
    assert response.success, response.message
    assert response.solution.force_closure
    assert list(response.solution.finger_joints.name) == [
        'thumb_proximal', 'thumb_distal', 'index_proximal', 'index_distal', 'middle_proximal',
        'middle_distal']


def test_hand_target_node_answers_and_survives_bad_requests(ros_context, ros_executor,
                                                            client_node):
    node = HandTargetNode(context=ros_context)
    ros_executor.add_node(node)
    model = node.hand.model
    q = np.clip(np.array([0.6, 0.0, 0.0, 1.2, 0.0, 0.0, 0.0]), model.arm_lower, model.arm_upper)
    client = client_node.create_client(ComputeHandTarget, 'compute_hand_target')

    def ask(handle, state=None):
        request = ComputeHandTarget.Request(handle=handle,
                                            joint_state=state or joint_state(model, q))
        return call(ros_executor, client, request)

    good = ask(handle_msg(*LADLE))
    assert good.success, good.message
    assert good.best.reachable and good.best == good.candidates[0]
    assert good.best.palm_target.header.frame_id == 'base_link'
    T = pose_stamped_to_matrix(good.best.palm_target, expected_frame='base_link')
    hand = HandKinematics.from_model(model)
    # B lands on the handle's axis (at its centre A or moved along it), inside its ends.
    offset = T[:3, :3] @ hand.B_palm + T[:3, 3] - np.array(LADLE[0])
    along = float(offset @ np.array(LADLE[1]))
    np.testing.assert_allclose(offset - along * np.array(LADLE[1]), 0.0, atol=1e-9)
    assert abs(along) <= LADLE[3] / 2
    T_now = model.forward_kinematics(q)
    B_now = T_now[:3, :3] @ hand.B_palm + T_now[:3, 3]
    np.testing.assert_allclose(vector3_to_array(good.best.displacement),
                               np.array(LADLE[0]) - B_now, atol=1e-9)
    pre = pose_stamped_to_matrix(good.best.palm_pregrasp)
    assert np.linalg.norm(pre[:3, 3] - T[:3, 3]) == pytest.approx(
        HandTargetParameters().target.pregrasp_distance, abs=1e-9)
    # The approach shape its checks assumed: thumb and index pre-closed on the thin ladle
    # handle, the other fingers open.
    assert list(good.preshape.name) == list(model.finger_active_names)
    shape = np.array(good.preshape.position)
    thumb, index = (model.finger_names.index(f) for f in ('thumb', 'index'))
    assert shape[thumb] > 0.0 and shape[index] > 0.0
    np.testing.assert_allclose(np.delete(shape, [thumb, index]),
                               np.delete(model.open_hand(), [thumb, index]))

    bad = [
        (handle_msg(LADLE[0], LADLE[1], float('nan')), 'radius'),
        (handle_msg(LADLE[0], LADLE[1], -0.01), 'radius'),
        (handle_msg(LADLE[0], (0.0, 0.0, 0.0), 0.009), 'axis'),
        (handle_msg((1.5, -0.2, 0.0), (0.0, 0.0, 1.0), 0.03), 'outside the workspace'),
        (handle_msg(*LADLE, frame='camera_depth_optical_frame'), 'frame'),
        (handle_msg(LADLE[0], LADLE[1], 0.07), 'too large'),
    ]
    for handle, match in bad:
        response = ask(handle)
        assert not response.success
        assert match in response.message, response.message
    missing = ask(handle_msg(*LADLE), JointState(name=['r_elbow_pitch'], position=[1.0]))
    assert not missing.success and 'lacks joint' in missing.message
    assert ask(handle_msg(*LADLE)).success  # still serving


def test_finger_solver_node_answers_and_survives_bad_requests(ros_context, ros_executor,
                                                              client_node):
    node = FingerSolverNode(context=ros_context)
    ros_executor.add_node(node)
    model = node.hand.model
    client = client_node.create_client(SolveFingers, 'solve_fingers')

    def ask(handle, friction=0.0):
        return call(ros_executor, client, SolveFingers.Request(handle=handle, friction=friction))

    good = ask(handle_msg(*BOTTLE))
    assert good.success, good.message
    solution = good.solution
    assert solution.force_closure and solution.epsilon > 0.0
    assert solution.distance_error < 0.002
    assert list(solution.finger_joints.name) == list(model.finger_joint_names)
    assert len(solution.finger_joints.position) == 13 and len(solution.active_angles) == 5
    position = dict(zip(solution.finger_joints.name, solution.finger_joints.position))
    active = dict(zip(model.finger_active_names, solution.active_angles))
    for follower, rule in model.mimic.items():
        assert position[follower] == pytest.approx(rule.multiplier * active[rule.master]
                                                   + rule.offset, abs=1e-15)
    assert len(solution.contact_links) == len(solution.contact_points) == 5

    # At a palm pose asked for: the default one answers the same; one far from the handle
    # closes on nothing; one in another frame is refused.
    hand = HandKinematics.from_model(model)
    T = default_palm_pose(hand, handle_from_msg(handle_msg(*BOTTLE), base_frame='base_link'),
                          config=FingerSolverNodeConfig().target,
                          finger_config=FingerSolverNodeConfig().fingers)
    at = call(ros_executor, client, SolveFingers.Request(
        handle=handle_msg(*BOTTLE), palm_pose=matrix_to_pose_stamped(T, frame_id='base_link',
                                                                     stamp=0.0)))
    assert at.success and list(at.solution.active_angles) == pytest.approx(
        list(solution.active_angles), abs=1e-9)
    away = T.copy()
    away[:3, 3] += np.array([0.0, 0.0, 0.3])
    missed = call(ros_executor, client, SolveFingers.Request(
        handle=handle_msg(*BOTTLE), palm_pose=matrix_to_pose_stamped(away, frame_id='base_link',
                                                                     stamp=0.0)))
    assert missed.success and not missed.solution.force_closure
    elsewhere = call(ros_executor, client, SolveFingers.Request(
        handle=handle_msg(*BOTTLE), palm_pose=matrix_to_pose_stamped(T, frame_id='camera',
                                                                     stamp=0.0)))
    assert not elsewhere.success and 'frame' in elsewhere.message

    frictionless = ask(handle_msg(*BOTTLE), friction=1e-9)
    assert frictionless.success and not frictionless.solution.force_closure

    for handle, friction, match in [
        (handle_msg(BOTTLE[0], BOTTLE[1], 0.07), 0.0, 'too large'),
        (handle_msg(BOTTLE[0], BOTTLE[1], -0.02), 0.0, 'radius'),
        (handle_msg(BOTTLE[0], BOTTLE[1], float('nan')), 0.0, 'radius'),
        (handle_msg(*BOTTLE), -0.5, 'friction'),
        (handle_msg(*BOTTLE, kind=7), 0.0, 'kind'),
    ]:
        response = ask(handle, friction)
        assert not response.success
        assert match in response.message, response.message
    assert ask(handle_msg(*BOTTLE)).success  # still serving
