"""Shared test fixtures: the test kit's (ar601m_grasp.testing, as a downstream package gets
them), and the project's own. ROS traffic stays on this machine, on a domain of this run's
own, with config/dds_profile.xml (the kit's plugin sets that up as it is imported)."""

import pytest

# The kit's fixtures (ros_context, ros_executor, graph_options, grasp_graph) and spin_until,
# which tests import from here. Imported rather than named in pytest_plugins: pytest refuses
# pytest_plugins in a conftest below the rootdir.
from ar601m_grasp.testing.pytest_plugin import (  # noqa: F401
    graph_options,
    grasp_graph,
    ros_context,
    ros_executor,
)
from ar601m_grasp.testing.ros import spin_until  # noqa: F401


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
