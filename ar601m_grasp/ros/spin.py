"""Spinning nodes: the multi-threaded executor every runner uses, and one node as its own
process (what every node's ``main()`` does)."""

from __future__ import annotations

import sys
import time
import weakref
from collections.abc import Callable

import rclpy
from rclpy import executors
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ar601m_grasp.errors import GraspError

# Exit status of a node that could not start (a bad parameter, no display for the GUI, ...).
EXIT_START_FAILED = 1
# Pause of the executor's thread when it is handed a callback it has already passed to a
# worker that has not begun it yet [s] (see MultiThreadedExecutor).
RESUBMIT_PAUSE = 0.002


class MultiThreadedExecutor(executors.MultiThreadedExecutor):
    """rclpy's MultiThreadedExecutor without its busy wait.

    rclpy's (9.x) yields a callback again and again, and submits it to the pool each time,
    until a worker begins it; the waiting thread spins on the GIL the worker needs, so the
    wait lasts. Measured here: a 50 Hz timer publishing to a subscription in the same process
    kept 81-90 % of a core busy and lost 45-65 % of the messages (2-8 threads), against 15 %
    and none lost with the SingleThreadedExecutor; in the in-process graph the simulation ran
    at half its speed. This one pauses RESUBMIT_PAUSE instead of submitting a callback that
    already waits for a worker.
    """

    def __init__(self, num_threads: int | None = None, *, context=None) -> None:
        super().__init__(num_threads, context=context)
        self._waiting: weakref.WeakSet = weakref.WeakSet()  # submitted, not yet begun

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
                self._executor.submit(self._run, handler)
            return
        self._waiting.add(handler)
        self._executor.submit(self._run, handler)
        self._futures.append(handler)
        for future in self._futures[:]:
            if future.done():
                self._futures.remove(future)
                future.result()  # raise any exceptions

    def _run(self, handler) -> None:
        self._waiting.discard(handler)
        handler()


def run_node(make_node: Callable[[], Node], args: list[str] | None = None, *,
             threads: int | None = None) -> int:
    """rclpy.init, build the node, spin a multi-threaded executor until Ctrl-C, clean up.

    A node that cannot start (its constructor raises one of our errors: an invalid
    parameter, a GUI without a display) is reported in one line, not a traceback.

    Args:
        make_node: builds the node (after rclpy.init, so it may read its parameters).
        args: command-line arguments for rclpy (``--ros-args ...``); None: sys.argv.
        threads: executor threads (None: rclpy's default, the number of CPUs).
    Returns:
        the exit status: 0 after Ctrl-C, EXIT_START_FAILED when the node could not start.
    """
    rclpy.init(args=args)
    node = None
    executor = MultiThreadedExecutor(num_threads=threads)
    status = 0
    try:
        node = make_node()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except GraspError as exc:
        name = getattr(make_node, '__name__', 'node')
        print(f'{name}: cannot start: {type(exc).__name__}: {exc}', file=sys.stderr, flush=True)
        status = EXIT_START_FAILED
    finally:
        if node is not None:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return status
