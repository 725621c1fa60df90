"""Faults with every node its own process: a node killed in the middle of a goal is named in
the goal's failure within 2 s, and once it is started again the next goal succeeds; the kit's
ProcessGraph (which the kill and the restart go through) kills and starts one node, and says
what is wrong with a kill or start it cannot do."""

import signal
import time

import pytest

pytest.importorskip('ar601m_grasp_interfaces')

from ar601m_grasp_interfaces.action import Grasp  # noqa: E402
from ar601m_grasp_interfaces.srv import ResetScene  # noqa: E402

from ar601m_grasp.errors import InvalidInputError  # noqa: E402
from ar601m_grasp.ros.grasp_client import GraspClient  # noqa: E402
from ar601m_grasp.testing.running_graph import (  # noqa: E402
    GraphOptions,
    ProcessGraph,
    RunningGraph,
    start_graph,
)

pytestmark = pytest.mark.slow
STARTUP = 90.0  # every node up [s]
GOAL_TIMEOUT = 120.0  # [s]
NAMED_WITHIN = 2.0  # a killed node named in the failure within this [s] (issue 18)


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    """Every node its own process (the kit's process mode), each one killable."""
    with start_graph(GraphOptions(mode='processes', startup=STARTUP),
                     log_dir=tmp_path_factory.mktemp('kill_restart')) as running:
        yield running


def _grasp(client: GraspClient, **kwargs):
    reset = client.reset(ResetScene.Request(object='bottle'), timeout=STARTUP)
    client.wait_for_view(reset, timeout=STARTUP)
    return client.grasp(Grasp.Goal(mode=Grasp.Goal.MODE_BEST, lift=True),
                        timeout=GOAL_TIMEOUT, **kwargs)


def test_the_sim_killed_during_the_approach_is_named_fast_and_a_restart_serves(graph):
    client = graph.client
    killed: dict[str, float] = {}

    def kill_in_approach(feedbacks) -> bool:
        if not killed and any(f.stage == 'approach' and '%' in f.detail for f in feedbacks):
            graph.kill('sim')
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
    graph.restart('sim')
    graph.wait_ready(STARTUP)
    again = _grasp(client)
    assert again.result.success, again.result.message



def test_kill_and_restart_need_process_mode():
    in_process = RunningGraph(GraphOptions(), context=None, node=None, client=None)
    with pytest.raises(InvalidInputError, match="need mode 'processes'"):
        in_process.kill('sim')
    with pytest.raises(InvalidInputError, match="need mode 'processes'"):
        in_process.restart('sim')


def test_a_node_process_is_killed_and_started_again(tmp_path):
    # Its own namespace: the module's graph may still run.
    options = GraphOptions(mode='processes', namespace='/process_graph_test', nodes=('sim',))
    nodes = ProcessGraph(options, tmp_path)
    try:
        first = nodes.processes['sim']
        with pytest.raises(InvalidInputError, match="node 'sim' is running"):
            nodes.start('sim')
        with pytest.raises(InvalidInputError, match="unknown node 'arm'"):
            nodes.kill('arm')
        nodes.kill('sim')
        assert first.returncode == -signal.SIGKILL
        nodes.start('sim')
        assert nodes.processes['sim'] is not first and nodes.processes['sim'].poll() is None
    finally:
        codes = nodes.stop()
    assert set(codes) == {'sim'}
    assert nodes.processes['sim'].poll() is not None  # stop() leaves nothing running


def test_a_node_process_prints_its_stacks_on_sigusr1_and_keeps_running(tmp_path):
    # What the kit sends a node that does not end after SIGINT, before it kills it.
    options = GraphOptions(mode='processes', namespace='/stack_dump_test',
                           nodes=('finger_solver',))
    nodes = ProcessGraph(options, tmp_path)
    try:
        process, log = nodes.processes['finger_solver'], nodes.logs['finger_solver']
        deadline = time.monotonic() + 60.0
        while 'ready' not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.2)
        process.send_signal(signal.SIGUSR1)
        deadline = time.monotonic() + 10.0
        while 'in run_node' not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert 'in run_node' in log.read_text(), log.read_text()[-2000:]
        assert process.poll() is None
    finally:
        codes = nodes.stop()
    assert codes == {'finger_solver': 0}
