"""Sim time: with use_sim_time the sim keeps running (its timers are on the wall clock) and
stamps with the simulated time; its clock topic is relative, so two sims in /robot1 and
/robot2 publish two clocks, each monotonic, and a node with use_sim_time in a namespace
(-r /clock:=clock) follows its own sim's clock."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('ar601m_grasp_interfaces')

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from ar601m_grasp.robot.model import AR601M_CAMERA_FRAME  # noqa: E402
from ar601m_grasp.ros.conversions import time_to_seconds  # noqa: E402
from ar601m_grasp.ros.graph import (  # noqa: E402
    NODES,
    UNWATCHED_PARAMETERS,
    process_command,
    select,
    spinning,
    start_in_process,
)
from ar601m_grasp.ros.spin import MultiThreadedExecutor  # noqa: E402
from ar601m_grasp.ros.tf_buffer import TF_QOS, TransformBuffer, listen  # noqa: E402

pytestmark = pytest.mark.slow
NAMESPACES = ('/robot1', '/robot2')
# Light sims: an empty table, a cloud every 2 s (a render holds the simulation).
SIM_PARAMETERS = {'sim': {'object': '', 'cloud_rate': 0.5}}
STARTUP = 90.0  # both sims publishing [s]
LISTEN = 3.0  # wall time the clocks are watched [s]
MIN_MESSAGES = 20  # of 50 Hz clocks in LISTEN: far fewer means a frozen sim
WALL_EPOCH = 1.0e9  # stamps beyond this [s] are wall time (2001 on), not simulated time
# TF against FK of the last JointState: the resting arm sags a little between the two [m].
REST_TOLERANCE = 1e-3


def monotonic(values: list[float]) -> bool:
    """Never backwards, and forwards overall (a render holds the simulation: equal values)."""
    return all(b >= a for a, b in zip(values, values[1:])) and values[-1] > values[0]


def test_in_one_process_a_sim_with_sim_time_runs_and_stamps_simulated_time(ros_executor):
    from ar601m_grasp.ros.sim_node import SimNode

    sim = SimNode(context=ros_executor.context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('object', value=''),
        Parameter('cloud_rate', value=0.5)])
    ros_executor.add_node(sim)
    probe = rclpy.create_node('sim_time_probe', context=ros_executor.context)
    ros_executor.add_node(probe)
    stamps: list[float] = []
    clocks: list[float] = []
    probe.create_subscription(JointState, 'joint_states',
                              lambda m: stamps.append(time_to_seconds(m.header.stamp)), 100)
    probe.create_subscription(Clock, '/clock', lambda m: clocks.append(
        time_to_seconds(m.clock)), 100)
    deadline = time.monotonic() + STARTUP
    while len(stamps) < MIN_MESSAGES and time.monotonic() < deadline:
        ros_executor.spin_once(timeout_sec=0.05)
    assert len(stamps) >= MIN_MESSAGES, f'{len(stamps)} joint states: the sim is frozen'
    assert monotonic(stamps) and monotonic(clocks)
    assert stamps[-1] < WALL_EPOCH  # simulated, not wall, time
    assert abs(stamps[-1] - clocks[-1]) < 1.0


def test_two_sims_in_two_namespaces_have_two_monotonic_clocks(tmp_path):
    from ament_index_python.packages import get_package_prefix

    if not os.environ.get('AMENT_PREFIX_PATH'):
        pytest.fail('AMENT_PREFIX_PATH is not set: run the tests with `make test`')
    (spec,) = select(['sim'])
    launchers = Path(get_package_prefix('ar601m_grasp')) / 'lib' / 'ar601m_grasp'
    env = dict(os.environ, PYTHONUNBUFFERED='1',
               PATH=f'{Path(sys.executable).parent}:{os.environ.get("PATH", "")}')
    processes = []
    logs = []
    for namespace in NAMESPACES:
        log = tmp_path / f'sim{namespace.replace("/", "_")}.log'
        logs.append(log)
        with open(log, 'w') as out:
            processes.append(subprocess.Popen(
                [*process_command(spec, launchers, SIM_PARAMETERS), '-p', 'use_sim_time:=true',
                 '-r', f'__ns:={namespace}'], stdout=out, stderr=subprocess.STDOUT, env=env))
    context = Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    try:
        probe = rclpy.create_node('clock_probe', context=context)
        executor.add_node(probe)
        clocks: dict[str, list[float]] = {name: [] for name in ('', *NAMESPACES)}
        for namespace in clocks:
            probe.create_subscription(Clock, f'{namespace}/clock', lambda m, ns=namespace: (
                clocks[ns].append(time_to_seconds(m.clock))), 100)
        # A node of each robot with use_sim_time, its /clock remapped to its namespace's.
        followers = [rclpy.create_node(
            'sim_time_follower', namespace=namespace, context=context,
            cli_args=['--ros-args', '-r', '/clock:=clock'],
            parameter_overrides=[Parameter('use_sim_time', value=True)])
            for namespace in NAMESPACES]
        for node in followers:
            executor.add_node(node)
        readings: dict[str, list[float]] = {name: [] for name in NAMESPACES}
        with spinning(executor):
            deadline = time.monotonic() + STARTUP
            while not all(clocks[ns] for ns in NAMESPACES) and time.monotonic() < deadline:
                for process, log in zip(processes, logs):
                    assert process.poll() is None, log.read_text()
                time.sleep(0.1)
            assert all(clocks[ns] for ns in NAMESPACES), {ns: len(v) for ns, v in clocks.items()}
            for values in clocks.values():
                values.clear()
            end = time.monotonic() + LISTEN
            while time.monotonic() < end:
                for namespace, node in zip(NAMESPACES, followers):
                    readings[namespace].append(node.get_clock().now().nanoseconds * 1e-9)
                time.sleep(0.02)
        assert clocks[''] == [], 'a namespaced sim published on /clock'
        for namespace in NAMESPACES:
            values = clocks[namespace]
            assert len(values) >= MIN_MESSAGES, (namespace, len(values))
            assert monotonic(values), (namespace, values)
            # The follower's clock: never backwards, and its own sim's time.
            followed = readings[namespace]
            assert monotonic(followed), (namespace, followed)
            assert values[0] - 1.0 <= followed[-1] <= values[-1] + 1.0, namespace
    finally:
        executor.shutdown(timeout_sec=2.0)
        rclpy.try_shutdown(context=context)
        for process in processes:
            process.send_signal(signal.SIGINT)
        for process in processes:
            try:
                process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_every_node_runs_with_sim_time_in_one_process_and_tf_follows_the_sim(robot_model):
    """use_sim_time for every node of the graph: the services are offered, the sim runs,
    and the transforms on tf are stamped with the simulated time and match the FK of the
    sim's joint_states."""
    pytest.importorskip('tf2_msgs')
    from tf2_msgs.msg import TFMessage

    parameters = {spec.name: {**UNWATCHED_PARAMETERS.get(spec.name, {}), 'use_sim_time': True}
                  for spec in NODES}
    with start_in_process(parameters=parameters) as graph:
        assert all(node.get_parameter('use_sim_time').value for node in graph.nodes)
        probe = rclpy.create_node('sim_time_graph_probe', context=graph.context)
        buffer = TransformBuffer()
        listen(probe, buffer)
        tf_stamps: list[float] = []
        probe.create_subscription(TFMessage, 'tf', lambda m: tf_stamps.append(
            time_to_seconds(m.transforms[0].header.stamp)), TF_QOS)
        states: list[JointState] = []
        probe.create_subscription(JointState, 'joint_states', states.append, 10)
        graph.add_node(probe)
        wanted = {'/reset_scene', '/detect_handles', '/compute_hand_target', '/solve_fingers',
                  '/plan_arm'}
        deadline = time.monotonic() + STARTUP
        while time.monotonic() < deadline and not (
                len(tf_stamps) >= MIN_MESSAGES
                and wanted <= {name for name, _ in probe.get_service_names_and_types()}
                and buffer.can_transform('base_link', AR601M_CAMERA_FRAME)):
            time.sleep(0.1)
        assert len(tf_stamps) >= MIN_MESSAGES, f'{len(tf_stamps)} tf messages'
        assert wanted <= {name for name, _ in probe.get_service_names_and_types()}
        assert monotonic(tf_stamps) and tf_stamps[-1] < WALL_EPOCH
        # The sim's arm stands still here: TF's palm is the FK of its joint_states.
        state = states[-1]
        positions = dict(zip(state.name, state.position))
        q_arm = np.array([positions[name] for name in robot_model.arm_joint_names])
        active = np.array([positions[name] for name in robot_model.finger_active_names])
        for frame in (AR601M_CAMERA_FRAME, robot_model.palm_frame):
            np.testing.assert_allclose(buffer.lookup('base_link', frame),
                                       robot_model.forward_kinematics(q_arm, frame, active),
                                       atol=REST_TOLERANCE, err_msg=frame)
