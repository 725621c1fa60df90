"""detect_handles on the simulated Kinect's noisy clouds of the five objects in PyBullet (issue 4).

One SimWorld serves the module. Each case places one object (and lets it settle), renders one
frame of the head Kinect with its noise model on (a seeded Generator), moves the organised
cloud from the optical frame into base_link with the simulator's camera pose (which must be
the URDF's), and runs detect_handles with its one default configuration. The truth comes
from the object's settled pose and the dimensions the object URDF generator
(urdf/objects/generate.py) builds it from.

Bounds (issue 4): a cylinder handle's radius within 2 mm of the truth, its centre within 3 mm
of the true axis line, its axis within 2 deg; a box's handle is its oriented box, as wide as
the box's smaller horizontal side within 3 mm, with a vertical axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.perception import Handle, HandleDetectorConfig, detect_handles
from ar601m_grasp.robot.model import AR601M_CAMERA_FRAME
from ar601m_grasp.sim.kinect import SimulatedKinect, project
from ar601m_grasp.sim.objects import OBJECT_NAMES, ObjectInfo, object_info
from ar601m_grasp.sim.placement import TablePose, check_on_table, default_pose
from ar601m_grasp.sim.world import SimWorld

# Issue 4's accuracy bounds.
RADIUS_TOLERANCE = 0.002  # [m]
CENTRE_TOLERANCE = 0.003  # [m] from the true axis line
AXIS_TOLERANCE_DEG = 2.0
BOX_WIDTH_TOLERANCE = 0.003  # [m]
# A handle whose centre lies this far outside the object's bounding box is somewhere else.
NEAR_OBJECT_MARGIN = 0.01  # [m]
# The simulator's camera pose against the URDF's forward kinematics (PyBullet keeps link
# poses in float32-ish precision: ~4e-8 measured).
CAMERA_POSE_TOLERANCE = 1e-6
# The table top in front of the right shoulder that the head camera sees whole (the image's
# footprint on the top spans x 0.09-1.12 m; its near edge runs from (0.31, 0.25) to
# (0.09, -0.35), its right edge from there to (0.74, -0.85)); random poses are drawn here and
# each object's bounding box is also checked to project inside the image.
VIEW_X = (0.28, 0.50)  # [m] base_link
VIEW_Y = (-0.32, 0.0)  # [m] base_link
VIEW_MARGIN_PX = 10.0
POSE_DRAWS = 100
POSE_SEED = 4
NOISE_SEED = 40
POSES = ('default', 'random-1', 'random-2')
CYLINDER_OBJECTS = ('bottle', 'cup', 'ladle')
OBJECT_TOP_TOLERANCE = 0.015  # [m] the top's points seen below it: noise, the cap's edge
BOX_OBJECTS = ('vitamin_box', 'juice_box')
# Least points with a return that a frame of the table must have (the view is not empty).
MIN_TABLE_POINTS = 10_000

_Z = np.array([0.0, 0.0, 1.0])

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def world(robot_model):
    with SimWorld(robot_model) as sim:
        yield sim


@pytest.fixture(scope='module')
def kinect():
    return SimulatedKinect()


@pytest.fixture(scope='module')
def config():
    return HandleDetectorConfig()


# --- ground truth ----------------------------------------------------------------------------

@dataclass(frozen=True)
class TrueHandle:
    """A handle's truth in base_link: its axis from point (3,) [m] along axis (3,) unit for
    length [m], its radius [m] changing linearly from radius_start to radius_end over it."""

    point: np.ndarray
    axis: np.ndarray
    length: float
    radius_start: float
    radius_end: float

    def along(self, position: np.ndarray) -> float:
        """Position's coordinate along the axis from point [m]."""
        return float((position - self.point) @ self.axis)

    def off_axis(self, position: np.ndarray) -> float:
        """Position's distance from the axis line [m]."""
        d = position - self.point
        return float(np.linalg.norm(d - (d @ self.axis) * self.axis))

    def radius_at(self, along: float) -> float:
        """The surface's radius [m] at a coordinate along the axis [m]."""
        return self.radius_start + (self.radius_end - self.radius_start) * along / self.length


def _primitive(model, name: str):
    return next(p for p in model.visuals if p.name == name)


def _cylinder_axis(generator, primitive) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A cylinder primitive's start point (3,) and axis (3,) in its object's frame, its
    length and radius [m]."""
    radius, length = primitive.size
    axis = generator.rotation_from_rpy(primitive.rpy) @ _Z
    return np.asarray(primitive.xyz) - axis * length / 2, axis, length, radius


def true_handle(generator, name: str, T_base_object: np.ndarray) -> TrueHandle:
    """The handle of a round object as the generator builds it, posed by T_base_object."""
    if name == 'bottle':  # the body cylinder, below the shoulder
        point, axis, length, radius = _cylinder_axis(
            generator, _primitive(generator.bottle(), 'body'))
        radius_start = radius_end = radius
    elif name == 'ladle':  # the sloping handle cylinder
        point, axis, length, radius = _cylinder_axis(
            generator, _primitive(generator.ladle(), 'handle'))
        radius_start = radius_end = radius
    elif name == 'cup':  # the truncated cone's outer surface
        point, axis, length = np.zeros(3), _Z, generator.CUP_HEIGHT
        radius_start, radius_end = generator.CUP_BOTTOM_RADIUS, generator.CUP_TOP_RADIUS
    else:
        raise ValueError(f'no true handle for {name!r}')
    rotation, position = T_base_object[:3, :3], T_base_object[:3, 3]
    return TrueHandle(rotation @ point + position, rotation @ axis, float(length),
                      float(radius_start), float(radius_end))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle [deg] between two lines' directions (sign-free)."""
    cosine = abs(float(a @ b)) / float(np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(min(1.0, cosine)))


def _bbox_corners(info: ObjectInfo, T_base_object: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) [m] in base_link of the object's bounding box."""
    low, high = np.asarray(info.bbox_min), np.asarray(info.bbox_max)
    corners = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1])
                        for z in (low[2], high[2])])
    return corners @ T_base_object[:3, :3].T + T_base_object[:3, 3]


def _near_object(handle: Handle, info: ObjectInfo, T_base_object: np.ndarray) -> bool:
    corners = _bbox_corners(info, T_base_object)
    low = corners.min(axis=0) - NEAR_OBJECT_MARGIN
    high = corners.max(axis=0) + NEAR_OBJECT_MARGIN
    return bool(np.all((handle.center >= low) & (handle.center <= high)))


# --- scene -----------------------------------------------------------------------------------

def camera_in_base(world: SimWorld) -> np.ndarray:
    """T_base_optical (4, 4) of the head Kinect, as the simulator renders from it."""
    return world.to_base(world.camera_pose_world())


def _in_view(info: ObjectInfo, pose: TablePose, world: SimWorld,
             kinect: SimulatedKinect) -> bool:
    """Whether the object's bounding box at pose projects inside the image, in range."""
    corners = _bbox_corners(info, pose.pose_in_base(world.scene.table))
    T_optical_base = np.linalg.inv(camera_in_base(world))
    optical = corners @ T_optical_base[:3, :3].T + T_optical_base[:3, 3]
    config = kinect.config
    if not np.all((optical[:, 2] > config.min_range_m) & (optical[:, 2] < config.max_range_m)):
        return False
    u, v = project(optical, kinect.intrinsics).T
    return bool(np.all((u >= VIEW_MARGIN_PX) & (u <= config.width - 1 - VIEW_MARGIN_PX)
                       & (v >= VIEW_MARGIN_PX) & (v <= config.height - 1 - VIEW_MARGIN_PX)))


def scene_pose(name: str, pose_id: str, world: SimWorld, kinect: SimulatedKinect) -> TablePose:
    """The default pose, or a seeded random pose on the table top in the camera's view."""
    if pose_id == 'default':
        return default_pose(name)
    draw = POSES.index(pose_id)
    rng = np.random.default_rng([POSE_SEED, OBJECT_NAMES.index(name), draw])
    info = object_info(name)
    for _ in range(POSE_DRAWS):
        pose = TablePose(rng.uniform(*VIEW_X), rng.uniform(*VIEW_Y), rng.uniform(-math.pi,
                                                                               math.pi))
        try:
            check_on_table(info, pose, world.scene.table)
        except InvalidInputError:
            continue
        if _in_view(info, pose, world, kinect):
            return pose
    raise AssertionError(f'no pose of {name} in {POSE_DRAWS} draws lies on the table in view')


def capture_in_base(world: SimWorld, kinect: SimulatedKinect, seed: list[int]) -> np.ndarray:
    """One noisy Kinect frame as an organised cloud (H, W, 3) [m] in base_link."""
    assert kinect.config.noise, 'the accuracy is to be shown on noisy clouds'
    _, cloud_optical = kinect.capture(world.client, world.camera_pose_world(),
                                      np.random.default_rng(seed))
    T_base_optical = camera_in_base(world)
    return cloud_optical.astype(np.float64) @ T_base_optical[:3, :3].T + T_base_optical[:3, 3]


def detect_on_table(name: str, pose_id: str, world: SimWorld, kinect: SimulatedKinect,
                    config: HandleDetectorConfig):
    """Place name at its pose, let it settle, detect: (handles, T_base_object, info)."""
    pose = scene_pose(name, pose_id, world, kinect)
    world.reset_robot()
    info = world.place_object(name, pose)
    T_base_object = world.object_pose()
    cloud = capture_in_base(world, kinect,
                            [NOISE_SEED, OBJECT_NAMES.index(name), POSES.index(pose_id)])
    return detect_handles(cloud, config), T_base_object, info


def _describe(handles: list[Handle]) -> str:
    return '; '.join(f'{h.kind} c={np.round(h.center, 4).tolist()} '
                     f'a={np.round(h.axis, 3).tolist()} r={h.radius:.4f}' for h in handles)


# --- tests -----------------------------------------------------------------------------------

def test_the_sim_camera_is_the_urdf_optical_frame(world, robot_model):
    T_sim = camera_in_base(world)
    T_urdf = robot_model.forward_kinematics(world.arm_positions(), frame=AR601M_CAMERA_FRAME)
    np.testing.assert_allclose(T_sim, T_urdf, atol=CAMERA_POSE_TOLERANCE)
    # The head camera does not move with the arm: one transform serves every frame.
    q_other = robot_model.random_arm_configuration(np.random.default_rng(POSE_SEED))
    np.testing.assert_allclose(
        robot_model.forward_kinematics(q_other, frame=AR601M_CAMERA_FRAME), T_urdf, atol=1e-12)


def test_the_table_alone_gives_no_handle(world, kinect, config):
    world.remove_object()
    world.reset_robot()
    cloud = capture_in_base(world, kinect, [NOISE_SEED, len(OBJECT_NAMES)])
    timings: dict = {}
    handles = detect_handles(cloud, config, timings=timings)
    assert timings['n_cropped'] >= MIN_TABLE_POINTS
    assert handles == [], _describe(handles)


@pytest.mark.parametrize('pose_id', POSES)
@pytest.mark.parametrize('name', CYLINDER_OBJECTS)
def test_round_handles_are_accurate_on_noisy_sim_clouds(name, pose_id, world, kinect, config,
                                                        generator):
    handles, T_base_object, info = detect_on_table(name, pose_id, world, kinect, config)
    elsewhere = [h for h in handles if not _near_object(h, info, T_base_object)]
    assert not elsewhere, f'handles away from the {name}: {_describe(elsewhere)}'
    truth = true_handle(generator, name, T_base_object)
    cylinders = [h for h in handles if h.kind == 'cylinder']
    assert cylinders, f'no cylinder handle on the {name}; found: {_describe(handles)}'
    handle = min(cylinders, key=lambda h: truth.off_axis(h.center))

    along = truth.along(handle.center)
    radius_error = handle.radius - truth.radius_at(along)
    off_axis = truth.off_axis(handle.center)
    angle = _angle_deg(handle.axis, truth.axis)
    summary = (f'{name} {pose_id}: radius {1e3 * handle.radius:.2f} mm (error '
               f'{1e3 * radius_error:+.2f}), centre {1e3 * off_axis:.2f} mm off the axis, '
               f'axis {angle:.2f} deg off')
    assert 0.0 <= along <= truth.length, f'{summary}; centre {along:.4f} m along a ' \
                                         f'{truth.length:.3f} m handle'
    assert abs(radius_error) <= RADIUS_TOLERANCE, summary
    assert off_axis <= CENTRE_TOLERANCE, summary
    assert angle <= AXIS_TOLERANCE_DEG, summary
    # An upright object's points reach its top (the planner's obstacle; the handle itself
    # is the part the fingers wrap).
    if name in ('bottle', 'cup'):
        top = (T_base_object @ np.array([0.0, 0.0, info.bbox_max[2], 1.0]))[2]
        ends = [handle.center[2] + along * handle.axis[2] for along in handle.object_span]
        assert -OBJECT_TOP_TOLERANCE <= max(ends) - top <= 0.005, \
            f'{summary}; object points end {1e3 * (max(ends) - top):+.1f} mm from its top'
    # What stands out of the handle's cylinder beyond its ends, boxed for the planner: the
    # ladle's bowl, below the handle's top (where the palm goes); nothing on the others.
    parts = handle.object_parts
    if name != 'ladle':
        assert parts == (), f'{summary}; parts {[p.center.tolist() for p in parts]}'
        return
    bowl_centre = (T_base_object @ np.array([0.0, 0.0, 0.02, 1.0]))[:3]
    assert any(np.all(np.abs((bowl_centre - p.center) @ p.rotation) <= p.size / 2)
               for p in parts), f'{summary}; no part holds the bowl centre {bowl_centre}'
    for part in parts:
        top = part.center[2] + 0.5 * np.abs(part.rotation[2]) @ part.size
        assert top <= handle.center[2] + handle.radius, \
            f'{summary}; a part reaches {1e3 * (top - handle.center[2]):.1f} mm above the axis'


@pytest.mark.parametrize('pose_id', POSES)
@pytest.mark.parametrize('name', BOX_OBJECTS)
def test_boxes_give_their_oriented_box_handle(name, pose_id, world, kinect, config, generator):
    handles, T_base_object, info = detect_on_table(name, pose_id, world, kinect, config)
    elsewhere = [h for h in handles if not _near_object(h, info, T_base_object)]
    assert not elsewhere, f'handles away from the {name}: {_describe(elsewhere)}'
    boxes = [h for h in handles if h.kind == 'box']
    assert len(boxes) == 1 and len(handles) == 1, \
        f'the {name} should give one box handle; found: {_describe(handles)}'
    handle = boxes[0]
    size = np.asarray(getattr(generator, f'{name.upper()}_SIZE'))  # (x, y, z) in its frame
    rotation = T_base_object[:3, :3]
    short = int(np.argmin(size[:2]))
    centre = T_base_object[:3, 3] + rotation[:, 2] * size[2] / 2

    width_error = handle.diameter - size[short]
    centre_error = float(np.linalg.norm(handle.center - centre))
    axis_angle = _angle_deg(handle.axis, rotation[:, 2])
    across_angle = _angle_deg(handle.box_rotation[:, 1], rotation[:, short])
    summary = (f'{name} {pose_id}: width {1e3 * handle.diameter:.2f} mm (error '
               f'{1e3 * width_error:+.2f}), centre {1e3 * centre_error:.2f} mm off, axis '
               f'{axis_angle:.2f} deg, short side {across_angle:.2f} deg off')
    assert abs(width_error) <= BOX_WIDTH_TOLERANCE, summary
    assert axis_angle <= AXIS_TOLERANCE_DEG, summary
    assert centre_error <= CENTRE_TOLERANCE, summary
    # The fingers close across the short side: turned by the angle, the box's corners move
    # across the grip by half the long side times its sine, held to the width tolerance.
    long_half = float(size[1 - short]) / 2
    assert across_angle <= math.degrees(math.asin(BOX_WIDTH_TOLERANCE / long_half)), summary
