"""Shared test fixtures. ROS traffic stays on this machine, on a domain of this run's own."""

import os

import pytest

# Before rclpy is imported anywhere: no traffic off the machine, no cross-talk between runs.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(20 + os.getpid() % 180))
# Small matrix products on a shared 2-core machine: threaded BLAS only adds stalls.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')


@pytest.fixture(scope='session')
def robot_model():
    """The shipped AR-601M model (built once: loading costs ~50 ms)."""
    from ar601m_grasp.robot.model import RobotModel

    return RobotModel()


@pytest.fixture(scope='session')
def generator():
    """urdf/objects/generate.py as a module: the objects' dimensions, from their one source."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / 'urdf' / 'objects' / 'generate.py'
    spec = importlib.util.spec_from_file_location('object_generator', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def ros_context():
    """An rclpy Context of the test's own, shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    yield context
    if context.ok():
        rclpy.shutdown(context=context)


@pytest.fixture
def ros_executor(ros_context):
    """A multi-threaded executor on the test's context; nodes added to it are destroyed after."""
    from rclpy.executors import MultiThreadedExecutor

    executor = MultiThreadedExecutor(num_threads=4, context=ros_context)
    yield executor
    for node in list(executor.get_nodes()):
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown(timeout_sec=2.0)


def spin_until(executor, predicate, timeout: float = 10.0) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout`` [s] passes."""
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.05)
    return bool(predicate())
