"""The camera's slip sense (pipeline.slip_view): the object's move in the hand between a frame
after the close and one after the hold, on synthetic frames, and in the grasp sequence."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from fakes import BOTTLE_RADIUS, BOTTLE_XY, FakeRobot, bottle_cloud

from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.perception import Handle
from ar601m_grasp.perception.shells import ShellArray
from ar601m_grasp.pipeline import GraspSequence, LocalSolvers, PipelineConfig, sequence
from ar601m_grasp.pipeline.robot import Cloud
from ar601m_grasp.pipeline.slip_view import (
    MIN_POINTS,
    ObjectView,
    floor_plane,
    hand_mask,
    object_view,
    view_slip,
)

BOX_SIZE = np.array([0.09, 0.06, 0.195])  # the large carton's [m]
BOX_CENTRE = np.array([0.38, 0.07, -0.0325])  # on the table, base_link [m]
STEP = 0.004  # surface sampling [m], about the Kinect's at 1 m
LIFT = np.array([0.0, 0.0, 0.13])  # [m]
SLIDE_M = 0.03  # a clear slip (the criterion fails at 0.02 m)
# A bare cylinder sliding along its own axis shows it only at its top (the synthetic bottle's
# 30 mm slide was estimated at 13 mm, 50 mm at 11 mm: its top falls below the table's cut), so
# the sequence's tests move the bottle across its axis, as a turn in the pinch does [m].
BOTTLE_SHIFT_M = np.array([0.0, 0.03, 0.0])
# Nearest-point ICP underestimates a slide along the object's own faces (points of a face
# match the face wherever along it they lie; only its edges and the other faces pull):
# measured 12 % short on this box, sliding or turning. The slip sense's threshold allows it.
UNDERESTIMATE = 0.8


@pytest.fixture(scope='module')
def hand(robot_model):
    return HandKinematics.from_model(robot_model)


@pytest.fixture(scope='module')
def solvers():
    return LocalSolvers()


def _box_handle() -> Handle:
    return Handle(kind='box', center=BOX_CENTRE, axis=np.array([0.0, 0.0, 1.0]),
                  radius=BOX_SIZE[1] / 2, extent=BOX_SIZE[2], score=1.0,
                  shells=ShellArray.concatenate([]), cluster_id=0, num_points=100,
                  box_size=BOX_SIZE, box_rotation=np.eye(3))


def _box_surface() -> np.ndarray:
    """Points on the top and the -x face of the box (what a camera behind it sees) [m]."""
    half = BOX_SIZE / 2
    u, v = np.meshgrid(np.arange(-half[0], half[0], STEP), np.arange(-half[1], half[1], STEP))
    top = np.column_stack([u.ravel(), v.ravel(), np.full(u.size, half[2])])
    v, w = np.meshgrid(np.arange(-half[1], half[1], STEP), np.arange(-half[2], half[2], STEP))
    side = np.column_stack([np.full(v.size, -half[0]), v.ravel(), w.ravel()])
    return np.vstack([top, side]) + BOX_CENTRE


def _table() -> np.ndarray:
    """Table points around the box's foot [m]."""
    x, y = np.meshgrid(np.arange(0.25, 0.5, STEP), np.arange(-0.05, 0.2, STEP))
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, BOX_CENTRE[2]
                                                           - BOX_SIZE[2] / 2)])


def _palm_pose() -> np.ndarray:
    """A palm beside the box's top, its approach (z) along +x [m]."""
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    T[:3, 3] = BOX_CENTRE + np.array([-0.12, 0.0, 0.06])
    return T


def _views(hand, shift_in_hand: np.ndarray, turn_deg: float = 0.0
           ) -> tuple[ObjectView, ObjectView, np.ndarray]:
    """The box's view after the close (on the table) and after a 0.13 m lift in which it
    moved by ``shift_in_hand`` (3,) [m] and turned ``turn_deg`` about the x axis through its
    top, with the table left behind; and the handle centre in the palm frame."""
    handle, T_close = _box_handle(), _palm_pose()
    open_hand = np.zeros(len(hand.fingers))
    centre = T_close[:3, :3].T @ (BOX_CENTRE - T_close[:3, 3])
    floor = floor_plane(handle, T_close)
    before = object_view(np.vstack([_box_surface(), _table()]), T_close, open_hand, hand=hand,
                         handle=handle, centre_palm=centre, floor_palm=floor)
    angle = math.radians(turn_deg)
    R = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(angle), -math.sin(angle)],
                  [0.0, math.sin(angle), math.cos(angle)]])
    pivot = BOX_CENTRE + np.array([0.0, 0.0, BOX_SIZE[2] / 2])
    moved = (_box_surface() - pivot) @ R.T + pivot + LIFT + shift_in_hand
    T_hold = T_close.copy()
    T_hold[:3, 3] += LIFT
    after = object_view(np.vstack([moved, _table()]), T_hold, open_hand, hand=hand,
                        handle=handle, centre_palm=centre, floor_palm=floor)
    return before, after, centre


def test_a_box_carried_still_has_not_moved(hand):
    before, after, centre = _views(hand, np.zeros(3))
    slip = view_slip(before, after, centre)
    assert slip.known and slip.distance < 1e-3 and slip.matched > 0.95, slip


def test_a_box_sliding_down_in_the_hand_is_seen(hand):
    before, after, centre = _views(hand, np.array([0.0, 0.0, -SLIDE_M]))
    slip = view_slip(before, after, centre)
    assert slip.known and UNDERESTIMATE * SLIDE_M < slip.distance < 1.05 * SLIDE_M, slip


def test_a_box_turning_about_the_pinch_is_seen(hand):
    # The large carton turned 18-27 deg about the thumb-index line near its top, its centre
    # moving 36-41 mm, with the fingertips still (the finger sense said held).
    turn = 20.0
    before, after, centre = _views(hand, np.zeros(3), turn_deg=turn)
    slip = view_slip(before, after, centre)
    expected = 2 * (BOX_SIZE[2] / 2) * math.sin(math.radians(turn) / 2)
    assert slip.known and UNDERESTIMATE * expected < slip.distance < 1.05 * expected, slip


def test_the_table_under_the_object_is_not_the_object(hand):
    handle, T = _box_handle(), _palm_pose()
    centre = T[:3, :3].T @ (BOX_CENTRE - T[:3, 3])
    view = object_view(_table(), T, np.zeros(len(hand.fingers)), hand=hand, handle=handle,
                       centre_palm=centre, floor_palm=floor_plane(handle, T))
    assert view.count == 0


def test_the_hands_own_points_are_filtered_out(hand):
    closed = np.full(len(hand.fingers), 0.5)
    centres, _ = hand.hull(closed)
    far = centres + np.array([0.0, 0.0, 0.5])  # half a metre beyond the fingers' reach
    assert hand_mask(hand, closed, centres).all()
    assert not hand_mask(hand, closed, far).any()


def test_frames_that_do_not_align_are_no_verdict(hand):
    before, _, centre = _views(hand, np.zeros(3))
    rng = np.random.default_rng(0)
    scattered = ObjectView(rng.uniform(-0.1, 0.1, size=(500, 3)) + centre)
    slip = view_slip(before, scattered, centre)
    assert not slip.known and slip.matched < 0.5 and 'do not align' in slip.message, slip


def test_too_few_points_is_no_verdict(hand):
    before, _, centre = _views(hand, np.zeros(3))
    few = ObjectView(before.points_palm[:MIN_POINTS - 1])
    slip = view_slip(before, few, centre)
    assert not slip.known and 'fewer than' in slip.message


@dataclasses.dataclass
class CameraRobot(FakeRobot):
    """A FakeRobot whose camera gives a new frame at each call, the bottle carried by the hand
    once it has closed (its points move with the palm since the close), moved by ``shift``
    (3,) [m, base_link] in the hand after the lift."""

    shift: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    stamp: float = 0.0
    T_close: np.ndarray | None = None

    def latest_cloud(self) -> Cloud:
        self.calls.append('latest_cloud')
        self.stamp += 1.0
        points = self.points.copy()
        closed = bool(np.any(self.finger_command > self.model.open_hand() + 0.1))
        if closed:
            T_now = self.model.forward_kinematics(self.q_arm)
            if self.T_close is None:
                self.T_close = T_now
            near = np.hypot(points[:, 0] - BOTTLE_XY[0],
                            points[:, 1] - BOTTLE_XY[1]) < BOTTLE_RADIUS + 0.003
            moved = T_now @ np.linalg.inv(self.T_close)
            carried = points[near] @ moved[:3, :3].T + moved[:3, 3]
            if not np.allclose(moved, np.eye(4)):
                carried += self.shift
            points[near] = carried
        return Cloud(points=points, frame_id='base_link', stamp=self.stamp)


@pytest.fixture
def bottle_judged(monkeypatch):
    """The camera's sense on the synthetic bottle's cylinder handle too (by default it judges
    boxes only: sequence.SLIP_VIEW_KINDS), to test it in the sequence."""
    monkeypatch.setattr(sequence, 'SLIP_VIEW_KINDS', ('box', 'cylinder'))


def test_the_camera_does_not_judge_a_round_handle_by_default(robot_model, solvers):
    outcome = GraspSequence(robot_model, solvers, PipelineConfig(slip_view=True)).run(
        CameraRobot(robot_model, bottle_cloud(), shift=BOTTLE_SHIFT_M))
    assert outcome.success and outcome.hold.view is None, outcome.message


def test_the_sequence_holds_a_bottle_the_camera_sees_carried(robot_model, solvers,
                                                            bottle_judged):
    robot = CameraRobot(robot_model, bottle_cloud())
    outcome = GraspSequence(robot_model, solvers, PipelineConfig(slip_view=True)).run(robot)
    assert outcome.success, outcome.message
    assert outcome.hold.view is not None and outcome.hold.view.distance < 0.003, outcome.hold
    assert 'the camera saw it move' in outcome.message


def test_the_sequence_fails_the_hold_of_a_bottle_the_camera_sees_move(robot_model, solvers,
                                                                     bottle_judged):
    robot = CameraRobot(robot_model, bottle_cloud(), shift=BOTTLE_SHIFT_M)
    config = PipelineConfig(max_attempts=1, slip_view=True)
    outcome = GraspSequence(robot_model, solvers, config).run(robot)
    assert not outcome.success and outcome.failed_stage == 'hold'
    assert 'the camera saw the object move' in outcome.message
    assert outcome.hold.view.distance == pytest.approx(np.linalg.norm(BOTTLE_SHIFT_M),
                                                       abs=0.005)
    # Without the camera's sense the fingers alone (still blocked) say held.
    blind = GraspSequence(robot_model, solvers, dataclasses.replace(config, slip_view=False))
    assert blind.run(CameraRobot(robot_model, bottle_cloud(), shift=BOTTLE_SHIFT_M)).success
