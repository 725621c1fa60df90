"""The whole grasp, ROS-free: the bottle is seen, grasped and lifted end to end; failures name
their stage; the `trial` command's JSON and exit codes."""

import dataclasses
import json
import math

import numpy as np
import pytest

from ar601m_grasp.cli import main
from ar601m_grasp.errors import InvalidInputError, UnreachableError
from ar601m_grasp.perception.handles import Handle
from ar601m_grasp.pipeline import (
    STAGES,
    GraspPipeline,
    HandleSelection,
    StageError,
    capture_cloud_base,
    run_trial,
)
from ar601m_grasp.sim.config import LiftCriterion
from ar601m_grasp.sim.placement import TablePose, default_pose
from ar601m_grasp.sim.world import SimWorld

pytestmark = pytest.mark.slow

# Far beyond the right arm's reach (0.82 m from the shoulder; the arm reaches ~0.70 m), on the
# table and in the camera's view.
OUT_OF_REACH = TablePose(0.70, 0.20, 0.0)
JSON_KEYS = {'success', 'failed_stage', 'message', 'object', 'pose', 'handle', 'lift_height',
             'slip', 'force_closure', 'epsilon', 'stage_times'}
HANDLE_KEYS = {'kind', 'center', 'axis', 'radius', 'extent'}


@pytest.fixture(scope='module')
def pipeline(robot_model):
    return GraspPipeline(robot_model)


@pytest.fixture(scope='module')
def bottle_trial(pipeline):
    return run_trial('bottle', pipeline=pipeline)


def test_the_bottle_at_its_default_pose_is_grasped_lifted_and_held(bottle_trial):
    result, criterion = bottle_trial, LiftCriterion()
    assert result.success, result.message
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
        points = capture_cloud_base(world, np.random.default_rng(0))
        times: dict = {}
        with pytest.raises(StageError) as caught:
            pipeline.plan(points, world.arm_positions(), stage_times=times)
    assert caught.value.stage in ('perceive', 'select')
    assert 'no handle' in str(caught.value)
    assert caught.value.stage in times  # the failed stage was timed too
    assert 'plan' not in times


def test_an_object_out_of_reach_fails_at_the_hand_target(pipeline):
    result = run_trial('bottle', pose=OUT_OF_REACH, pipeline=pipeline)
    assert not result.success
    assert result.failed_stage in ('target', 'plan')
    assert 'reach' in result.message
    assert result.handle is not None  # it was seen and selected
    assert math.isnan(result.lift_height) and math.isnan(result.slip)
    assert 'approach' not in result.stage_times


def test_a_region_with_no_handle_fails_the_selection(pipeline, robot_model):
    with SimWorld(robot_model) as world:
        world.place_object('bottle', default_pose('bottle'))
        points = capture_cloud_base(world, np.random.default_rng(0))
        far = HandleSelection(point=(0.6, 0.2, 0.0), radius=0.05)
        with pytest.raises(StageError) as caught:
            pipeline.plan(points, world.arm_positions(), far)
        assert caught.value.stage == 'select'
        with pytest.raises(StageError) as caught:
            pipeline.plan(points, world.arm_positions(), HandleSelection(index=5))
        assert caught.value.stage == 'select' and 'index 5' in str(caught.value)


@pytest.mark.parametrize('radius', [0.0015, 0.08])
def test_a_seen_handle_the_hand_cannot_take_fails_the_target_stage(pipeline, robot_model,
                                                                   radius):
    # The detector now and then reports a box edge as a ~3 mm handle: a failed stage, named,
    # not an exception out of the pipeline.
    handle = Handle(kind='cylinder', center=np.array([0.3, -0.2, -0.06]),
                    axis=np.array([0.0, 0.0, 1.0]), radius=radius, extent=0.1, score=1.0,
                    shells=None, cluster_id=0, num_points=100)
    with pytest.raises(StageError) as caught:
        pipeline._hand_target(handle, np.zeros(robot_model.n_arm))
    assert caught.value.stage == 'target' and 'diameter' in str(caught.value)


def test_a_handle_near_the_midline_is_reached_by_the_second_seed_pass(pipeline, robot_model):
    # The cup's rim as the detector saw it at bench seed 4 (y -0.06 m, near the body's
    # midline): the nearest seed-table samples lead the elbow into the torso, so only the
    # second pass from further samples finds a collision-free IK solution.
    cup = Handle(kind='cylinder', center=np.array([0.345, -0.061, -0.05]),
                 axis=np.array([0.0, 0.0, 1.0]), radius=0.035, extent=0.034, score=1.0,
                 shells=None, cluster_id=0, num_points=100)
    with SimWorld(robot_model) as world:
        q_start = world.arm_positions()
    one_pass = GraspPipeline(robot_model)
    one_pass.target_configs = tuple(dataclasses.replace(c, retry_seed_neighbours=0)
                                    for c in pipeline.target_configs)
    with pytest.raises(UnreachableError, match='no palm orientation'):
        one_pass._hand_target(cup, q_start)
    target = pipeline._hand_target(cup, q_start)
    reachable = [c for c in target.candidates if c.reachable]
    assert reachable
    scene = pipeline.planner_for(np.asarray(target.preshape_active)).scene
    assert scene.is_valid(np.asarray(reachable[0].q_pregrasp))


def test_random_poses_without_a_grasp_pose_are_drawn_again(pipeline):
    from ar601m_grasp.pipeline.poses import GraspableCheck

    check = GraspableCheck(pipeline, 'cup')
    # The cup near the body's midline: in the reachable region and in view, but no
    # collision-free grasp pose exists there.
    assert not check(TablePose(0.27, -0.03, 0.0))
    assert check.rejected == 1 and 'no palm orientation' in check.reasons[0]
    assert check(default_pose('cup'))
    assert check.rejected == 1
    # Nearer still (bench seed 11's first draw), its lower part is below the image's edge.
    assert not check(TablePose(0.214, -0.032, -2.699))
    assert "outside the camera's view" in check.reasons[1]
    # The bottle at the view's right edge: its centre and top are beyond it, so the planner
    # would not know of its top (a bench trial's fingers hit it there).
    bottle = GraspableCheck(pipeline, 'bottle')
    assert not bottle(TablePose(0.359, -0.536, 2.819))
    assert "outside the camera's view" in bottle.reasons[0]
    seeded = run_trial('cup', seed=11, noise_seed=11, pipeline=pipeline)
    assert seeded.rejected_draws >= 1
    unchecked = run_trial('cup', seed=11, noise_seed=11, pipeline=pipeline, graspable=False)
    assert unchecked.rejected_draws == 0 and unchecked.pose != seeded.pose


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
    assert captured.err.startswith('error:') and captured.out == ''


def test_an_open_hand_lifts_nothing_and_the_failure_is_blamed_on_close_or_lift(
        pipeline, robot_model):
    with SimWorld(robot_model) as world:
        world.place_object('bottle', default_pose('bottle'))
        points = capture_cloud_base(world, np.random.default_rng(0))
        plan = pipeline.plan(points, world.arm_positions())
        open_plan = dataclasses.replace(plan, close_active=plan.preshape_active)
        outcome = pipeline.execute_in_sim(world, open_plan)
    assert not outcome.success
    assert outcome.failed_stage in ('close', 'lift')
    assert outcome.object_rise < LiftCriterion().min_lift <= outcome.palm_rise + 1e-3
    assert outcome.pushed <= pipeline.config.push_tolerance


def test_the_planners_of_the_latest_hand_shapes_are_kept(robot_model):
    from ar601m_grasp.planning.planner import MAX_HAND_SHAPES

    pipeline = GraspPipeline(robot_model)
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
