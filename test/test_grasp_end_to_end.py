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

import numpy as np
import pytest

pytest.importorskip('ar601m_grasp_interfaces')

import rclpy  # noqa: E402
from action_msgs.msg import GoalStatus  # noqa: E402
from ar601m_grasp_interfaces.action import Grasp  # noqa: E402
from ar601m_grasp_interfaces.msg import Handle as HandleMsg  # noqa: E402
from ar601m_grasp_interfaces.srv import ResetScene  # noqa: E402

from ar601m_grasp.pipeline import STAGES  # noqa: E402
from ar601m_grasp.ros.conversions import msg_to_trajectory  # noqa: E402
from ar601m_grasp.ros.graph import UNWATCHED_PARAMETERS, start_in_process  # noqa: E402
from ar601m_grasp.ros.grasp_client import GraspClient, GraspOutcome  # noqa: E402
from ar601m_grasp.testing.running_graph import GraphOptions, start_graph  # noqa: E402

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
# Grasp feedback during the approach and the lift: at least this often [Hz] (issue 14, item 7).
MIN_MOTION_FEEDBACK_RATE = 5.0


def check_ended_cleanly(outcome: GraspOutcome) -> None:
    """Every outcome: one stage failed (named), or all succeeded; timings in stage order (a
    fallback to another handle runs a failed stage again right after it; a regrasp backs out,
    'retreat', and starts again from 'perceive')."""
    result = outcome.result
    stages = [t.stage for t in result.timings]
    attempts: list[list[str]] = [[]]
    for stage in stages:
        if stage == 'retreat':
            attempts.append([])
        else:
            attempts[-1].append(stage)
    for attempt in filter(None, attempts):
        distinct = [s for i, s in enumerate(attempt) if i == 0 or s != attempt[i - 1]]
        assert distinct == list(STAGES[:len(distinct)]), stages
    for timing, after in zip(result.timings, result.timings[1:]):
        assert timing.success or after.stage in (timing.stage, 'retreat'), stages
    if result.success:
        assert outcome.status == GoalStatus.STATUS_SUCCEEDED and result.failed_stage == ''
        assert result.timings[-1].success
    else:
        assert outcome.status in (GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_CANCELED)
        assert result.failed_stage == stages[-1] and not result.timings[-1].success
        assert result.message.startswith(f'{result.failed_stage}: ')


def _last_attempt(stages: list[str]) -> list[str]:
    """The stages after the last regrasp's 'retreat' (all of them when there was none)."""
    retreats = [i for i, stage in enumerate(stages) if stage == 'retreat']
    return stages[retreats[-1] + 1:] if retreats else stages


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
    in grasp_at_default_pose), judged on the attempt that lifted: a regrasp (the robot's own
    slip sense fired, 'retreat') may come before it."""
    result = outcome.result
    kind = HandleMsg.KIND_BOX if name in BOX_OBJECTS else HandleMsg.KIND_CYLINDER
    assert result.handle.kind == kind
    trajectory = msg_to_trajectory(result.arm_trajectory)
    assert trajectory.times[-1] > 0.0 and len(result.fingers.active_angles) == 5
    timings = [t.stage for t in result.timings]
    assert _last_attempt(timings) == list(STAGES), timings
    feedback = outcome.feedback[len(outcome.feedback) - len(_last_attempt(
        [f.stage for _, f in outcome.feedback])):]
    stages = [f.stage for _, f in feedback]
    assert list(dict.fromkeys(stages)) == list(STAGES)
    progress = [f.progress for _, f in feedback]
    assert progress == sorted(progress) and 0.0 <= progress[0] and progress[-1] < 1.0
    # During the motions the feedback reports the fraction of the motion done, often: the
    # messages of the approach and the lift (received, wall time) come at
    # MIN_MOTION_FEEDBACK_RATE or more (the median interval; the stage's first message, at its
    # start, is no motion's). The lift, simulated faster than real time here, may last a
    # tenth of a second of wall time: its rate is judged when it gave three messages or more.
    for stage in ('approach', 'lift'):
        stamps = [t for t, f in feedback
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

@pytest.fixture(scope='class')
def process_client(tmp_path_factory):
    """A client (in this process) of the graph's nodes, each in its own process (the test
    kit's process mode); on teardown every node must end with status 0 after SIGINT (else
    the kit raises GraphStartError with the exit codes and the nodes' output)."""
    options = GraphOptions(mode='processes', startup=STARTUP)
    with start_graph(options, log_dir=tmp_path_factory.mktemp('nodes')) as graph:
        yield graph.client
    print(f'node exit codes: {graph.exit_codes}')


class TestEachNodeInItsOwnProcess:
    """Each node started by its launcher; this process is only the client."""

    @pytest.mark.parametrize('name', OBJECTS)
    def test_is_grasped_and_lifted(self, process_client, name):
        check_lifted(name, grasp_at_default_pose(process_client, name))
