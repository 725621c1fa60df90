"""A client of the node graph: reset the sim's scene, wait for a view of it, send a Grasp goal.

What the demo and the end-to-end tests do through ROS, once. The client's node must be spun by
an executor in another thread (``graph.start_in_process`` spins its nodes, a client added to
it included; a test in process mode spins its own): every call here waits on futures with
events, never spins, and every wait is bounded.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from action_msgs.msg import GoalStatus
from ar601m_grasp_interfaces.action import Grasp
from ar601m_grasp_interfaces.msg import HandleArray
from ar601m_grasp_interfaces.srv import DetectHandles, GetGroundTruth, ResetScene
from rclpy.action import ActionClient
from rclpy.client import Client
from rclpy.node import Node

from ar601m_grasp.errors import GraspError, SimulationError
from ar601m_grasp.ros.conversions import time_to_seconds

# How often a wait looks at its condition (a cancel predicate, a server's appearance) [s].
POLL_PERIOD = 0.02
# Wait for the goal to be accepted, and for a cancel request to be answered [s].
GOAL_RESPONSE_WAIT = 10.0

STATUS_NAMES = {GoalStatus.STATUS_SUCCEEDED: 'succeeded', GoalStatus.STATUS_ABORTED: 'aborted',
                GoalStatus.STATUS_CANCELED: 'canceled', GoalStatus.STATUS_UNKNOWN: 'unknown'}


class NoAnswerError(GraspError):
    """A node's service or action did not appear, or did not answer, in time."""


@dataclass(frozen=True)
class GraspOutcome:
    """A Grasp goal's end: status (action_msgs GoalStatus), the result, every feedback message
    with its arrival (wall seconds since sending), and the wall time to the result [s]."""

    status: int
    result: Grasp.Result
    feedback: tuple[tuple[float, Grasp.Feedback], ...]
    seconds: float

    @property
    def status_name(self) -> str:
        """'succeeded', 'aborted', 'canceled', ..."""
        return STATUS_NAMES.get(self.status, str(self.status))


def wait_future(future, timeout: float, what: str):
    """The future's result within ``timeout`` [s]; NoAnswerError (the future cancelled) else."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        future.cancel()
        raise NoAnswerError(f'{what} did not answer within {timeout:.1f} s')
    return future.result()


def wait_until(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    """Return once ``predicate()`` holds; NoAnswerError after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise NoAnswerError(f'{what} within {timeout:.1f} s')
        time.sleep(POLL_PERIOD)


class GraspClient:
    """ResetScene, DetectHandles and the Grasp action, from ``node``.

    Args:
        node: the client's node (spun elsewhere, see the module docstring).
        action, reset_service, detect_service: the names (config/*.yaml's defaults).
    """

    def __init__(self, node: Node, *, action: str = 'grasp', reset_service: str = 'reset_scene',
                 detect_service: str = 'detect_handles',
                 ground_truth_service: str = 'get_ground_truth') -> None:
        self.node = node
        self._reset: Client = node.create_client(ResetScene, reset_service)
        self._truth: Client = node.create_client(GetGroundTruth, ground_truth_service)
        self._detect: Client = node.create_client(DetectHandles, detect_service)
        self._action: ActionClient = ActionClient(node, Grasp, action)

    def destroy(self) -> None:
        """Release the clients (the node stays)."""
        self._action.destroy()
        self.node.destroy_client(self._reset)
        self.node.destroy_client(self._truth)
        self.node.destroy_client(self._detect)

    def wait_for_servers(self, timeout: float) -> None:
        """Until the sim's reset, the detector and the Grasp action are all there."""
        def ready() -> bool:
            return (self._reset.service_is_ready() and self._detect.service_is_ready()
                    and self._action.server_is_ready())

        wait_until(ready, timeout, f"the services '{self._reset.srv_name}', "
                                   f"'{self._detect.srv_name}' and the Grasp action did not "
                                   'all appear')

    def reset(self, request: ResetScene.Request, *, timeout: float) -> ResetScene.Response:
        """Reset the sim's scene; SimulationError when the sim refuses, with its reason."""
        wait_until(self._reset.service_is_ready, timeout,
                   f"the service '{self._reset.srv_name}' did not appear (is the sim running?)")
        response = wait_future(self._reset.call_async(request), timeout,
                               f"the service '{self._reset.srv_name}'")
        if not response.success:
            raise SimulationError(response.message)
        return response

    def ground_truth(self, *, timeout: float) -> GetGroundTruth.Response:
        """The sim's ground truth now (lift height, slip, lifted), for evaluating a grasp:
        the grasp itself never asks for it."""
        wait_until(self._truth.service_is_ready, timeout,
                   f"the service '{self._truth.srv_name}' did not appear (is the sim running?)")
        response = wait_future(self._truth.call_async(GetGroundTruth.Request()), timeout,
                               f"the service '{self._truth.srv_name}'")
        if not response.success:
            raise SimulationError(response.message)
        return response

    def wait_for_view(self, reset: ResetScene.Response, *, timeout: float) -> HandleArray:
        """The handles of the first cloud rendered after ``reset`` (the sim renders one as it
        resets), detected on request: after it the Grasp action perceives the new scene."""
        after = time_to_seconds(reset.object_pose.header.stamp)
        deadline = time.monotonic() + timeout
        what = f"the service '{self._detect.srv_name}'"
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                raise NoAnswerError(f'no cloud rendered after the reset reached the detector '
                                    f'within {timeout:.1f} s')
            wait_until(self._detect.service_is_ready, remaining,
                       f'{what} did not appear (is the handle_detector running?)')
            response = wait_future(self._detect.call_async(DetectHandles.Request(
                use_latest=True)), max(remaining, POLL_PERIOD), what)
            if response.success and time_to_seconds(response.handles.header.stamp) >= after:
                return response.handles
            time.sleep(POLL_PERIOD)  # no cloud yet, or the one before the reset

    def grasp(self, goal: Grasp.Goal, *, timeout: float,
              on_feedback: Callable[[float, Grasp.Feedback], None] | None = None,
              cancel_when: Callable[[list[Grasp.Feedback]], bool] | None = None
              ) -> GraspOutcome:
        """Send a goal and wait (``timeout`` [s], on top of the acceptance) for its result.

        Args:
            on_feedback: called with (wall seconds since sending, feedback) as each arrives.
            cancel_when: polled with the feedback so far; once true, the goal is cancelled.
        Raises:
            NoAnswerError: no action server, no acceptance, or no result in time (the goal
                is then cancelled).
            GraspError: the server rejected the goal (a grasp is running).
        """
        wait_until(self._action.server_is_ready, GOAL_RESPONSE_WAIT,
                   'the Grasp action server did not appear (is grasp_server running?)')
        feedback: list[tuple[float, Grasp.Feedback]] = []
        started = time.monotonic()

        def received(message) -> None:
            item = (time.monotonic() - started, message.feedback)
            feedback.append(item)
            if on_feedback is not None:
                on_feedback(*item)

        handle = wait_future(self._action.send_goal_async(goal, feedback_callback=received),
                             GOAL_RESPONSE_WAIT, 'the Grasp action (goal)')
        if not handle.accepted:
            raise GraspError('grasp_server rejected the goal: a grasp is already running')
        answer = handle.get_result_async()
        done = threading.Event()
        answer.add_done_callback(lambda _f: done.set())
        deadline = started + timeout
        cancelled = False
        while not done.wait(POLL_PERIOD):
            if not cancelled and cancel_when is not None and cancel_when(
                    [f for _, f in feedback]):
                handle.cancel_goal_async()
                cancelled = True
            if time.monotonic() > deadline:
                handle.cancel_goal_async()
                done.wait(GOAL_RESPONSE_WAIT)
                raise NoAnswerError(f'the Grasp goal did not end within {timeout:.1f} s '
                                    f'(stages seen: {[f.stage for _, f in feedback]}); '
                                    'it was cancelled')
        reply = answer.result()
        return GraspOutcome(status=reply.status, result=reply.result, feedback=tuple(feedback),
                            seconds=time.monotonic() - started)
