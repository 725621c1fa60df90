"""A bounded fuzz of the whole in-process graph (issue 18): FUZZ_INPUTS generated requests,
goals and messages over every service, action and topic the nodes serve, seeded; every
request and goal answered, no answer an internal error, every node still serving after."""

import threading
import time
from collections import Counter

import pytest
import rclpy
from ar601m_grasp_interfaces.srv import (
    ComputeHandTarget,
    DetectHandles,
    GetGroundTruth,
    PlanArm,
    SolveFingers,
)
from control_msgs.action import FollowJointTrajectory
from fuzz_requests import SERVICE_INPUTS, Templates, bottle_handle, inputs
from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st
from rclpy.action import ActionClient
from rclpy.callback_groups import ReentrantCallbackGroup
from sensor_msgs.msg import JointState
from test_arm_planner_node import HANDLE, PSI
from test_planning import top_grasp

from ar601m_grasp.ros.conversions import matrix_to_pose_stamped
from ar601m_grasp.ros.graph import UNWATCHED_PARAMETERS, start_in_process
from ar601m_grasp.ros.safe_callbacks import INTERNAL_ERROR
from ar601m_grasp.ros.service_calls import call_service

# The sim's arm controller (control_msgs/FollowJointTrajectory).
ARM_CONTROLLER = 'arm_controller/follow_joint_trajectory'
FUZZ_INPUTS = 2000  # requests, goals and messages in all
BATCH = 10  # sent at once, then all answers awaited
ANSWER_TIMEOUT = 60.0  # [s] for a batch's answers: a hang shows as a missing answer
WALL_LIMIT = 120.0  # [s] the bound for the whole fuzz on this 2-core machine
# Fuzz settings: the planner plans for at most 0.2 s; the sim as fast as it can, rendering
# a cloud every 20 s (a render and its detection cost ~1 s of a core: at the unwatched 2 s
# they took a third of the budget; the detector detects on request, as in the demo: its
# subscription's detection is fuzzed in test_validation).
FUZZ_CLOUD_RATE = 0.05  # [Hz]
PARAMETERS = {**UNWATCHED_PARAMETERS,
              'sim': {**UNWATCHED_PARAMETERS['sim'], 'cloud_rate': FUZZ_CLOUD_RATE},
              'arm_planner': {'planner.timeout': 0.2}}


@pytest.fixture(scope='module')
def fuzzed():
    """Every node of the graph in process, a client node with a client per service, the
    action client and a publisher per topic; the templates of the strategies."""
    with start_in_process(parameters=PARAMETERS) as graph:
        node = rclpy.create_node('fuzzer', context=graph.context)
        group = ReentrantCallbackGroup()
        ends = {}
        for name, (kind, kind_type, _maker) in SERVICE_INPUTS.items():
            if kind == 'service':
                ends[name] = node.create_client(kind_type, name, callback_group=group)
            elif kind == 'action':
                ends[name] = ActionClient(node, kind_type, name, callback_group=group)
            else:
                ends[name] = node.create_publisher(kind_type, name, 10)
        graph.add_node(node)
        planner = graph.node('arm_planner')
        T = top_grasp(planner.planner, HANDLE, PSI)
        templates = Templates(arm_joints=planner.model.arm_joint_names,
                              T_target_palm=matrix_to_pose_stamped(T, frame_id='base_link',
                                                                   stamp=0.0))
        deadline = time.monotonic() + ANSWER_TIMEOUT
        for end in ends.values():
            ready = getattr(end, 'service_is_ready', getattr(end, 'server_is_ready', None))
            while ready is not None and not ready() and time.monotonic() < deadline:
                time.sleep(0.05)
        yield node, ends, templates
        ends[ARM_CONTROLLER].destroy()


class Tally:
    """What was sent and what came back."""

    def __init__(self):
        self.sent, self.answered = Counter(), Counter()
        self.published = Counter()
        self.failures: list[str] = []  # internal errors, missing answers


def _send(name, message, ends, tally: Tally):
    """Send one input; the future whose completion is its answer (None for a topic)."""
    kind = SERVICE_INPUTS[name][0]
    if kind == 'topic':
        ends[name].publish(message)
        tally.published[name] += 1
        return None
    tally.sent[name] += 1
    if kind == 'service':
        return ends[name].call_async(message)
    return ends[name].send_goal_async(message)


def _await_batch(pending, ends, tally: Tally) -> None:
    """Wait for every answer of a batch (a goal: accepted then cancelled, or rejected)."""
    deadline = time.monotonic() + ANSWER_TIMEOUT
    results = []
    for name, future in pending:
        done = threading.Event()
        future.add_done_callback(lambda _f, done=done: done.set())
        if not done.wait(max(0.0, deadline - time.monotonic())):
            tally.failures.append(f'{name}: no answer within {ANSWER_TIMEOUT} s')
            continue
        answer = future.result()
        if SERVICE_INPUTS[name][0] == 'action':
            if answer.accepted:  # stop it at once (an accepted goal may be an hour long)
                answer.cancel_goal_async()
                results.append((name, answer.get_result_async()))
            else:
                tally.answered[name] += 1
            continue
        tally.answered[name] += 1
        if INTERNAL_ERROR in answer.message:
            tally.failures.append(f'{name}: {answer.message}')
    for name, future in results:
        done = threading.Event()
        future.add_done_callback(lambda _f, done=done: done.set())
        if not done.wait(max(0.0, deadline - time.monotonic())):
            tally.failures.append(f'{name}: the goal got no result within {ANSWER_TIMEOUT} s')
            continue
        tally.answered[name] += 1
        result = future.result().result
        message = getattr(result, 'message', None) or getattr(result, 'error_string', '')
        if INTERNAL_ERROR in message:
            tally.failures.append(f'{name}: {message}')


def test_every_fuzzed_request_is_answered_and_every_node_keeps_serving(fuzzed):
    node, ends, templates = fuzzed
    tally = Tally()
    started = time.monotonic()

    @seed(18)
    @settings(max_examples=FUZZ_INPUTS // BATCH, deadline=None, database=None,
              phases=[Phase.generate],
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                     HealthCheck.large_base_example])
    @given(st.data())
    def batch(data):
        drawn = data.draw(st.lists(inputs(templates), min_size=BATCH, max_size=BATCH))
        pending = [(name, future) for name, message in drawn
                   if (future := _send(name, message, ends, tally)) is not None]
        _await_batch(pending, ends, tally)

    batch()
    seconds = time.monotonic() - started
    total = sum(tally.sent.values()) + sum(tally.published.values())
    print(f'\nfuzz: {total} inputs ({sum(tally.sent.values())} requests and goals, '
          f'{sum(tally.published.values())} messages) in {seconds:.1f} s; answered '
          f'{sum(tally.answered.values())} of {sum(tally.sent.values())}; '
          f'by input: {dict(tally.sent + tally.published)}')
    assert not tally.failures, tally.failures[:10]
    assert tally.answered == tally.sent
    assert total == FUZZ_INPUTS
    assert set(tally.sent) | set(tally.published) == set(SERVICE_INPUTS)  # every input kind
    assert seconds < WALL_LIMIT
    # Every node still serves a valid request.
    zero = JointState(name=list(templates.arm_joints), position=[0.0] * 7)
    for name, request in (
            ('compute_hand_target', ComputeHandTarget.Request(handle=bottle_handle(),
                                                              joint_state=zero)),
            ('solve_fingers', SolveFingers.Request(handle=bottle_handle())),
            ('plan_arm', PlanArm.Request(target=templates.T_target_palm, start_state=zero)),
            ('detect_handles', DetectHandles.Request(use_latest=True)),
            ('get_ground_truth', GetGroundTruth.Request())):
        response = call_service(node, ends[name], request, timeout=ANSWER_TIMEOUT)
        # The latest cloud and the scene may be fuzzed ones: there only the answer counts.
        assert response.success or name in ('detect_handles', 'get_ground_truth'), (
            name, response.message)
        assert INTERNAL_ERROR not in response.message
    handle = ends[ARM_CONTROLLER].send_goal_async(FollowJointTrajectory.Goal())
    done = threading.Event()
    handle.add_done_callback(lambda _f: done.set())
    assert done.wait(ANSWER_TIMEOUT), 'the sim no longer answers goals'
