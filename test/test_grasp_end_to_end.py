"""End to end: the Grasp action grasps and lifts each of the five objects through the nodes.

Both ways of running the graph: (a) every node in this process on one multi-threaded
executor (``graph.start_in_process``, the embedded default), (b) every node as its own OS
process, started by its installed launcher as ``ros2 run`` starts it (<prefix>/lib/
ar601m_grasp/<node>, so the installed copy of the package runs: reinstall after editing),
with this process as the client. One graph per mode serves all five objects, so start-up is
paid once per mode. For each object: ResetScene puts it at its default pose, the client waits
until the detector has seen a cloud of the new scene, and a Grasp goal (best handle, lift)
must succeed by the robot's own verdict, and the sim's ground truth afterwards must agree:
OBJECTS.md's lift (>= 0.10 m) and slip (< 0.02 m). The motions go through the sim's
control_msgs/FollowJointTrajectory controllers (arm_controller, hand_controller), and the
Grasp feedback during the approach and the lift must come at >= 5 Hz.

Each object gets at most GOALS_PER_OBJECT goals: the physics lets a held object slip past
0.02 m now and then (the bench: 6 % of grasps over 200 seeded trials), and a second goal
sees a new noisy cloud; a second failure fails the test with both goals' messages. Every
wait is bounded (STARTUP, VIEW_TIMEOUT, GOAL_TIMEOUT). The graph runs with
graph.UNWATCHED_PARAMETERS: the sim steps as fast as the CPU allows while the arm or hand
moves (the hold is a trajectory too, so it lasts its 2 s of simulated time), the detector
detects when asked.
"""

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
from action_msgs.msg import GoalStatus  # noqa: E402
from ament_index_python.packages import get_package_prefix  # noqa: E402
from ar601m_grasp_interfaces.action import Grasp  # noqa: E402
from ar601m_grasp_interfaces.msg import Handle as HandleMsg  # noqa: E402
from ar601m_grasp_interfaces.srv import ResetScene  # noqa: E402
from rclpy.context import Context  # noqa: E402

from ar601m_grasp.pipeline import STAGES  # noqa: E402
from ar601m_grasp.ros.conversions import msg_to_trajectory  # noqa: E402
from ar601m_grasp.ros.graph import (  # noqa: E402
    NODES,
    UNWATCHED_PARAMETERS,
    process_command,
    spinning,
    start_in_process,
)
from ar601m_grasp.ros.grasp_client import GraspClient, GraspOutcome, NoAnswerError  # noqa: E402
from ar601m_grasp.ros.spin import MultiThreadedExecutor  # noqa: E402

pytestmark = pytest.mark.slow

OBJECTS = ('bottle', 'cup', 'ladle', 'vitamin_box', 'juice_box')
# The boxes have no cylinder: the detector gives them a box handle.
BOX_OBJECTS = ('vitamin_box', 'juice_box')
GOALS_PER_OBJECT = 2
MIN_LIFT = 0.10  # OBJECTS.md [m]
MAX_SLIP = 0.02  # OBJECTS.md [m]
STARTUP = 90.0  # every node up and answering (processes import open3d, pinocchio, ...) [s]
VIEW_TIMEOUT = 30.0  # a reset, and the detector seeing its cloud [s]
GOAL_TIMEOUT = 120.0  # one whole goal: a bound on hanging, not an expectation [s]
STOP_WAIT = 20.0  # a node process ending after SIGINT [s]
CLIENT_THREADS = 4
# Grasp feedback during the approach and the lift: at least this often [Hz] (issue 14, item 7).
MIN_MOTION_FEEDBACK_RATE = 5.0


def check_ended_cleanly(outcome: GraspOutcome) -> None:
    """Every outcome: one stage failed (named), or all succeeded; timings in stage order (a
    fallback to another handle runs a failed stage again right after it)."""
    result = outcome.result
    stages = [t.stage for t in result.timings]
    distinct = [s for i, s in enumerate(stages) if i == 0 or s != stages[i - 1]]
    assert distinct == list(STAGES[:len(distinct)]), stages
    for timing, after in zip(result.timings, result.timings[1:]):
        assert timing.success or after.stage == timing.stage, stages
    if result.success:
        assert outcome.status == GoalStatus.STATUS_SUCCEEDED and result.failed_stage == ''
        assert result.timings[-1].success
    else:
        assert outcome.status in (GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_CANCELED)
        assert result.failed_stage == stages[-1] and not result.timings[-1].success
        assert result.message.startswith(f'{result.failed_stage}: ')


def describe(what: str, outcome: GraspOutcome) -> str:
    """One line: the outcome, the goal's wall time and each stage's time and message."""
    result = outcome.result
    return (f'{what}: {outcome.status_name} in {outcome.seconds:.1f} s: {result.message}; '
            + '; '.join(f'{t.stage} {t.seconds:.2f} s ({t.message[:160]})'
                        for t in result.timings))


def grasp_at_default_pose(client: GraspClient, name: str) -> GraspOutcome:
    """Up to GOALS_PER_OBJECT goals on ``name`` at its default pose; the last outcome."""
    messages = []
    for _ in range(GOALS_PER_OBJECT):
        reset = client.reset(ResetScene.Request(object=name), timeout=VIEW_TIMEOUT)
        client.wait_for_view(reset, timeout=VIEW_TIMEOUT)
        outcome = client.grasp(Grasp.Goal(mode=Grasp.Goal.MODE_BEST, lift=True),
                               timeout=GOAL_TIMEOUT)
        truth = client.ground_truth(timeout=VIEW_TIMEOUT)  # the sim's, to score the goal
        print(describe(name, outcome), f'| ground truth: lift {truth.lift_height:.3f} m, '
              f'slip {truth.slip:.4f} m')
        check_ended_cleanly(outcome)
        messages.append(outcome.result.message)
        held = truth.lifted and truth.lift_height >= MIN_LIFT and truth.slip < MAX_SLIP
        # The robot's own verdict must agree with the ground truth's.
        assert outcome.result.success == held, (outcome.result.message, truth)
        if held:
            break
    assert outcome.result.success, f'{name}: {GOALS_PER_OBJECT} goals failed: {messages}'
    return outcome


def check_lifted(name: str, outcome: GraspOutcome) -> None:
    """A result that reports what was done (the lift itself is scored by the ground truth
    in grasp_at_default_pose)."""
    result = outcome.result
    kind = HandleMsg.KIND_BOX if name in BOX_OBJECTS else HandleMsg.KIND_CYLINDER
    assert result.handle.kind == kind
    trajectory = msg_to_trajectory(result.arm_trajectory)
    assert trajectory.times[-1] > 0.0 and len(result.fingers.active_angles) == 5
    assert [t.stage for t in result.timings] == list(STAGES)
    stages = [f.stage for _, f in outcome.feedback]
    assert list(dict.fromkeys(stages)) == list(STAGES)
    progress = [f.progress for _, f in outcome.feedback]
    assert progress == sorted(progress) and 0.0 <= progress[0] and progress[-1] < 1.0
    # During the motions the feedback reports the fraction of the motion done, often: the
    # messages of the approach and the lift (received, wall time) come at
    # MIN_MOTION_FEEDBACK_RATE or more (the median interval; the stage's first message, at its
    # start, is no motion's). The lift, simulated faster than real time here, may last a
    # tenth of a second of wall time: its rate is judged when it gave three messages or more.
    for stage in ('approach', 'lift'):
        stamps = [t for t, f in outcome.feedback
                  if f.stage == stage and 'of the motion done' in f.detail]
        if stage == 'lift' and len(stamps) < 3:
            continue
        assert len(stamps) >= 3, (stage, len(stamps))
        intervals = np.diff(stamps)
        rate = 1.0 / float(np.median(intervals))
        print(f'{name}: {stage} feedback {rate:.1f} Hz (median interval; {len(stamps)} '
              f'messages in {stamps[-1] - stamps[0]:.2f} s, longest gap '
              f'{intervals.max():.2f} s)')
        assert rate >= MIN_MOTION_FEEDBACK_RATE, (stage, rate)


# --- (a) every node in this process ------------------------------------------------------------

@pytest.fixture(scope='class')
def in_process_client():
    """A client of the graph running in this process (class scope: it is gone before (b)
    starts, so that the two graphs never share the domain or the CPU)."""
    with start_in_process(parameters=UNWATCHED_PARAMETERS) as graph:
        node = rclpy.create_node('end_to_end_client', context=graph.context)
        graph.add_node(node)
        client = GraspClient(node)
        client.wait_for_servers(STARTUP)
        yield client
        client.destroy()


class TestAllNodesInOneProcess:
    """The embedded default: one process, one executor."""

    @pytest.mark.parametrize('name', OBJECTS)
    def test_is_grasped_and_lifted(self, in_process_client, name):
        check_lifted(name, grasp_at_default_pose(in_process_client, name))


# --- (b) every node its own process ------------------------------------------------------------

class _Processes:
    """The graph's nodes as processes; their output in ``log_dir``."""

    def __init__(self, log_dir: Path) -> None:
        launchers = Path(get_package_prefix('ar601m_grasp')) / 'lib' / 'ar601m_grasp'
        self.logs = {spec.name: log_dir / f'{spec.name}.log' for spec in NODES}
        # The launchers start with '#!/usr/bin/env python3': the venv's, as `make` puts it
        # first on PATH. ROS_DOMAIN_ID is this run's (conftest).
        env = dict(os.environ, PYTHONUNBUFFERED='1',
                   PATH=f'{Path(sys.executable).parent}:{os.environ.get("PATH", "")}')
        self.processes: dict[str, subprocess.Popen] = {}
        for spec in NODES:
            with open(self.logs[spec.name], 'w') as output:
                self.processes[spec.name] = subprocess.Popen(
                    process_command(spec, launchers, UNWATCHED_PARAMETERS), stdout=output,
                    stderr=subprocess.STDOUT, env=env, cwd=log_dir)

    def dead(self) -> str:
        """'' while all run; else which ended, with the end of its output."""
        ended = [name for name, p in self.processes.items() if p.poll() is not None]
        return '; '.join(f'{name} exited {self.processes[name].returncode}: '
                         f'{self.logs[name].read_text()[-2000:]}' for name in ended)

    def stop(self) -> dict[str, int | None]:
        """SIGINT every node (as Ctrl-C does), wait, kill what is left; the exit codes."""
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        codes: dict[str, int | None] = {}
        deadline = time.monotonic() + STOP_WAIT
        for name, process in self.processes.items():
            try:
                codes[name] = process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
                codes[name] = None
        return codes


@pytest.fixture(scope='class')
def process_client(tmp_path_factory):
    """A client (in this process) of the graph's nodes, each in its own process; on teardown
    every node must end with status 0 after SIGINT."""
    if not os.environ.get('AMENT_PREFIX_PATH'):
        pytest.fail('AMENT_PREFIX_PATH is not set: run the tests with `make test`')
    processes = _Processes(tmp_path_factory.mktemp('nodes'))
    context = Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=CLIENT_THREADS, context=context)
    node = rclpy.create_node('end_to_end_client', context=context)
    executor.add_node(node)
    client = GraspClient(node)
    try:
        with spinning(executor):
            deadline = time.monotonic() + STARTUP
            while True:
                assert not processes.dead(), processes.dead()
                try:
                    client.wait_for_servers(1.0)
                    break
                except NoAnswerError:
                    if time.monotonic() > deadline:
                        raise
            yield client
    finally:
        client.destroy()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        codes = processes.stop()
        print(f'node exit codes: {codes}')
    assert all(code == 0 for code in codes.values()), (codes, processes.dead())


class TestEachNodeInItsOwnProcess:
    """Each node started by its launcher; this process is only the client."""

    @pytest.mark.parametrize('name', OBJECTS)
    def test_is_grasped_and_lifted(self, process_client, name):
        check_lifted(name, grasp_at_default_pose(process_client, name))
