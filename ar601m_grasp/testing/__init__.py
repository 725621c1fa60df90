"""Test kit for packages that use ar601m_grasp: a fake robot for the grasp sequence, the node
graph started for a test (in this process or as processes, under a namespace, with ROS
arguments, waited for), and pytest fixtures (``pytest_plugins =
['ar601m_grasp.testing.pytest_plugin']``). See docs/testing_kit.md."""

from ar601m_grasp.testing.environment import isolate_ros
from ar601m_grasp.testing.fake_robot import FakeRobot
from ar601m_grasp.testing.ros import executor_on, own_context, spin_until
from ar601m_grasp.testing.running_graph import (
    MODES,
    GraphOptions,
    GraphStartError,
    RunningGraph,
    start_graph,
)

__all__ = ['MODES', 'FakeRobot', 'GraphOptions', 'GraphStartError', 'RunningGraph',
           'executor_on', 'isolate_ros', 'own_context', 'spin_until', 'start_graph']
