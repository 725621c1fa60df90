"""Calls to other nodes that notice a dead server within about a second (issue 18).

A service's future only completes when an answer comes; a server that died mid-call leaves
it pending until the caller's timeout (the planner killed: 30.1 s to the failure). These
helpers wait on the future and, every LIVENESS_PERIOD, ask the graph whether the server is
still there (``node.count_services``: its node left the graph); when it is gone they drop
the pending request and raise ServerGoneError naming the service. A killed process leaves
the graph when its DDS lease runs out: 20 s by default, about 1 s with the profile every
node process runs with (config/dds_profile.xml, set by ``ros.spin.run_node``).

A restarted server: the first request after a restart was often never answered (2 of 3
restarts of a toy server here, with the default lease and with the short one; the second
request always was), while the server counted as ready. So ``call_service`` tells servers
apart (the GIDs of their request readers, ``server_ids``): a call to a server set that has
not answered this client before, but replaced ones that did, is sent again every
NEW_SERVER_RESEND until one of the copies is answered (the first answer wins, the others
are dropped; a slow restarted server may work through a copy or two); a call whose servers
all left the graph while a restarted one took their place is sent to that one; a call
whose servers all left with none in their place raises ServerGoneError. Where the
middleware does not name services the DDS way (``server_ids`` empty) only the server count
is watched.

Use them from a callback (a goal) or a thread while another thread spins the node's
executor (a multi-threaded executor, with the clients in a Reentrant callback group):
they wait on events and never spin. ``should_stop`` is polled every POLL_PERIOD (a cancel
request, a node shutting down): when it returns True the wait ends with CallStoppedError.

Typical use (the grasp_server's stage call)::

    response = call_service(self.node, client, request, timeout=config.plan_timeout,
                            should_stop=lambda: goal_handle.is_cancel_requested)

Every error is a ServiceCallError (a GraspError) whose ``name`` is the service or action.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

from rclpy.action import ActionClient
from rclpy.client import Client
from rclpy.node import Node
from rclpy.task import Future

from ar601m_grasp.errors import GraspError, InvalidInputError

# How often a wait looks at should_stop and its deadline [s].
POLL_PERIOD = 0.05
# How often a wait asks the graph whether the server is still there [s] (a graph query
# costs ~0.1 ms; a dead server leaves the graph within the DDS lease, 1 s).
LIVENESS_PERIOD = 0.2
# A request to servers that have not answered this client before is sent again after this
# long without an answer [s] (a first request to a restarted server could be lost), at most
# NEW_SERVER_RESENDS times.
NEW_SERVER_RESEND = 1.0
NEW_SERVER_RESENDS = 5
# The DDS topic of a service's requests (the ROS 2 DDS mangling: 'rq' + name + 'Request').
REQUEST_TOPIC = 'rq{service}Request'
# The service every action server has (rclpy's naming), counted for the action's server.
ACTION_RESULT_SERVICE = '{action}/_action/get_result'
# Where call_service keeps a client's ServiceCaller (the client owns what it remembers).
CALLER_ATTRIBUTE = '_ar601m_grasp_caller'


class ServiceCallError(GraspError):
    """A call to another node's service or action did not give an answer."""

    def __init__(self, name: str, message: str) -> None:
        super().__init__(message)
        self.name = name


class ServerUnavailableError(ServiceCallError):
    """No server of the service or action appeared within the wait."""


class ServerGoneError(ServiceCallError):
    """The server left the graph (its node died or was stopped) before it answered."""


class AnswerTimeoutError(ServiceCallError):
    """The server is there but did not answer within the timeout."""


class CallStoppedError(ServiceCallError):
    """``should_stop`` asked the wait to end (a cancel, a shutdown)."""


def _never() -> bool:
    return False


def _check_timeout(timeout: float) -> float:
    if not timeout > 0.0:  # NaN too
        raise InvalidInputError(f'timeout must be > 0 s, got {timeout}')
    return float(timeout)


def server_count(node: Node, service_name: str) -> int:
    """Servers of ``service_name`` (relative names expand in ``node``'s namespace) in the
    graph as ``node`` sees it now."""
    return node.count_services(service_name)


def action_server_count(node: Node, action_name: str) -> int:
    """Servers of the action ``action_name`` (counted by its get_result service)."""
    return server_count(node, ACTION_RESULT_SERVICE.format(action=action_name))


def _server_gone(name: str, what: str, elapsed: float) -> ServerGoneError:
    return ServerGoneError(
        name, f'{what}: the server of {name!r} left the graph after {elapsed:.1f} s without '
              'answering (its node died or was stopped)')


def _watch(done: threading.Event, *, name: str, what: str, timeout: float,
           should_stop: Callable[[], bool], check: Callable[[float], None],
           poll: Callable[[float], None] | None = None) -> None:
    """Wait until ``done`` is set, the one wait loop of every call here.

    Every POLL_PERIOD it asks ``should_stop`` and calls ``poll(now)`` (resends); every
    LIVENESS_PERIOD it calls ``check(elapsed)``, which raises when the server is gone.
    Raises CallStoppedError, AnswerTimeoutError after ``timeout`` [s], or what ``check``
    raises.
    """
    started = time.monotonic()
    deadline, next_check = started + timeout, started + LIVENESS_PERIOD
    while not done.wait(POLL_PERIOD):
        now = time.monotonic()
        if should_stop():
            raise CallStoppedError(name, f'stopped while waiting for {what}')
        if now >= next_check:
            next_check = now + LIVENESS_PERIOD
            check(now - started)
        if poll is not None:
            poll(now)
        if now >= deadline:
            raise AnswerTimeoutError(name, f'{what}: no answer within {timeout:.1f} s '
                                           f'(the server of {name!r} is still there)')


def wait_for(future: Future, *, node_alive: Callable[[], bool], name: str, what: str,
             timeout: float, should_stop: Callable[[], bool] = _never) -> Any:
    """The result of ``future`` within ``timeout`` [s]; typed errors otherwise.

    Args:
        node_alive: True while the server is in the graph; asked every LIVENESS_PERIOD.
        name: the service or action, for the errors (``ServiceCallError.name``).
        what: what is awaited, for the messages ("the answer of service '/plan_arm'").
    Raises:
        ServerGoneError: ``node_alive()`` turned False (checked again once the future is
            done: an answer that came first wins).
        AnswerTimeoutError, CallStoppedError: as their names say.
    """
    timeout = _check_timeout(timeout)
    done = threading.Event()
    future.add_done_callback(lambda _future: done.set())

    def check(elapsed: float) -> None:
        if not node_alive() and not future.done():
            raise _server_gone(name, what, elapsed)

    _watch(done, name=name, what=what, timeout=timeout, should_stop=should_stop, check=check)
    return future.result()


def wait_for_server(node: Node, name: str, is_ready: Callable[[], bool], *, timeout: float,
                    should_stop: Callable[[], bool] = _never) -> None:
    """Return once ``is_ready()`` (a client's service_is_ready / server_is_ready); else
    ServerUnavailableError after ``timeout`` [s] or CallStoppedError."""
    timeout = _check_timeout(timeout)
    deadline = time.monotonic() + timeout
    while not is_ready():
        if should_stop():
            raise CallStoppedError(name, f'stopped while waiting for a server of {name!r}')
        if time.monotonic() >= deadline:
            raise ServerUnavailableError(
                name, f'no server of {name!r} within {timeout:.1f} s: is its node running?')
        time.sleep(POLL_PERIOD)


def service_name(client: Client) -> str:
    """The fully qualified name of ``client``'s service (as remapped), for the graph."""
    return getattr(client, 'service_name', client.srv_name)


def server_ids(node: Node, service_name: str) -> frozenset[bytes]:
    """The servers of a fully qualified ``service_name`` told apart: the GIDs of their
    request readers; empty where the middleware does not name them the DDS way."""
    try:
        infos = node.get_subscriptions_info_by_topic(
            REQUEST_TOPIC.format(service=service_name), no_mangle=True)
    except Exception:  # noqa: BLE001 - a middleware without DDS topics: counts only
        return frozenset()
    return frozenset(bytes(info.endpoint_gid) for info in infos)


class ServiceCaller:
    """Calls through one client that notice a dead server and resend to a new one.

    It remembers which servers last answered, so that a first request to a restarted
    server is sent again if it goes unanswered (see the module doc).
    """

    def __init__(self, node: Node, client: Client) -> None:
        self.node, self.client = node, client
        self.name = service_name(client)
        self._answered_by: frozenset[bytes] = frozenset()

    def call(self, request, *, timeout: float, server_wait: float | None = None,
             should_stop: Callable[[], bool] = _never):
        """The answer to ``request``; see call_service."""
        node, client, name = self.node, self.client, self.name
        timeout = _check_timeout(timeout)
        wait_for_server(node, name, client.service_is_ready,
                        timeout=timeout if server_wait is None else server_wait,
                        should_stop=should_stop)
        sent_to = server_ids(node, name)
        # Only to servers that replaced ones that answered: a first call ever is not sent
        # twice (a slow server would work through the copies).
        replaced = bool(sent_to and self._answered_by and sent_to != self._answered_by)
        resends = NEW_SERVER_RESENDS if replaced else 0
        done = threading.Event()
        futures: list[Future] = []

        def send() -> None:
            future = client.call_async(request)
            future.add_done_callback(lambda _future: done.set())
            futures.append(future)

        def servers_now() -> frozenset[bytes] | None:
            """The servers when told apart; None when only counted (no DDS names)."""
            return server_ids(node, name) if sent_to else None

        next_resend = math.inf  # the first resend's time, set once the request is sent

        def check(elapsed: float) -> None:
            nonlocal sent_to, resends, next_resend
            ids = servers_now()
            gone = not ids if ids is not None else server_count(node, name) == 0
            if gone and not done.is_set():
                raise _server_gone(name, what, elapsed)
            if ids and not ids & sent_to and not done.is_set():
                # Those it was sent to are gone, a restarted one is there: to it.
                sent_to, resends = ids, max(resends, 1)
                next_resend = time.monotonic()

        def resend(now: float) -> None:
            nonlocal resends, next_resend
            if resends and now >= next_resend:
                resends -= 1
                next_resend = now + NEW_SERVER_RESEND
                send()

        send()
        next_resend = time.monotonic() + NEW_SERVER_RESEND
        what = f'the answer of service {name!r}'
        try:
            _watch(done, name=name, what=what, timeout=timeout, should_stop=should_stop,
                   check=check, poll=resend)
        finally:
            for future in futures:
                if not future.done():
                    client.remove_pending_request(future)
        self._answered_by = server_ids(node, name)
        return next(future for future in futures if future.done()).result()


def call_service(node: Node, client: Client, request, *, timeout: float,
                 server_wait: float | None = None,
                 should_stop: Callable[[], bool] = _never):
    """The answer of ``client``'s service to ``request``, noticing a dead server.

    The first call through a client makes its ServiceCaller (kept on the client), which
    remembers the servers that answered.

    Args:
        node: the node that owns ``client`` (its graph view tells the servers apart).
        timeout: how long to wait for the answer once it is sent [s].
        server_wait: how long to wait for a server first [s] (None: ``timeout``).
    Raises:
        ServerUnavailableError, ServerGoneError, AnswerTimeoutError, CallStoppedError; the
        pending request is dropped on any of them (a late answer is ignored).
    """
    caller = getattr(client, CALLER_ATTRIBUTE, None)
    if caller is None or caller.node is not node:
        caller = ServiceCaller(node, client)
        setattr(client, CALLER_ATTRIBUTE, caller)
    return caller.call(request, timeout=timeout, server_wait=server_wait,
                       should_stop=should_stop)


def send_goal(node: Node, client: ActionClient, action_name: str, goal, *, timeout: float,
              server_wait: float | None = None, should_stop: Callable[[], bool] = _never,
              feedback_callback: Callable[[Any], None] | None = None):
    """Send ``goal`` to the action ``action_name`` of ``client``; its ClientGoalHandle
    (accepted or not: check ``.accepted``), noticing a dead server as call_service does."""
    wait_for_server(node, action_name, client.server_is_ready,
                    timeout=timeout if server_wait is None else server_wait,
                    should_stop=should_stop)
    return wait_for(client.send_goal_async(goal, feedback_callback=feedback_callback),
                    node_alive=lambda: action_server_count(node, action_name) > 0,
                    name=action_name, what=f'the answer to a goal of action {action_name!r}',
                    timeout=timeout, should_stop=should_stop)


def goal_result(node: Node, goal_handle, action_name: str, *, timeout: float,
                should_stop: Callable[[], bool] = _never):
    """The result (the GetResult response: ``.status``, ``.result``) of an accepted goal
    within ``timeout`` [s]; ServerGoneError within about a second when the action's server
    left the graph. The goal is not cancelled on an error: cancel it if it may still run."""
    return wait_for(goal_handle.get_result_async(),
                    node_alive=lambda: action_server_count(node, action_name) > 0,
                    name=action_name, what=f'the result of a goal of action {action_name!r}',
                    timeout=timeout, should_stop=should_stop)
