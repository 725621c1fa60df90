"""The node graph: one list behind the launchers, the launch file and the in-process runner;
its parameter files hold the nodes' defaults; overrides reach the nodes in process and are
on the command line of each node process."""

import os
import runpy
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest
import yaml

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.paths import config_path
from ar601m_grasp.pipeline import PREGRASP_DISTANCE_M, PipelineConfig, pipeline_target_config
from ar601m_grasp.ros.graph import (
    NODES,
    UNWATCHED_PARAMETERS,
    check_namespace,
    node_arguments,
    process_command,
    select,
    start_in_process,
)
from ar601m_grasp.ros.parameter_schema import ANY_NODE_KEY
from ar601m_grasp.ros.parameters import load_yaml_config

REPO = Path(__file__).resolve().parent.parent


def test_every_node_has_a_launcher_and_every_launcher_a_node():
    launchers = {p.name: p.read_text() for p in (REPO / 'nodes').iterdir()}
    assert set(launchers) == {spec.name for spec in NODES}
    for spec in NODES:
        assert f'from {spec.module} import main' in launchers[spec.name]


def test_every_parameter_file_is_keyed_for_any_namespace_and_name():
    for spec in NODES:
        content = yaml.safe_load(config_path(spec.params_file).read_text())
        assert list(content) == [ANY_NODE_KEY], spec.params_file
        assert 'ros__parameters' in content[ANY_NODE_KEY]
        # The reader without ROS matches it for the node under a namespace and a rename.
        config_cls = spec.node_class().PARAMETERS
        for name in (spec.name, f'/robot1/{spec.name}', '/robot1/renamed'):
            assert load_yaml_config(config_path(spec.params_file), name, config_cls) == \
                config_cls()


def test_every_parameter_file_holds_its_nodes_defaults():
    for spec in NODES:
        config_cls = spec.node_class().PARAMETERS
        loaded = load_yaml_config(config_path(spec.params_file), spec.name, config_cls)
        assert loaded == config_cls(), spec.params_file


def test_grasp_execution_defaults_are_the_pipelines():
    from ar601m_grasp.ros.grasp_server_node import GraspServerConfig
    from ar601m_grasp.ros.hand_target_node import HandTargetParameters

    # The server runs the sequence with PipelineConfig itself; the hand target aims with the
    # in-process solvers' target settings.
    assert GraspServerConfig().sequence == PipelineConfig()
    target = HandTargetParameters().target
    assert target == pipeline_target_config()
    assert target.pregrasp_distance == PREGRASP_DISTANCE_M


def test_node_arguments_give_one_node_its_file_and_its_values_with_their_types():
    sim, planner = select(['sim', 'arm_planner'])
    parameters = {'sim': {'real_time_factor': 4.0, 'gui': False, 'seed': 3, 'object': "it's"},
                  'arm_planner': {'planner.acceleration_limits': [1.0, 2.5]}}
    file_arguments = ['--ros-args', '--params-file', str(config_path('sim.yaml'))]
    assert node_arguments(sim, parameters) == [
        *file_arguments, '-p', 'real_time_factor:=4.0', '-p', 'gui:=false', '-p', 'seed:=3',
        '-p', "object:='it''s'"]
    assert node_arguments(planner, parameters)[-2:] == [
        '-p', 'planner.acceleration_limits:=[1.0, 2.5]']
    assert node_arguments(sim) == file_arguments
    with pytest.raises(InvalidInputError, match="unknown node.*'gazebo'"):
        node_arguments(sim, {'gazebo': {'x': 1.0}})
    with pytest.raises(InvalidInputError, match='has no ROS type'):
        node_arguments(sim, {'sim': {'x': None}})


def test_process_command_is_the_launcher_with_its_file_and_only_its_overrides(tmp_path):
    sim, detector = select(['sim', 'handle_detector'])
    command = process_command(sim, tmp_path, UNWATCHED_PARAMETERS)
    assert command[0] == str(tmp_path / 'sim')
    assert command[1:4] == ['--ros-args', '--params-file', str(config_path('sim.yaml'))]
    assert 'real_time_factor:=100.0' in command
    assert not any('detect_on_receive' in part for part in command)
    assert process_command(detector, tmp_path) == [
        str(tmp_path / 'handle_detector'), '--ros-args', '--params-file',
        str(config_path('handle_detector.yaml'))]


def test_a_namespace_and_ros_args_reach_the_command_after_the_nodes_own_arguments(tmp_path):
    sim = select(['sim'])[0]
    command = process_command(sim, tmp_path, namespace='robot1',
                              ros_args=['--ros-args', '-r', '/tf:=tf'])
    # The node's own arguments, its namespace, then the caller's (the last assignment wins).
    assert command == [str(tmp_path / 'sim'), *node_arguments(sim), '-r', '__ns:=/robot1',
                       '-r', '/tf:=tf']
    assert check_namespace('/') == check_namespace('') == ''
    assert check_namespace('lab/robot1/') == '/lab/robot1'
    for bad in ('robot 1', '/1robot', '/a__b', '/a//b'):
        with pytest.raises(InvalidInputError, match='is not a ROS namespace; valid:'):
            check_namespace(bad)
    with pytest.raises(InvalidInputError, match='ros_args must be a sequence of str'):
        process_command(sim, tmp_path, ros_args='-r /tf:=tf')


def test_select_keeps_graph_order_and_names_unknown_nodes():
    assert [s.name for s in select(['arm_planner', 'sim'])] == ['sim', 'arm_planner']
    with pytest.raises(InvalidInputError, match="unknown node.*'gazebo'"):
        select(['gazebo'])


class _Recorder:
    """Stands in for a launch action class: keeps its keyword arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _run_launch_file(monkeypatch, wanted: str, namespace: str = ''):
    """Execute the launch file with stub launch/launch_ros modules; return its Node actions."""
    values = {'nodes': wanted, 'namespace': namespace}
    launch = types.ModuleType('launch')
    launch.LaunchDescription = lambda actions: actions
    actions = types.ModuleType('launch.actions')
    actions.DeclareLaunchArgument = _Recorder
    actions.OpaqueFunction = _Recorder
    substitutions = types.ModuleType('launch.substitutions')
    substitutions.LaunchConfiguration = lambda name: types.SimpleNamespace(
        perform=lambda context: values[name])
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
    assert {n.kwargs['namespace'] for n in some} == {''}
    robot = _run_launch_file(monkeypatch, 'sim', namespace='robot1')
    assert [n.kwargs['namespace'] for n in robot] == ['/robot1']
    with pytest.raises(InvalidInputError, match="namespace 'robot 1' is not a ROS namespace"):
        _run_launch_file(monkeypatch, 'sim', namespace='robot 1')


def test_all_nodes_run_in_one_process_and_offer_their_services():
    import rclpy

    with start_in_process(parameters=UNWATCHED_PARAMETERS) as graph:
        probe = rclpy.create_node('graph_probe', context=graph.context)
        graph.add_node(probe)
        wanted = {'/reset_scene', '/get_ground_truth', '/detect_handles',
                  '/compute_hand_target', '/solve_fingers', '/plan_arm'}

        def offered() -> bool:
            return wanted <= {name for name, _ in probe.get_service_names_and_types()}

        deadline = time.monotonic() + 20.0
        while not offered() and time.monotonic() < deadline:
            time.sleep(0.05)  # the graph's own thread spins
        assert offered(), probe.get_service_names_and_types()
        assert [n.get_name() for n in graph.nodes] == [spec.name for spec in NODES] + [
            'graph_probe']
        # The overrides come after each node's own file, so they win; and a node is given no
        # other node's file (each is keyed /**: on one context they would reach every node).
        sim = graph.node('sim')
        assert sim.config.real_time_factor == UNWATCHED_PARAMETERS['sim']['real_time_factor']
        assert not graph.node('handle_detector').node_config.detect_on_receive
        # (rclpy keeps a node's initial values in _parameter_overrides; no public accessor.)
        assert 'real_time_factor' not in graph.node('handle_detector')._parameter_overrides
        assert 'planner.timeout' not in sim._parameter_overrides
        assert 'planner.timeout' in graph.node('arm_planner')._parameter_overrides
        with pytest.raises(InvalidInputError, match="no node 'gazebo'"):
            graph.node('gazebo')
    assert not graph.context.ok()


SHUTDOWN_RACE = """
import time, rclpy
from rclpy.context import Context
from std_msgs.msg import Empty
from ar601m_grasp.ros.graph import spinning
from ar601m_grasp.ros.spin import MultiThreadedExecutor, shut_down
for _ in range(ROUNDS):
    context = Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    node = rclpy.create_node('racer', context=context)
    publisher = node.create_publisher(Empty, 'tick', 10)
    node.create_subscription(Empty, 'tick', lambda _msg: None, 10)
    for _ in range(4):
        node.create_timer(0.0005, lambda: publisher.publish(Empty()))
    executor.add_node(node)
    with spinning(executor):
        time.sleep(0.05)
    shut_down(executor, [node])
    rclpy.try_shutdown(context=context)
print('done')
"""


def test_shutting_down_under_a_storm_of_callbacks_leaves_no_stray_exception():
    # Before the shutdown order of spin.shut_down, 3 in 100 such rounds printed "The following
    # exception was never retrieved: cannot use Destroyable because destruction was
    # requested" at exit (issue 18), as `make demo` and the tests did now and then.
    result = subprocess.run([sys.executable, '-c', SHUTDOWN_RACE.replace('ROUNDS', '40')],
                            capture_output=True, text=True, timeout=300,
                            env={**os.environ, 'PYTHONPATH': str(REPO)})
    assert result.returncode == 0 and result.stdout.strip() == 'done', result.stderr
    assert 'never retrieved' not in result.stderr and 'Traceback' not in result.stderr, \
        result.stderr
    assert 'was never awaited' not in result.stderr, result.stderr


def test_a_node_process_under_a_namespace_and_a_rename_takes_its_files_values(tmp_path):
    """The shipped file's layout, with one value changed: it applies to /robot1/renamed."""
    import rclpy
    from ament_index_python.packages import get_package_prefix
    from rcl_interfaces.srv import GetParameters
    from rclpy.context import Context

    from ar601m_grasp.ros.graph import spinning
    from ar601m_grasp.ros.spin import MultiThreadedExecutor

    pytest.importorskip('tf2_msgs')
    if not os.environ.get('AMENT_PREFIX_PATH'):
        pytest.fail('AMENT_PREFIX_PATH is not set: run the tests with `make test`')
    (spec,) = select(['state_publisher'])
    shipped = config_path(spec.params_file).read_text()
    assert "joint_states_topic: 'joint_states'" in shipped
    params_file = tmp_path / 'state_publisher.yaml'
    params_file.write_text(shipped.replace("joint_states_topic: 'joint_states'",
                                           "joint_states_topic: 'arm/joint_states'"))
    launcher = Path(get_package_prefix('ar601m_grasp')) / 'lib' / 'ar601m_grasp' / spec.name
    env = dict(os.environ, PATH=f'{Path(sys.executable).parent}:{os.environ.get("PATH", "")}')
    log = tmp_path / 'node.log'
    with open(log, 'w') as out:
        process = subprocess.Popen(
            [str(launcher), '--ros-args', '-r', '__ns:=/robot1', '-r', '__node:=renamed',
             '--params-file', str(params_file)], stdout=out, stderr=subprocess.STDOUT, env=env)
    context = Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    try:
        probe = rclpy.create_node('params_probe', context=context)
        executor.add_node(probe)
        client = probe.create_client(GetParameters, '/robot1/renamed/get_parameters')
        with spinning(executor):
            assert client.wait_for_service(timeout_sec=60.0), log.read_text()
            future = client.call_async(GetParameters.Request(names=['joint_states_topic']))
            deadline = time.monotonic() + 10.0
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.05)
            assert future.done(), 'GetParameters was not answered'
            assert [v.string_value for v in future.result().values] == ['arm/joint_states']
            # And the node acts on it: it subscribes the namespaced, renamed-file topic.
            topics = {name for name, _ in probe.get_subscriber_names_and_types_by_node(
                'renamed', '/robot1')}
            assert '/robot1/arm/joint_states' in topics, topics
    finally:
        executor.shutdown(timeout_sec=2.0)
        rclpy.try_shutdown(context=context)
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
