"""The grasp sequence on a fake robot: no simulator, every call checked.

The sequence runs with the real in-process solvers on a synthetic Kinect frame of a bottle;
the robot is test/fakes.py's FakeRobot. A separate interpreter checks that the sequence and
its solvers never import pybullet or rclpy.
"""

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fakes import FakeRobot, bottle_cloud

from ar601m_grasp.pipeline import STAGES, GraspSequence, LocalSolvers, PipelineConfig
from ar601m_grasp.pipeline.robot import MotionResult

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope='module')
def solvers(robot_model):
    return LocalSolvers(robot_model)


@pytest.fixture(scope='module')
def points():
    return bottle_cloud()


def _run(robot_model, solvers, robot, **kwargs):
    feedback = []
    outcome = GraspSequence(robot_model, solvers, PipelineConfig(**kwargs)).run(
        robot, on_stage=lambda stage, detail, fraction: feedback.append((stage, fraction)))
    return outcome, feedback


def test_the_whole_sequence_drives_the_robot_stage_by_stage(robot_model, solvers, points):
    robot = FakeRobot(robot_model, points)
    outcome, feedback = _run(robot_model, solvers, robot)
    assert outcome.success, outcome.message
    assert [r.stage for r in outcome.records] == list(STAGES)
    # One frame, read first; the arm read for the target; five motions; the fingers sensed
    # after the close and after the hold (the camera's slip sense is off by default).
    assert robot.calls[0] == 'latest_cloud' and robot.calls.count('latest_cloud') == 1
    assert outcome.hold.view is None
    assert robot.calls.count('execute') == 5 and robot.calls.count('finger_state') == 2
    preshape, approach, close, lift, hold = robot.motions
    hand, arm = robot_model.finger_active_names, robot_model.arm_joint_names
    assert preshape.joint_names == hand and close.joint_names == hand
    np.testing.assert_allclose(preshape.positions[-1], outcome.target.preshape_active)
    np.testing.assert_allclose(close.positions[-1], outcome.close_active)
    # The close reaches its command at close_time and holds it for settle_time: the settle.
    config = PipelineConfig()
    np.testing.assert_allclose(close.times, [config.close_time,
                                             config.close_time + config.settle_time])
    np.testing.assert_allclose(close.positions[0], close.positions[-1])
    assert approach.joint_names == arm and lift.joint_names == arm and hold.joint_names == arm
    np.testing.assert_allclose(approach.positions[0], np.clip(
        np.zeros(robot_model.n_arm), robot_model.arm_lower, robot_model.arm_upper), atol=1e-6)
    # The approach ends at the plan's grasp, the lift starts there, the hold stays at its end.
    grasp = outcome.plan.trajectory.positions[outcome.plan.grasp_index]
    np.testing.assert_allclose(approach.positions[-1], grasp)
    np.testing.assert_allclose(lift.positions[0], grasp)
    np.testing.assert_allclose(hold.positions[-1], lift.positions[-1])
    assert hold.duration == pytest.approx(PipelineConfig().hold_time)
    # The closing command is the solution plus the squeeze, and the handle is the bottle.
    assert np.all(outcome.close_active >= np.asarray(outcome.fingers.active) - 1e-9)
    assert outcome.handle.kind == 'cylinder' and abs(outcome.handle.radius - 0.033) < 0.003
    # Feedback: every stage in order, and the motions' progress in between.
    stages_seen = list(dict.fromkeys(s for s, _ in feedback))
    assert stages_seen == list(STAGES)
    fractions = [f for _, f in feedback]
    assert fractions == sorted(fractions) and fractions[0] == 0.0 and 0.99 < fractions[-1] < 1.0
    assert outcome.hold.holding and max(outcome.hold.short_after_hold) > 0.2


def test_fingers_that_reach_their_command_closed_on_nothing(robot_model, solvers, points):
    robot = FakeRobot(robot_model, points, finger_block=0.0)
    outcome, _ = _run(robot_model, solvers, robot, max_attempts=1)
    assert not outcome.success and outcome.failed_stage == 'close'
    assert 'closed on nothing' in outcome.message
    assert robot.calls.count('execute') == 3  # no lift after an empty hand


def _first_close_on_nothing(robot, robot_model, real_execute):
    """robot's execute, where the first close finds nothing (the fingers reach their command)
    and every later close holds (the fingers stop 0.3 rad short)."""
    closes = {'n': 0}

    def execute(trajectory, **kwargs):
        closing = trajectory.joint_names == robot_model.finger_active_names and \
            trajectory.positions[-1].max() > robot_model.open_hand().max() + 0.3
        if closing:
            closes['n'] += 1
            robot.finger_block = 0.0 if closes['n'] == 1 else 0.3
        return real_execute(trajectory, **kwargs)

    return execute


def test_a_hand_that_closed_on_nothing_backs_out_and_tries_another_palm_pose(
        robot_model, solvers, points):
    # The first close finds nothing (the fingers reach their command); the second holds.
    robot = FakeRobot(robot_model, points, finger_block=0.0)
    robot.execute = _first_close_on_nothing(robot, robot_model, robot.execute)
    outcome, _ = _run(robot_model, solvers, robot)
    assert outcome.success, outcome.message
    assert [(a.number, a.stage) for a in outcome.attempts] == [(1, 'close')]
    assert 'closed on nothing' in outcome.attempts[0].reason and 'attempt 2' in outcome.message
    stages = [r.stage for r in outcome.records]
    assert stages.count('perceive') == 2 and 'retreat' in stages
    assert stages.index('retreat') == stages.index('close') + 1
    # It backed out along the approach, reversed, to where it started.
    opened, retreat = robot.motions[3], robot.motions[4]
    np.testing.assert_allclose(opened.positions[-1], outcome.target.preshape_active)
    np.testing.assert_allclose(retreat.positions[0], robot.motions[1].positions[-1])
    np.testing.assert_allclose(retreat.positions[-1], robot.motions[1].positions[0])
    # The second attempt grasped at another palm pose.
    first_grasp = robot.motions[1].positions[-1]
    assert not np.allclose(outcome.plan.approach.positions[-1], first_grasp, atol=1e-3)


@pytest.mark.parametrize('outcome_of_retreat, goes_on', [('goal', True), ('blocked', False)])
def test_a_retreat_that_ends_near_its_goal_goes_on_to_the_next_attempt(
        robot_model, solvers, points, outcome_of_retreat, goes_on):
    # The first close finds nothing; the arm's retreat then ends outside its goal tolerance
    # (it only has to get clear: the next attempt goes on) or blocked (the grasp ends there).
    robot = FakeRobot(robot_model, points, finger_block=0.0)
    first_close_on_nothing = _first_close_on_nothing(robot, robot_model, robot.execute)

    def execute(trajectory, **kwargs):
        result = first_close_on_nothing(trajectory, **kwargs)
        if len(robot.motions) == 5:  # the approach reversed, after the hand opened
            return MotionResult(False, outcome_of_retreat, 'r_wrist_yaw 0.047 rad off its goal')
        return result

    robot.execute = execute
    outcome, _ = _run(robot_model, solvers, robot)
    assert outcome.success == goes_on, outcome.message
    stages = [r.stage for r in outcome.records]
    if goes_on:
        assert stages.count('perceive') == 2
        assert 'ended near its goal' in next(r.message for r in outcome.records
                                             if r.stage == 'retreat')
    else:
        assert outcome.failed_stage == 'retreat' and stages.count('perceive') == 1


def test_an_object_that_falls_out_during_the_hold_fails_the_hold(robot_model, solvers, points):
    robot = FakeRobot(robot_model, points, drop_after=4)  # after the lift
    outcome, _ = _run(robot_model, solvers, robot, max_attempts=1)
    assert not outcome.success and outcome.failed_stage == 'hold'
    assert 'left the hand' in outcome.message
    assert outcome.hold.short_after_close and not outcome.hold.holding


@pytest.mark.parametrize('push, holds', [(0.2, False), (0.03, True)])
def test_a_fingertip_the_object_takes_along_in_the_hand_fails_the_hold(
        robot_model, solvers, points, push, holds):
    # During the lift and hold the index closes ``push`` rad further while it stays short of its
    # command (as when a heavy box turns in the pinch): 0.2 rad moves its tip some 25 mm, more
    # than slip_tip_travel, and less than slip_fraction of its shortfall; 0.03 rad is the few
    # millimetres of a hold that held.
    robot = FakeRobot(robot_model, points)
    real_execute = robot.execute
    index = robot_model.finger_names.index('index')

    def execute(trajectory, **kwargs):
        result = real_execute(trajectory, **kwargs)
        if len(robot.motions) == 5:  # the hold (the fake sets the fingers anew each motion)
            robot.fingers[index] += push
        return result

    robot.execute = execute
    outcome, _ = _run(robot_model, solvers, robot, max_attempts=1)
    assert outcome.success == holds, outcome.message
    travel = outcome.hold.tip_travel
    assert len(travel) == len(robot_model.finger_names)
    assert max(t for i, t in enumerate(travel) if i != index) == pytest.approx(0.0, abs=1e-9)
    if holds:
        assert travel[index] < PipelineConfig().slip_tip_travel
    else:
        assert outcome.failed_stage == 'hold' and not outcome.hold.holding
        assert travel[index] > PipelineConfig().slip_tip_travel
        assert 'the tip of index moved' in outcome.message, outcome.message


def test_a_failed_motion_fails_its_stage_and_nothing_runs_after(robot_model, solvers, points):
    robot = FakeRobot(robot_model, points, fail_on='execute:2')  # the arm's approach
    outcome, _ = _run(robot_model, solvers, robot)
    assert outcome.failed_stage == 'approach' and 'collision' in outcome.message
    assert robot.calls.count('execute') == 2


def test_a_cancel_ends_the_grasp_canceled(robot_model, solvers, points):
    robot = FakeRobot(robot_model, points)
    def cancel_after_plan() -> bool:
        return 'execute' in robot.calls

    outcome = GraspSequence(robot_model, solvers).run(robot, should_cancel=cancel_after_plan)
    assert outcome.canceled and not outcome.success
    assert outcome.failed_stage in ('approach', 'close')


def test_the_sequence_imports_no_simulator_and_no_ros():
    code = (
        'import sys\n'
        'sys.path.insert(0, "test")\n'
        'import numpy as np\n'
        'from fakes import FakeRobot, bottle_cloud\n'
        'points = bottle_cloud()  # test data, from the harness\n'
        'data_modules = set(sys.modules)\n'
        'from ar601m_grasp.pipeline import GraspSequence, LocalSolvers\n'
        'solvers = LocalSolvers()\n'
        'outcome = GraspSequence(solvers.model, solvers).run(\n'
        '    FakeRobot(solvers.model, points))\n'
        'assert outcome.success, outcome.message\n'
        'bad = sorted(m for m in sys.modules if m.split(".")[0] in\n'
        '             ("pybullet", "rclpy", "ar601m_grasp_interfaces")\n'
        '             or m.startswith(("ar601m_grasp.sim", "ar601m_grasp.ros"))\n'
        '             or (m.startswith("ar601m_grasp.experiments")\n'
        '                 and m not in data_modules))\n'
        'print("imported:", bad)\n'
        'assert not bad, bad\n')
    done = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'imported: []' in done.stdout


def test_a_handle_the_hand_cannot_take_is_passed_over_for_the_next(robot_model, points):
    # A 3 mm "handle" ranked first (as the detector reports a box edge now and then, or a
    # mug's thin handle beside its body): the target fails there and the bottle is taken.
    from ar601m_grasp.perception.handles import Handle

    thin = Handle(kind='cylinder', center=np.array([0.32, -0.12, -0.06]),
                  axis=np.array([0.0, 0.0, 1.0]), radius=0.0015, extent=0.1, score=9.0,
                  shells=None, cluster_id=7, num_points=50)

    class ThinFirst(LocalSolvers):
        def detect(self, cloud, **kwargs):
            return [thin, *super().detect(cloud, **kwargs)]

    robot = FakeRobot(robot_model, points)
    outcome, _ = _run(robot_model, ThinFirst(robot_model), robot)
    assert outcome.success, outcome.message
    assert [(a.number, a.stage, a.handle_index) for a in outcome.attempts] == [(1, 'target', 0)]
    assert 'diameter' in outcome.attempts[0].reason
    assert outcome.handle is outcome.handles[1]
    # Without the fallback the first handle's failure ends the grasp.
    alone, _ = _run(robot_model, ThinFirst(robot_model), FakeRobot(robot_model, points),
                    try_other_handles=False)
    assert alone.failed_stage == 'target' and 'diameter' in alone.message


def _box(size=(0.060, 0.035, 0.110)):
    from ar601m_grasp.perception.handles import Handle

    return Handle(kind='box', center=np.array([0.23, -0.15, -0.075]),
                  axis=np.array([0.0, 0.0, 1.0]), radius=0.5 * size[1], extent=size[2],
                  score=0.7, shells=None, cluster_id=0, num_points=900,
                  box_size=np.array(size), box_rotation=np.eye(3))


def test_a_box_is_turned_to_be_pinched_across_its_other_side():
    from ar601m_grasp.grasp.surfaces import surface_from_handle
    from ar601m_grasp.pipeline.selection import across_the_other_side

    box = _box()
    turned = across_the_other_side(box)
    assert turned.radius == pytest.approx(0.030) and turned.box_size is box.box_size
    # The finger surface of the turned handle pinches along the box's 60 mm side.
    surface = surface_from_handle(turned, taper_threshold=0.003)
    assert surface.pinch_diameter == pytest.approx(0.060)
    np.testing.assert_allclose(np.abs(surface.pinch_direction), [1.0, 0.0, 0.0])
    assert across_the_other_side(_box((0.040, 0.038, 0.1))) is None  # sides alike
    assert across_the_other_side(dataclasses.replace(box, kind='cylinder', box_size=None)) \
        is None


def test_a_box_with_no_pose_across_its_narrow_side_is_tried_across_its_wide_side(
        robot_model, points):
    # The target finds nothing for either width here (a stand-in): the grasp fails at
    # 'target' after trying the box as detected and then across its other side, in that order.
    from ar601m_grasp.errors import UnreachableError

    asked = []

    class Nowhere(LocalSolvers):
        def detect(self, cloud, **kwargs):
            return [_box()]

        def hand_target(self, handle, q_arm):
            asked.append(round(float(handle.radius), 4))
            raise UnreachableError(f'no palm pose for a box pinched {2 * handle.radius:.3f} m '
                                   'wide')

    robot = FakeRobot(robot_model, points)
    outcome, _ = _run(robot_model, Nowhere(robot_model), robot)
    assert asked == [0.0175, 0.03]
    assert outcome.failed_stage == 'target' and '2 handles tried' in outcome.message
    assert [(a.stage, a.handle_index) for a in outcome.attempts] == [('target', 0)] * 2
    assert '0.060 m wide' in outcome.attempts[1].reason
    assert 'execute' not in robot.calls  # no motion
    asked.clear()
    _run(robot_model, Nowhere(robot_model), FakeRobot(robot_model, points),
         try_other_handles=False)
    assert asked == [0.0175]


def test_the_close_holds_its_command_for_the_settle_time(robot_model):
    from ar601m_grasp.pipeline.sequence import closing

    hand = robot_model.finger_active_names
    command = np.linspace(0.2, 0.6, len(hand))
    settled = closing(hand, command, 1.0, 0.5)
    np.testing.assert_allclose(settled.times, [1.0, 1.5])
    np.testing.assert_allclose(settled.positions, [command, command])
    assert settled.duration == pytest.approx(1.5)
    unsettled = closing(hand, command, 1.0, 0.0)  # no settle: the one point at close_time
    np.testing.assert_allclose(unsettled.times, [1.0])
    np.testing.assert_allclose(unsettled.positions[-1], command)


def test_after_a_failed_hold_the_object_is_set_down_before_the_hand_opens(
        robot_model, solvers, points):
    # The first hold fails (the index's tip taken along, as above); the retreat lowers the
    # closed hand along the lift reversed, then opens it, then reverses the approach.
    robot = FakeRobot(robot_model, points)
    real_execute = robot.execute
    index = robot_model.finger_names.index('index')

    def execute(trajectory, **kwargs):
        result = real_execute(trajectory, **kwargs)
        if len(robot.motions) == 5:  # the first attempt's hold
            robot.fingers[index] += 0.2
        return result

    robot.execute = execute
    outcome, _ = _run(robot_model, solvers, robot, max_attempts=2)
    assert outcome.success, outcome.message
    assert [(a.number, a.stage) for a in outcome.attempts] == [(1, 'hold')]
    _, approach, close, lift, _, lowered, opened, backed = robot.motions[:8]
    np.testing.assert_allclose(lowered.positions[0], lift.positions[-1])
    np.testing.assert_allclose(lowered.positions[-1], lift.positions[0])
    assert opened.joint_names == robot_model.finger_active_names
    assert opened.positions[-1].max() < close.positions[-1].max()
    np.testing.assert_allclose(backed.positions[-1], approach.positions[0])


def test_a_retreat_starts_from_where_the_arm_sagged(robot_model, solvers, points):
    # The large carton's wrist sagged 0.08-0.09 rad under its load in the hold; the lift
    # reversed from the lift's end at t = 0 was rejected (start_tolerance 0.05 rad) and the
    # failed retreat ended the grasp. Now the reversed lift is delayed so that the arm first
    # moves from where it is to the lift's end.
    robot = FakeRobot(robot_model, points)
    real_execute = robot.execute
    index = robot_model.finger_names.index('index')
    sag = 0.09  # [rad] on the last arm joint (the wrist's yaw)

    def execute(trajectory, **kwargs):
        result = real_execute(trajectory, **kwargs)
        if len(robot.motions) == 5:  # the first attempt's hold: the tip taken along, the sag
            robot.fingers[index] += 0.2
            robot.q_arm[-1] -= sag
        return result

    robot.execute = execute
    outcome, _ = _run(robot_model, solvers, robot, max_attempts=2)
    assert outcome.success, outcome.message
    lift, lowered = robot.motions[3], robot.motions[5]
    np.testing.assert_allclose(lowered.positions[0], lift.positions[-1])
    lead = 2.0 * sag / robot_model.arm_velocity_limit[-1]  # at half the speed limit
    assert lowered.times[0] == pytest.approx(lead)
    assert lowered.duration == pytest.approx(lift.duration + lead)
    # Where the arm is where the motion begins, it starts at once (t = 0).
    backed = robot.motions[7]
    assert backed.times[0] == 0.0
