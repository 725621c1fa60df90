"""The novel-object set (issue 16): generated as committed, one rigid body each, documented as
built (docs/objects.md), resting at its default poses, and seen by the handle detector."""

import importlib.util
import math
import re
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pybullet
import pytest

from ar601m_grasp.errors import SimulationError
from ar601m_grasp.perception import detect_handles
from ar601m_grasp.sim.config import PhysicalTableConfig, RegionConfig
from ar601m_grasp.sim.kinect import KinectConfig, SimulatedKinect, project
from ar601m_grasp.sim.objects import (
    NOVEL_OBJECT_NAMES,
    OBJECT_NAMES,
    SHIPPED_OBJECT_NAMES,
    load_object,
    object_info,
    object_urdf_path,
)
from ar601m_grasp.sim.placement import DEFAULT_POSES, check_on_table
from ar601m_grasp.sim.reachability import reachable_region
from ar601m_grasp.sim.robot import capture_cloud_base
from ar601m_grasp.sim.scene import SceneRequest, reset_scene
from ar601m_grasp.sim.world import SimWorld

# The one novel object whose reachable region is empty (see the default-pose test).
UNREACHABLE_FLAT_ON_THE_TABLE = 'thin_rod'

ROOT = Path(__file__).resolve().parent.parent
NOVEL_DIR = ROOT / 'urdf' / 'objects' / 'novel'
DOC = ROOT / 'docs' / 'objects.md'
PICTURES = ROOT / 'docs' / 'objects'
PAPER_FIVE = ('bottle', 'vitamin_box', 'juice_box', 'ladle', 'cup')
# The brief's bounds: a picture's size, and rest at the default pose.
MAX_PICTURE_BYTES = 60 * 1024
REST_TIME = 1.0  # [s]
MAX_DRIFT = 0.005  # [m]
MAX_TILT_DEG = 3.0
# docs/objects.md prints sizes to 1 mm, masses to 1 g, mass centres to 0.1 mm.
SIZE_TOLERANCE = 0.0005 + 1e-9  # [m]
MASS_TOLERANCE = 0.0005 + 1e-9  # [kg]
COM_TOLERANCE = 0.00005 + 1e-9  # [m]
# A re-rendered picture may differ from the committed one by float round-off of the raster.
PICTURE_MEAN_DIFFERENCE = 2.0  # [grey levels of 255]
# Detector smoke test: radius bounds that hold with a margin (issue 4's bound is 2 mm on
# the paper's objects with noise; here noise-free, polygonal walls).
CAN_RADIUS_TOLERANCE = 0.003  # [m]
CARTON_WIDTH_TOLERANCE = 0.003  # [m]
VERTICAL_TOLERANCE_DEG = 3.0
NEAR_OBJECT_MARGIN = 0.01  # [m] a handle's centre lies in the object's box grown by this
CANS = {'slim_can': 0.025, 'soda_can': 0.033, 'food_tin': 0.045}  # radius [m]
CARTONS = {'small_carton': 0.028, 'medium_carton': 0.055, 'large_carton': 0.060}  # narrow [m]


def _load_by_path(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope='module')
def novel_generator():
    return _load_by_path('novel_object_generator', NOVEL_DIR.parent / 'generate_novel.py')


@pytest.fixture(scope='module')
def doc_rows() -> dict[str, list[str]]:
    """docs/objects.md's novel-set table: name -> its cells."""
    rows = {}
    for line in DOC.read_text().splitlines():
        match = re.match(r'\|\s*`(\w+)`\s*\|', line)
        if match and match.group(1) in NOVEL_OBJECT_NAMES and match.group(1) not in rows:
            cells = [cell.strip() for cell in line.strip().strip('|').split('|')]
            if len(cells) == 8:
                rows[match.group(1)] = cells
    return rows


def _numbers(text: str) -> list[float]:
    return [float(value) for value in re.findall(r'-?\d+(?:\.\d+)?', text)]


# --- the set and its generator ---------------------------------------------------------------

def test_the_sets_are_the_generators_and_the_papers_is_unchanged(novel_generator):
    assert OBJECT_NAMES == PAPER_FIVE
    assert tuple(novel_generator.BUILDERS) == NOVEL_OBJECT_NAMES
    assert len(NOVEL_OBJECT_NAMES) >= 12
    assert not set(NOVEL_OBJECT_NAMES) & set(OBJECT_NAMES)
    assert SHIPPED_OBJECT_NAMES == OBJECT_NAMES + NOVEL_OBJECT_NAMES


def test_generated_novel_urdfs_equal_committed(novel_generator):
    generated = novel_generator.generate()
    assert sorted(generated) == sorted(f'{name}.urdf' for name in NOVEL_OBJECT_NAMES)
    assert sorted(path.name for path in NOVEL_DIR.glob('*.urdf')) == sorted(generated)
    for file_name, text in generated.items():
        assert (NOVEL_DIR / file_name).read_text() == text, (
            f'{file_name} is stale: run python urdf/objects/generate_novel.py')


def test_a_bottle_with_more_water_than_its_body_holds_is_refused(novel_generator):
    with pytest.raises(ValueError, match='more than the body'):
        novel_generator.liquid_bottle('flood', novel_generator.NARROW_BOTTLE, water=5.0,
                                      shell=0.2, friction=0.6, rgba=(1, 1, 1, 1),
                                      material='glass')


@pytest.mark.parametrize('name', NOVEL_OBJECT_NAMES)
def test_novel_object_is_one_rigid_body_found_by_name(name):
    info = object_info(name)
    assert info.name == name
    assert info.path.resolve() == (NOVEL_DIR / f'{name}.urdf').resolve()
    assert object_urdf_path(name) == info.path
    assert info.bbox_min[2] == pytest.approx(0.0, abs=1e-6), 'origin at the bottom'
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = load_object(client, name, position=(0.0, 0.0, 1.0))
        assert pybullet.getNumJoints(body, physicsClientId=client) == 0
        dynamics = pybullet.getDynamicsInfo(body, -1, physicsClientId=client)
    finally:
        pybullet.disconnect(physicsClientId=client)
    assert dynamics[0] == pytest.approx(info.mass)
    assert 0.4 <= dynamics[1] <= 0.8, 'lateral friction on rubber: metal to cardboard'
    assert dynamics[6] > 0.0 and dynamics[7] > 0.0, 'rolling and spinning friction'


def test_unknown_name_lists_both_sets():
    with pytest.raises(SimulationError) as error:
        object_urdf_path('teapot')
    for name in SHIPPED_OBJECT_NAMES:
        assert name in str(error.value)


# --- docs/objects.md -------------------------------------------------------------------------

@pytest.mark.parametrize('name', NOVEL_OBJECT_NAMES)
def test_docs_table_says_what_the_urdf_is(name, doc_rows):
    assert name in doc_rows, f'docs/objects.md has no row for {name}'
    _, _, size, mass, friction, centre, _, picture = doc_rows[name]
    info = object_info(name)
    np.testing.assert_allclose(np.array(_numbers(size)) / 1e3, info.size, atol=SIZE_TOLERANCE)
    assert float(mass) == pytest.approx(info.mass, abs=MASS_TOLERANCE)
    link = ElementTree.parse(info.path).getroot().find('link')
    assert float(friction) == float(link.find('contact/lateral_friction').get('value'))
    com = [float(value) for value in link.find('inertial/origin').get('xyz').split()]
    np.testing.assert_allclose(np.array(_numbers(centre)) / 1e3, com, atol=COM_TOLERANCE)
    assert picture == f'![{name}](objects/{name}.png)'
    path = PICTURES / f'{name}.png'
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert path.stat().st_size < MAX_PICTURE_BYTES


def test_a_picture_is_what_the_render_script_draws():
    from PIL import Image

    script = _load_by_path('render_objects', ROOT / 'scripts' / 'render_objects.py')
    name = 'mug'
    drawn = script.render(name).astype(float)
    committed = np.asarray(Image.open(PICTURES / f'{name}.png').convert('RGB'), dtype=float)
    assert committed.shape == drawn.shape == (*script.IMAGE_SIZE[::-1], 3)
    assert np.abs(committed - drawn).mean() < PICTURE_MEAN_DIFFERENCE
    # The object is in the picture: its blue covers a good part of it.
    blue = (drawn[:, :, 2] > drawn[:, :, 0] + 40).mean()
    assert blue > 0.05


# --- in the simulated world ------------------------------------------------------------------

@pytest.fixture(scope='module')
def world(robot_model):
    with SimWorld(robot_model) as sim:
        yield sim


@pytest.mark.slow
@pytest.mark.parametrize('name', NOVEL_OBJECT_NAMES)
def test_novel_object_rests_at_its_default_pose(world, name):
    pose = DEFAULT_POSES[name]
    world.remove_object()
    world.reset_robot()
    info = world.place_object(name, pose, settle=False)
    check_on_table(info, pose, world.scene.table)
    placed = world.object_pose()
    np.testing.assert_allclose(placed, pose.pose_in_base(world.scene.table), atol=1e-6)
    world.run(REST_TIME)
    rested = world.object_pose()
    assert np.linalg.norm(rested[:3, 3] - placed[:3, 3]) < MAX_DRIFT
    tilt = math.degrees(math.acos(np.clip(rested[:3, 2] @ placed[:3, 2], -1.0, 1.0)))
    assert tilt < MAX_TILT_DEG


@pytest.mark.slow
@pytest.mark.parametrize('name', NOVEL_OBJECT_NAMES)
def test_default_pose_is_in_the_reachable_region(name):
    pose = DEFAULT_POSES[name]
    region = reachable_region(object_info(name), table=PhysicalTableConfig(),
                              config=RegionConfig())
    if name == UNREACHABLE_FLAT_ON_THE_TABLE:
        # Its centre 6 mm above the table: no open hand reaches it clear of the table (the
        # region checks the planner's table, padded 10 mm), so no pose of it is drawn.
        assert region.count == 0
        return
    assert region.contains(pose.x, pose.y, pose.yaw)


def _box_corners_in_base(info, T_base_object: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) [m] of the object's collision bounding box, in base_link."""
    low, high = np.asarray(info.bbox_min), np.asarray(info.bbox_max)
    corners = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1])
                        for z in (low[2], high[2])])
    return corners @ T_base_object[:3, :3].T + T_base_object[:3, 3]


@pytest.mark.slow
@pytest.mark.parametrize('name', NOVEL_OBJECT_NAMES)
def test_the_head_camera_sees_the_whole_object_at_its_default_pose(world, name):
    kinect = SimulatedKinect(KinectConfig(noise=False))
    corners = _box_corners_in_base(object_info(name),
                                   DEFAULT_POSES[name].pose_in_base(world.scene.table))
    T_optical_base = np.linalg.inv(world.to_base(world.camera_pose_world()))
    optical = corners @ T_optical_base[:3, :3].T + T_optical_base[:3, 3]
    config = kinect.config
    # Inside the image; not all in range: the tops of objects taller than about 0.19 m (the
    # paper's bottle too) come nearer the head Kinect than its 0.5 m minimum range.
    assert np.all(optical[:, 2] < config.max_range_m)
    u, v = project(optical, kinect.intrinsics).T
    assert np.all((u >= 0.0) & (u <= config.width - 1) & (v >= 0.0) & (v <= config.height - 1))


@pytest.mark.slow
def test_a_novel_name_alone_resets_the_scene_to_its_default_pose(world):
    placed = reset_scene(world, SceneRequest('saucepan'))
    assert placed.how == 'its default pose' and placed.pose == DEFAULT_POSES['saucepan']
    assert world.object_source == 'saucepan'


@pytest.fixture(scope='module')
def detections(world):
    """name -> (handles, T_base_object, info) from one noise-free frame at the default pose."""
    kinect = SimulatedKinect(KinectConfig(noise=False))
    found = {}
    for name in NOVEL_OBJECT_NAMES:
        world.remove_object()
        world.reset_robot()
        info = world.place_object(name, DEFAULT_POSES[name])
        handles = detect_handles(capture_cloud_base(world, None, kinect))
        found[name] = (handles, world.object_pose(), info)
    return found


def _vertical(handle) -> bool:
    return math.degrees(math.acos(min(1.0, abs(float(handle.axis[2]))))) < VERTICAL_TOLERANCE_DEG


@pytest.mark.slow
@pytest.mark.parametrize('name', NOVEL_OBJECT_NAMES)
def test_every_handle_found_lies_on_its_object(detections, name, record_property):
    handles, T_base_object, info = detections[name]
    record_property('handles', [f'{h.kind} r{h.radius * 1e3:.1f}mm' for h in handles])
    corners_base = _box_corners_in_base(info, T_base_object)
    for handle in handles:
        assert np.all(handle.center >= corners_base.min(axis=0) - NEAR_OBJECT_MARGIN)
        assert np.all(handle.center <= corners_base.max(axis=0) + NEAR_OBJECT_MARGIN)


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(CANS))
def test_each_can_gives_a_vertical_cylinder_of_its_radius(detections, name):
    handles, _, _ = detections[name]
    cylinders = [h for h in handles if h.kind == 'cylinder' and _vertical(h)]
    assert cylinders, f'{name}: {[(h.kind, h.radius) for h in handles]}'
    assert cylinders[0].radius == pytest.approx(CANS[name], abs=CAN_RADIUS_TOLERANCE)


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(CARTONS))
def test_each_carton_gives_a_vertical_box_as_wide_as_its_narrow_side(detections, name):
    handles, _, _ = detections[name]
    boxes = [h for h in handles if h.kind == 'box' and _vertical(h)]
    assert boxes, f'{name}: {[(h.kind, h.radius) for h in handles]}'
    assert boxes[0].diameter == pytest.approx(CARTONS[name], abs=CARTON_WIDTH_TOLERANCE)
