"""Ground truth of the scene and the lift check that decides whether a grasp succeeded.

OBJECTS.md's criterion (LiftCriterion): the object has risen at least ``min_lift`` above its
resting height, stays so for ``hold_time`` while the arm holds still, and has moved less than
``max_slip`` relative to the palm since the grasp closed. "Since the grasp closed" is the
moment the last hand trajectory ended with the hand on the object (SimWorld.mark_grasp); the
slip therefore includes any slip during the lift itself. Without such a moment (the hand never
closed on the object) the reference is the start of the check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ar601m_grasp.sim.config import LiftCriterion
from ar601m_grasp.sim.world import SimWorld


@dataclass(frozen=True)
class GroundTruth:
    """What the simulator knows, in base_link.

    Attributes:
        object_source: the object's name or URDF path.
        T_base_object: the object's link origin pose (4, 4).
        T_base_palm: the palm frame's pose (4, 4).
        lift_height: object origin z now minus at rest [m].
        slip: distance the object's centre of mass moved in the palm frame since the grasp
            closed [m]; NaN when no grasp has closed.
        in_hand: the hand touches the object.
        on_table: the object touches the table.
    """

    object_source: str
    T_base_object: np.ndarray
    T_base_palm: np.ndarray
    lift_height: float
    slip: float
    in_hand: bool
    on_table: bool

    @property
    def lifted(self) -> bool:
        """The object is off the table and held by the hand."""
        return self.in_hand and not self.on_table


@dataclass(frozen=True)
class LiftResult:
    """Outcome of a lift check: success, why, and what was measured over the hold.

    min_lift_height: lowest lift height during the hold [m]; max_slip: largest slip [m];
    held_time: simulated time the object stayed lifted and unslipped from the start [s].
    """

    success: bool
    message: str
    min_lift_height: float
    max_slip: float
    held_time: float
    final: GroundTruth


def _slip(T_palm_object_now: np.ndarray, T_palm_object_ref: np.ndarray | None,
          com_object: np.ndarray) -> float:
    """How far the object's centre of mass com_object (3,) [m, object frame] moved in the palm
    frame. The centre of mass, not the link origin: our objects' origins lie on their bottom
    face, 8-15 cm below the grasp, so a few degrees of turn in the hand counted as 2 cm."""
    if T_palm_object_ref is None:
        return math.nan
    now = T_palm_object_now[:3, :3] @ com_object + T_palm_object_now[:3, 3]
    ref = T_palm_object_ref[:3, :3] @ com_object + T_palm_object_ref[:3, 3]
    return float(np.linalg.norm(now - ref))


def ground_truth(world: SimWorld) -> GroundTruth:
    """The object's and the palm's poses, lift height, slip and contacts now.

    Raises:
        SimulationError: the scene has no object.
    """
    body = world.require_object()
    T_base_object = world.object_pose()
    T_base_palm = world.palm_pose()
    rest = world.T_base_object_rest
    lift = float(T_base_object[2, 3] - (rest[2, 3] if rest is not None else T_base_object[2, 3]))
    slip = _slip(np.linalg.inv(T_base_palm) @ T_base_object, world.T_palm_object_grasp,
                 world.object_com())
    in_hand = any(link in world.hand_links for link, _, _ in world.contacts(world.robot, body))
    on_table = bool(world.contacts(body, world.table))
    return GroundTruth(object_source=world.object_source, T_base_object=T_base_object,
                       T_base_palm=T_base_palm, lift_height=lift, slip=slip, in_hand=in_hand,
                       on_table=on_table)


def lift_check(world: SimWorld, criterion: LiftCriterion | None = None) -> LiftResult:
    """Hold the robot still for ``hold_time`` and judge the grasp by OBJECTS.md's criterion.

    Call it after the lift: the object must already be up by ``min_lift``.
    """
    criterion = criterion or LiftCriterion()
    if world.T_palm_object_grasp is None:
        world.mark_grasp()
        reference = 'the start of the check (no grasp closed on the object before)'
    else:
        reference = 'the grasp'
    world.command_arm(world.arm_target)  # hold: no feed-forward velocity
    world.command_fingers(world.finger_target)
    first = ground_truth(world)
    lowest, worst = first.lift_height, first.slip
    held, failure = 0.0, ''
    steps = int(round(criterion.hold_time / world.time_step))
    for _ in range(steps + 1):
        truth = ground_truth(world)
        lowest, worst = min(lowest, truth.lift_height), max(worst, truth.slip)
        if truth.lift_height < criterion.min_lift:
            failure = (f'lift height {truth.lift_height:.3f} m < {criterion.min_lift} m after '
                       f'{held:.2f} s')
        elif truth.slip > criterion.max_slip:
            failure = (f'slip {truth.slip:.3f} m > {criterion.max_slip} m relative to the palm '
                       f'after {held:.2f} s')
        if failure:
            break
        if held + 1e-9 >= criterion.hold_time:
            break
        world.step()
        held += world.time_step
    final = ground_truth(world)
    if failure:
        message = f'grasp failed: {failure}'
    else:
        message = (f'grasp held: lifted >= {lowest:.3f} m for {held:.2f} s, slip '
                   f'{worst:.4f} m since {reference}')
    return LiftResult(success=not failure, message=message, min_lift_height=lowest,
                      max_slip=worst, held_time=held, final=final)
