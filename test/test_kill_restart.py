"""Faults with every node its own process: a node killed in the middle of a goal is named in
the goal's failure within 2 s, and once it is started again the next goal succeeds."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('ar601m_grasp_interfaces')

import rclpy  # noqa: E402
from ament_index_python.packages import get_package_prefix  # noqa: E402
from ar601m_grasp_interfaces.action import Grasp  # noqa: E402
from ar601m_grasp_interfaces.srv import ResetScene  # noqa: E402
from rclpy.context import Context  # noqa: E402

from ar601m_grasp.ros.graph import (  # noqa: E402
    NODES,
    UNWATCHED_PARAMETERS,
    process_command,
    spinning,
)
from ar601m_grasp.ros.grasp_client import GraspClient, NoAnswerError  # noqa: E402
from ar601m_grasp.ros.spin import MultiThreadedExecutor  # noqa: E402

pytestmark = pytest.mark.slow
STARTUP = 90.0  # every node up [s]
GOAL_TIMEOUT = 120.0  # [s]
NAMED_WITHIN = 2.0  # a killed node named in the failure within this [s] (issue 18)


class Graph:
    """The graph's nodes as processes, each restartable; their output under ``log_dir``."""

    def __init__(self, log_dir: Path) -> None:
        self.launchers = Path(get_package_prefix('ar601m_grasp')) / 'lib' / 'ar601m_grasp'
        self.log_dir = log_dir
        self.env = dict(os.environ, PYTHONUNBUFFERED='1',
                        PATH=f'{Path(sys.executable).parent}:{os.environ.get("PATH", "")}')
        self.specs = {spec.name: spec for spec in NODES}
        self.processes: dict[str, subprocess.Popen] = {}
        for name in self.specs:
            self.start(name)

    def start(self, name: str) -> None:
        log = open(self.log_dir / f'{name}.log', 'a')  # noqa: SIM115 - the process holds it
        self.processes[name] = subprocess.Popen(
            process_command(self.specs[name], self.launchers, UNWATCHED_PARAMETERS),
            stdout=log, stderr=subprocess.STDOUT, env=self.env, cwd=self.log_dir)

    def kill(self, name: str) -> None:
        process = self.processes[name]
        process.kill()
        process.wait()

    def stop(self) -> None:
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in self.processes.values():
            try:
                process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    if not os.environ.get('AMENT_PREFIX_PATH'):
        pytest.fail('AMENT_PREFIX_PATH is not set: run the tests with `make test`')
    nodes = Graph(tmp_path_factory.mktemp('kill_restart'))
    context = Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    node = rclpy.create_node('kill_restart_client', context=context)
    executor.add_node(node)
    client = GraspClient(node)
    try:
        with spinning(executor):
            _wait_for_graph(client)
            yield nodes, client
    finally:
        client.destroy()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        nodes.stop()


def _wait_for_graph(client: GraspClient) -> None:
    deadline = time.monotonic() + STARTUP
    while True:
        try:
            client.wait_for_servers(1.0)
            return
        except NoAnswerError:
            if time.monotonic() > deadline:
                raise


def _grasp(client: GraspClient, **kwargs):
    reset = client.reset(ResetScene.Request(object='bottle'), timeout=STARTUP)
    client.wait_for_view(reset, timeout=STARTUP)
    return client.grasp(Grasp.Goal(mode=Grasp.Goal.MODE_BEST, lift=True),
                        timeout=GOAL_TIMEOUT, **kwargs)


def test_the_sim_killed_during_the_approach_is_named_fast_and_a_restart_serves(graph):
    nodes, client = graph
    killed: dict[str, float] = {}

    def kill_in_approach(feedbacks) -> bool:
        if not killed and any(f.stage == 'approach' and '%' in f.detail for f in feedbacks):
            nodes.kill('sim')
            killed['at'] = time.monotonic()
        return False  # never cancel

    reset = client.reset(ResetScene.Request(object='bottle'), timeout=STARTUP)
    client.wait_for_view(reset, timeout=STARTUP)
    outcome = client.grasp(Grasp.Goal(mode=Grasp.Goal.MODE_BEST, lift=True),
                           timeout=GOAL_TIMEOUT, cancel_when=kill_in_approach)
    ended = time.monotonic()
    assert killed, 'the approach never began'
    result = outcome.result
    named_after = ended - killed['at']
    assert not result.success and result.failed_stage == 'approach', result.message
    # The approach's first motion is the hand's preshape, then the arm's: either controller.
    assert '_controller/follow_joint_trajectory' in result.message, result.message
    assert named_after < NAMED_WITHIN, (named_after, result.message)
    # Restarted, the sim serves at once, and the next goal succeeds.
    nodes.start('sim')
    _wait_for_graph(client)
    again = _grasp(client)
    assert again.result.success, again.result.message

