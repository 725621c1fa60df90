"""The five object URDFs, their generator, the loader's validation and resting in PyBullet."""

import math
from pathlib import Path

import numpy as np
import pybullet
import pytest
import yourdfpy

from ar601m_grasp.errors import SimulationError
from ar601m_grasp.sim.objects import (
    OBJECT_NAMES,
    load_object,
    object_info,
    object_origin_pose,
    object_urdf_path,
    validate_object_urdf,
)

OBJECTS_DIR = Path(__file__).resolve().parent.parent / 'urdf' / 'objects'
TABLE_TOP = 0.72  # [m], OBJECTS.md
TIME_STEP = 1.0 / 240.0  # [s], PyBullet's default
REST_TIME = 2.0  # [s]
MAX_DRIFT = 0.001  # [m]
MAX_TILT = math.radians(0.5)
LADLE_MIN_CLEARANCE = 0.02  # [m] under the raised handle

# OBJECTS.md: the size (x, y, z) [m] and mass [kg] each URDF must have.
SPEC = {
    'bottle': ((0.065, 0.065, 0.205), 0.30),
    'vitamin_box': ((0.060, 0.035, 0.110), 0.10),
    'juice_box': ((0.063, 0.040, 0.105), 0.22),
    'cup': ((0.075, 0.075, 0.095), 0.012),
}
SIZE_TOLERANCE = 0.001  # [m]: polygonal walls circumscribe the true circle
PRINTED = 1e-6  # [m]: the URDFs print six significant digits


@pytest.fixture
def client():
    client_id = pybullet.connect(pybullet.DIRECT)
    pybullet.setGravity(0.0, 0.0, -9.81, physicsClientId=client_id)
    pybullet.setTimeStep(TIME_STEP, physicsClientId=client_id)
    yield client_id
    pybullet.disconnect(physicsClientId=client_id)


def _table(client_id: int) -> int:
    half = (0.4, 0.6, TABLE_TOP / 2)
    shape = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half,
                                          physicsClientId=client_id)
    return pybullet.createMultiBody(0.0, shape, basePosition=(0.5, 0.0, TABLE_TOP / 2),
                                    physicsClientId=client_id)


def _matrix(position, quaternion_xyzw) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3] = np.reshape(pybullet.getMatrixFromQuaternion(quaternion_xyzw), (3, 3))
    transform[:3, 3] = position
    return transform


def test_generated_urdfs_equal_committed(generator):
    generated = generator.generate()
    assert sorted(generated) == sorted(f'{name}.urdf' for name in OBJECT_NAMES)
    for file_name, text in generated.items():
        assert (OBJECTS_DIR / file_name).read_text() == text, (
            f'{file_name} is stale: run python urdf/objects/generate.py')


def _sample_points(generator, primitive, count: int, rng: np.random.Generator) -> np.ndarray:
    """Points (count, 3) uniform inside a primitive, in the link frame."""
    if primitive.kind == 'box':
        local = (rng.random((count, 3)) - 0.5) * np.asarray(primitive.size)
    elif primitive.kind == 'cylinder':
        radius, length = primitive.size
        r = radius * np.sqrt(rng.random(count))
        angle = rng.random(count) * 2.0 * math.pi
        local = np.column_stack([r * np.cos(angle), r * np.sin(angle),
                                 (rng.random(count) - 0.5) * length])
    else:
        direction = rng.normal(size=(count, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        local = direction * primitive.size[0] * rng.random((count, 1)) ** (1.0 / 3.0)
    rotation = generator.rotation_from_rpy(primitive.rpy)
    return local @ rotation.T + np.asarray(primitive.xyz)


def test_compound_inertia_matches_sampled_mass(generator):
    rng = np.random.default_rng(3)
    kinds = [('box', (0.05, 0.02, 0.11)), ('cylinder', (0.03, 0.2)), ('sphere', (0.04,)),
             ('box', (0.01, 0.08, 0.03)), ('cylinder', (0.01, 0.05))]
    elements = [
        generator.MassElement(
            generator.Primitive(kind, size, tuple(rng.uniform(-0.1, 0.1, 3)),
                                tuple(rng.uniform(-math.pi, math.pi, 3))),
            float(rng.uniform(0.05, 0.5)))
        for kind, size in kinds]
    result = generator.compound_inertia(elements)
    count = 40000
    points = np.vstack([_sample_points(generator, e.primitive, count, rng) for e in elements])
    weights = np.repeat([e.mass / count for e in elements], count)
    com = weights @ points / weights.sum()
    offsets = points - com
    sampled = (np.eye(3) * (weights @ np.sum(offsets**2, axis=1))
               - (offsets * weights[:, None]).T @ offsets)
    assert result.mass == pytest.approx(sum(e.mass for e in elements))
    np.testing.assert_allclose(result.com, com, atol=1e-3)
    scale = np.abs(sampled).max()
    np.testing.assert_allclose(result.tensor, sampled, atol=0.02 * scale)


@pytest.mark.parametrize('name', OBJECT_NAMES)
def test_object_info_follows_the_spec(name):
    info = object_info(name)
    assert info.path == object_urdf_path(name)
    assert info.name == name
    assert info.bbox_min[2] == pytest.approx(0.0, abs=PRINTED), 'origin must be at the bottom'
    assert abs(info.bbox_min[0] + info.bbox_max[0]) < SIZE_TOLERANCE or name == 'ladle'
    if name in SPEC:
        size, mass = SPEC[name]
        np.testing.assert_allclose(info.size, size, atol=SIZE_TOLERANCE)
        assert info.height == pytest.approx(size[2], abs=PRINTED)
        assert info.mass == pytest.approx(mass)
    else:  # ladle: bowl 0.085 across, handle 0.26 long along +x
        assert info.mass == pytest.approx(0.15)
        assert info.size[1] == pytest.approx(0.085, abs=SIZE_TOLERANCE)
        assert info.bbox_max[0] > 0.26


@pytest.mark.parametrize('name', OBJECT_NAMES)
def test_pybullet_reads_mass_inertia_and_friction(client, name):
    body = load_object(client, name, position=(0.0, 0.0, 1.0))
    dynamics = pybullet.getDynamicsInfo(body, -1, physicsClientId=client)
    link = yourdfpy.URDF.load(str(object_urdf_path(name)), build_scene_graph=False,
                              load_meshes=False).robot.links[0]
    assert dynamics[0] == pytest.approx(link.inertial.mass)
    # PyBullet diagonalises the tensor (rotating the inertial frame) when it has products.
    np.testing.assert_allclose(np.sort(dynamics[2]), np.linalg.eigvalsh(link.inertial.inertia),
                               rtol=1e-4)
    assert 0.5 <= dynamics[1] <= 0.8, 'lateral friction, plastic/cardboard on rubber'
    assert dynamics[6] > 0.0 and dynamics[7] > 0.0, 'rolling and spinning friction'


@pytest.mark.parametrize('name', OBJECT_NAMES)
def test_object_rests_stably_on_the_table(client, name):
    table = _table(client)
    placed = np.array([0.45, -0.1, TABLE_TOP])
    yaw = 0.3
    body = load_object(client, name, position=placed, yaw=yaw)
    start, quaternion = object_origin_pose(client, body)
    np.testing.assert_allclose(start, placed, atol=1e-9)
    assert pybullet.getEulerFromQuaternion(quaternion)[2] == pytest.approx(yaw)
    for _ in range(round(REST_TIME / TIME_STEP)):
        pybullet.stepSimulation(physicsClientId=client)
    position, orientation = object_origin_pose(client, body)
    assert np.linalg.norm(position - placed) < MAX_DRIFT
    turned = 2.0 * math.acos(min(1.0, abs(float(np.dot(orientation, quaternion)))))
    assert turned < MAX_TILT
    if name == 'ladle':
        _check_ladle_rests_on_bowl_and_hook(client, table, body)


def _check_ladle_rests_on_bowl_and_hook(client: int, table: int, body: int) -> None:
    T_world_ladle = _matrix(*object_origin_pose(client, body))
    link = yourdfpy.URDF.load(str(object_urdf_path('ladle')), build_scene_graph=False,
                              load_meshes=False).robot.links[0]
    geometry = {collision.name: collision for collision in link.collisions}
    handle = geometry['handle']
    bowl_radius = object_info('ladle').size[1] / 2
    hook_x = geometry['hook'].origin[0, 3]
    # The table touches the ladle under the bowl and under the hook, and nowhere between.
    contacts = pybullet.getContactPoints(bodyA=body, bodyB=table, physicsClientId=client)
    T_ladle_world = np.linalg.inv(T_world_ladle)
    contact_x = [(T_ladle_world @ np.append(c[5], 1.0))[0] for c in contacts]
    assert any(abs(x) < bowl_radius for x in contact_x)
    assert any(abs(x - hook_x) < 2 * geometry['hook'].geometry.cylinder.radius
               for x in contact_x)
    assert all(abs(x) < bowl_radius or x > hook_x - 0.02 for x in contact_x)
    # The handle between the bowl's rim and the hook stays clear of the table.
    length, radius = handle.geometry.cylinder.length, handle.geometry.cylinder.radius
    along = np.linspace(-length / 2, length / 2, 200)
    points_handle = np.column_stack(
        [np.zeros_like(along), np.zeros_like(along), along, np.ones_like(along)])
    axis_link = points_handle @ handle.origin.T
    axis_world = axis_link @ T_world_ladle.T
    raised = (axis_link[:, 0] > bowl_radius) & (axis_link[:, 0] < hook_x - 0.02)
    assert raised.sum() > 100
    clearance = axis_world[raised, 2] - radius - TABLE_TOP
    assert clearance.min() >= LADLE_MIN_CLEARANCE


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(SimulationError) as error:
        object_urdf_path('spoon')
    for name in OBJECT_NAMES:
        assert name in str(error.value)


def _write(tmp_path: Path, text: str, name: str = 'object.urdf') -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


LINK = """<link name="{name}">
  <inertial><mass value="{mass}"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0"
    izz="1e-4"/></inertial>
  <collision><origin xyz="0 0 0.05"/><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
</link>"""


def test_malformed_urdf_is_rejected(tmp_path):
    path = _write(tmp_path, '<robot name="broken"><link name="a"><inertial>')
    with pytest.raises(SimulationError, match='not well-formed XML'):
        validate_object_urdf(path)


def test_two_joined_links_are_rejected(tmp_path):
    path = _write(tmp_path, '<robot name="two">' + LINK.format(name='a', mass=0.1)
                  + LINK.format(name='b', mass=0.1)
                  + '<joint name="glue" type="fixed"><parent link="a"/><child link="b"/>'
                  '</joint></robot>')
    with pytest.raises(SimulationError) as error:
        validate_object_urdf(path)
    message = str(error.value)
    assert '2 link(s) (a, b)' in message and '1 joint(s) (glue)' in message
    assert 'exactly one link and no joints' in message


def test_massless_link_is_rejected(tmp_path):
    path = _write(tmp_path, '<robot name="ghost">' + LINK.format(name='a', mass=0.0)
                  + '</robot>')
    with pytest.raises(SimulationError, match='mass > 0'):
        validate_object_urdf(path)


def test_non_physical_inertia_is_rejected(tmp_path):
    text = LINK.format(name='a', mass=0.1).replace('izz="1e-4"', 'izz="5e-4"')
    with pytest.raises(SimulationError, match='non-physical inertia'):
        validate_object_urdf(_write(tmp_path, f'<robot name="odd">{text}</robot>'))


def test_link_without_collision_is_rejected(tmp_path):
    text = LINK.format(name='a', mass=0.1).split('<collision>')[0] + '</link>'
    with pytest.raises(SimulationError, match='no <collision>'):
        validate_object_urdf(_write(tmp_path, f'<robot name="air">{text}</robot>'))


def test_missing_file_is_rejected(tmp_path):
    with pytest.raises(SimulationError, match='does not exist'):
        validate_object_urdf(tmp_path / 'nothing.urdf')


def test_user_mesh_object_loads_and_rests(client, tmp_path):
    """A user's object: one link whose collision is a (scaled) mesh, not a shipped file."""
    corners = [(x, y, z) for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (0.0, 1.0)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    (tmp_path / 'block.obj').write_text(
        ''.join(f'v {x} {y} {z}\n' for x, y, z in corners)
        + ''.join(f'f {" ".join(map(str, face))}\n' for face in faces))
    mesh = '<geometry><mesh filename="block.obj" scale="0.04 0.06 0.12"/></geometry>'
    path = _write(tmp_path, f"""<robot name="block"><link name="block">
  <inertial><origin xyz="0 0 0.06"/><mass value="0.2"/>
    <inertia ixx="3e-4" ixy="0" ixz="0" iyy="2.7e-4" iyz="0" izz="8.7e-5"/></inertial>
  <visual>{mesh}</visual><collision>{mesh}</collision></link></robot>""")
    assert object_urdf_path(str(path)) == path
    info = validate_object_urdf(path)
    np.testing.assert_allclose(info.size, (0.04, 0.06, 0.12), atol=1e-9)
    assert info.height == pytest.approx(0.12)
    _table(client)
    body = load_object(client, path, position=(0.4, 0.0, TABLE_TOP))
    for _ in range(round(REST_TIME / TIME_STEP)):
        pybullet.stepSimulation(physicsClientId=client)
    position, _ = object_origin_pose(client, body)
    # PyBullet pads a convex mesh with a 1 mm collision margin, hence the looser tolerance.
    assert np.linalg.norm(position - (0.4, 0.0, TABLE_TOP)) < 2.0 * MAX_DRIFT
