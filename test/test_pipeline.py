"""The whole grasp in one process: the sequence on the PyBullet robot with the in-process
solvers. The bottle is seen, grasped and lifted end to end (by the robot's own verdict and by
the ground truth); failures name their stage; the `trial` command's JSON and exit codes."""

import dataclasses
import json
import math

import numpy as np
import pytest

from ar601m_grasp.cli import main
from ar601m_grasp.errors import InvalidInputError, UnreachableError
from ar601m_grasp.experiments.trial import run_trial
from ar601m_grasp.perception.handles import Handle
from ar601m_grasp.pipeline import (
    STAGES,
    GraspSequence,
    HandleSelection,
    LocalSolvers,
    PipelineConfig,
)
from ar601m_grasp.sim.config import LiftCriterion
from ar601m_grasp.sim.placement import TablePose, default_pose
from ar601m_grasp.sim.robot import SimRobot
from ar601m_grasp.sim.world import SimWorld

pytestmark = pytest.mark.slow

# Far beyond the right arm's reach (0.82 m from the shoulder; the arm reaches ~0.70 m), on the
# table and in the camera's view.
OUT_OF_REACH = TablePose(0.70, 0.20, 0.0)
JSON_KEYS = {'success', 'failed_stage', 'message', 'robot_verdict', 'object', 'pose', 'handle',
             'lift_height', 'slip', 'force_closure', 'epsilon', 'stage_times'}
HANDLE_KEYS = {'kind', 'center', 'axis', 'radius', 'extent'}


@pytest.fixture(scope='module')
def pipeline(robot_model):
    """The in-process solvers (planners, IK seed table), built once."""
    return LocalSolvers(robot_model)


@pytest.fixture(scope='module')
def bottle_trial(pipeline):
    return run_trial('bottle', solvers=pipeline)


def _run(solvers, world, selection=None):
    """The sequence on ``world`` with noise seed 0."""
    robot = SimRobot(world, np.random.default_rng(0))
    return GraspSequence(solvers.model, solvers).run(robot, selection)


def test_the_bottle_at_its_default_pose_is_grasped_lifted_and_held(bottle_trial):
    result, criterion = bottle_trial, LiftCriterion()
    assert result.success, result.message
    assert result.robot_verdict and not result.verdicts_disagree
    assert result.failed_stage == ''
    assert result.lift_height >= criterion.min_lift
    assert 0.0 <= result.slip < criterion.max_slip
    assert result.force_closure is True and result.epsilon > 0.0
    # The handle is the bottle's: an upright cylinder on its axis, about its radius.
    pose = default_pose('bottle')
    handle = result.handle
    assert handle.kind == 'cylinder'
    np.testing.assert_allclose(handle.center[:2], [pose.x, pose.y], atol=0.01)
    assert abs(handle.axis[2]) > 0.99
    assert 0.025 < handle.radius < 0.04
    # Every stage ran and was timed.
    assert set(STAGES) <= set(result.stage_times)
    assert all(t >= 0.0 for t in result.stage_times.values())


def test_an_empty_table_fails_at_perception_or_selection_with_a_reason(pipeline, robot_model):
    with SimWorld(robot_model) as world:
        outcome = _run(pipeline, world)
    assert not outcome.success and outcome.failed_stage in ('perceive', 'select')
    assert 'no handle' in outcome.message
    assert outcome.failed_stage in outcome.stage_times  # the failed stage was timed too
    assert 'plan' not in outcome.stage_times
    assert outcome.records[-1].stage == outcome.failed_stage and not outcome.records[-1].success


def test_an_object_out_of_reach_fails_at_the_hand_target(pipeline):
    result = run_trial('bottle', pose=OUT_OF_REACH, solvers=pipeline)
    assert not result.success
    assert result.failed_stage in ('target', 'plan')
    assert 'reach' in result.message
    assert result.handle is not None  # it was seen and selected
    assert math.isnan(result.lift_height) and math.isnan(result.slip)
    assert 'approach' not in result.stage_times


def test_a_region_with_no_handle_fails_the_selection(pipeline, robot_model):
    with SimWorld(robot_model) as world:
        world.place_object('bottle', default_pose('bottle'))
        far = HandleSelection(point=(0.6, 0.2, 0.0), radius=0.05)
        outcome = _run(pipeline, world, far)
        assert outcome.failed_stage == 'select'
        outcome = _run(pipeline, world, HandleSelection(index=5))
        assert outcome.failed_stage == 'select' and 'index 5' in outcome.message


@pytest.mark.parametrize('radius', [0.0015, 0.08])
def test_a_seen_handle_the_hand_cannot_take_fails_the_target_stage(pipeline, robot_model,
                                                                   radius):
    # The detector now and then reports a box edge as a ~3 mm handle: a failed stage, named,
    # not an exception out of the pipeline.
    handle = Handle(kind='cylinder', center=np.array([0.3, -0.2, -0.06]),
                    axis=np.array([0.0, 0.0, 1.0]), radius=radius, extent=0.1, score=1.0,
                    shells=None, cluster_id=0, num_points=100)
    class OneHandle(LocalSolvers):
        def detect(self, cloud, **_):
            return [handle]

    solvers = OneHandle(robot_model)
    with SimWorld(robot_model) as world:
        outcome = _run(solvers, world)
    assert outcome.failed_stage == 'target' and 'diameter' in outcome.message


def test_a_handle_near_the_midline_is_reached_by_the_second_seed_pass(pipeline, robot_model):
    # The cup's rim as the detector saw it at bench seed 4 (y -0.06 m, near the body's
    # midline): the nearest seed-table samples lead the elbow into the torso, so only the
    # second pass from further samples finds a collision-free IK solution.
    cup = Handle(kind='cylinder', center=np.array([0.345, -0.061, -0.05]),
                 axis=np.array([0.0, 0.0, 1.0]), radius=0.035, extent=0.034, score=1.0,
                 shells=None, cluster_id=0, num_points=100)
    with SimWorld(robot_model) as world:
        q_start = world.arm_positions()
    one_pass = LocalSolvers(robot_model)
    one_pass.target_configs = tuple(dataclasses.replace(c, retry_seed_neighbours=0)
                                    for c in pipeline.target_configs)
    # The seed passes alone, not the short pre-grasp's try.
    one_pass.fallback_pregrasp_distance = None
    with pytest.raises(UnreachableError, match='no palm orientation'):
        one_pass.hand_target(cup, q_start)
    answer = pipeline.hand_target(cup, q_start)
    target = answer.detail
    reachable = [c for c in target.candidates if c.reachable]
    assert reachable
    scene = pipeline.planner_for(np.asarray(target.preshape_active)).scene
    assert scene.is_valid(np.asarray(reachable[0].q_pregrasp))


class _WithoutRimGrasps(LocalSolvers):
    """The hand target without the object's span, so without the rim grasps."""

    def hand_target(self, handle, q_arm):
        return super().hand_target(dataclasses.replace(handle, object_span=None), q_arm)


def _without_span(target):
    """``target`` (checked_hand_target) given the handle without its span."""
    return lambda hand, handle, *args, **kwargs: target(
        hand, dataclasses.replace(handle, object_span=None), *args, **kwargs)


def test_random_poses_without_a_grasp_pose_are_drawn_again(pipeline, monkeypatch):
    from ar601m_grasp.experiments import poses
    from ar601m_grasp.experiments.poses import GraspableCheck

    check = GraspableCheck(pipeline, 'cup')
    # The cup near the body's midline: in the reachable region and in view; our search finds
    # a grasp pose there only with the short pre-grasp (its last try) or the rim grasps (the
    # fallbacks for an upright round handle of a short object, given its span: see
    # grasp.candidates.rim_family), and the check uses them.
    without_short = _WithoutRimGrasps(pipeline.model)
    without_short.fallback_pregrasp_distance = None
    strict = GraspableCheck(without_short, 'cup')
    with monkeypatch.context() as patched:
        patched.setattr(poses, 'checked_hand_target', _without_span(poses.checked_hand_target))
        assert not strict(TablePose(0.27, -0.03, 0.0))
    assert strict.rejected == 1 and 'no palm orientation' in strict.reasons[0]
    assert check(TablePose(0.27, -0.03, 0.0))
    assert check(default_pose('cup'))
    assert check.rejected == 0
    # Nearer still (bench seed 11's first draw), its lower part is below the image's edge.
    assert not check(TablePose(0.214, -0.032, -2.699))
    assert "outside the camera's view" in check.reasons[0]
    # The bottle at the view's right edge: its centre and top are beyond it, so the planner
    # would not know of its top (a bench trial's fingers hit it there).
    bottle = GraspableCheck(pipeline, 'bottle')
    assert not bottle(TablePose(0.359, -0.536, 2.819))
    assert "outside the camera's view" in bottle.reasons[0]
    # Seed 30's first draw (0.223, -0.147): in view, but our search without the short
    # pre-grasp finds no grasp there (the region, which checks the table, admits it).
    with monkeypatch.context() as patched:
        patched.setattr(poses, 'checked_hand_target', _without_span(poses.checked_hand_target))
        seeded = run_trial('cup', seed=30, noise_seed=30, solvers=without_short,
                           graspable=True)
    assert seeded.rejected_draws >= 1
    unchecked = run_trial('cup', seed=30, noise_seed=30, solvers=without_short,
                          graspable=False)
    assert unchecked.pose != seeded.pose
    # The raw draw is drawn again only where the cup is not wholly in the camera's view.
    from ar601m_grasp.experiments.poses import camera_view
    from ar601m_grasp.sim.objects import object_info
    from ar601m_grasp.sim.placement import out_of_view

    with SimWorld(pipeline.model) as world:
        assert out_of_view(object_info('cup'), unchecked.pose, world.scene.table,
                           camera_view(world)) == ''
    assert unchecked.rejected_draws == 0  # seed 30's first draw is wholly in view


def test_a_selection_is_checked():
    with pytest.raises(InvalidInputError):
        HandleSelection(index=0, point=(0.3, -0.2, 0.0))
    with pytest.raises(InvalidInputError):
        HandleSelection(index=-1)
    with pytest.raises(InvalidInputError):
        HandleSelection(point=(0.3, -0.2, 0.0), radius=0.0)


def test_trial_json_reports_success_and_exits_0(capsys):
    status = main(['trial', '--object', 'bottle', '--json'])
    out = json.loads(capsys.readouterr().out)
    assert status == 0, out['message']
    assert set(out) >= JSON_KEYS
    assert out['success'] is True and out['failed_stage'] is None
    assert set(out['handle']) >= HANDLE_KEYS
    assert out['lift_height'] >= LiftCriterion().min_lift
    assert set(out['stage_times']) >= set(STAGES)


def test_trial_of_an_unreachable_pose_exits_1(capsys):
    status = main(['trial', '--object', 'bottle', '--x', str(OUT_OF_REACH.x),
                   '--y', str(OUT_OF_REACH.y), '--json'])
    out = json.loads(capsys.readouterr().out)
    assert status == 1
    assert out['success'] is False and out['failed_stage'] in ('target', 'plan')


@pytest.mark.parametrize('argv', [
    ['--object', 'teapot'],                              # unknown object
    ['--object', 'bottle', '--seed', '1', '--x', '0.3', '--y', '-0.2'],  # both
    ['--object', 'bottle', '--x', '0.3'],                # x without y
    ['--object', 'bottle', '--x', '5.0', '--y', '0.0'],  # off the table
])
def test_trial_bad_input_exits_2(capsys, argv):
    status = main(['trial', *argv, '--json'])
    captured = capsys.readouterr()
    assert status == 2
    assert captured.err.startswith('error:')
    # --json: one JSON object on stdout, failures included.
    out = json.loads(captured.out)
    assert out['success'] is False and out['error'] == 'error' and out['message']


def test_an_open_hand_closes_on_nothing_and_the_robot_says_so(pipeline, robot_model):
    # Fingers "solved" to stay open: they reach their command, so the robot's own sense says
    # the hand closed on nothing, and the ground truth agrees.
    class OpenFingers(LocalSolvers):
        def solve_fingers(self, handle, T_base_palm):
            solution = super().solve_fingers(handle, T_base_palm)
            return dataclasses.replace(solution, active=robot_model.open_hand())

    solvers = OpenFingers(robot_model)
    result = run_trial('bottle', solvers=solvers,
                       config=dataclasses.replace(PipelineConfig(), squeeze=0.0,
                                                  wrap_squeeze=0.0))
    assert not result.success and not result.robot_verdict and not result.verdicts_disagree
    assert result.failed_stage == 'close' and 'closed on nothing' in result.message


def test_the_planners_of_the_latest_hand_shapes_are_kept(robot_model):
    from ar601m_grasp.planning.planner import MAX_HAND_SHAPES

    pipeline = LocalSolvers(robot_model)
    shapes = [np.full(len(robot_model.fingers), 0.01 * k) for k in range(MAX_HAND_SHAPES + 1)]
    first = pipeline.planner_for(shapes[0])
    np.testing.assert_allclose(first.scene.finger_active, shapes[0])
    assert pipeline.planner_for(shapes[0]) is first  # the same shape: the same planner
    for shape in shapes[1:]:
        planner = pipeline.planner_for(shape)
        np.testing.assert_allclose(planner.scene.finger_active, shape)
    assert pipeline.planner_for(shapes[-1]) is planner
    # The oldest shape was dropped: a server seeing many handles does not grow without end.
    assert pipeline.planner_for(shapes[0]) is not first


BIG_BOX_URDF = """<?xml version="1.0"?>
<robot name="crate">
  <link name="crate">
    <inertial><origin xyz="0 0 0.15"/><mass value="5.0"/>
      <inertia ixx="0.2" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.2"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><box size="0.7 1.0 0.3"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><box size="0.7 1.0 0.3"/></geometry>
    </collision>
  </link>
</robot>
"""


def test_trial_json_of_an_object_with_no_reachable_pose_says_why(tmp_path, capsys):
    # A crate larger than the table: no random pose exists; --json still prints one JSON
    # object with the reason.
    path = tmp_path / 'crate.urdf'
    path.write_text(BIG_BOX_URDF)
    status = main(['trial', '--object', str(path), '--seed', '0', '--json'])
    captured = capsys.readouterr()
    assert status in (1, 2)
    out = json.loads(captured.out)
    assert out['success'] is False and out['message']
    assert captured.err.strip()
