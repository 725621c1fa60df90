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
approaches from below, from beyond the object towards the torso, and poses where the
approaching hand (pre-shaped, at the target or the pre-grasp) would dip into the table.
The prior prefers approaches from above, then away from the shoulder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np

from ar601m_grasp.errors import InvalidInputError, check_finite
from ar601m_grasp.grasp.config import FingerSolverConfig, HandTargetConfig
from ar601m_grasp.grasp.fingers import Pinch, preshape
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.surfaces import BoxSurface, Surface

_UP = np.array([0.0, 0.0, 1.0])
_FORWARD = np.array([1.0, 0.0, 0.0])  # REP-103: x forward, the fallback outward direction
_ZERO_NORM = 1e-9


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


def axial_shifts(surface: Surface, config: HandTargetConfig) -> np.ndarray:
    """Offsets s [m] along the handle axis at which B may land (A + s axis): 0 first, then
    +/- config.axial_step, ..., and +/- the largest that keeps B config.axial_margin inside
    the handle's ends."""
    half = 0.5 * _extent(surface) - config.axial_margin
    if half <= 0.0:
        return np.zeros(1)
    steps = np.arange(config.axial_step, half, config.axial_step)
    steps = np.append(steps[steps < half - 0.25 * config.axial_step], half)
    return np.concatenate([[0.0], np.column_stack([steps, -steps]).ravel()])


def candidate_orientations(hand: HandKinematics, surface: Surface, pinch: Pinch, *,
                           config: HandTargetConfig, finger_config: FingerSolverConfig,
                           approach_shape: np.ndarray | None = None
                           ) -> tuple[CandidateSet, int]:
    """Direction- and table-filtered candidates sorted by prior (best first), and how many
    (orientation, axial shift) pairs were generated. approach_shape: (n_fingers,) active
    angles the hand approaches with [rad] (default: ``preshape`` with
    config.preshape_clearance)."""
    A, axis = surface.center, surface.axis
    outward = _outward(hand, A)
    rotations, tilts = [], []
    for tilt in config.tilt_fractions:
        axis_palm = tilted_axis_palm(hand, pinch, tilt)
        made = (_box_rotations(hand, surface, pinch, axis_palm)
                if isinstance(surface, BoxSurface)
                else _revolution_rotations(hand, axis, axis_palm, outward, config.approach_step))
        rotations += made
        tilts += [tilt] * len(made)
    R = np.array([r for r, _ in rotations])                               # (K, 3, 3)
    signs = [sign for _, sign in rotations]
    tilt_penalty = config.weight_untilted * (1.0 - np.array(tilts))
    shifts = axial_shifts(surface, config)                                # (S,)
    shape = approach_shape if approach_shape is not None else preshape(
        hand, surface.pinch_diameter, clearance=config.preshape_clearance, config=finger_config)
    hull_points, hull_radii = hand.hull(shape)
    v = R @ hand.approach_palm                                            # (K, 3)
    # Palm positions p = A + s axis - R B (K, S, 3); the hand's lowest point, at the target
    # and at the pre-grasp, from its bounding spheres.
    grasp_points = A + shifts[:, None] * axis                             # (S, 3)
    positions = grasp_points[None, :, :] - (R @ hand_point(hand, pinch, config))[:, None, :]
    hull_low = np.min(hull_points @ R[:, 2, :].T - hull_radii[:, None], axis=0)   # (K,)
    lowest = hull_low[:, None] + positions[..., 2] \
        - np.maximum(0.0, config.pregrasp_distance * v[:, 2])[:, None]
    direction_ok = (v @ _UP <= config.max_approach_up) & \
        (v @ outward >= config.min_approach_outward)
    ok = direction_ok[:, None] & (lowest >= config.table_height + config.table_clearance)
    half = max(0.5 * _extent(surface), _ZERO_NORM)
    prior = (config.weight_above * (-v @ _UP) + config.weight_outward * (v @ outward)
             - tilt_penalty)[:, None] - config.weight_axial * np.abs(shifts)[None, :] / half
    k, j = np.nonzero(ok)
    order = np.argsort(-prior[k, j], kind='stable')
    k, j = k[order], j[order]
    T = np.zeros((len(k), 4, 4))
    T[:, :3, :3] = R[k]
    T[:, :3, 3] = positions[k, j]
    T[:, 3, 3] = 1.0
    return CandidateSet(T_base_palm=T, approach=v[k], axis_sign=np.asarray(signs)[k],
                        tilt=np.asarray(tilts, dtype=float)[k], grasp_point=grasp_points[j],
                        axial_shift=shifts[j], prior=prior[k, j],
                        pregrasp_distance=config.pregrasp_distance), R.shape[0] * len(shifts)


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


def _extent(surface: Surface) -> float:
    """The handle's length along its axis [m]."""
    if isinstance(surface, BoxSurface):
        return float(2.0 * np.abs(surface.R_base_box.T @ surface.axis) @ surface.half)
    return surface.extent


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
    result = []
    for v in approaches:
        for sign in (1, -1):
            R_base_grasp = np.column_stack([_cross(sign * axis, v), sign * axis, v])
            result.append((R_base_grasp @ R_palm_grasp.T, sign))
    return result


def _box_rotations(hand: HandKinematics, box: BoxSurface, pinch: Pinch, axis_palm: np.ndarray
                   ) -> list[tuple[np.ndarray, int]]:
    """The four rotations putting the thumb-index line (at S = d) across the box's width and
    the hand's grasp axis along the box's axis."""
    line = pinch.line_palm - axis_palm * float(pinch.line_palm @ axis_palm)
    line /= np.linalg.norm(line)
    basis_palm = np.column_stack([line, axis_palm, _cross(line, axis_palm)])
    width = box.pinch_direction
    axis = box.axis - width * float(box.axis @ width)
    axis /= np.linalg.norm(axis)
    result = []
    for sign in (1, -1):
        for flip in (1.0, -1.0):
            basis_base = np.column_stack([flip * width, sign * axis,
                                          _cross(flip * width, sign * axis)])
            result.append((basis_base @ basis_palm.T, sign))
    return result


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~10 us of argument handling per call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _frozen(array: np.ndarray) -> np.ndarray:
    out = np.array(array, dtype=np.float64)
    out.setflags(write=False)
    return out
