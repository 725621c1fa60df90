"""Running one node as its own process: what every node's ``main()`` does."""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node


def run_node(make_node: Callable[[], Node], args: list[str] | None = None, *,
             threads: int | None = None) -> None:
    """rclpy.init, build the node, spin a multi-threaded executor until Ctrl-C, clean up.

    Args:
        make_node: builds the node (after rclpy.init, so it may read its parameters).
        args: command-line arguments for rclpy (``--ros-args ...``); None: sys.argv.
        threads: executor threads (None: rclpy's default, the number of CPUs).
    """
    rclpy.init(args=args)
    node = None
    executor = MultiThreadedExecutor(num_threads=threads)
    try:
        node = make_node()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
