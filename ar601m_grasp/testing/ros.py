"""rclpy helpers for tests: a context of the test's own, an executor, spinning until."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

# The executor's threads in ros_executor: enough for a service answer and the callbacks
# it waits on.
EXECUTOR_THREADS = 4
EXECUTOR_SHUTDOWN_WAIT = 2.0  # [s]
SPIN_SLICE = 0.05  # spin_until looks at its predicate this often [s]


@contextmanager
def own_context() -> Iterator:
    """An rclpy Context of the caller's own, shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


@contextmanager
def executor_on(context, threads: int = EXECUTOR_THREADS) -> Iterator:
    """A multi-threaded executor on ``context``; nodes added to it are destroyed after."""
    from rclpy.executors import MultiThreadedExecutor

    executor = MultiThreadedExecutor(num_threads=threads, context=context)
    try:
        yield executor
    finally:
        for node in list(executor.get_nodes()):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN_WAIT)


def spin_until(executor, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout`` [s] passes; the last
    value of the predicate."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=SPIN_SLICE)
    return bool(predicate())
