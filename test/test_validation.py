"""The validation boundary (issue 18): conversions that normalise without overflow and bound
what they let through, property-tested; every node callback answers whatever it gets; the
issue's targeted requests answered through the graph while the nodes keep serving."""

import copy
import math

import numpy as np
import pytest
import rclpy
from ar601m_grasp_interfaces.msg import HandleArray
from ar601m_grasp_interfaces.srv import ComputeHandTarget, PlanArm, SolveFingers
from fuzz_requests import (
    Templates,
    bottle_handle,
    box_handle,
    clouds,
    detect_requests,
    floats,
    hand_target_requests,
    handles,
    joint_states,
    plan_arm_requests,
    solve_fingers_requests,
    trajectories,
)
from geometry_msgs.msg import Point, PoseStamped, Quaternion, Vector3
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from test_arm_planner_node import HANDLE, PSI
from test_planning import top_grasp

from ar601m_grasp.errors import InvalidInputError, PerceptionError, check_finite
from ar601m_grasp.planning.cartesian import interpolate_poses
from ar601m_grasp.ros.conversions import (
    MAX_ABS_VALUE,
    MAX_JOINTS,
    direction_to_array,
    joint_state_to_arrays,
    matrix_to_pose_stamped,
    msg_to_cloud,
    msg_to_trajectory,
    point_to_array,
    quaternion_to_matrix,
    safe_norm,
)
from ar601m_grasp.ros.graph import start_in_process
from ar601m_grasp.ros.handle_msgs import handle_from_msg
from ar601m_grasp.ros.safe_callbacks import INTERNAL_ERROR, service_callback
from ar601m_grasp.ros.service_calls import AnswerTimeoutError, call_service

TIMEOUT = 30.0  # [s] an answer through the graph
EXAMPLES = 40  # hypothesis examples per request type called directly
PROPERTY = settings(max_examples=200, deadline=None, database=None, derandomize=True)
NODE_PROPERTY = settings(max_examples=EXAMPLES, deadline=None, database=None,
                         derandomize=True,
                         suppress_health_check=[HealthCheck.too_slow,
                                                HealthCheck.function_scoped_fixture,
                                                HealthCheck.data_too_large])


# --- conversions -----------------------------------------------------------------------------

@PROPERTY
@given(st.tuples(floats, floats, floats, floats))
def test_any_quaternion_is_a_rotation_or_refused_with_a_reason(xyzw):
    try:
        R = quaternion_to_matrix(Quaternion(x=xyzw[0], y=xyzw[1], z=xyzw[2], w=xyzw[3]))
    except InvalidInputError as exc:
        assert 'finite' in str(exc) or 'norm' in str(exc)
        return
    assert np.all(np.isfinite(R))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)


def test_a_quaternion_component_of_1e200_normalises():
    # np.linalg.norm((1e200, 0, 0, 1)) is inf and the quaternion divided by it zeros: the
    # arm_planner died of "Found zero norm quaternions" (issue 18).
    assert math.isinf(np.linalg.norm([1e200, 0.0, 0.0, 1.0]))
    R = quaternion_to_matrix(Quaternion(x=1e200, y=0.0, z=0.0, w=1.0))
    np.testing.assert_allclose(R, Rotation.from_euler('x', np.pi).as_matrix(), atol=1e-12)
    R = quaternion_to_matrix(Quaternion(x=1e308, y=1e308, z=1e308, w=1e308))
    np.testing.assert_allclose(R, Rotation.from_quat([0.5, 0.5, 0.5, 0.5]).as_matrix(),
                               atol=1e-12)
    with pytest.raises(InvalidInputError, match='norm'):
        quaternion_to_matrix(Quaternion(x=1e-9, y=0.0, z=0.0, w=0.0))


@PROPERTY
@given(st.lists(st.floats(-1e300, 1e300), min_size=1, max_size=6),
       st.integers(-300, 300))
def test_safe_norm_scales_and_matches_numpy_where_numpy_does_not_overflow(values, exponent):
    v = np.array(values)
    norm = safe_norm(v)
    assert np.isfinite(norm) or np.abs(v).max() > 1e307
    plain = np.linalg.norm(v)
    if np.isfinite(plain) and plain > 1e-150:
        assert norm == pytest.approx(plain, rel=1e-12)
    scale = 2.0 ** (exponent // 4)  # exact in binary
    if np.isfinite(norm) and norm * scale < 1e300 and norm * scale > 1e-300:
        assert safe_norm(v * scale) == pytest.approx(norm * scale, rel=1e-12)


@PROPERTY
@given(floats, floats, floats)
def test_points_and_directions_are_bounded_finite_unit_or_refused(x, y, z):
    try:
        p = point_to_array(Point(x=x, y=y, z=z))
        assert np.all(np.abs(p) <= MAX_ABS_VALUE)
    except InvalidInputError as exc:
        assert 'Point' in str(exc)
    try:
        d = direction_to_array(Vector3(x=x, y=y, z=z), name='axis')
        assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-12)
    except InvalidInputError as exc:
        assert 'axis' in str(exc)


def test_check_finite_bounds_magnitude_and_size():
    assert check_finite('v', [1.0, -2.0], max_abs=2.0).tolist() == [1.0, -2.0]
    with pytest.raises(InvalidInputError, match=r'v must lie within \[-2, 2\]'):
        check_finite('v', [1.0, 2.5], max_abs=2.0)
    with pytest.raises(InvalidInputError, match='v has 4 elements; at most 3'):
        check_finite('v', [0.0] * 4, max_size=3)
    with pytest.raises(InvalidInputError, match='numeric'):
        check_finite('v', [10**400])  # an int too large for a float


TEMPLATES = Templates(arm_joints=tuple(f'r_arm_{k}' for k in range(7)),
                      T_target_palm=PoseStamped())


@PROPERTY
@given(joint_states(TEMPLATES))
def test_joint_states_are_finite_bounded_unique_or_refused(msg):
    try:
        names, positions = joint_state_to_arrays(msg)
    except InvalidInputError as exc:
        assert 'JointState' in str(exc)
        return
    assert len(set(names)) == len(names) <= MAX_JOINTS
    assert positions.shape == (len(names),) and np.all(np.abs(positions) <= MAX_ABS_VALUE)


def test_a_joint_state_of_1e308_or_with_thousands_of_names_is_refused():
    with pytest.raises(InvalidInputError, match=r'JointState positions must lie within'):
        joint_state_to_arrays(JointState(name=['a', 'b'], position=[0.0, 1e308]))
    many = [f'j{k}' for k in range(100_000)]  # counted once each, not n^2 times
    with pytest.raises(InvalidInputError, match=f'at most {MAX_JOINTS}'):
        joint_state_to_arrays(JointState(name=many, position=[0.0] * len(many)))


@PROPERTY
@given(handles())
def test_handles_are_valid_core_handles_or_refused(msg):
    try:
        handle = handle_from_msg(msg, base_frame='base_link')
    except InvalidInputError:
        return
    assert np.linalg.norm(handle.axis) == pytest.approx(1.0, abs=1e-12)
    assert 0.0 < handle.radius <= MAX_ABS_VALUE and 0.0 < handle.extent <= MAX_ABS_VALUE
    assert np.all(np.abs(handle.center) <= MAX_ABS_VALUE)
    if handle.box_rotation is not None:
        np.testing.assert_allclose(handle.box_rotation.T @ handle.box_rotation, np.eye(3),
                                   atol=1e-9)
    assert np.all(np.isfinite(handle.shells.radius)) and np.all(handle.shells.radius > 0)


def test_a_box_orientation_with_a_component_of_1e200_is_a_rotation():
    msg = box_handle()
    msg.box_orientation = Quaternion(x=1e200, w=1.0)
    handle = handle_from_msg(msg, base_frame='base_link')
    np.testing.assert_allclose(handle.box_rotation, np.diag([1.0, -1.0, -1.0]), atol=1e-12)


@PROPERTY
@given(clouds())
def test_clouds_are_read_or_refused_as_perception_errors(msg):
    try:
        points = msg_to_cloud(msg)
    except PerceptionError:
        return
    assert points.shape[-1] == 3


@PROPERTY
@given(trajectories(TEMPLATES))
def test_trajectories_are_valid_arrays_or_refused(msg):
    try:
        arrays = msg_to_trajectory(msg)
    except InvalidInputError:
        return
    assert np.all(np.diff(arrays.times) > 0) and np.all(np.abs(arrays.positions) <= 1e3)


def test_a_straight_motion_of_1e308_m_is_refused_not_an_overflow():
    T_to = np.eye(4)
    T_to[2, 3] = 1e308  # a lift_height of 1e308: int(inf) raised OverflowError (issue 18)
    with pytest.raises(InvalidInputError, match='at most 10000 are made'):
        interpolate_poses(np.eye(4), T_to, step=0.005, rotation_step=0.05)


# --- the callback wrapper --------------------------------------------------------------------

class _Buggy:
    """Stands in for a node: a logger and callbacks that fail in the ways nodes did."""

    def __init__(self):
        self.logged = []

    def get_logger(self):
        return self

    def warning(self, text):
        self.logged.append(('warning', text))

    def error(self, text):
        self.logged.append(('error', text))

    @service_callback
    def raises(self, request, response):
        raise OverflowError('cannot convert float infinity to integer')

    @service_callback
    def refuses(self, request, response):
        raise InvalidInputError('friction must be finite')

    @service_callback
    def returns_none(self, request, response):
        return None

    @service_callback
    def unsendable(self, request, response):
        response.message = 3  # rclpy would fail to serialise it
        return response


def test_every_failure_of_a_service_callback_is_an_answer_and_a_log_line():
    node = _Buggy()
    answer = node.raises(Trigger.Request(), Trigger.Response())
    assert not answer.success
    assert answer.message == f'{INTERNAL_ERROR}: OverflowError: cannot convert float infinity ' \
                             'to integer'
    level, text = node.logged[-1]
    assert level == 'error' and 'Traceback' in text and 'OverflowError' in text
    answer = node.refuses(Trigger.Request(), Trigger.Response())
    assert (answer.success, answer.message) == (False,
                                                'InvalidInputError: friction must be finite')
    assert node.logged[-1] == ('warning', 'refuses (Trigger_Response): InvalidInputError: '
                                          'friction must be finite')
    for callback in (node.returns_none, node.unsendable):
        answer = callback(Trigger.Request(), Trigger.Response())
        assert not answer.success and INTERNAL_ERROR in answer.message
        serialize_message(answer)


# --- every request type, called directly -----------------------------------------------------

@pytest.fixture(scope='module')
def nodes():
    """The four computing nodes on a context of their own (not spun: called directly)."""
    from rclpy.context import Context

    from ar601m_grasp.ros.arm_planner_node import ArmPlannerNode
    from ar601m_grasp.ros.finger_solver_node import FingerSolverNode
    from ar601m_grasp.ros.hand_target_node import HandTargetNode
    from ar601m_grasp.ros.handle_detector_node import HandleDetectorNode

    context = Context()
    rclpy.init(context=context)
    built = {cls.__name__: cls(context=context) for cls in (
        FingerSolverNode, HandTargetNode, ArmPlannerNode, HandleDetectorNode)}
    planner = built['ArmPlannerNode']
    T = top_grasp(planner.planner, HANDLE, PSI)
    templates = Templates(arm_joints=planner.model.arm_joint_names,
                          T_target_palm=matrix_to_pose_stamped(T, frame_id='base_link',
                                                               stamp=0.0))
    yield built, templates
    for node in built.values():
        node.destroy_node()
    rclpy.shutdown(context=context)


def answered(response) -> None:
    assert isinstance(response.success, bool)
    assert response.success or response.message, 'a failure without a reason'
    assert INTERNAL_ERROR not in response.message, response.message
    serialize_message(response)


@pytest.mark.parametrize('node_name, make, service', [
    ('FingerSolverNode', solve_fingers_requests, SolveFingers),
    ('HandTargetNode', hand_target_requests, ComputeHandTarget),
    ('ArmPlannerNode', plan_arm_requests, PlanArm),
    ('HandleDetectorNode', detect_requests, None),
])
def test_every_request_type_is_answered_without_an_internal_error(nodes, node_name, make,
                                                                  service):
    from ar601m_grasp_interfaces.srv import DetectHandles

    built, templates = nodes
    node = built[node_name]
    service = service or DetectHandles

    calls = []

    @NODE_PROPERTY
    @given(make(templates))
    def check(request):
        answered(node._on_request(request, service.Response()))
        calls.append(1)

    check()
    assert len(calls) >= EXAMPLES  # the examples ran (and none failed)


def test_subscriptions_survive_hostile_messages(nodes):
    built, templates = nodes
    planner, detector = built['ArmPlannerNode'], built['HandleDetectorNode']
    detector.set_parameters([rclpy.parameter.Parameter('detect_on_receive', value=True)])

    calls = []

    @NODE_PROPERTY
    @given(st.lists(handles(), max_size=3), clouds(), joint_states(templates))
    def check(handle_list, cloud, joints):
        msg = HandleArray(handles=handle_list)
        msg.header.frame_id = 'base_link'
        planner._on_handles(msg)  # the decorated callbacks raise nothing, whatever they get
        planner._on_joint_state(joints)
        detector._on_cloud(cloud)
        calls.append(1)

    check()
    assert len(calls) >= EXAMPLES


# --- the issue's targeted requests through the graph -----------------------------------------

@pytest.fixture(scope='module')
def graph():
    """hand_target, finger_solver and arm_planner in process, with a client node."""
    with start_in_process(['hand_target', 'finger_solver', 'arm_planner']) as running:
        client = rclpy.create_node('validation_client', context=running.context)
        running.add_node(client)
        yield running, client


def targeted_requests(templates: Templates):
    """The issue's 12: (service, request) each of which was never answered or killed a node."""
    zero = JointState(name=list(templates.arm_joints), position=[0.0] * 7)
    huge_joint = JointState(name=list(templates.arm_joints), position=[1e308] + [0.0] * 6)
    box = box_handle()
    box.box_orientation = Quaternion(x=1e200, w=1.0)
    palm = PoseStamped()
    palm.header.frame_id = 'base_link'
    palm.pose.position = Point(x=0.3, y=-0.2, z=-0.05)
    palm.pose.orientation = Quaternion(x=1e200, w=1.0)
    tilted = copy.deepcopy(templates.T_target_palm)
    tilted.pose.orientation.x = 1e200

    def plan(**change):
        request = PlanArm.Request(target=templates.T_target_palm, start_state=zero,
                                  timeout=0.5, lift_height=0.1)
        for name, value in change.items():
            setattr(request, name, value)
        return request

    return [
        ('compute_hand_target', ComputeHandTarget.Request(handle=box, joint_state=zero)),
        ('compute_hand_target', ComputeHandTarget.Request(handle=bottle_handle(),
                                                          joint_state=huge_joint)),
        ('solve_fingers', SolveFingers.Request(handle=box)),
        ('solve_fingers', SolveFingers.Request(handle=bottle_handle(), palm_pose=palm)),
        ('solve_fingers', SolveFingers.Request(handle=bottle_handle(), friction=1e308)),
        ('solve_fingers', SolveFingers.Request(handle=bottle_handle(), friction=math.nan)),
        ('plan_arm', plan(target=tilted)),
        ('plan_arm', plan(pregrasp=tilted)),
        ('plan_arm', plan(lift_height=1e308)),
        ('plan_arm', plan(start_state=huge_joint)),
        ('plan_arm', plan(timeout=1e308)),
        ('plan_arm', plan(lift_height=math.inf)),
    ]


SERVICE_TYPES = {'compute_hand_target': ComputeHandTarget, 'solve_fingers': SolveFingers,
                 'plan_arm': PlanArm}


def test_the_issues_targeted_requests_are_answered_and_the_nodes_keep_serving(graph, nodes):
    running, client_node = graph
    _, templates = nodes
    clients = {name: client_node.create_client(kind, name)
               for name, kind in SERVICE_TYPES.items()}
    outcomes = []
    for name, request in targeted_requests(templates):
        response = call_service(client_node, clients[name], request, timeout=TIMEOUT)
        assert INTERNAL_ERROR not in response.message, (name, response.message)
        outcomes.append((name, response.success, response.message))
    print('\n'.join(f'{name}: {ok} {message[:110]}' for name, ok, message in outcomes))
    refused = [o for o in outcomes if not o[1]]
    # Out of range: the joint of 1e308 (twice), friction 1e308 and NaN, lift 1e308 and inf,
    # the budget of 1e308. The quaternions of 1e200 normalise and are answered on their merits.
    assert len(refused) >= 7, outcomes
    for name, _, message in refused:
        assert any(word in message for word in ('must lie within', 'is invalid', 'finite',
                                                'Error')), (name, message)
    # Every node still serves a valid request.
    good = {
        'compute_hand_target': ComputeHandTarget.Request(
            handle=bottle_handle(), joint_state=JointState(name=list(templates.arm_joints),
                                                           position=[0.0] * 7)),
        'solve_fingers': SolveFingers.Request(handle=bottle_handle()),
        'plan_arm': PlanArm.Request(target=templates.T_target_palm, timeout=1.0,
                                    start_state=JointState(name=list(templates.arm_joints),
                                                           position=[0.0] * 7)),
    }
    for name, request in good.items():
        response = call_service(client_node, clients[name], request, timeout=TIMEOUT)
        assert response.success, (name, response.message)



# --- the executor ----------------------------------------------------------------------------

def test_a_callback_that_raises_neither_waits_for_the_next_event_nor_stops_the_executor(
        ros_context):
    """An undecorated callback's exception used to surface in spin_once at the next event and
    end the process with the next, innocent request (issue 18); now it is logged at once and
    the executor goes on."""
    from ar601m_grasp.ros.graph import spinning
    from ar601m_grasp.ros.spin import MultiThreadedExecutor

    executor = MultiThreadedExecutor(num_threads=2, context=ros_context)
    server = rclpy.create_node('raising_server', context=ros_context)
    client_node = rclpy.create_node('raising_client', context=ros_context)
    reported = []
    executor._report = lambda handler, report=executor._report: (  # noqa: SLF001
        reported.append(handler.exception()), report(handler))

    def bad(_request, _response):
        raise OverflowError('cannot convert float infinity to integer')

    def good(_request, response):
        response.success, response.message = True, 'fine'
        return response

    server.create_service(Trigger, 'bad', bad)
    server.create_service(Trigger, 'good', good)
    bad_client = client_node.create_client(Trigger, 'bad')
    good_client = client_node.create_client(Trigger, 'good')
    for node in (server, client_node):
        executor.add_node(node)
    try:
        with spinning(executor):
            with pytest.raises(AnswerTimeoutError):  # rclpy sends no answer for it
                call_service(client_node, bad_client, Trigger.Request(), timeout=1.0)
            # Logged when the callback ended, before any other event.
            assert any(isinstance(e, OverflowError) for e in reported), reported
            for _ in range(3):  # the next requests are answered: the executor still spins
                assert call_service(client_node, good_client, Trigger.Request(),
                                    timeout=TIMEOUT).message == 'fine'
    finally:
        executor.shutdown(timeout_sec=1.0)
        for node in (server, client_node):
            node.destroy_node()
