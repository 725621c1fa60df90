"""The reachable region's reach test (sim.reachability) against the table, its notion of an
object's centre, and the pipeline's last hand-target try for a low handle far out."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from ar601m_grasp.scene import TableConfig
from ar601m_grasp.sim.config import RegionConfig
from ar601m_grasp.sim.objects import object_info, object_urdf_path
from ar601m_grasp.sim.reachability import (
    SIDE,
    TOP,
    TOP_APPROACH_LEANS,
    GraspFinder,
    GraspSpec,
    grasp_frames,
    grasp_spec,
)

# A side grasp of a short round object, B 0.080 m above the table: the cup's point before the
# region checked the table (the hand, pinky down, then reaches below the table top).
LOW_B = 0.080  # [m]
# How far a second table is lowered, the same B kept in space: nothing else changes [m].
TABLE_DROP = 0.20


@pytest.fixture(scope='module')
def region_config():
    return RegionConfig(workspace_samples=50_000)


def test_the_reach_test_rejects_a_pose_whose_only_reach_is_through_the_table(robot_model,
                                                                            region_config):
    table = TableConfig()
    low = TableConfig(top_z=table.top_z - TABLE_DROP)
    at_table = GraspSpec(SIDE, (0.0, 0.0, LOW_B), yaw_period=0.0)
    lowered = GraspSpec(SIDE, (0.0, 0.0, LOW_B + TABLE_DROP), yaw_period=0.0)
    # The same palm poses in space: one table 0.08 m below B, the other 0.28 m.
    frames = grasp_frames(at_table, 0.30, -0.20, 0.0, top_z=table.top_z, yaw_step=0.5,
                          shoulder=np.zeros(3))
    again = grasp_frames(lowered, 0.30, -0.20, 0.0, top_z=low.top_z, yaw_step=0.5,
                         shoulder=np.zeros(3))
    np.testing.assert_allclose(np.array(frames), np.array(again), atol=1e-12)
    clear = GraspFinder(robot_model, lowered, low, region_config).find(0.30, -0.20, 0.0)
    assert clear is not None  # the arm reaches there: only the table is in the way
    assert GraspFinder(robot_model, at_table, table, region_config).find(0.30, -0.20,
                                                                         0.0) is None


def test_the_ladle_is_reached_at_its_mass_centre_on_its_handle():
    info = object_info('ladle')
    link = ET.parse(object_urdf_path('ladle')).getroot().find('link')
    mass_centre = np.array(link.find('inertial/origin').get('xyz').split(), dtype=float)
    spec = grasp_spec(info)
    assert spec.kind == TOP
    assert spec.point[0] == pytest.approx(mass_centre[0], abs=1e-3)
    assert spec.point[1] == pytest.approx(0.0)
    # On the handle's axis (the URDF's handle cylinder), not at the mass centre's own height
    # (0.0315 m, below the handle's underside).
    handle = [c for c in link.findall('collision') if c.get('name') == 'handle']
    assert handle, 'the ladle URDF names its handle collision'
    origin = np.array(handle[0].find('origin').get('xyz').split(), dtype=float)
    pitch = float(handle[0].find('origin').get('rpy').split()[1])
    direction = np.array([math.sin(pitch), 0.0, math.cos(pitch)])  # the cylinder's z, pitched
    offset = np.asarray(spec.point) - origin
    assert np.linalg.norm(offset - (offset @ direction) * direction) < 1e-3


def test_top_grasps_lean_about_the_handle():
    spec = grasp_spec(object_info('ladle'))
    frames = grasp_frames(spec, 0.40, -0.25, 0.0, top_z=-0.13, yaw_step=0.5,
                          shoulder=np.zeros(3))
    assert len(frames) == 2 * len(TOP_APPROACH_LEANS)
    approach = np.array([f[:3, 2] for f in frames])
    leans = np.degrees(np.arccos(-approach[:, 2]))
    np.testing.assert_allclose(sorted(set(np.round(leans, 6))),
                               sorted({abs(math.degrees(a)) for a in TOP_APPROACH_LEANS}))
    # Every lean keeps the approach across the handle (here along x).
    np.testing.assert_allclose(approach[:, 0], 0.0, atol=1e-12)


def test_side_grasps_try_the_rim_after_the_top_clearance():
    spec = grasp_spec(object_info('cup'))
    heights = [p[2] for p in spec.points]
    assert heights[0] < heights[1] < object_info('cup').height
    frames = grasp_frames(spec, 0.30, -0.20, 0.0, top_z=0.0, yaw_step=math.pi / 2,
                          shoulder=np.zeros(3))
    z = [f[2, 3] for f in frames]
    assert z == sorted(z)  # the lower point's frames first
