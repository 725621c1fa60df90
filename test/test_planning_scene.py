"""The planning scene: arm model, hand hulls, collision pairs, modes, and conservativeness against
an independent check (PyBullet with the true shapes)."""

import itertools

import coal
import numpy as np
import pinocchio as pin
import pytest
from test_planning_oracle import PybulletOracle

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.planning import (
    CollisionMode,
    PlanningScene,
    SceneConfig,
    SceneObject,
    densify,
)
from ar601m_grasp.planning import CollisionTableConfig as TableConfig
from ar601m_grasp.planning.geometry import convex_hull, outer_points

TABLE = TableConfig()
OBJECT = SceneObject.cylinder([0.3, -0.2, TABLE.top_z + 0.08], [0, 0, 1], 0.03, 0.16)


@pytest.fixture(scope='module')
def scene(robot_model):
    return PlanningScene(robot_model, SceneConfig(), target_object=OBJECT)


@pytest.fixture(scope='module')
def random_states(robot_model):
    rng = np.random.default_rng(7)
    return np.array([robot_model.random_arm_configuration(rng) for _ in range(400)])


def test_arm_model_matches_the_robot_model(scene, robot_model, random_states):
    """The 7-joint model with locked fingers puts the palm and fingertips where RobotModel does."""
    data = scene.pin_model.createData()
    frames = [robot_model.palm_frame, *(f.tip_frame for f in robot_model.fingers)]
    for q in random_states[:20]:
        pin.framesForwardKinematics(scene.pin_model, data, q)
        expected = robot_model.frame_poses(q, frames)
        for frame in frames:
            got = data.oMf[scene.pin_model.getFrameId(frame)].homogeneous
            np.testing.assert_allclose(got, expected[frame], atol=1e-9)


def test_hand_hulls_contain_the_hand_shapes(scene, robot_model):
    """Every point of every palm and finger shape lies inside one of the hulls."""
    hulls = [g for g in scene.geometry_model.geometryObjects if g.name.endswith('_hull')]
    assert {h.name for h in hulls} == {'palm_hull', 'thumb_hull'}
    full = pin.buildModelFromUrdf(str(robot_model.path))
    geometry = pin.buildGeomFromUrdf(full, str(robot_model.path), pin.GeometryType.COLLISION)
    q = pin.neutral(full)  # open hand: every finger joint at 0 (its lower limit)
    data, geometry_data = full.createData(), pin.GeometryData(geometry)
    pin.framesForwardKinematics(full, data, q)
    pin.updateGeometryPlacements(full, data, geometry, geometry_data)
    hand_joint = full.getJointId(robot_model.arm_joint_names[-1])
    T_hand = data.oMi[hand_joint]
    probe = coal.Sphere(1e-6)
    request, result = coal.CollisionRequest(), coal.CollisionResult()
    request.security_margin = 1e-5  # points on a hull's face count as inside
    rng = np.random.default_rng(3)
    hand_names = {'r_hand_link'} | {j + '_link' for j in robot_model.finger_joint_names}
    checked = 0
    for k, obj in enumerate(geometry.geometryObjects):
        if obj.name.removesuffix('_0') not in hand_names:
            continue
        T_local = T_hand.actInv(geometry_data.oMg[k])
        corners = outer_points(obj.geometry)
        # Points on and inside the shape's bounding polytope, shrunk onto the shape itself.
        weights = rng.dirichlet(np.ones(len(corners)), size=50)
        points = np.vstack([corners, weights @ corners])
        if type(obj.geometry).__name__ == 'Cylinder':
            radial = np.linalg.norm(points[:, :2], axis=1, keepdims=True)
            limit = obj.geometry.radius
            points[:, :2] *= np.minimum(1.0, limit / np.maximum(radial, 1e-12))
        for p in points:
            p_hand = T_local.rotation @ p + T_local.translation
            inside = False
            for hull in hulls:
                result.clear()
                coal.collide(hull.geometry, coal.Transform3s(), probe,
                             coal.Transform3s(np.eye(3), p_hand), request, result)
                inside = inside or result.isCollision()
            assert inside, f'{obj.name} point {p_hand} outside the hulls'
            checked += 1
    assert checked > 14 * 50


def test_pairs_skip_adjacent_bodies_and_the_hand_inside(scene):
    parents = scene.pin_model.parents
    index = {g.name: g for g in scene.geometry_model.geometryObjects}
    names = set()
    for pair in scene.pairs:
        a, b = index[pair.first], index[pair.second]
        ja, jb = a.parentJoint, b.parentJoint
        assert ja != jb and parents[ja] != jb and parents[jb] != ja, pair
        assert pair.padding > 0.0
        names.add(frozenset((pair.first, pair.second)))
    # Each hull meets the table and the torso in every mode; the palm box only the object,
    # only on the approach; the finger hulls the object only in transit.
    for hull in ('palm_hull', 'thumb_hull'):
        assert frozenset((hull, 'table')) in names
        assert frozenset((hull, 'base_link_0')) in names
    modes = {frozenset((p.first, p.second)): p.modes for p in scene.pairs}
    assert modes[frozenset(('r_hand_link_0', 'object'))] == {CollisionMode.APPROACH}
    assert modes[frozenset(('palm_hull', 'object'))] == {CollisionMode.TRANSIT}
    assert CollisionMode.LIFT not in modes[frozenset(('r_forearm_link_0', 'object'))]
    assert all(CollisionMode.LIFT in p.modes for p in scene.pairs if 'object' not in
               (p.first, p.second))
    assert scene.allowed_pairs == ()  # nothing touches in the shipped URDF's zero pose


def test_fast_checker_agrees_with_pairwise_check(scene, random_states):
    """The broad-phase checker (OMPL's) and the pair-by-pair check give the same verdicts."""
    for mode in CollisionMode:
        fast = scene.state_checker(mode)
        verdicts = [(fast(q), scene.is_valid(q, mode)) for q in random_states]
        assert all(a == b for a, b in verdicts), mode
        assert 0 < sum(a for a, _ in verdicts) < len(verdicts)  # both kinds present


def test_scene_is_conservative_against_independent_check(scene, robot_model, random_states):
    """A state the scene accepts has no contact of the true shapes (PyBullet), in every stage."""
    oracle = PybulletOracle(robot_model, TABLE, OBJECT)
    try:
        accepted = 0
        for q in random_states[:200]:
            for mode in CollisionMode:
                if scene.is_valid(q, mode):
                    accepted += 1
                    assert oracle.contacts(q, mode.value) == [], (q, mode)
        assert accepted > 200
    finally:
        oracle.close()


def test_modes_allow_what_they_say(robot_model):
    q = np.zeros(robot_model.n_arm)
    palm = robot_model.forward_kinematics(q)
    tips = robot_model.frame_poses(q, [f.tip_frame for f in robot_model.fingers])
    # An object among the fingertips but clear of the palm box: only transit objects to it.
    fingertips = np.mean([tips[f.tip_frame][:3, 3] for f in robot_model.fingers[1:]], axis=0)
    among = PlanningScene(robot_model, target_object=SceneObject.cylinder(
        fingertips, palm[:3, 1], 0.012, 0.03))
    assert not among.is_valid(q, CollisionMode.TRANSIT)
    assert among.is_valid(q, CollisionMode.APPROACH)
    assert among.is_valid(q, CollisionMode.LIFT)
    # An object through the palm: the approach objects too; the lift does not.
    through = among.with_object(SceneObject.cylinder(palm[:3, 3], [1, 0, 0], 0.02, 0.1))
    assert ('r_hand_link_0', 'object') in through.colliding_pairs(q, CollisionMode.APPROACH)
    assert through.is_valid(q, CollisionMode.LIFT)
    assert 'object' in through.describe_collision(q, CollisionMode.APPROACH)


def test_with_object_leaves_the_original_alone(scene):
    bare = scene.with_object(None)
    assert 'object' not in bare.body_names
    assert not any('object' in (p.first, p.second) for p in bare.pairs)
    assert 'object' in scene.body_names
    assert bare.pin_model is scene.pin_model  # the robot's model is shared, not rebuilt


def test_smaller_padding_accepts_more(scene, random_states):
    full = scene.state_checker(CollisionMode.TRANSIT)
    half = scene.state_checker(CollisionMode.TRANSIT, padding_scale=0.5)
    full_ok = np.array([full(q) for q in random_states])
    half_ok = np.array([half(q) for q in random_states])
    assert np.all(half_ok[full_ok])
    assert half_ok.sum() > full_ok.sum()


def test_first_invalid_finds_a_collision_between_valid_waypoints(scene, robot_model):
    scene = scene.with_object(None)
    q_down = np.zeros(robot_model.n_arm)
    q_bent = q_down.copy()
    q_bent[3] = 1.5  # the forearm raised over the table's near edge
    assert scene.is_valid(q_down) and scene.is_valid(q_bent)
    # Lowering it straight sweeps the hand through the table's edge on the way.
    bad = scene.first_invalid(np.stack([q_bent, q_down]), resolution=0.01)
    assert bad is not None and not scene.is_valid(bad)
    assert 0.0 < bad[3] < 1.5
    assert 'table' in scene.describe_collision(bad)
    q_folded = q_down.copy()
    q_folded[3] = robot_model.arm_upper[3]  # fully folded: forearm into the upper arm
    assert 'r_upper_arm_link_0' in scene.describe_collision(q_folded)
    assert scene.first_invalid(np.stack([q_bent, q_bent + 0.01]), resolution=0.01) is None


def test_densify_keeps_waypoints_and_step():
    rng = np.random.default_rng(0)
    path = rng.uniform(-1, 1, (5, 7))
    dense = densify(path, 0.03)
    assert np.abs(np.diff(dense, axis=0)).max() <= 0.03 + 1e-12
    for waypoint in path:
        assert np.min(np.abs(dense - waypoint).max(axis=1)) < 1e-12
    np.testing.assert_array_equal(dense[[0, -1]], path[[0, -1]])
    with pytest.raises(InvalidInputError):
        densify(path, 0.0)


def test_hull_of_a_box_is_the_box():
    hull = convex_hull(outer_points(coal.Box(0.2, 0.1, 0.4)))
    vertices = np.asarray(hull.points())
    np.testing.assert_allclose(np.sort(np.abs(vertices), axis=0)[0], [0.1, 0.05, 0.2])
    assert hull.num_points == 8


@pytest.mark.parametrize('make', [
    lambda: SceneObject.cylinder([0, 0, np.nan], [0, 0, 1], 0.02, 0.1),
    lambda: SceneObject.cylinder([0, 0, 0], [0, 0, 0], 0.02, 0.1),
    lambda: SceneObject.cylinder([0, 0, 0], [0, 0, 1], 0.0, 0.1),
    lambda: SceneObject.cylinder([0, 0, 0], [0, 0, 1], 0.02, -0.1),
    lambda: SceneObject.box([0, 0, 0], np.diag([1.0, 1.0, -1.0]), [0.1, 0.1, 0.1]),
    lambda: SceneObject.box([0, 0, 0], np.eye(3), [0.1, 0.0, 0.1]),
])
def test_bad_objects_are_rejected(make):
    with pytest.raises(InvalidInputError):
        make()


def test_bad_scene_config_is_rejected(robot_model):
    with pytest.raises(InvalidInputError, match='palm_hull_fingers'):
        PlanningScene(robot_model, SceneConfig(palm_hull_fingers=('index', 'sixth')))
    with pytest.raises(InvalidInputError):
        TableConfig(x_min=0.8, x_max=0.2)
    with pytest.raises(InvalidInputError):
        SceneConfig(palm_hull_fingers=('index', 'index'))


def test_box_object_matches_its_corners(robot_model):
    R = pin.rpy.rpyToMatrix(0.1, 0.2, 0.3)
    box = SceneObject.box([0.3, -0.2, -0.1], R, [0.06, 0.035, 0.11])
    shape = box.shape()
    np.testing.assert_allclose(2 * np.asarray(shape.halfSide), [0.06, 0.035, 0.11])
    corners = [box.rotation @ (np.array(s) * box.size / 2) + box.center
               for s in itertools.product((-1, 1), repeat=3)]
    assert np.allclose(np.mean(corners, axis=0), box.center)


def test_an_upright_handle_reaches_down_to_the_table_a_lying_one_does_not():
    from ar601m_grasp.perception.handles import Handle
    from ar601m_grasp.planning.config import CollisionTableConfig as TableConfig
    from ar601m_grasp.planning.config import SceneConfig
    from ar601m_grasp.planning.geometry import scene_object_from_handle, table_top

    def handle(axis, center):
        return Handle(kind='cylinder', center=np.array(center), axis=np.array(axis, float),
                      radius=0.033, extent=0.09, score=1.0, shells=None, cluster_id=0,
                      num_points=100)

    floor = table_top(SceneConfig())
    assert table_top(SceneConfig(table=TableConfig(enabled=False))) is None
    # The bottle as detected: its handle ends 45 mm above the table.
    for axis in ((0.0, 0.0, 1.0), (0.0, 0.0, -1.0)):
        bottle = scene_object_from_handle(handle(axis, (0.4, -0.3, floor + 0.09)), floor=floor)
        length = float(bottle.size[2])
        assert length == pytest.approx(0.09 + 0.045)
        assert bottle.center[2] - length / 2 == pytest.approx(floor)
        assert bottle.center[2] + length / 2 == pytest.approx(floor + 0.135)
    lying = handle((0.0, 1.0, 0.0), (0.4, -0.3, floor + 0.04))
    assert float(scene_object_from_handle(lying, floor=floor).size[2]) == pytest.approx(0.09)
    unchanged = scene_object_from_handle(handle((0.0, 0.0, 1.0), (0.4, -0.3, floor + 0.09)))
    assert float(unchanged.size[2]) == pytest.approx(0.09)


def test_a_cylinder_obstacle_spans_the_whole_object_where_it_is_known():
    from ar601m_grasp.perception.handles import Handle
    from ar601m_grasp.planning.config import SceneConfig
    from ar601m_grasp.planning.geometry import scene_object_from_handle, table_top

    floor = table_top(SceneConfig())

    def handle(axis, span):
        return Handle(kind='cylinder', center=np.array([0.4, -0.3, floor + 0.06]),
                      axis=np.array(axis, float), radius=0.033, extent=0.06, score=1.0,
                      shells=None, cluster_id=0, num_points=100, object_span=span)

    # The bottle's handle covers 30-90 mm above the table, its points reach 205 mm.
    for axis, span in (((0.0, 0.0, 1.0), (-0.06, 0.145)), ((0.0, 0.0, -1.0), (-0.145, 0.06))):
        bottle = scene_object_from_handle(handle(axis, span), floor=floor)
        length = float(bottle.size[2])
        assert bottle.center[2] - length / 2 == pytest.approx(floor)
        assert bottle.center[2] + length / 2 == pytest.approx(floor + 0.205)
    # A span inside the handle's extent never shortens it.
    short = scene_object_from_handle(handle((0.0, 0.0, 1.0), (-0.01, 0.01)))
    assert float(short.size[2]) == pytest.approx(0.06)


def test_a_handles_wide_parts_are_obstacles_like_the_object_itself(robot_model, random_states):
    from ar601m_grasp.perception.handles import Handle, ObjectPart
    from ar601m_grasp.planning.geometry import scene_object_from_handle

    far = SceneObject.cylinder([0.3, 0.4, TABLE.top_z + 0.05], [1, 0, 0], 0.01, 0.1)
    plain = PlanningScene(robot_model, SceneConfig(), target_object=far)
    q = next(q for q in random_states if plain.is_valid(q))
    palm = robot_model.frame_poses(q, [robot_model.palm_frame])[robot_model.palm_frame]
    # A ladle-like handle far from the arm, whose bowl (a part) is boxed around the palm.
    bowl = ObjectPart(center=palm[:3, 3], rotation=np.eye(3), size=np.array([0.05] * 3))
    handle = Handle(kind='cylinder', center=far.center, axis=np.array([1.0, 0.0, 0.0]),
                    radius=0.01, extent=0.1, score=1.0, shells=None, cluster_id=0,
                    num_points=100, object_parts=(bowl,))
    obstacle = scene_object_from_handle(handle)
    assert len(obstacle.parts) == 1 and obstacle.parts[0].kind == 'box'
    np.testing.assert_allclose(obstacle.parts[0].center, palm[:3, 3])
    scene = plain.with_object(obstacle)
    assert 'object_part_1' in scene.body_names
    assert not scene.is_valid(q)
    assert any('object_part_1' in pair for pair in scene.colliding_pairs(q))
    # The object moves with the hand in the lift: none of its shapes is checked then.
    assert scene.is_valid(q, CollisionMode.LIFT)
    with pytest.raises(InvalidInputError, match='single shape'):
        far.with_parts([obstacle])
