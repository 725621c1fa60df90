"""pytest fixtures for packages that test with ar601m_grasp. Enable in your top conftest.py:

    pytest_plugins = ['ar601m_grasp.testing.pytest_plugin']

(explicitly, not through a ``pytest11`` entry point: an entry point would load in every
pytest run of the environment and set its ROS variables, whether the project uses us or not).
Importing this module isolates the run's ROS traffic (testing.environment.isolate_ros: this
machine only, a domain of the run's own, config/dds_profile.xml), before any rclpy.init.

Fixtures:
    ros_context       an rclpy Context of the test's own
    ros_executor      a multi-threaded executor on it; its nodes are destroyed after
    graph_options     how grasp_graph starts (GraphOptions(): every node in this process, at
                      the root); override it in a conftest or a module, or parametrize it
                      indirectly: ``@pytest.mark.parametrize('graph_options', [...],
                      indirect=True)``
    grasp_graph       the graph started as graph_options say and ready (RunningGraph: its
                      ``client`` is a GraspClient in the graph's namespace), module scope
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from ar601m_grasp.testing.environment import isolate_ros
from ar601m_grasp.testing.ros import executor_on, own_context
from ar601m_grasp.testing.running_graph import GraphOptions, RunningGraph, start_graph

isolate_ros()


@pytest.fixture
def ros_context() -> Iterator:
    """An rclpy Context of the test's own, shut down afterwards."""
    with own_context() as context:
        yield context


@pytest.fixture
def ros_executor(ros_context) -> Iterator:
    """A multi-threaded executor on the test's context; nodes added to it are destroyed
    after."""
    with executor_on(ros_context) as executor:
        yield executor


@pytest.fixture(scope='module')
def graph_options(request) -> GraphOptions:
    """GraphOptions of grasp_graph: the parameter of an indirect parametrize, else the
    default (every node in this process, at the root)."""
    return getattr(request, 'param', GraphOptions())


@pytest.fixture(scope='module')
def grasp_graph(graph_options: GraphOptions, tmp_path_factory) -> Iterator[RunningGraph]:
    """The graph started as ``graph_options`` say, ready; stopped after the module."""
    with start_graph(graph_options, log_dir=tmp_path_factory.mktemp('graph')) as graph:
        yield graph
