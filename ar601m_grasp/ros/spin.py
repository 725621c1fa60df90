"""Spinning nodes: the multi-threaded executor every runner uses, the shutdown order, and one
node as its own process (what every node's ``main()`` does)."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
import time
import traceback
import weakref
from collections.abc import Callable, MutableMapping, Sequence
from pathlib import Path

import rclpy
import rclpy.logging
from rclpy import executors
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ar601m_grasp.errors import GraspError
from ar601m_grasp.paths import config_path

# Exit status of a node that could not start (a bad parameter, no display for the GUI, ...).
EXIT_START_FAILED = 1
# Pause of the executor's thread when it is handed a callback it has already passed to a
# worker that has not begun it yet [s] (see MultiThreadedExecutor).
RESUBMIT_PAUSE = 0.002
# Wall time shut_down waits for running callbacks before it destroys the nodes [s]: a
# service answer in progress finishes well within it; a goal that waits on other nodes
# ends only when its node is destroyed, so it is not waited for longer than this.
SHUTDOWN_WAIT = 5.0
# Name of the logger that reports a callback's unexpected exception.
EXECUTOR_LOGGER = 'executor'
# The Fast DDS profile of every participant we start (config/dds_profile.xml: a 1 s lease, so
# a killed node leaves the graph within about a second; shared-memory segments that hold
# whole 640 x 480 clouds; see docs/transport.md).
DDS_PROFILE = 'dds_profile.xml'
# The variables Fast DDS reads a default profile from: 3.x (Kilted) reads the first, and its
# rmw warns at every start when the second is set; 2.x (Humble, Jazzy) reads only the second.
DDS_PROFILE_VARIABLES = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE')
FAST_DDS_2_DISTROS = ('humble', 'jazzy')


def dds_profile_path() -> Path:
    """The shipped Fast DDS profile (config/dds_profile.xml)."""
    return config_path(DDS_PROFILE)


def use_dds_profile(environ: MutableMapping[str, str] = os.environ) -> None:
    """Point Fast DDS at config/dds_profile.xml, unless a profile of the user's own is set
    already (then it applies, whole).

    Fast DDS reads the variable once per process, when the process's first participant is
    made: call this before the first rclpy.init. ``ROS_DISTRO`` (set by a sourced ROS 2
    install) humble or jazzy also sets the variable of Fast DDS 2.x.
    """
    if any(environ.get(variable) for variable in DDS_PROFILE_VARIABLES):
        return
    path = str(dds_profile_path())
    environ[DDS_PROFILE_VARIABLES[0]] = path
    if environ.get('ROS_DISTRO', '').lower() in FAST_DDS_2_DISTROS:
        environ[DDS_PROFILE_VARIABLES[1]] = path


def _invalid_handle_type() -> type[BaseException]:
    """rclpy's InvalidHandle (what using a destroyed entity raises), wherever rclpy keeps it."""
    from rclpy.impl.implementation_singleton import rclpy_implementation

    return rclpy_implementation.InvalidHandle


class MultiThreadedExecutor(executors.MultiThreadedExecutor):
    """rclpy's MultiThreadedExecutor without its busy wait, that reports a failed callback at
    once and never raises it, and that shuts down without leaving work to destroyed handles.

    Busy wait: rclpy's (9.x) yields a callback again and again, and submits it to the pool
    each time, until a worker begins it; the waiting thread spins on the GIL the worker needs,
    so the wait lasts. Measured here: a 50 Hz timer publishing to a subscription in the same
    process kept 81-90 % of a core busy and lost 45-65 % of the messages (2-8 threads),
    against 15 % and none lost with the SingleThreadedExecutor; in the in-process graph the
    simulation ran at half its speed. This one pauses RESUBMIT_PAUSE instead of submitting a
    callback that already waits for a worker.

    Failures: rclpy's keeps a callback's exception in its task and raises it from spin_once
    when the next event wakes the executor, so the process died on the next, innocent
    request (issue 18). Here the worker that ran the callback logs the exception with its
    traceback (logger ``EXECUTOR_LOGGER``) as soon as the callback ends, and spinning goes
    on. Nodes answer failures themselves (``ros.safe_callbacks``); this is the last net.

    Shutdown: rclpy's destroys its guard condition while the pool still holds callbacks that
    have not begun; each then raised InvalidHandle ("cannot use Destroyable because
    destruction was requested") into a task nobody read, printed at exit (3 times in 100
    start-stop rounds of a node with 2 kHz timers here). Here shutdown waits (bounded) until
    the pool has run what it was handed before it destroys the guard, and every task's
    outcome is read; see ``shut_down`` for the order with the nodes.
    """

    def __init__(self, num_threads: int | None = None, *, context=None) -> None:
        super().__init__(num_threads, context=context)
        self._waiting: weakref.WeakSet = weakref.WeakSet()  # submitted, not yet begun
        self._unfinished = 0  # callbacks submitted to the pool, not yet ended
        self._running_changed = threading.Condition()
        self._stopping = False  # shutdown has begun
        self._invalid_handle = _invalid_handle_type()

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False) -> None:
        try:
            handler, _entity, _node = self.wait_for_ready_callbacks(timeout_sec, None,
                                                                    wait_condition)
        except (ExternalShutdownException, executors.ShutdownException,
                executors.TimeoutException, executors.ConditionReachedException):
            return
        if handler in self._waiting:
            time.sleep(RESUBMIT_PAUSE)  # let the worker take the GIL and begin it
            if not (handler.executing() or handler.done()):
                self._submit(handler)
            return
        self._waiting.add(handler)
        self._submit(handler)
        self._futures.append(handler)
        # Outcomes were read by the workers (_run); only the bookkeeping is left.
        self._futures[:] = [future for future in self._futures if not future.done()]

    def _submit(self, handler) -> None:
        with self._running_changed:
            self._unfinished += 1
        self._executor.submit(self._run, handler)

    def _run(self, handler) -> None:
        self._waiting.discard(handler)
        try:
            handler()
        finally:
            with self._running_changed:
                self._unfinished -= 1
                self._running_changed.notify_all()
        if handler.done():
            self._report(handler)

    def _report(self, handler) -> None:
        """Log the exception a finished callback raised (reading it marks it retrieved)."""
        exc = handler.exception()
        if exc is None:
            return
        logger = rclpy.logging.get_logger(EXECUTOR_LOGGER)
        if self._stopping and isinstance(exc, self._invalid_handle):
            # A callback that met an entity destroyed by the shutdown: expected, harmless.
            logger.debug(f'callback ended by the shutdown: {exc}')
            return
        trace = ''.join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        logger.error(f'a callback raised {type(exc).__name__}: {exc}; the executor goes on\n'
                     f'{trace}')

    def shutdown(self, timeout_sec: float | None = None, *,
                 wait_for_threads: bool = True) -> bool:
        """Stop dispatching, wait up to ``timeout_sec`` [s] (None: no limit) until the pool
        has run what it was handed, then release the executor's handles; join the workers
        when ``wait_for_threads``.

        Returns:
            True when every callback handed to the pool had ended within the wait.
        """
        self._stopping = True
        with self._running_changed:
            drained = self._running_changed.wait_for(lambda: self._unfinished == 0,
                                                     timeout=timeout_sec)
        executors.Executor.shutdown(self, timeout_sec=0.0)
        self._executor.shutdown(wait=wait_for_threads)
        return drained

    def join_threads(self) -> None:
        """Wait until the workers have finished the callbacks still running (after shutdown)."""
        self._executor.shutdown(wait=True)


def shut_down(executor: MultiThreadedExecutor, nodes: Sequence[Node], *,
              timeout: float = SHUTDOWN_WAIT) -> None:
    """Stop ``executor`` and destroy ``nodes``, in the order that leaves no callback on a
    destroyed entity and no exception unread.

    1. The executor stops dispatching and waits up to ``timeout`` [s] for running callbacks
       (an answer in progress goes out); callbacks not begun are dropped.
    2. The nodes are destroyed, last first: a callback still running (a goal waiting on
       other nodes, a trajectory) sees its node go and ends.
    3. The workers are joined. The caller then shuts the context down (rclpy.try_shutdown).
    The executor must no longer be spun (stop the thread that spins it first).
    """
    executor.shutdown(timeout_sec=timeout, wait_for_threads=False)
    for node in reversed(list(nodes)):
        executor.remove_node(node)
        node.destroy_node()
    executor.join_threads()


def run_node(make_node: Callable[[], Node], args: list[str] | None = None, *,
             threads: int | None = None) -> int:
    """rclpy.init, build the node, spin a multi-threaded executor until Ctrl-C, clean up.

    A node that cannot start (its constructor raises one of our errors: an invalid
    parameter, a GUI without a display) is reported in one line, not a traceback.

    Args:
        make_node: builds the node (after rclpy.init, so it may read its parameters).
        args: command-line arguments for rclpy (``--ros-args ...``); None: sys.argv.
        threads: executor threads (None: rclpy's default, the number of CPUs).
    The process's DDS participant gets config/dds_profile.xml (use_dds_profile): its short
    lease lets callers notice within about a second when it dies, its shared memory carries
    whole clouds.

    Returns:
        the exit status: 0 after Ctrl-C, EXIT_START_FAILED when the node could not start.
    """
    use_dds_profile()
    # SIGUSR1 prints every thread's stack to stderr (the node's log): what a node that does not
    # end after Ctrl-C is waiting on (the test kit sends it before it kills such a node). A
    # fatal signal prints them too: a state_publisher once died of SIGSEGV after Ctrl-C (1 in
    # ~30 downstream-example runs), and its log said nothing of where.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    faulthandler.enable(all_threads=True)
    rclpy.init(args=args)
    nodes: list[Node] = []
    executor = MultiThreadedExecutor(num_threads=threads)
    status = 0
    try:
        nodes.append(make_node())
        executor.add_node(nodes[0])
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except GraspError as exc:
        name = getattr(make_node, '__name__', 'node')
        print(f'{name}: cannot start: {type(exc).__name__}: {exc}', file=sys.stderr, flush=True)
        status = EXIT_START_FAILED
    finally:
        shut_down(executor, nodes)
        rclpy.try_shutdown()
    return status
