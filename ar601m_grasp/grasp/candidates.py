"""Candidate palm poses for a handle: orientations, grasp points along it, direction and
table filters, and a prior score.

The paper (Khusnutdinov et al., 2019) leaves the hand's orientation open; what we add: the
palm faces the handle, approaching along v perpendicular to the handle's axis, and the
handle's axis runs, in the palm frame, between two directions (``tilt`` from 0 to 1):
  - 1, 'pinch' (the issue's wording): n x u, n the palm's facing direction and u the
    thumb-index line at S = d, so that the thumb-index line is perpendicular to the axis;
    the fingers' flexion axis is then tilted from the handle axis by ~10 degrees for wide
    handles and up to ~30 for thin ones (where the tips pass each other);
  - 0, 'wrap' (the lead's design note): the fingers' flexion axis itself, so that the
    fingers wrap square around the handle; the thumb and index tips then meet a thin handle
    staggered along it (8 mm on the ladle), and such grasps fail force closure there.
Candidates come at several tilts (default 1, 0.5, 0): with this arm the untilted ones are
reachable more often (28 of 30 bottles in the simulator's reachable region against 18),
the tilted ones grip thin handles better (ladle: force closure from a tilt of 0.25 on);
tilted ones get a prior bonus and the target's finger check decides. B_palm is a constant of
the hand, so with R chosen the palm goes to p = A - R B_palm, which puts B on A exactly.

Where B lands: the paper's A, the handle's centre, first; since the wrist cannot turn the
hand horizontal low over the table, also points A + s a along the handle (s every
``axial_step``, B kept ``axial_margin`` inside the ends), with a prior penalty growing with
|s|.

Approach directions every ``approach_step`` around the axis, for both signs of the axis (a
box: the four orientations that put the thumb-index line across its pinch width). Dropped:
approaches from below, from beyond the object towards the torso, poses where the
approaching hand (pre-shaped, at the target or the pre-grasp) would dip into the table, and
poses where the hand, open or closing, would reach into a part of the object beyond a round
handle's ends (the ladle's bowl). The prior prefers approaches from above, then away from
the shoulder. On request (``pregrasp_above``, the pipeline's last resort for a lying
handle), a palm leaning over a lying handle is also approached straight down.

This hand's thumb opposes the palm, its tip well in front of it: an upright handle is also
approached midway between the preshaped tips (not only along the palm normal), and a pose
whose thumb would cross the handle on its way in is dropped (it pushed the object away).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, overload

import numpy as np

from ar601m_grasp.arrays import frozen_array as _frozen
from ar601m_grasp.errors import InvalidInputError, check_finite
from ar601m_grasp.grasp.config import FingerSolverConfig, HandTargetConfig
from ar601m_grasp.grasp.fingers import Pinch, preshape
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.surfaces import (
    BoxSurface,
    ConeSurface,
    HandleLike,
    Surface,
    standing_on,
)
from ar601m_grasp.scene import is_upright

_UP = np.array([0.0, 0.0, 1.0])
_FORWARD = np.array([1.0, 0.0, 0.0])  # REP-103: x forward, the fallback outward direction
_ZERO_NORM = 1e-9
# The approaching fingers' clearance from a box: the preshape already keeps the thumb and
# index off its faces, so only little more than contact [m].
_FINGER_CLEARANCE = 0.003
# B at least this far inside a box's face nearest the hand: the fingers' pads (~17 mm) on it.
_MIN_BOX_GRASP_DEPTH = 0.015
# The thumb's path onto the handle is checked from the pre-grasp to this short of the target
# (contact at the very end is the grasp) [m], at this many steps, with points along each of
# its capsules.
_SWEEP_FREE_END = 0.005
_SWEEP_STEPS = 12
_SWEEP_POINTS_PER_CAPSULE = 4
# The sweep's screen of the thumb's points keeps this much more than its bound [m]: the
# bound is exact, this only absorbs rounding, so no point within reach is dropped.
_SWEEP_SCREEN_MARGIN = 1e-6
# The rim family's B heights below an upright object's top [m]: the thumb and index tips
# (radius ~8.5 mm) wholly on the object, and the fingers below them on its body. Measured on
# tuning raw draws: with B 5 mm below (the region's SIDE_GRASP_RIM_CLEARANCE, the tips half on
# the rim) the soda can of draw 200 stayed on the table while the palm rose 0.13 m; with 15
# mm the 0.8 kg food tin of draws 203 and 204 slid out of the hand, with 25 mm both held.
RIM_DEPTHS = (0.025, 0.035)
# ... and, ranked after every rim grasp at RIM_DEPTHS, B this far below the top: the region's
# side-grasp height (sim.reachability SIDE_GRASP_TOP_CLEARANCE). On the 106 mm jar (tuning raw
# draws 202, 203, 205, 207) B 25 mm below its top put the little finger into the table at
# every rotation (the hand's lowest point 7 mm above the table, 15 mm needed), and with B 15
# mm below it, approached straight down, IK reached the grasp and its pre-grasp clear of the
# robot and the table (the hand's lowest point 17 mm above the table).
RIM_SHALLOW_DEPTHS = (0.015,)
# The raised family's B depths inside a lying handle's surface, from its top [m]: the
# region's top grasp heights (sim.reachability: B 15 mm below the top) and one between it
# and the axis of the lying bottle (r 32.5 mm).
RAISED_DEPTHS = (0.015, 0.025)
# Rim grasps only where the object's top lies at most this far above the detected handle's
# upper end [m]: with B 15 mm below the top, the little finger, ~60 mm from the index along
# the axis, then still reaches the handle. Measured: the soda can's top 26-40 mm above its
# handle's end, the food tin's 54 mm (raw draw 201, a 20 mm handle); a bottle's neck ~100 mm
# above its body's.
RIM_MAX_ABOVE_HANDLE = 0.07
# A palm whose normal leans from straight down by more than this (1 - cos) is also approached
# straight down when asked (``pregrasp_above``): ~3 deg, so the palms already straight down
# are not made twice.
LEANING_APPROACH_DOWN_MIN = 1e-3
# The hand is checked against an object's parts beyond its handle with the fingers at these
# fractions of the way from the approach shape to fully closed [-].
PART_CHECK_CLOSURES = (0.0, 0.5, 1.0)


# A box's weight is estimated as that of its visible volume full of water: a carton of liquid,
# the heaviest a box of its size usually is (the large carton: 1.04 kg for 1.05 l; the paper's
# juice box 0.22 kg for 0.26 l) [kg/m^3].
BOX_FILL_DENSITY = 1000.0
STANDARD_GRAVITY = 9.81  # [m/s^2], as the simulator's (sim.config)
# A pinch whose line passes farther from a box's centre than this torque [N m] over the box's
# weight is ranked down, by WEIGHT_BOX_TORQUE per N m beyond [1/(N m)]. Measured on the large
# carton (tuning raw draws 200-209, 10.3 N full): pinch lines 8 mm from its centre (~0.1 N m)
# held (slip 18-19 mm); 24-36 mm off horizontally, 60-80 mm above the centre (0.7-0.9 N m)
# turned 18-27 deg about the line and slipped 28-41 mm; 17 mm off and 82 mm up (0.9 N m) the
# tips slid off the top edge. 0.15 N m is above what any pinch on the paper's boxes asks (the
# vitamin box, 2.3 N, B 5 mm under its top: 55 mm, 0.13 N m), so their ranking is unchanged.
PINCH_TWIST_HOLD_NM = 0.15
WEIGHT_BOX_TORQUE = 4.0


class ObjectPartLike(Protocol):
    """A box around part of an object (perception's ObjectPart): centre (3,) [m], rotation
    (3, 3) R_base_part, full sides (3,) [m]."""

    @property
    def center(self) -> np.ndarray: ...

    @property
    def rotation(self) -> np.ndarray: ...

    @property
    def size(self) -> np.ndarray: ...


@dataclass(frozen=True, eq=False)
class TargetCandidate:
    """One palm orientation for a handle.

    Attributes:
        T_base_palm: (4, 4) palm target; B of the open hand lands on grasp_point.
        T_base_pregrasp: (4, 4) the same orientation, backed off along -approach.
        approach: (3,) unit direction in which the hand moves onto the handle (base frame).
        axis_sign: +1 if the hand's grasp axis (index -> pinky side) runs along +handle axis.
        tilt: where the handle axis lies in the palm frame, from the fingers' flexion axis (0,
            the 'wrap' rule) to the normal of the thumb-index line at S = d (1, 'pinch').
        grasp_point: (3,) where B lands [m]: the handle centre A moved by axial_shift [m]
            along the handle axis (0 is the paper's A = B).
        prior: score from the direction and the shift alone [-]; score: prior + joint margin
            weight [-].
        ik_checked: IK was run; reachable: IK solved the target and the pre-grasp.
        q_target, q_pregrasp: (n_arm,) IK solutions [rad] (None unless reachable).
        joint_margin: smallest distance of a joint from its limits over both solutions,
            as a fraction of its range, in [0, 0.5] [-].
        force_closure, epsilon: the finger solver's verdict at this pose (None: not solved;
            see HandTargetConfig.check_fingers).
    """

    T_base_palm: np.ndarray
    T_base_pregrasp: np.ndarray
    approach: np.ndarray
    axis_sign: int
    tilt: float
    grasp_point: np.ndarray
    axial_shift: float
    prior: float
    score: float
    ik_checked: bool = False
    reachable: bool = False
    q_target: np.ndarray | None = None
    q_pregrasp: np.ndarray | None = None
    joint_margin: float = 0.0
    force_closure: bool | None = None
    epsilon: float | None = None


def palm_target(A: np.ndarray, R_base_palm: np.ndarray, B_palm: np.ndarray) -> np.ndarray:
    """(4, 4) palm pose with rotation R that puts the hand point B_palm on A: p = A - R B."""
    T = np.eye(4)
    T[:3, :3] = R_base_palm
    T[:3, 3] = check_finite('A', A, shape=(3,)) - R_base_palm @ B_palm
    return T


def grasp_axis_palm(hand: HandKinematics, pinch: Pinch) -> np.ndarray:
    """(3,) unit: the direction the handle axis takes in the palm frame for this pinch,
    perpendicular to both the palm's facing direction and the thumb-index line."""
    axis = _cross(hand.approach_palm, pinch.line_palm)
    norm = float(np.linalg.norm(axis))
    if norm < _ZERO_NORM:
        raise InvalidInputError('the thumb-index line runs along the palm normal at this '
                                'width; no handle axis is perpendicular to both')
    axis /= norm
    return axis if float(axis @ hand.wrap_axis_palm) >= 0.0 else -axis


def tilted_axis_palm(hand: HandKinematics, pinch: Pinch, tilt: float) -> np.ndarray:
    """(3,) unit handle axis in the palm frame, ``tilt`` of the way (in angle) from the
    fingers' flexion axis (0) to ``grasp_axis_palm`` (1); both are perpendicular to the
    palm's facing direction, and so is every axis between them."""
    start, end = np.asarray(hand.wrap_axis_palm), grasp_axis_palm(hand, pinch)
    angle = float(np.arccos(np.clip(start @ end, -1.0, 1.0)))
    if angle < _ZERO_NORM:
        return end
    return (np.sin((1.0 - tilt) * angle) * start + np.sin(tilt * angle) * end) / np.sin(angle)


def hand_point(hand: HandKinematics, pinch: Pinch, config: HandTargetConfig) -> np.ndarray:
    """(3,) the palm-frame point put on the handle centre (``config.hand_centre``)."""
    if config.hand_centre == 'pinch_tips':
        return 0.5 * (pinch.thumb_tip + pinch.index_tip)
    return np.asarray(hand.B_palm)


def axial_shifts(extent: float, config: HandTargetConfig) -> np.ndarray:
    """Offsets s [m] along a handle of length ``extent`` [m] at which B may land (A + s axis):
    0 first, then +/- config.axial_step, ..., and +/- the largest that keeps B
    config.axial_margin inside the handle's ends."""
    row = axial_shifts_many(np.array([float(extent)]), config)[0]
    return row[np.isfinite(row)]


def axial_shifts_many(extents: np.ndarray, config: HandTargetConfig) -> np.ndarray:
    """``axial_shifts`` for handles of lengths ``extents`` (K,) [m] at once: (K, S) [m], row k
    the offsets of extents[k] followed by NaN (S: the longest row). A box's grasp axis, and
    so its length, differs per rotation: one call instead of ~150 (~5 ms)."""
    step = config.axial_step
    half = 0.5 * np.asarray(extents, dtype=np.float64) - config.axial_margin     # (K,)
    # As np.arange(step, half, step): ceil((half - step) / step) values step + i step.
    count = np.where(half > 0.0, np.maximum(np.ceil((half - step) / step), 0.0), 0.0)
    index = np.arange(int(count.max(initial=0.0)))
    steps = step + index * step                                                  # (N,)
    inner = np.count_nonzero((index < count[:, None])
                             & (steps < (half - 0.25 * step)[:, None]), axis=1)  # (K,)
    width = int(inner.max(initial=0)) + 1
    # Per row: the inner steps, then half itself (where half > 0), NaN after.
    ladder = np.full((len(half), width), np.nan)
    ladder[:, :width - 1] = np.where(np.arange(width - 1) < inner[:, None],
                                     steps[:width - 1], np.nan)
    ends = np.flatnonzero(half > 0.0)
    ladder[ends, inner[ends]] = half[ends]
    if not len(ends):
        return np.zeros((len(half), 1))
    shifts = np.full((len(half), 1 + 2 * width), np.nan)
    shifts[:, 0] = 0.0
    shifts[:, 1::2], shifts[:, 2::2] = ladder, -ladder
    return shifts


def balance_shift(handle: HandleLike, config: HandTargetConfig) -> float:
    """The shift [m] along a lying round handle to the middle of its object's span
    (``object_span``), inside the handle's grasp points; 0 for other handles.

    A handle's centre need not be its object's balance point: the ladle's handle centre lies
    4.9 cm from its centre of mass, away from the bowl, and a grasp there let the bowl pivot
    down out of the hand (bench seed 19). The span's middle is 1.1 cm from it.
    Upright handles and boxes keep their centre: their object hangs below the grasp.
    """
    span = getattr(handle, 'object_span', None)
    if span is None or handle.kind != 'cylinder' or is_upright(np.asarray(handle.axis)):
        return 0.0
    half = max(0.5 * float(handle.extent) - config.axial_margin, 0.0)
    return float(np.clip(0.5 * (float(span[0]) + float(span[1])), -half, half))


def candidate_orientations(hand: HandKinematics, surface: Surface, pinch: Pinch, *,
                           config: HandTargetConfig, finger_config: FingerSolverConfig,
                           approach_shape: np.ndarray | None = None,
                           axial_centre: float = 0.0,
                           object_span: tuple[float, float] | None = None,
                           pregrasp_above: bool = False,
                           object_parts: Sequence[ObjectPartLike] = ()
                           ) -> tuple[CandidateSet, int]:
    """Direction- and table-filtered candidates sorted by prior (best first), and how many
    (orientation, axial shift) pairs were generated (a box's before its fit test, which is
    not computed where the direction filter drops the rotation). approach_shape:
    (n_fingers,) active angles the hand approaches with [rad] (default: ``preshape`` with
    config.preshape_clearance); axial_centre: the shift [m] the axial prior prefers (0: the
    handle's centre; see balance_shift); object_span: (lo, hi) [m] the object's points along
    the axis from the handle's centre (Handle.object_span): an upright round handle then also
    gets the rim family (``rim_family``: B RIM_DEPTHS below the top, then RIM_SHALLOW_DEPTHS,
    ranked after those), and a thick lying one the raised family (``raised_family``), each
    ranked after every other candidate and checked against ``object_parts`` as they are;
    pregrasp_above: a lying round handle's leaning palms are also approached straight down,
    their pre-grasp above the target (see LEANING_APPROACH_DOWN_MIN); object_parts: boxes
    around what lies beyond a round handle's ends (perception's Handle.object_parts):
    poses whose hand, open or closing, would reach into one are dropped
    (``_fingers_reach_parts``)."""
    A, axis = surface.center, surface.axis
    outward = _outward(hand, A)
    box = surface if isinstance(surface, BoxSurface) else None
    upright = is_upright(axis)
    rotations, tilts, square = [], [], []
    tilt_fractions = config.tilt_fractions if box is not None or upright \
        else config.lying_tilt_fractions
    for tilt in tilt_fractions:
        axis_palm = tilted_axis_palm(hand, pinch, tilt)
        if box is None:
            made = _revolution_rotations(hand, axis, axis_palm, outward, config.approach_step)
        else:
            made = _box_rotations(box, pinch, axis_palm, config.approach_step)
            facing = _box_face_rotations(hand, box, axis_palm)
            square += [False] * len(made) + [True] * len(facing)
            made += facing
        rotations += [(R, sign, axis_palm) for R, sign in made]
        tilts += [tilt] * len(made)
    R = np.array([r for r, _, _ in rotations])                            # (K, 3, 3)
    signs = [sign for _, sign, _ in rotations]
    v = R @ hand.approach_palm                                            # (K, 3)
    shape = approach_shape if approach_shape is not None else preshape(
        hand, surface.pinch_diameter, clearance=config.preshape_clearance, config=finger_config)
    hull_points, hull_radii = hand.hull(shape)
    fallback = _NO_FALLBACK
    if isinstance(surface, ConeSurface) and upright and object_span is not None:
        rim = [rim_family(hand, surface, pinch, R, np.asarray(signs), np.asarray(tilts, float),
                          shape, (hull_points, hull_radii), object_span, outward, config,
                          depths=depths, handle_points=not shallow,
                          offset=fallback_prior_offset(config) if shallow else 0.0)
               for depths, shallow in ((RIM_DEPTHS, False), (RIM_SHALLOW_DEPTHS, True))]
        fallback = _joined([part for part in rim if part is not _NO_FALLBACK])
    elif isinstance(surface, ConeSurface) and not upright:
        fallback = raised_family(hand, surface, pinch, shape, (hull_points, hull_radii),
                                 outward, axial_centre, config)
    if fallback is not _NO_FALLBACK and len(object_parts):
        fallback = _clear_of_parts(hand, shape, fallback, object_parts)
    # An upright handle (taken from the side) is approached so that the thumb cannot push it
    # away: each rotation twice, moving along the palm normal and midway between the tips
    # (where the two differ), and the thumb sweep check drops those whose thumb crosses the
    # handle. Not a lying handle: there the oblique approaches from above, ranked first,
    # closed on the ladle's handle at its centre and the ladle pivoted on its bowl (6 of 20
    # bench trials failed 'lift', against 0 without), and the sweep check, with the thumb
    # pre-closed on the thin handle, left no pose at 3 of 3 ladle poses that lift without it.
    if box is None and upright:
        between = _between_the_tips(hand, shape, R, v, axis)
        differs = np.flatnonzero(np.sum(between * v, axis=1) < 1.0 - 1e-6)
        R = np.concatenate([R, R[differs]])
        v = np.concatenate([v, between[differs]])
        signs = signs + [signs[i] for i in differs]
        tilts = tilts + [tilts[i] for i in differs]
    elif box is None and pregrasp_above:
        # A lying handle far out: the palm leaning over it from beyond reaches it, but backing
        # off along its normal swings the open thumb through the handle or out of the arm's
        # reach (tuning raw draw 208: the pre-grasp 0.02-0.05 m back along the normal hit
        # the ladle, 0.08 m had no IK; 0.04-0.08 m straight up was clear and reached). So the
        # same palm also comes straight down onto the handle.
        # Only palms that face down at all: one facing sideways or up would come down onto
        # the handle with its back or its edge.
        downward = -v @ _UP
        leaning = np.flatnonzero((downward > 0.0) & (downward < 1.0 - LEANING_APPROACH_DOWN_MIN))
        R = np.concatenate([R, R[leaning]])
        v = np.concatenate([v, np.broadcast_to(-_UP, (len(leaning), 3))])
        signs = signs + [signs[i] for i in leaning]
        tilts = tilts + [tilts[i] for i in leaning]
    tilt_penalty = config.weight_untilted * (1.0 - np.array(tilts))
    # Where B lands, per rotation and axial shift (K, S, 3), NaN where a rotation has fewer
    # shifts; a cylinder's handle axis is the same for every rotation, a box's grasp axis
    # (the hand's, in the base frame) and depth are the rotation's.
    if box is None:
        assert not isinstance(surface, BoxSurface)  # for the type checker
        shifts = axial_shifts(surface.extent, config)[None, :]           # (1, S)
        halves = np.full(len(R), max(0.5 * surface.extent, _ZERO_NORM))
        grasp_points = np.broadcast_to(A + shifts[0][:, None] * axis, (len(R), shifts.size, 3))
    else:
        # A box's approach directions first (cheap), so that the depths, the costly part
        # (~60 % of a box's candidates), are computed only for the rotations whose approach
        # the direction filter keeps: the others are dropped whatever their depth.
        v = _box_approaches(box, v, np.array(square))
        direction_ok = _direction_ok(v, outward, config)
        shifts, halves, grasp_points = _box_grasp_points(
            hand, box, R, v, np.array([r @ a for r, _, a in rotations]),
            np.flatnonzero(direction_ok), hull_points, hull_radii, config)
    shifts = np.broadcast_to(shifts, grasp_points.shape[:2])
    # Palm positions p = grasp point - R B (K, S, 3); the hand's lowest point, at the target
    # and at the pre-grasp, from its bounding spheres.
    positions = grasp_points - (R @ hand_point(hand, pinch, config))[:, None, :]
    ok = _allowed(hand, surface, shape, (hull_points, hull_radii), R, v, v, positions,
                  outward, config, sweep=upright)
    # Only the parts beyond the handle's ends: fingers closing on a part beside it (a mug's
    # loop) hook it, and the planner keeps the approaching fingers off it (planning.scene).
    beyond = [part for part in object_parts if isinstance(surface, ConeSurface) and abs(
        float((np.asarray(part.center) - A) @ axis)) > 0.5 * float(surface.extent)]
    if beyond:
        ok[ok] = ~_fingers_reach_parts(hand, shape, R, positions, ok, beyond)
    prior = (config.weight_above * (-v @ _UP) + config.weight_outward * (v @ outward)
             - tilt_penalty)[:, None] \
        - config.weight_axial * np.abs(shifts - axial_centre) / halves[:, None]
    if box is not None:
        prior = prior - box_torque_penalty(box_gravity_torque(hand, box, pinch, R,
                                                              grasp_points, config))
    k, j = np.nonzero(ok)
    generated = int(np.count_nonzero(np.isfinite(shifts)))
    arrays: tuple[np.ndarray, ...] = (R[k], positions[k, j], v[k], np.asarray(signs)[k],
                                      np.asarray(tilts, dtype=float)[k], grasp_points[k, j],
                                      shifts[k, j], prior[k, j])
    if fallback is not _NO_FALLBACK:
        arrays = tuple(np.concatenate([a, b]) for a, b in zip(arrays, fallback.arrays))
        generated += fallback.generated
    R_k, position_k, v_k, sign_k, tilt_k, point_k, shift_k, prior_k = arrays
    order = np.argsort(-prior_k, kind='stable')
    T = np.zeros((len(order), 4, 4))
    T[:, :3, :3] = R_k[order]
    T[:, :3, 3] = position_k[order]
    T[:, 3, 3] = 1.0
    return CandidateSet(T_base_palm=T, approach=v_k[order], axis_sign=sign_k[order],
                        tilt=tilt_k[order], grasp_point=point_k[order],
                        axial_shift=shift_k[order], prior=prior_k[order],
                        pregrasp_distance=config.pregrasp_distance), generated


def box_gravity_torque(hand: HandKinematics, box: BoxSurface, pinch: Pinch, R: np.ndarray,
                       grasp_points: np.ndarray, config: HandTargetConfig) -> np.ndarray:
    """(K, S) [N m] the largest gravity torque a box can exert about the thumb-index line of
    palm rotations R (K, 3, 3) putting the hand point on grasp_points (K, S, 3) [m] (NaN stays
    NaN): the box's weight (its visible volume full of water, BOX_FILL_DENSITY) times the
    distance of its centre from the line at S = d (the lever once the box swings about it).

    Why: a heavy box pinched off its centre turns about the pinch line (the large carton, 1.04
    kg, 18-27 deg with the fingertips still, so the robot's fingers did not see it), or,
    pinched near its top, slides out past the edge; one pinched through its centre hangs."""
    mid_palm = 0.5 * (pinch.thumb_tip + pinch.index_tip) - hand_point(hand, pinch, config)
    offset = box.center - (grasp_points + (R @ mid_palm)[:, None, :])        # (K, S, 3)
    line = R @ pinch.line_palm                                             # (K, 3)
    along = np.einsum('ksi,ki->ks', offset, line)
    lever = np.linalg.norm(offset - along[..., None] * line[:, None, :], axis=-1)
    weight = BOX_FILL_DENSITY * STANDARD_GRAVITY * float(np.prod(2.0 * np.asarray(box.half)))
    return weight * lever


def box_torque_penalty(torque: np.ndarray) -> np.ndarray:
    """The prior's penalty [-] of an estimated gravity torque about the pinch line [N m]
    (``box_gravity_torque``): WEIGHT_BOX_TORQUE per N m beyond PINCH_TWIST_HOLD_NM."""
    with np.errstate(invalid='ignore'):
        return WEIGHT_BOX_TORQUE * np.maximum(np.asarray(torque) - PINCH_TWIST_HOLD_NM, 0.0)


def _allowed(hand: HandKinematics, surface: Surface, shape: np.ndarray,
             hull: tuple[np.ndarray, np.ndarray], R: np.ndarray, normals: np.ndarray,
             v: np.ndarray, positions: np.ndarray, outward: np.ndarray,
             config: HandTargetConfig, *, sweep: bool) -> np.ndarray:
    """(K, S) bool: the poses (rotations R (K, 3, 3), palm positions (K, S, 3) [m], NaN for
    none) the direction and table filters keep, for a hand preshaped to ``shape`` facing
    ``normals`` (K, 3) and moving in along v (K, 3), its bounding spheres ``hull`` (centres
    (M, 3) in the palm frame [m], radii (M,) [m]): not from below, not from beyond the
    object towards the torso (both judged on ``normals``), the hand's lowest bounding sphere
    at the target and the pre-grasp above the table; with ``sweep``, the thumb not passing
    through the handle on the way in."""
    hull_points, hull_radii = hull
    hull_low = np.min(hull_points @ R[:, 2, :].T - hull_radii[:, None], axis=0)   # (K,)
    lowest = hull_low[:, None] + positions[..., 2] \
        - np.maximum(0.0, config.pregrasp_distance * v[:, 2])[:, None]
    direction_ok = _direction_ok(normals, outward, config)
    with np.errstate(invalid='ignore'):
        ok = direction_ok[:, None] & (lowest >= config.table_height + config.table_clearance)
    if sweep:
        ok[ok] = ~_thumb_sweeps_through(hand, surface, shape, R, v, positions, ok,
                                        config.pregrasp_distance)
    return ok


@dataclass(frozen=True, eq=False)
class FallbackFamily:
    """A fallback family's filtered candidates as arrays, in CandidateSet's field order
    (rotations (N, 3, 3), palm positions (N, 3) [m], approaches (N, 3), axis signs (N,), tilts
    (N,), grasp points (N, 3) [m], axial shifts (N,) [m], priors (N,)), and how many
    (orientation, grasp point, approach) triples were generated."""

    arrays: tuple[np.ndarray, ...]
    generated: int


_NO_FALLBACK = FallbackFamily(arrays=(), generated=0)


def rim_family(hand: HandKinematics, surface: ConeSurface, pinch: Pinch, R: np.ndarray,
               signs: np.ndarray, tilts: np.ndarray, shape: np.ndarray,
               hull: tuple[np.ndarray, np.ndarray], object_span: tuple[float, float],
               outward: np.ndarray,
               config: HandTargetConfig, *, depths: Sequence[float] = RIM_DEPTHS,
               handle_points: bool = True, offset: float = 0.0) -> FallbackFamily:
    """Palm poses for an upright round handle that the side grasps above leave out, ranked
    after all of them (their prior less ``fallback_prior_offset``, and less ``offset``): the
    side-grasp rotations R (K, 3, 3) (axis signs and tilts (K,)) with B high on the object,
    ``depths`` [m] below its top (``object_span``), where the upper fingers hold its rim and
    the lower ones the handle, approached from the side (as the side grasps); and with B at
    those heights and (``handle_points``) at the handle's own grasp points, approached
    straight down (the pre-grasp above the grasp).

    Why: on the short cans and tins (115-118 mm tall, detected handles 30-58 mm long about
    their middle) a side grasp with B on the handle puts the little finger into the table,
    and where it does not, IK reaches the palm target but no pre-grasp back along the palm
    normal (the wrist's yaw and the forearm's roll at their limits). The region
    (sim.reachability) reaches these objects with B 5-15 mm below the top and its IK
    solution raised by the lift height: a pre-grasp straight above the grasp is the lift's
    first part reversed, and the hand then slides down over the rim as over a sleeve (the
    open thumb and fingers wider apart than the object). An object whose top lies more than
    RIM_MAX_ABOVE_HANDLE above the handle's upper end (a bottle's neck) gets no rim grasps.
    """
    axis = surface.axis
    up = 1.0 if float(axis[2]) > 0.0 else -1.0
    top = float(object_span[1]) if up > 0.0 else -float(object_span[0])
    half = 0.5 * surface.extent
    standard = axial_shifts(surface.extent, config)
    rim_shifts = [up * (top - c) for c in depths
                  if top - half <= RIM_MAX_ABOVE_HANDLE and top - c > half - config.axial_margin]
    if not rim_shifts and not handle_points:
        return _NO_FALLBACK
    n = R @ hand.approach_palm                                                 # (K, 3)
    down = np.broadcast_to(-_UP, n.shape)
    # (approach, shifts) pairs: from the side at the rim (midway between the tips, as the side
    # grasps: along the palm normal the thumb crosses the object), straight down everywhere.
    groups = [(_between_the_tips(hand, shape, R, n, axis), np.asarray(rim_shifts)),
              (down, np.concatenate([standard if handle_points else [], rim_shifts]))]
    B = hand_point(hand, pinch, config)
    tilt_penalty = config.weight_untilted * (1.0 - tilts)
    # The thumb's sweep is checked against the object up to its top, not the handle alone
    # (no surface beyond the handle's ends: the rim would pass as free).
    whole = standing_on(surface, config.table_height, object_span)
    parts = []
    for v, shifts in groups:
        if not len(shifts):
            continue
        points = np.broadcast_to(surface.center + shifts[:, None] * axis,
                                 (len(R), len(shifts), 3))                   # (K, S, 3)
        shift_prior = config.weight_axial * np.minimum(np.abs(shifts) / max(half, _ZERO_NORM),
                                                       1.0)
        parts.append(_family_part(hand, whole, shape, hull, R, n, v, B, points,
                                  np.broadcast_to(shifts, points.shape[:2]),
                                  tilt_penalty[:, None] + shift_prior[None, :] + offset,
                                  signs, tilts, outward, config, sweep=True))
    return _joined(parts)


def raised_family(hand: HandKinematics, surface: ConeSurface, pinch: Pinch,
                  shape: np.ndarray, hull: tuple[np.ndarray, np.ndarray],
                  outward: np.ndarray, axial_centre: float, config: HandTargetConfig
                  ) -> FallbackFamily:
    """Palm poses for a lying round handle with B raised off its axis towards the palm, to
    RAISED_DEPTHS inside its surface (the thumb and index close across its upper part,
    no finger passes under it), at every tilt of config.tilt_fractions and grasp point along
    it; ranked after every other candidate (their prior less ``fallback_prior_offset``).

    Why: the lying bottle (r 32.5 mm, its axis 33 mm above the table) had every palm
    orientation with B on its axis filtered out, the open fingers in the table; the region
    (sim.reachability) reaches it with B 15 mm below its top, untilted (the handle along the
    fingers' flexion axis), leaning 30 deg from straight down. A handle thinner than a
    clearance gets no pose at that depth.
    """
    axis = surface.axis
    rotations, signs, tilts = [], [], []
    for tilt in config.tilt_fractions:
        made = _revolution_rotations(hand, axis, tilted_axis_palm(hand, pinch, tilt), outward,
                                     config.approach_step)
        rotations += [R for R, _ in made]
        signs += [sign for _, sign in made]
        tilts += [tilt] * len(made)
    R = np.array(rotations)
    n = R @ hand.approach_palm                                                 # (K, 3)
    depths = np.array([surface.radius - c for c in RAISED_DEPTHS if surface.radius - c > 0.0])
    if not len(depths):
        return _NO_FALLBACK
    shifts = axial_shifts(surface.extent, config)
    half = max(0.5 * surface.extent, _ZERO_NORM)
    # (K, S * D, 3): B at each grasp point along the axis, moved back along the palm normal.
    along = surface.center + shifts[:, None] * axis                            # (S, 3)
    points = (along[None, :, None, :] - depths[None, None, :, None] * n[:, None, None, :]
              ).reshape(len(R), -1, 3)
    flat_shifts = np.repeat(shifts, len(depths))
    tilt_array = np.asarray(tilts, dtype=float)
    prior_terms = config.weight_untilted * (1.0 - tilt_array)[:, None] \
        + config.weight_axial * np.abs(flat_shifts - axial_centre)[None, :] / half
    return _joined([_family_part(hand, surface, shape, hull, R, n, n,
                                 hand_point(hand, pinch, config), points,
                                 np.broadcast_to(flat_shifts, points.shape[:2]), prior_terms,
                                 np.asarray(signs), tilt_array, outward, config,
                                 sweep=False)])


def _family_part(hand: HandKinematics, surface: Surface, shape: np.ndarray,
                 hull: tuple[np.ndarray, np.ndarray], R: np.ndarray, n: np.ndarray,
                 v: np.ndarray, B: np.ndarray, points: np.ndarray, shifts: np.ndarray,
                 penalties: np.ndarray, signs: np.ndarray, tilts: np.ndarray,
                 outward: np.ndarray, config: HandTargetConfig, *, sweep: bool
                 ) -> FallbackFamily:
    """The filtered poses of rotations R (K, 3, 3) (palm normals n (K, 3), approaches v
    (K, 3), axis signs and tilts (K,)) putting the hand point B (3,) on grasp points (K, S, 3)
    [m] (axial shifts (K, S) [m]), with the prior of the direction less ``penalties`` (K, S)
    and less ``fallback_prior_offset``."""
    positions = points - (R @ B)[:, None, :]                                   # (K, S, 3)
    ok = _allowed(hand, surface, shape, hull, R, n, v, positions, outward, config, sweep=sweep)
    prior = (config.weight_above * (-n @ _UP) + config.weight_outward * (n @ outward))[:, None] \
        - penalties - fallback_prior_offset(config)
    k, j = np.nonzero(ok)
    arrays = (R[k], positions[k, j], v[k], signs[k], tilts[k], points[k, j], shifts[k, j],
              prior[k, j])
    return FallbackFamily(arrays=arrays, generated=int(ok.size))


def _clear_of_parts(hand: HandKinematics, shape: np.ndarray, family: FallbackFamily,
                    parts: Sequence[ObjectPartLike]) -> FallbackFamily:
    """The family without its poses whose hand, open or closing, comes near one of the object's
    ``parts`` (``_fingers_reach_parts``, as for the other candidates).

    The rim grasps of the wire-handle tin (tuning raw draw 200) came down over its top with
    the fingers through the wire's box (seen as the object's part beyond the body's handle):
    the tin was knocked 0.19 m away before the fingers closed."""
    R, positions = family.arrays[0], family.arrays[1]
    if not len(R):
        return family
    ok = np.ones((len(R), 1), dtype=bool)
    keep = ~_fingers_reach_parts(hand, shape, R, positions[:, None, :], ok, parts)
    return FallbackFamily(arrays=tuple(a[keep] for a in family.arrays),
                          generated=family.generated)


def _joined(parts: list[FallbackFamily]) -> FallbackFamily:
    """The parts' candidates in one family (none: an empty one)."""
    if not parts:
        return _NO_FALLBACK
    return FallbackFamily(arrays=tuple(np.concatenate(a) for a in zip(*(p.arrays
                                                                        for p in parts))),
                          generated=sum(p.generated for p in parts))


def fallback_prior_offset(config: HandTargetConfig) -> float:
    """How far [-] a fallback family's priors are moved below the others: twice the widest
    spread of the prior's terms, so that every fallback ranks after every other candidate."""
    return 2.0 * (config.weight_above + config.weight_outward + config.weight_untilted
                  + config.weight_axial)


class CandidateSet(Sequence[TargetCandidate]):
    """Candidates as arrays, sorted by prior (best first); a TargetCandidate is made when
    indexed (there are hundreds, and IK looks at a few). Arrays: T_base_palm (N, 4, 4),
    approach (N, 3), axis_sign (N,), tilt (N,), grasp_point (N, 3), axial_shift (N,),
    prior (N,)."""

    def __init__(self, *, T_base_palm: np.ndarray, approach: np.ndarray, axis_sign: np.ndarray,
                 tilt: np.ndarray, grasp_point: np.ndarray, axial_shift: np.ndarray,
                 prior: np.ndarray, pregrasp_distance: float) -> None:
        self.T_base_palm, self.approach, self.axis_sign = T_base_palm, approach, axis_sign
        self.tilt, self.grasp_point, self.axial_shift = tilt, grasp_point, axial_shift
        self.prior, self._back_off = prior, pregrasp_distance

    def __len__(self) -> int:
        return len(self.prior)

    def pregrasp_poses(self) -> np.ndarray:
        """(N, 4, 4) the pre-grasp poses: each palm target backed off along -approach."""
        T = self.T_base_palm.copy()
        T[:, :3, 3] -= self._back_off * self.approach
        return T

    @overload
    def __getitem__(self, index: int) -> TargetCandidate: ...
    @overload
    def __getitem__(self, index: slice) -> list[TargetCandidate]: ...

    def __getitem__(self, index: int | slice) -> TargetCandidate | list[TargetCandidate]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if not -len(self) <= index < len(self):
            raise IndexError(index)
        T = self.T_base_palm[index]
        T_pre = T.copy()
        T_pre[:3, 3] -= self._back_off * self.approach[index]
        prior = float(self.prior[index])
        return TargetCandidate(T_base_palm=_frozen(T), T_base_pregrasp=_frozen(T_pre),
                               approach=_frozen(self.approach[index]),
                               axis_sign=int(self.axis_sign[index]),
                               tilt=float(self.tilt[index]),
                               grasp_point=_frozen(self.grasp_point[index]),
                               axial_shift=float(self.axial_shift[index]), prior=prior,
                               score=prior)


def _outward(hand: HandKinematics, A: np.ndarray) -> np.ndarray:
    """Horizontal unit direction from the shoulder to A (forward if A is above it)."""
    horizontal = A - hand.shoulder_base
    horizontal = horizontal - _UP * float(horizontal @ _UP)
    norm = float(np.linalg.norm(horizontal))
    return horizontal / norm if norm > _ZERO_NORM else _FORWARD


def _revolution_rotations(hand: HandKinematics, axis: np.ndarray, axis_palm: np.ndarray,
                          outward: np.ndarray, step: float) -> list[tuple[np.ndarray, int]]:
    """Rotations for approach directions around the axis, every ``step``, from the most
    outward one, with the hand's grasp axis along +/- the handle axis."""
    e1 = outward - axis * float(outward @ axis)
    if np.linalg.norm(e1) < _ZERO_NORM:
        e1 = _cross(axis, _FORWARD) if abs(float(axis @ _FORWARD)) < 1.0 - _ZERO_NORM \
            else _cross(axis, _UP)
    e1 /= np.linalg.norm(e1)
    e2 = _cross(axis, e1)
    n = hand.approach_palm
    R_palm_grasp = np.column_stack([_cross(axis_palm, n), axis_palm, n])
    count = max(int(np.floor(2.0 * np.pi / step + 1e-9)), 1)
    angles = np.arange(count) * (2.0 * np.pi / count)
    approaches = np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2     # (count, 3)
    # Per approach both signs, as arrays (the same arithmetic as one matrix at a time: a
    # lying handle's five tries built ~60 of them each, 4-6 ms a ladle target).
    signs = np.tile([1, -1], count)                                              # (2 count,)
    v = np.repeat(approaches, 2, axis=0)
    grasp_axes = signs[:, None] * axis
    R_base_grasp = np.stack([_cross_rows(grasp_axes, v), grasp_axes, v], axis=-1)
    return list(zip(R_base_grasp @ R_palm_grasp.T, signs.tolist()))


def _box_rotations(box: BoxSurface, pinch: Pinch, axis_palm: np.ndarray, step: float
                   ) -> list[tuple[np.ndarray, int]]:
    """Rotations putting the thumb-index line (at S = d) across the box's width, both ways,
    with the hand turned about that line every ``step``: the hand's grasp axis then sweeps
    the plane across the width, from along the box's axis (a side grasp of an upright box)
    to across it (from above). A sign of -1 marks the grasp axis running against the box's
    axis."""
    line = pinch.line_palm - axis_palm * float(pinch.line_palm @ axis_palm)
    line /= np.linalg.norm(line)
    basis_palm = np.column_stack([line, axis_palm, _cross(line, axis_palm)])
    width = box.pinch_direction
    axis = box.axis - width * float(box.axis @ width)
    axis /= np.linalg.norm(axis)
    count = max(int(np.floor(2.0 * np.pi / step + 1e-9)), 1)
    angles = np.arange(count) * (2.0 * np.pi / count)
    grasp_axes = np.cos(angles)[:, None] * axis + np.sin(angles)[:, None] * _cross(width, axis)
    # The sign per row with 1-d dot products, as the rows' own: across the box's axis the
    # product is ~1e-17, and its sign must not depend on how it is summed.
    signs = [1 if grasp_axis @ box.axis >= 0 else -1 for grasp_axis in grasp_axes]
    result = []
    for flip in (1.0, -1.0):
        across = np.broadcast_to(flip * width, grasp_axes.shape)
        basis_base = np.stack([across, grasp_axes, _cross_rows(across, grasp_axes)], axis=-1)
        result += list(zip(basis_base @ basis_palm.T, signs))
    return result


def _box_face_rotations(hand: HandKinematics, box: BoxSurface, axis_palm: np.ndarray
                        ) -> list[tuple[np.ndarray, int]]:
    """Rotations square to a face: the palm facing it (the approach along a box axis), the
    hand's grasp axis along another box axis, both ways; the fingers then wrap the box and
    the thumb-index line crosses it obliquely (the palm's facing direction is not across
    the thumb-index line). A sign of -1 marks the grasp axis running against the box's
    axis, 0 a grasp axis across it."""
    n = hand.approach_palm
    basis_palm = np.column_stack([_cross(axis_palm, n), axis_palm, n])
    approaches, grasp_axes = [], []
    for g in range(3):
        for a in range(3):
            if a == g:
                continue
            for approach_sign in (1.0, -1.0):
                for grasp_sign in (1.0, -1.0):
                    approaches.append(approach_sign * box.R_base_box[:, a])
                    grasp_axes.append(grasp_sign * box.R_base_box[:, g])
    v, grasp_axis = np.array(approaches), np.array(grasp_axes)
    basis_base = np.stack([_cross_rows(grasp_axis, v), grasp_axis, v], axis=-1)
    # Products of box axes: +/-1 or ~1e-17, so rounding the whole array at once is safe.
    signs = np.sign(np.round(grasp_axis @ box.axis, 6)).astype(int).tolist()
    return list(zip(basis_base @ basis_palm.T, signs))


def _direction_ok(v: np.ndarray, outward: np.ndarray, config: HandTargetConfig) -> np.ndarray:
    """(K,) bool: the approaches v (K, 3) neither come from below (config.max_approach_up)
    nor from beyond the object towards the torso (config.min_approach_outward)."""
    return (v @ _UP <= config.max_approach_up) & (v @ outward >= config.min_approach_outward)


def _box_approaches(box: BoxSurface, v: np.ndarray, square: np.ndarray) -> np.ndarray:
    """(K, 3) the directions in which the hand moves onto a box, for rotations with palm
    normals v (K, 3) and family ``square`` (K,).

    A pinch across the width slides in along the faces of the width (the palm's facing
    direction crosses them at ~45 deg, and moving along it swept the thumb over the box's
    top: measured, the approach was blocked); a hand square to a face moves along its
    facing direction."""
    width = box.pinch_direction
    along_faces = v - np.outer(v @ width, width)
    along_faces /= np.maximum(np.linalg.norm(along_faces, axis=1, keepdims=True), _ZERO_NORM)
    return np.where(square[:, None], v, along_faces)


def _box_grasp_points(hand: HandKinematics, box: BoxSurface, R: np.ndarray, v: np.ndarray,
                      grasp_axes: np.ndarray, rows: np.ndarray, hull_points: np.ndarray,
                      hull_radii: np.ndarray, config: HandTargetConfig
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For rotations R (K, 3, 3) with approaches v (K, 3) (``_box_approaches``) and grasp
    axes (K, 3): the axial shifts (K, S) [m] (NaN: none), half extents along the grasp axes
    (K,) [m] and where B lands (K, S, 3) [m], computed at the rotations ``rows`` (R's
    indices) only (NaN at the others, and where the box does not fit the hand)."""
    A = box.center
    extents = 2.0 * _ray_exit(box, grasp_axes)                             # (K,)
    shifts = axial_shifts_many(extents, config)                            # (K, S)
    grasp_points = np.full(shifts.shape + (3,), np.nan)
    if len(rows):
        kept = shifts[rows]
        along = np.nan_to_num(kept)[..., None] * grasp_axes[rows][:, None, :]   # (k, S, 3)
        depth = _box_depth_offsets(hand, box, R[rows], v[rows], along, hull_points,
                                   hull_radii, config)
        points = A + along - depth[..., None] * v[rows][:, None, :]
        # Dropped: a hand that clears the box only with B less than _MIN_BOX_GRASP_DEPTH
        # inside its near face (the box does not fit between the approaching fingers), and B
        # less than axial_margin inside any face.
        local = np.abs((points - A) @ box.R_base_box) - box.half           # (k, S, 3)
        with np.errstate(invalid='ignore'):
            points[np.isnan(kept)
                   | (depth > (_ray_exit(box, v[rows]) - _MIN_BOX_GRASP_DEPTH)[:, None])
                   | (np.max(local, axis=-1) > -config.axial_margin)] = np.nan
        grasp_points[rows] = points
    return shifts, np.maximum(0.5 * extents, _ZERO_NORM), grasp_points


def _ray_exit(box: BoxSurface, directions: np.ndarray) -> np.ndarray:
    """(K,) [m] how far from the box's centre a ray along each of directions (K, 3) (unit)
    leaves the box."""
    local = np.abs(directions @ box.R_base_box)
    with np.errstate(divide='ignore'):
        return np.min(np.where(local > _ZERO_NORM, box.half / local, np.inf), axis=1)


def _box_depth_offsets(hand: HandKinematics, box: BoxSurface, R: np.ndarray, v: np.ndarray,
                       along: np.ndarray, hull_points: np.ndarray, hull_radii: np.ndarray,
                       config: HandTargetConfig) -> np.ndarray:
    """(K, S) [m] how far to move B back, against the approach v (K, 3), from the box's centre
    moved by along (K, S, 3) [m], per rotation R (K, 3, 3), so that the approaching hand,
    spheres (M, 3) in the palm frame with radii (M,) [m], stays clear of the box: its palm
    by ``table_clearance``, its fingers by _FINGER_CLEARANCE. A box longer along the
    approach than the hand is deep is so taken by its near end."""
    # The spheres with B at the moved centre (K, S, M, 3) and their motion as B moves back
    # (K, 3), in the box frame; each sphere must leave the box grown by its radius and
    # clearance (a box, not a rounded one: a little conservative at the edges). Moving back,
    # a sphere leaves through the first face its ray meets, at the smallest slab exit.
    spheres = np.einsum('kij,mj->kmi', R, hull_points - np.asarray(hand.B_palm))
    spheres = (spheres[:, None, :, :] + along[:, :, None, :]) @ box.R_base_box
    motion = (-v @ box.R_base_box)[:, None, None, :]                       # (K, 1, 1, 3)
    clearance = np.full(len(hull_radii), _FINGER_CLEARANCE)
    clearance[:len(hand.rigid_hull_radii)] = config.table_clearance
    grown = box.half + (hull_radii + clearance)[:, None]                   # (M, 3)
    inside = np.all(np.abs(spheres) < grown, axis=-1)                      # (K, S, M)
    # The exits only of the spheres inside (~3 % of them on the juice and vitamin boxes),
    # each with the same arithmetic as over the whole array, so the same depths bit for bit.
    k, s, m = np.nonzero(inside)
    needed = np.zeros(inside.shape)                                        # (K, S, M)
    if len(k):
        moving = motion[k, 0, 0]                                           # (n, 3)
        with np.errstate(divide='ignore', invalid='ignore'):
            exits = (np.sign(moving) * grown[m] - spheres[k, s, m]) / moving
        exits = np.where(np.abs(moving) > _ZERO_NORM, exits, np.inf)
        needed[k, s, m] = np.min(exits, axis=-1)
    return np.max(needed, axis=-1)


def _between_the_tips(hand: HandKinematics, shape: np.ndarray, R: np.ndarray,
                      normals: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(K, 3) approach directions for rotations R (K, 3, 3) onto a round handle along
    ``axis``: the palm normals (K, 3) less their component along the line between the thumb
    and index tips preshaped to ``shape`` (across the handle), so that the handle slides in
    midway between the tips.

    This hand's thumb opposes the palm: its preshaped tip lies ~57 mm deeper along the palm
    normal than the index's, and moving along the normal swept the thumb's tip within ~5 mm
    of the bottle's surface (measured: the thumb pushed the bottle, the cup and the juice box
    in 5 of 100 bench trials)."""
    thumb = hand.fingers[0].tip_points(np.array([shape[0]]))[0]
    index = hand.fingers[1].tip_points(np.array([shape[1]]))[0]
    line = R @ (thumb - index)                                             # (K, 3)
    line -= np.outer(line @ axis, axis)
    line /= np.maximum(np.linalg.norm(line, axis=1, keepdims=True), _ZERO_NORM)
    v = normals - np.sum(normals * line, axis=1, keepdims=True) * line
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), _ZERO_NORM)


def _thumb_sweeps_through(hand: HandKinematics, surface: Surface, shape: np.ndarray,
                          R: np.ndarray, v: np.ndarray, positions: np.ndarray, ok: np.ndarray,
                          pregrasp_distance: float) -> np.ndarray:
    """(n,) for the n poses where ``ok`` (K, S): does the thumb, preshaped to ``shape``, pass
    through the handle on the straight approach from the pre-grasp (palm positions (K, S, 3),
    rotations (K, 3, 3), approach v (K, 3)) before its last _SWEEP_FREE_END of travel?

    The planner lets the fingers touch the object on the final approach (they must, at the
    end); where the thumb's path crosses the handle it pushes the object away before the
    fingers close (measured: 5 of 100 bench trials failed at 'approach', each pushed by the
    thumb's distal link, whose end pose was clear)."""
    capsules = hand.fingers[0].capsules(np.array([shape[0]]))[0]          # (C, 2, 3)
    fractions = np.linspace(0.0, 1.0, _SWEEP_POINTS_PER_CAPSULE)
    points = (capsules[:, :1, :] * (1.0 - fractions)[None, :, None]
              + capsules[:, 1:, :] * fractions[None, :, None]).reshape(-1, 3)  # (P, 3)
    radii = np.repeat(hand.fingers[0].capsule_radius, _SWEEP_POINTS_PER_CAPSULE)
    k, j = np.nonzero(ok)
    back = np.linspace(_SWEEP_FREE_END, pregrasp_distance, _SWEEP_STEPS)     # (T,)
    reach = radii + _FINGER_CLEARANCE                                           # (P,)
    # The palm's positions at each step back along v (n, T, 3); a thumb point is the palm
    # position plus R q (q: the point in the palm frame). The costly part is the surface
    # query (closest points and normals, ~30,000 points for a bottle): it runs only on the
    # points that can come within reach, screened with sums over the pose and the point
    # (not the points themselves): a point beyond a round handle's ends has no distance
    # (inf), one farther from its axis than the largest radius plus the reach, or farther
    # beyond a box's face than the reach, is at least that far from the surface. The
    # points kept are made as before, so their distances are the same.
    rotations = R[k]                                                            # (n, 3, 3)
    offsets = positions[k, j][:, None, :] - back[None, :, None] * v[k][:, None, :]
    relative = offsets - surface.center                                         # (n, T, 3)
    if isinstance(surface, ConeSurface):
        largest = surface.radius + abs(surface.slope) * 0.5 * surface.extent
        axis = surface.axis
        # along = (offset - centre) . axis + q . R^T axis; |rel|^2 likewise expanded.
        along = (relative @ axis)[:, :, None] + ((rotations.transpose(0, 2, 1) @ axis)
                                                 @ points.T)[:, None, :]       # (n, T, P)
        in_frame = np.einsum('nji,ntj->nti', rotations, relative)              # R^T (offset - c)
        squared = (np.einsum('nti,nti->nt', relative, relative)[:, :, None]
                   + 2.0 * in_frame @ points.T + np.einsum('pi,pi->p', points, points))
        limit = reach + largest + _SWEEP_SCREEN_MARGIN                          # (P,)
        maybe = (np.abs(along) <= 0.5 * surface.extent + _SWEEP_SCREEN_MARGIN) \
            & (squared - along ** 2 < limit ** 2)
    else:
        # In the box frame: (offset - centre) R_box + q (R^T R_box).
        local = (relative @ surface.R_base_box)[:, :, None, :] \
            + (points @ (rotations.transpose(0, 2, 1) @ surface.R_base_box))[:, None, :, :]
        maybe = np.max(np.abs(local) - surface.half, axis=-1) \
            < reach + _SWEEP_SCREEN_MARGIN                                      # (n, T, P)
    rows, steps, which = np.nonzero(maybe)
    hit = np.zeros(len(k), dtype=bool)
    if len(rows):
        placed = np.einsum('mij,mj->mi', rotations[rows], points[which]) + offsets[rows, steps]
        close = surface.query(placed).distance < reach[which]
        hit[rows[close]] = True
    return hit


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, 3) row-wise a x b of (K, 3) arrays, the same arithmetic as _cross."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=-1)


def _fingers_reach_parts(hand: HandKinematics, shape: np.ndarray, R: np.ndarray,
                         positions: np.ndarray, ok: np.ndarray,
                         parts: Sequence[ObjectPartLike]) -> np.ndarray:
    """(n,) for the n poses where ``ok`` (K, S): does the hand (palm rotations R (K, 3, 3) at
    positions (K, S, 3)), its fingers anywhere from ``shape`` (n_fingers,) [rad] to fully
    closed (PART_CHECK_CLOSURES), come within _FINGER_CLEARANCE of one of the object's
    ``parts`` (boxes)?

    The planner lets the fingers touch the object on the final approach (they must, on the
    handle), and its boxes of the parts beyond the handle are checked against the palm only;
    a ladle taken near its bowl with the little-finger side towards the bowl had its ring
    finger on the bowl's wall when the fingers began to close, and the closing fingers rolled
    the bowl into the palm and the wrist (tuning raw draws 210, 219: 'close', the wrist roll
    link on the ladle with 9.9 and 18.2 N). The hand turned the other way round, or further
    along the handle, leaves the bowl alone."""
    upper = np.asarray(hand.model.finger_upper, dtype=float)
    closures = [shape + f * (upper - shape) for f in PART_CHECK_CLOSURES]
    spheres = [hand.hull(c) for c in closures]
    points = np.concatenate([p for p, _ in spheres])                       # (M, 3)
    radii = np.concatenate([r for _, r in spheres]) + _FINGER_CLEARANCE    # (M,)
    k, j = np.nonzero(ok)
    placed = np.einsum('nij,mj->nmi', R[k], points) + positions[k, j][:, None, :]  # (n, M, 3)
    hit = np.zeros(len(k), dtype=bool)
    for part in parts:
        rotation = np.asarray(part.rotation, dtype=float)
        local = np.abs((placed - np.asarray(part.center, dtype=float)) @ rotation)
        grown = 0.5 * np.asarray(part.size, dtype=float)[None, None, :] + radii[None, :, None]
        hit |= np.any(np.all(local < grown, axis=-1), axis=1)
    return hit


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~10 us of argument handling per call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])

