"""The node graph: one list behind the launchers, the launch file and the in-process runner."""

import runpy
import sys
import types
from pathlib import Path

import pytest
import yaml
from conftest import spin_until

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.paths import config_path
from ar601m_grasp.ros.graph import NODES, create_nodes, params_arguments, select

REPO = Path(__file__).resolve().parent.parent


def test_every_node_has_a_launcher_and_every_launcher_a_node():
    launchers = {p.name: p.read_text() for p in (REPO / 'nodes').iterdir()}
    assert set(launchers) == {spec.name for spec in NODES}
    for spec in NODES:
        assert f'from {spec.module} import main' in launchers[spec.name]


def test_every_parameter_file_is_keyed_by_its_node():
    for spec in NODES:
        content = yaml.safe_load(config_path(spec.params_file).read_text())
        assert list(content) == [spec.name]
        assert 'ros__parameters' in content[spec.name]


def test_select_keeps_graph_order_and_names_unknown_nodes():
    assert [s.name for s in select(['arm_planner', 'sim'])] == ['sim', 'arm_planner']
    with pytest.raises(InvalidInputError, match="unknown node.*'gazebo'"):
        select(['gazebo'])


class _Recorder:
    """Stands in for a launch action class: keeps its keyword arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _run_launch_file(monkeypatch, wanted: str):
    """Execute the launch file with stub launch/launch_ros modules; return its Node actions."""
    launch = types.ModuleType('launch')
    launch.LaunchDescription = lambda actions: actions
    actions = types.ModuleType('launch.actions')
    actions.DeclareLaunchArgument = _Recorder
    actions.OpaqueFunction = _Recorder
    substitutions = types.ModuleType('launch.substitutions')
    substitutions.LaunchConfiguration = lambda name: types.SimpleNamespace(
        perform=lambda context: wanted)
    launch_ros = types.ModuleType('launch_ros')
    ros_actions = types.ModuleType('launch_ros.actions')
    ros_actions.Node = _Recorder
    for name, module in (('launch', launch), ('launch.actions', actions),
                         ('launch.substitutions', substitutions), ('launch_ros', launch_ros),
                         ('launch_ros.actions', ros_actions)):
        monkeypatch.setitem(sys.modules, name, module)
    description = runpy.run_path(str(REPO / 'launch' / 'ar601m_grasp.launch.py'))[
        'generate_launch_description']()
    opaque = next(a for a in description if 'function' in a.kwargs)
    return opaque.kwargs['function'](context=None)


def test_the_launch_file_starts_the_graphs_nodes_with_their_parameters(monkeypatch):
    nodes = _run_launch_file(monkeypatch, '')
    assert [n.kwargs['executable'] for n in nodes] == [spec.name for spec in NODES]
    for node, spec in zip(nodes, NODES):
        assert node.kwargs['package'] == 'ar601m_grasp'
        assert node.kwargs['parameters'] == [str(config_path(spec.params_file))]
    some = _run_launch_file(monkeypatch, 'sim,arm_planner')
    assert [n.kwargs['executable'] for n in some] == ['sim', 'arm_planner']


def test_all_nodes_run_in_one_process_and_offer_their_services():
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import MultiThreadedExecutor

    context = Context()
    rclpy.init(args=params_arguments(NODES), context=context)
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    nodes = create_nodes(context, NODES)
    try:
        for node in nodes:
            executor.add_node(node)
        probe = nodes[0]
        wanted = {'/reset_scene', '/get_ground_truth', '/detect_handles',
                  '/compute_hand_target', '/solve_fingers', '/plan_arm'}

        def offered() -> bool:
            return wanted <= {name for name, _ in probe.get_service_names_and_types()}

        assert spin_until(executor, offered, 20.0), probe.get_service_names_and_types()
        assert [n.get_name() for n in nodes] == [spec.name for spec in NODES]
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
