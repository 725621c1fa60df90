"""The final approach keeps the fingers off the object's parts beyond its handle: the parts
the detector boxes (beyond a handle's ends and beside it) and the planner's finger-link check
on the approach (issue 16: a mug's loop under the little finger)."""

import numpy as np
import pytest

from ar601m_grasp.perception.handles import wide_parts
from ar601m_grasp.planning import CollisionMode, PlanningScene, SceneConfig, SceneObject

# A mug-like body: an upright cylinder of radius 41 mm, 95 mm tall, its loop on +x from the
# wall out to 73 mm at heights 22-80 mm (urdf/objects/generate_novel.py's mug).
RADIUS = 0.041
CENTRE = np.array([0.0, 0.0, 0.05])
AXIS = np.array([0.0, 0.0, 1.0])
HALF = 0.03  # the detected handle: the middle 60 mm of the body


def _body(rng: np.random.Generator, count: int = 3000) -> np.ndarray:
    angle = rng.uniform(0.0, 2.0 * np.pi, count)
    z = rng.uniform(0.0, 0.095, count)
    return np.column_stack([RADIUS * np.cos(angle), RADIUS * np.sin(angle), z])


def test_a_loop_beside_the_handle_is_boxed_and_the_box_stays_off_the_handle():
    rng = np.random.default_rng(5)
    loop = np.column_stack([rng.uniform(0.045, 0.073, 600), rng.uniform(-0.007, 0.007, 600),
                            rng.uniform(0.04, 0.075, 600)])
    parts = wide_parts(np.vstack([_body(rng), loop]), CENTRE, AXIS, RADIUS, 0.0, HALF)
    assert len(parts) == 1
    part = parts[0]
    # The loop where it stands out of the body by more than the Kinect's noise (10 mm).
    standing_out = loop[loop[:, 0] > RADIUS + 0.01]
    local = (standing_out - part.center) @ part.rotation
    inside = np.all(np.abs(local) <= part.size / 2 + 1e-3, axis=1)
    assert inside.mean() > 0.95, 'the box holds the loop'
    # Its near face lies outside the handle's surface: the fingers may still wrap the body.
    nearest = part.center @ part.rotation[:, 1] - part.size[1] / 2
    assert nearest > RADIUS
    np.testing.assert_allclose(part.rotation[:, 1], [1.0, 0.0, 0.0], atol=0.05)


def test_the_handle_alone_or_a_ring_round_it_gives_no_part_beside_it():
    rng = np.random.default_rng(6)
    body = _body(rng)
    assert wide_parts(body, CENTRE, AXIS, RADIUS, 0.0, HALF) == ()
    # A flange all round the body (points on every side): a box of it would swallow the
    # handle, so none is made.
    angle = rng.uniform(0.0, 2.0 * np.pi, 800)
    flange = np.column_stack([0.06 * np.cos(angle), 0.06 * np.sin(angle),
                              np.full(800, 0.05)])
    assert wide_parts(np.vstack([body, flange]), CENTRE, AXIS, RADIUS, 0.0, HALF) == ()


@pytest.fixture(scope='module')
def open_hand_state(robot_model):
    """An arm state valid far from any object, and the pose of the open little finger's
    distal link there."""
    rng = np.random.default_rng(11)
    far = SceneObject.cylinder([0.3, 0.45, 0.0], [1.0, 0.0, 0.0], 0.01, 0.05)
    scene = PlanningScene(robot_model, SceneConfig(), target_object=far)
    frame = 'r_pinky_distal_link'
    for _ in range(400):
        q = robot_model.random_arm_configuration(rng)
        if scene.is_valid(q) and scene.is_valid(q, CollisionMode.APPROACH):
            pose = robot_model.frame_poses(q, [frame])[frame]
            return scene, q, pose
    raise AssertionError('no valid random state')


def test_on_the_approach_a_finger_may_touch_the_handle_but_not_a_part(open_hand_state):
    scene, q, pinky = open_hand_state
    # A small box around the little finger's distal link, 5 cm along it from its joint.
    at_finger = pinky[:3, 3] + pinky[:3, :3] @ np.array([0.0, 0.0, -0.015])
    nub = SceneObject.box(at_finger, np.eye(3), np.full(3, 0.01))
    far = scene.target_object
    # As the handle itself: the fingers may touch it on the final approach.
    as_handle = scene.with_object(nub)
    assert as_handle.is_valid(q, CollisionMode.APPROACH)
    # Without parts the finger links are not in the scene at all (no pair would use them).
    assert not any('pinky_distal' in name for name in as_handle.body_names)
    # As a part beyond the handle (the handle far away): the finger may not.
    as_part = scene.with_object(far.with_parts([nub]))
    assert not as_part.is_valid(q, CollisionMode.APPROACH)
    pairs = as_part.colliding_pairs(q, CollisionMode.APPROACH)
    assert any('r_pinky_distal_link' in a + b and 'object_part_1' in a + b for a, b in pairs)
    # In transit the hand's hulls are checked (as before), in the lift nothing of the object.
    assert not as_part.is_valid(q, CollisionMode.TRANSIT)
    assert as_part.is_valid(q, CollisionMode.LIFT)


class _MovingObject:
    """What the trial's ground-truth watch reads of a world: the object's pose now and where
    the scene placed it."""

    object_body = 1

    def __init__(self) -> None:
        self.T_base_object_rest = np.eye(4)
        self.pose = np.eye(4)
        self.hooks: list = []

    def object_pose(self) -> np.ndarray:
        return self.pose.copy()


def test_a_push_is_measured_from_where_the_attempt_saw_the_object():
    from ar601m_grasp.experiments.trial import _GroundTruthWatch
    from ar601m_grasp.sim.config import LiftCriterion

    world = _MovingObject()
    watch = _GroundTruthWatch(world, LiftCriterion())
    watch.on_stage('perceive', '', 0.0)
    world.pose[0, 3] = 0.004  # the first approach nudged it 4 mm
    watch.on_stage('close', '', 0.5)
    assert watch.pushed == pytest.approx(0.004)
    # The first attempt dropped it 0.2 m away; the second perceives it there and pushes 3 mm.
    world.pose[0, 3] = 0.2
    watch.on_stage('perceive', '', 0.0)
    world.pose[1, 3] = 0.003
    watch.on_stage('close', '', 0.5)
    assert watch.pushed == pytest.approx(0.003)


class _PressedHand:
    """What the execution's message reads of a world: the robot's contacts with the object."""

    robot, object_body = 0, 1
    hand_links = frozenset({7, 8})

    def __init__(self, contacts: list[tuple[int, int, float]]) -> None:
        self._contacts = contacts

    def contacts(self, body_a: int, body_b: int) -> list[tuple[int, int, float]]:
        assert (body_a, body_b) == (self.robot, self.object_body)
        return self._contacts

    def link_name(self, link: int) -> str:
        return {7: 'r_pinky_distal_link', 8: 'r_thumb_distal_link', 3: 'r_forearm_link'}[link]


def test_a_blocked_motion_says_which_hand_link_presses_on_the_object():
    from ar601m_grasp.sim.execution import _hand_pressing

    pressed = _PressedHand([(8, -1, 3.0), (7, -1, 52.0), (3, -1, 80.0)])
    assert _hand_pressing(pressed) == (', while r_pinky_distal_link presses on the object '
                                       'with 52.0 N')
    assert _hand_pressing(_PressedHand([(3, -1, 80.0)])) == ''  # an arm link: a collision
    nothing = _PressedHand([])
    nothing.object_body = None
    assert _hand_pressing(nothing) == ''


def test_a_part_beside_a_handle_keeps_the_poses_whose_closing_fingers_reach_it(robot_model):
    """Fingers closing on a part beside the handle hook it (the mug's loop held mug draw 206
    by the middle finger); only a part beyond its ends (the ladle's bowl) drops poses."""
    from test_hand_target import FINGERS, LADLE, TABLE_Z, TARGET

    from ar601m_grasp.grasp.candidates import candidate_orientations
    from ar601m_grasp.grasp.fingers import preshape, solve_pinch
    from ar601m_grasp.grasp.hand import HandKinematics
    from ar601m_grasp.grasp.surfaces import surface_from_handle
    from ar601m_grasp.perception.handles import ObjectPart

    hand = HandKinematics.from_model(robot_model)
    surface = surface_from_handle(LADLE, taper_threshold=FINGERS.taper_threshold)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
    shape = preshape(hand, surface.pinch_diameter, clearance=TARGET.preshape_clearance,
                     config=FINGERS)
    kwargs = dict(config=TARGET, finger_config=FINGERS, approach_shape=shape)
    free, _ = candidate_orientations(hand, surface, pinch, **kwargs)
    size = np.array([0.06, 0.05, 0.033])

    def part_at(y: float) -> ObjectPart:
        return ObjectPart(center=np.array([0.40 + 0.045, y, TABLE_Z + 0.0165]),
                          rotation=np.eye(3), size=size)

    # The same box beside the handle's middle (x + 45 mm), and beyond its -y end.
    beside, _ = candidate_orientations(hand, surface, pinch, object_parts=(part_at(-0.25),),
                                       **kwargs)
    beyond, _ = candidate_orientations(hand, surface, pinch,
                                       object_parts=(part_at(-0.25 - 0.10 - 0.03),), **kwargs)
    assert len(beside) == len(free)
    assert len(beyond) < len(free)


def test_a_hand_the_object_fell_out_of_opens_before_it_comes_down(robot_model):
    """When the hold's fingers reach their command (the object left the hand, it lies below),
    the retreat opens the hand first, then reverses the lift and the approach: the closed
    hand came down on the fallen mug (draw 208: 87 N on its rim, the retreat blocked)."""
    from fakes import FakeRobot, bottle_cloud

    from ar601m_grasp.pipeline import GraspSequence, LocalSolvers, PipelineConfig

    # Motions: preshape, approach, close, lift, hold; after the hold the fingers are free.
    robot = FakeRobot(robot_model, bottle_cloud(), drop_after=4)
    sequence = GraspSequence(robot_model, LocalSolvers(robot_model),
                             PipelineConfig(max_attempts=2))
    outcome = sequence.run(robot)
    assert [(a.number, a.stage) for a in outcome.attempts][:1] == [(1, 'hold')]
    assert 'left the hand' in outcome.attempts[0].reason
    _, approach, close, lift, _, opened, lowered, backed = robot.motions[:8]
    assert opened.joint_names == robot_model.finger_active_names
    assert opened.positions[-1].max() < close.positions[-1].max()
    np.testing.assert_allclose(lowered.positions[0], lift.positions[-1])
    np.testing.assert_allclose(lowered.positions[-1], lift.positions[0])
    np.testing.assert_allclose(backed.positions[-1], approach.positions[0])
