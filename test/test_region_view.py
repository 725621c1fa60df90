"""The region's view test: an object's box against the head camera's frustum (issue 16: the
whole object in the camera's view), independent of perception and of the grasp search."""

import numpy as np
import pytest

from ar601m_grasp.experiments.poses import ViewCheck, camera_view
from ar601m_grasp.sim.kinect import KinectConfig, intrinsics, project
from ar601m_grasp.sim.objects import object_info
from ar601m_grasp.sim.placement import (
    DEFAULT_POSES,
    TablePose,
    box_corners_base,
    out_of_view,
)
from ar601m_grasp.sim.world import SimWorld


@pytest.fixture(scope='module')
def world(robot_model):
    with SimWorld(robot_model) as sim:
        yield sim


@pytest.fixture(scope='module')
def view(world):
    return camera_view(world)


def test_the_frustum_agrees_with_the_kinects_own_projection(view):
    # Points spread around the table in front of the robot: in_image is the Kinect's pinhole
    # projection (sim.kinect.project) inside the image, behind-the-camera points excluded.
    config = KinectConfig()
    rng = np.random.default_rng(3)
    points = rng.uniform([0.0, -0.8, -0.4], [1.2, 0.8, 0.6], size=(2000, 3))
    inside = view.in_image(points)
    optical = view.optical(points)
    ahead = optical[:, 2] > 0.0
    u, v = project(optical[ahead], intrinsics(config)).T
    expected = np.zeros(len(points), dtype=bool)
    expected[ahead] = (u >= -0.5) & (u <= config.width - 0.5) & (v >= -0.5) \
        & (v <= config.height - 0.5)
    np.testing.assert_array_equal(inside, expected)
    assert 0 < inside.sum() < len(points)  # both kinds occur
    assert not inside[~ahead].any()


def test_default_poses_are_in_view_and_a_pose_beside_the_image_is_not(world, view):
    table = world.scene.table
    for name in ('bottle', 'cup', 'ladle', 'mug', 'saucepan'):
        assert out_of_view(object_info(name), DEFAULT_POSES[name], table, view) == '', name
    # The 0.30 m hammer at the paper's spot: the upper half of its handle comes nearer the
    # head camera than its 0.5 m range (no return there): not wholly in view.
    assert 'nearer than the 0.5 m range' in out_of_view(
        object_info('hammer'), DEFAULT_POSES['hammer'], table, view)
    # The region reaches y -0.55 m at x 0.22 m, beyond the image's right edge (docs/bench.md).
    beside = TablePose(0.23, -0.55, 0.0)
    why = out_of_view(object_info('bottle'), beside, table, view)
    assert 'outside the image' in why
    corners = box_corners_base(object_info('bottle'), beside, table)
    assert not view.in_image(corners).all()


def test_the_view_check_counts_and_explains_what_it_turns_down(world, view):
    check = ViewCheck(view, 'juice_box', world.scene.table)
    assert check(DEFAULT_POSES['juice_box'])
    assert not check(TablePose(0.23, -0.55, 0.3))
    assert check.rejected == 1 and 'outside the image' in check.reasons[0]
