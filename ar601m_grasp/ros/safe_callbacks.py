"""Node callbacks that answer every request, whatever they raise (issue 18).

A callback that raises leaves its caller without an answer (rclpy sends no response and
keeps the exception in its task). Decorate each callback method of a node with the one of
these that fits its kind; the node's own code then only raises:

- ``@service_callback`` on ``def _on_request(self, request, response) -> response``: an
  exception becomes a fresh ``Response`` with ``success = False`` and ``message =
  '<ExceptionType>: <message>'``; so does an answer that is not a Response or that cannot be
  serialised (a field of the wrong type), which rclpy would fail to send.
- ``@subscription_callback`` on ``def _on_msg(self, msg) -> None``: an exception is logged and
  the message dropped.
- ``@goal_callback(ActionType)`` on an ActionServer's ``execute_callback(self, goal_handle)
  -> Result``: an exception aborts the goal (when it is still running) and returns an
  ``ActionType.Result()`` with ``success = False`` and the message.
- ``@goal_request_callback`` / ``@cancel_request_callback`` on an ActionServer's
  ``goal_callback`` / ``cancel_callback``: an exception rejects the goal / the cancel.

Our own errors (GraspError: bad input, an unreachable target) are logged as warnings with
their message; anything else is a bug and is logged as an error with its traceback, and its
answer's message starts with ``INTERNAL_ERROR``. Every result type used with these must have
``bool success`` and ``string message`` (all of ours do). The methods' ``self`` must be the
rclpy Node (its logger is used). KeyboardInterrupt and SystemExit pass through.
"""

from __future__ import annotations

import functools
import traceback
from collections.abc import Callable
from typing import Any, TypeVar

from rclpy.action import CancelResponse, GoalResponse
from rclpy.serialization import serialize_message

from ar601m_grasp.errors import GraspError

__all__ = ['INTERNAL_ERROR', 'cancel_request_callback', 'failure_message', 'goal_callback',
           'goal_request_callback', 'service_callback', 'subscription_callback']

F = TypeVar('F', bound=Callable[..., Any])
# Starts the message of an answer to a request that met a bug (not a GraspError).
INTERNAL_ERROR = 'internal error'


def failure_message(exc: BaseException) -> str:
    """The answer's message for ``exc``: '<Type>: <message>', marked when it is a bug."""
    text = f'{type(exc).__name__}: {exc}'
    return text if isinstance(exc, GraspError) else f'{INTERNAL_ERROR}: {text}'


def _log_failure(node, what: str, exc: Exception) -> str:
    """Log ``exc`` (a warning for our errors, an error with traceback for bugs); the message."""
    message = failure_message(exc)
    logger = node.get_logger()
    if isinstance(exc, GraspError):
        logger.warning(f'{what}: {message}')
    else:
        trace = ''.join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        logger.error(f'{what}: {message}\n{trace}')
    return message


def _failed(result_type: type, message: str):
    result = result_type()
    if hasattr(result, 'error_string'):
        # control_msgs' results (FollowJointTrajectory): an error code and error_string; a
        # goal the server could not run is an invalid goal to the client.
        result.error_code = getattr(result_type, 'INVALID_GOAL', -1)
        result.error_string = message
        return result
    result.success = False
    result.message = message
    return result


def service_callback(method: F) -> F:
    """A service callback method that always returns a sendable Response (see module doc)."""

    @functools.wraps(method)
    def guarded(self, request, response):
        response_type = type(response)
        what = f'{method.__name__} ({response_type.__qualname__})'
        try:
            answer = method(self, request, response)
            if not isinstance(answer, response_type):
                raise TypeError(f'the callback returned {type(answer).__name__}, not a '
                                f'{response_type.__name__}')
            serialize_message(answer)  # rclpy could not send it otherwise
        except Exception as exc:  # noqa: BLE001 - the point: every request gets an answer
            return _failed(response_type, _log_failure(self, what, exc))
        return answer

    return guarded  # type: ignore[return-value]


def subscription_callback(method: F) -> F:
    """A subscription callback method whose failure is logged, the message dropped."""

    @functools.wraps(method)
    def guarded(self, msg) -> None:
        try:
            method(self, msg)
        except Exception as exc:  # noqa: BLE001 - a bad message must not stop the node
            _log_failure(self, f'{method.__name__}: {type(msg).__name__} dropped', exc)

    return guarded  # type: ignore[return-value]


def goal_callback(action_type: type) -> Callable[[F], F]:
    """An ActionServer execute callback method that always ends its goal with a Result of
    ``action_type`` (see module doc)."""

    def decorate(method: F) -> F:
        @functools.wraps(method)
        def guarded(self, goal_handle):
            what = f'{method.__name__} ({action_type.__name__} goal)'
            try:
                result = method(self, goal_handle)
                if not isinstance(result, action_type.Result):
                    raise TypeError(f'the callback returned {type(result).__name__}, not a '
                                    f'{action_type.__name__}.Result')
                serialize_message(result)
                return result
            except Exception as exc:  # noqa: BLE001 - every goal gets a result
                message = _log_failure(self, what, exc)
            try:
                if goal_handle.is_active:
                    goal_handle.abort()
            except Exception as exc:  # noqa: BLE001 - e.g. the goal was ended already
                self.get_logger().warning(f'{what}: could not abort the goal: {exc}')
            return _failed(action_type.Result, message)

        return guarded  # type: ignore[return-value]

    return decorate


def goal_request_callback(method: F) -> F:
    """An ActionServer goal_callback method whose failure rejects the goal."""

    @functools.wraps(method)
    def guarded(self, goal) -> GoalResponse:
        try:
            return method(self, goal)
        except Exception as exc:  # noqa: BLE001 - the goal request gets an answer
            _log_failure(self, f'{method.__name__}: goal rejected', exc)
            return GoalResponse.REJECT

    return guarded  # type: ignore[return-value]


def cancel_request_callback(method: F) -> F:
    """An ActionServer cancel_callback method whose failure rejects the cancel."""

    @functools.wraps(method)
    def guarded(self, goal_handle) -> CancelResponse:
        try:
            return method(self, goal_handle)
        except Exception as exc:  # noqa: BLE001 - the cancel request gets an answer
            _log_failure(self, f'{method.__name__}: cancel rejected', exc)
            return CancelResponse.REJECT

    return guarded  # type: ignore[return-value]
