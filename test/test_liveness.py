"""Liveness (issue 18): a server killed mid-call is named within 2 s, not after the timeout;
a restarted server answers the next call; the same for an action goal's result."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import rclpy
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionClient
from rclpy.callback_groups import ReentrantCallbackGroup
from std_srvs.srv import Trigger

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.ros.graph import spinning
from ar601m_grasp.ros.service_calls import (
    AnswerTimeoutError,
    CallStoppedError,
    ServerGoneError,
    ServerUnavailableError,
    call_service,
    goal_result,
    send_goal,
    server_ids,
    wait_for_server,
)
from ar601m_grasp.ros.spin import (
    DDS_PROFILE_VARIABLES,
    MultiThreadedExecutor,
    use_dds_profile,
)

REPO = Path(__file__).resolve().parent.parent
# A toy node in its own process, run as every node's main() runs (run_node: the DDS profile
# with the short lease): service 'toy' (Trigger) and action 'toy_motion'
# (control_msgs/FollowJointTrajectory) answer after argv[1] seconds.
TOY_SERVER = """
import sys, time
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionServer
from rclpy.node import Node
from std_srvs.srv import Trigger
from ar601m_grasp.ros.spin import run_node

DELAY = float(sys.argv[1])

class Toy(Node):
    def __init__(self):
        super().__init__('toy_server')
        self.create_service(Trigger, 'toy', self.on_request)
        ActionServer(self, FollowJointTrajectory, 'toy_motion', self.on_goal)
        print('ready', flush=True)

    def on_request(self, request, response):
        time.sleep(DELAY)
        response.success, response.message = True, 'answered'
        return response

    def on_goal(self, goal_handle):
        time.sleep(DELAY)
        goal_handle.succeed()
        return FollowJointTrajectory.Result(error_string='done')

raise SystemExit(run_node(Toy, []))
"""
NAMED_WITHIN = 2.0  # [s] the bound from the kill to the named failure
SLOW = 60.0  # [s] a toy answer that a test never waits for
TIMEOUT = 30.0  # [s] the callers' timeouts: far above NAMED_WITHIN
RESTARTS = 3


def start_toy(delay: float) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    for variable in DDS_PROFILE_VARIABLES:
        env.pop(variable, None)  # the child sets the project's own, as a node process does
    process = subprocess.Popen([sys.executable, '-c', TOY_SERVER, str(delay)], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert process.stdout.readline().strip() == 'ready'
    return process


def kill(process: subprocess.Popen) -> None:
    process.send_signal(signal.SIGKILL)  # no goodbye to the graph: as a crash
    process.wait(timeout=10.0)


@pytest.fixture
def caller(ros_context):
    """A client node spun in the background; its Trigger and FollowJointTrajectory clients."""
    executor = MultiThreadedExecutor(num_threads=4, context=ros_context)
    node = rclpy.create_node('liveness_caller', context=ros_context)
    group = ReentrantCallbackGroup()
    client = node.create_client(Trigger, 'toy', callback_group=group)
    action = ActionClient(node, FollowJointTrajectory, 'toy_motion', callback_group=group)
    executor.add_node(node)
    with spinning(executor):
        yield node, client, action
    action.destroy()
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()


def kill_during(process, call, after: float = 0.5):
    """Run ``call()`` and kill ``process`` ``after`` [s] into it; (exception, seconds from
    the kill to the end of the call)."""
    outcome = {}

    def run():
        try:
            call()
        except Exception as exc:  # noqa: BLE001 - handed to the test
            outcome['error'] = exc
        outcome['ended'] = time.monotonic()

    thread = threading.Thread(target=run)
    thread.start()
    time.sleep(after)
    killed = time.monotonic()
    kill(process)
    thread.join(TIMEOUT + 5.0)
    assert not thread.is_alive(), 'the call never returned'
    return outcome.get('error'), outcome['ended'] - killed


def test_a_service_killed_mid_call_is_named_within_2_s_and_its_restart_answers(caller):
    node, client, _ = caller
    toy = start_toy(SLOW)
    try:
        wait_for_server(node, '/toy', client.service_is_ready, timeout=TIMEOUT)  # then kill
        error, seconds = kill_during(toy, lambda: call_service(node, client, Trigger.Request(),
                                                               timeout=TIMEOUT))
    finally:
        toy.kill()
    assert isinstance(error, ServerGoneError), error
    assert error.name == '/toy' and "'/toy' left the graph" in str(error)
    assert seconds < NAMED_WITHIN, f'named {seconds:.2f} s after the kill'
    print(f'service: named {seconds:.2f} s after the kill')
    restarted = start_toy(0.0)
    try:
        started = time.monotonic()
        response = call_service(node, client, Trigger.Request(), timeout=TIMEOUT)
        assert response.success and response.message == 'answered'
        print(f'restarted: answered {time.monotonic() - started:.2f} s after its start')
    finally:
        kill(restarted)


def test_the_first_call_to_a_restarted_server_is_answered(caller):
    # The server restarted at once, the call made once the dead one has left the graph. In
    # a probe here (a toy server on rclpy.spin) that first request went unanswered for 10 s
    # in 2 of 3 and in 3 of 3 restarts, the second always answered; call_service sends again
    # to a server that replaced one that answered. (This test, run once without the resend,
    # saw its 3 first requests answered: the loss does not come every time.)
    node, client, _ = caller
    toy = start_toy(0.0)
    try:
        assert call_service(node, client, Trigger.Request(), timeout=TIMEOUT).success
        for restart in range(RESTARTS):
            dead = server_ids(node, '/toy')
            kill(toy)
            toy = start_toy(0.0)  # at once: the dead server is still in the graph
            gone_by = time.monotonic() + TIMEOUT
            while (server_ids(node, '/toy') & dead or not server_ids(node, '/toy')) \
                    and time.monotonic() < gone_by:
                time.sleep(0.05)
            started = time.monotonic()
            response = call_service(node, client, Trigger.Request(), timeout=TIMEOUT)
            assert response.success and response.message == 'answered'
            print(f'restart {restart}: answered after {time.monotonic() - started:.2f} s')
    finally:
        kill(toy)


def test_an_action_server_killed_mid_goal_is_named_within_2_s(caller):
    node, _, action = caller
    toy = start_toy(SLOW)
    try:
        handle = send_goal(node, action, 'toy_motion', FollowJointTrajectory.Goal(),
                           timeout=TIMEOUT)
        assert handle.accepted
        error, seconds = kill_during(toy, lambda: goal_result(node, handle, 'toy_motion',
                                                              timeout=TIMEOUT))
    finally:
        toy.kill()
    assert isinstance(error, ServerGoneError), error
    assert error.name == 'toy_motion' and 'toy_motion' in str(error)
    assert seconds < NAMED_WITHIN, f'named {seconds:.2f} s after the kill'
    print(f'action: named {seconds:.2f} s after the kill')


def test_a_slow_server_times_out_a_stop_ends_the_wait_no_server_is_named(caller):
    node, client, _ = caller
    toy = start_toy(SLOW)
    try:
        with pytest.raises(AnswerTimeoutError, match='no answer within 0.5 s.*still there'):
            call_service(node, client, Trigger.Request(), timeout=0.5, server_wait=TIMEOUT)
        stop_at = time.monotonic() + 0.3
        with pytest.raises(CallStoppedError, match='stopped while waiting'):
            call_service(node, client, Trigger.Request(), timeout=TIMEOUT,
                         should_stop=lambda: time.monotonic() > stop_at)
        assert time.monotonic() - stop_at < 0.5
    finally:
        kill(toy)
    gone_by = time.monotonic() + NAMED_WITHIN
    while node.count_services('/toy') and time.monotonic() < gone_by:
        time.sleep(0.05)
    with pytest.raises(ServerUnavailableError, match="no server of '/toy' within 0.3 s"):
        call_service(node, client, Trigger.Request(), timeout=0.3)
    with pytest.raises(InvalidInputError, match='timeout must be > 0 s'):
        call_service(node, client, Trigger.Request(), timeout=float('nan'))


def test_the_profile_is_set_unless_the_user_has_one():
    environ: dict[str, str] = {}
    use_dds_profile(environ)
    # Fast DDS 3 (Kilted) reads only the first; its rmw warns when the second is set.
    assert set(environ) == {DDS_PROFILE_VARIABLES[0]}
    assert Path(environ[DDS_PROFILE_VARIABLES[0]]).read_text().count('<leaseDuration>') == 1
    jazzy = {'ROS_DISTRO': 'jazzy'}
    use_dds_profile(jazzy)
    assert set(jazzy) == {'ROS_DISTRO', *DDS_PROFILE_VARIABLES}
    for variable in DDS_PROFILE_VARIABLES:
        own = {variable: '/my/profile.xml'}
        use_dds_profile(own)
        assert own == {variable: '/my/profile.xml'}
