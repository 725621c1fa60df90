"""The finger solver: each finger has one active angle, the rest follow it as mimic joints.

The paper's method (Khusnutdinov et al., 2019): flex the thumb and the index together while
tracking the distance S of their tips, and take the angles that minimise |S - d|, d = the
handle's diameter; then flex the middle, ring and pinky until the grasp is force closure.

What we add: the thumb and the index follow one path, each angle moving in proportion to its
range (tau in [0, 1]), and S(tau) = d is solved on the part of the path before S is smallest
(after it the tips cross). Each other finger flexes until one of its phalanx
capsules (radius from the URDF collision cylinder) touches the handle's surface, found on a
grid and refined by nested grids; a finger that never touches it, typically because it flexes
beyond the handle's extent, is reported, not hidden. Every finger is then commanded a squeeze
margin past touching so that it presses. The contacts (the thumb and index tips, the touching
points of the others) with their inward normals go to the force-closure test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from ar601m_grasp.arrays import frozen_array as _frozen
from ar601m_grasp.errors import InvalidInputError, check_finite, check_rigid
from ar601m_grasp.grasp.config import FingerSolverConfig
from ar601m_grasp.grasp.force_closure import Contact, GraspQuality, evaluate_grasp
from ar601m_grasp.grasp.hand import FingerChain, HandKinematics
from ar601m_grasp.grasp.surfaces import BoxSurface, HandleLike, Surface, surface_from_handle

_END_FACE_COSINE = 0.5  # a box contact normal this close to the box's axis is on an end
_MIN_SLOPE = 1e-6  # m/rad: a finger touching this slowly is taken to press no further
MM = 1e3  # metres to millimetres, for messages


class HandleTooLargeError(InvalidInputError):
    """The handle is wider than the open thumb-index distance: the pinch cannot take it."""


class HandleTooSmallError(InvalidInputError):
    """The handle is thinner than the closest the thumb and index tips come."""


@dataclass(frozen=True)
class Pinch:
    """The thumb-index solution: path parameter tau [0, 1], the two active angles [rad], the
    tip distance S [m] and |S - d| [m], the tips (3,) in the palm frame [m]."""

    tau: float
    thumb_angle: float
    index_angle: float
    distance: float
    error: float
    thumb_tip: np.ndarray
    index_tip: np.ndarray

    @property
    def line_palm(self) -> np.ndarray:
        """(3,) unit direction from the thumb tip to the index tip, palm frame."""
        line = self.index_tip - self.thumb_tip
        return line / np.linalg.norm(line)


@dataclass(frozen=True)
class FingerContact:
    """One finger touching the handle: point (3,) and inward normal (3,) in the base frame,
    gap: signed distance of the finger from the surface at the touching angle [m]."""

    finger: str
    link: str
    point: np.ndarray
    normal: np.ndarray
    gap: float


@dataclass(frozen=True, eq=False)
class FingerSolution:
    """The fingers' grasp of one handle.

    Attributes:
        finger_names: (n_fingers,) model order; joint_names: (n_finger_joints,) model order.
        contact_active: (n_fingers,) active angles at which each finger touches [rad].
        active: (n_fingers,) commanded active angles, touching + squeeze [rad].
        positions: (n_finger_joints,) all commanded joint positions, active and mimic [rad].
        diameter: d [m]; thumb_index_distance: S at the touching pinch [m];
        distance_error: |S - d| [m].
        contacts: the touching fingers' contacts; untouched: fingers that closed without
            touching the handle; quality: the force-closure verdict on the contacts.
        warnings: what is doubtful about the grasp, in words; message: a summary.
    """

    finger_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    contact_active: np.ndarray
    active: np.ndarray
    positions: np.ndarray
    diameter: float
    thumb_index_distance: float
    distance_error: float
    contacts: tuple[FingerContact, ...]
    untouched: tuple[str, ...]
    quality: GraspQuality
    warnings: tuple[str, ...]
    message: str

    @property
    def force_closure(self) -> bool:
        return self.quality.force_closure

    @property
    def epsilon(self) -> float:
        return self.quality.epsilon


# --- the thumb-index pinch ----------------------------------------------------------------

def pinch_angles(hand: HandKinematics, tau: np.ndarray | float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Thumb and index active angles (N,) [rad] along the pinch path at tau (N,) in [0, 1]."""
    thumb, index = hand.fingers[0], hand.fingers[1]
    tau = np.atleast_1d(np.asarray(tau, dtype=np.float64))
    return (thumb.lower + tau * (thumb.upper - thumb.lower),
            index.lower + tau * (index.upper - index.lower))


def thumb_index_distance(hand: HandKinematics, tau: np.ndarray | float) -> np.ndarray:
    """S (N,) [m]: distance of the thumb and index tips along the pinch path."""
    thumb_angle, index_angle = pinch_angles(hand, tau)
    return np.linalg.norm(hand.fingers[0].tip_points(thumb_angle)
                          - hand.fingers[1].tip_points(index_angle), axis=1)


def closest_pinch(hand: HandKinematics, *, steps: int, tolerance: float) -> tuple[float, float]:
    """(tau*, S_min): where along the path the tips come closest, and how close [m].

    A constant of the hand, computed once per (steps, tolerance) and cached on it.
    """
    def compute() -> tuple[float, float]:
        grid = np.linspace(0.0, 1.0, steps + 1)
        k = int(np.argmin(thumb_index_distance(hand, grid)))
        low, high = grid[max(k - 1, 0)], grid[min(k + 1, steps)]
        best = minimize_scalar(lambda t: float(thumb_index_distance(hand, t)[0]),
                               bounds=(low, high), method='bounded',
                               options={'xatol': tolerance})
        return float(best.x), float(best.fun)

    return hand.cached(('closest_pinch', steps, tolerance), compute)


def solve_pinch(hand: HandKinematics, diameter: float, *,
                config: FingerSolverConfig) -> Pinch:
    """The thumb-index angles whose tip distance S equals the diameter d [m].

    Raises:
        InvalidInputError: d is not a finite positive number.
        HandleTooLargeError / HandleTooSmallError: |S - d| would exceed
            config.max_distance_error for every angle (the message gives the hand's range).
    """
    d = float(check_finite('handle diameter', diameter))
    if d <= 0.0:
        raise InvalidInputError(f'handle diameter must be > 0 [m], got {d}')
    tolerance = _tau_tolerance(hand, config)
    tau_min, s_min = closest_pinch(hand, steps=config.scan_steps, tolerance=tolerance)
    s_open = hand.open_width
    limit = config.max_distance_error
    if d > s_open + limit:
        raise HandleTooLargeError(
            f'handle diameter {d:.4f} m is too large for the hand: the open thumb and index '
            f'tips are {s_open:.4f} m apart; graspable diameters are {s_min:.4f} to '
            f'{s_open:.4f} m (+/- {limit * MM:.1f} mm)')
    if d < s_min - limit:
        raise HandleTooSmallError(
            f'handle diameter {d:.4f} m is too small for the hand: the thumb and index tips '
            f'come no closer than {s_min:.4f} m; graspable diameters are {s_min:.4f} to '
            f'{s_open:.4f} m (+/- {limit * MM:.1f} mm)')
    tau = _pinch_tau(hand, d, config)
    thumb_angle, index_angle = (float(a[0]) for a in pinch_angles(hand, tau))
    thumb_tip = hand.fingers[0].tip_points(thumb_angle)[0]
    index_tip = hand.fingers[1].tip_points(index_angle)[0]
    distance = float(np.linalg.norm(thumb_tip - index_tip))
    return Pinch(tau=float(tau), thumb_angle=thumb_angle, index_angle=index_angle,
                 distance=distance, error=abs(distance - d), thumb_tip=thumb_tip,
                 index_tip=index_tip)


def _pinch_tau(hand: HandKinematics, width: float, config: FingerSolverConfig,
               start: float = 0.0) -> float:
    """tau in [start, tau*] where S(tau) = width, clamped to the ends of that range."""
    tolerance = _tau_tolerance(hand, config)
    tau_min, s_min = closest_pinch(hand, steps=config.scan_steps, tolerance=tolerance)
    if start >= tau_min or width <= s_min:
        return max(tau_min, start)
    grid = None
    if start == 0.0:
        # From the open hand the scan's grid and S on it are constants of the hand (S less
        # the width is the scan's function): computed once, not for each width (a target
        # call solves three to a dozen pinches and preshapes, ~0.15 ms each scan).
        xs, distances = hand.cached(
            ('pinch scan', config.scan_steps, tolerance),
            lambda: _pinch_scan(hand, tau_min, config.scan_steps))
        grid = (xs, distances - width)
    found = _crossing(lambda t: thumb_index_distance(hand, t) - width, start, tau_min,
                      steps=config.scan_steps, tolerance=tolerance, grid=grid)
    return tau_min if found is None else found[0]


def _pinch_scan(hand: HandKinematics, tau_min: float, steps: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """The pinch scan from the open hand: tau (steps + 1,) from 0 to tau_min and S there [m]
    (read-only: cached on the hand)."""
    xs = np.linspace(0.0, tau_min, steps + 1)
    distances = thumb_index_distance(hand, xs)
    xs.setflags(write=False)
    distances.setflags(write=False)
    return xs, distances


def preshape(hand: HandKinematics, diameter: float, *, clearance: float,
             config: FingerSolverConfig) -> np.ndarray:
    """Active angles (n_fingers,) [rad] to approach a handle with: the thumb and index
    pre-closed to S = d + clearance (open if wider than the hand), the others open."""
    active = hand.model.open_hand()
    width = float(check_finite('handle diameter', diameter)) + float(clearance)
    if width < hand.open_width:
        tau = _pinch_tau(hand, width, config)
        thumb_angle, index_angle = pinch_angles(hand, tau)
        active[0], active[1] = float(thumb_angle[0]), float(index_angle[0])
    return active


# --- the whole hand -----------------------------------------------------------------------

def solve_fingers(hand: HandKinematics, handle: HandleLike | Surface, T_base_palm: np.ndarray,
                  *, config: FingerSolverConfig, friction: float | None = None
                  ) -> FingerSolution:
    """Close the hand, placed at ``T_base_palm``, on a handle and test force closure.

    Args:
        hand: the hand's kinematics.
        handle: a detector handle (or a surface from ``surface_from_handle``), base frame.
        T_base_palm: (4, 4) the palm's pose in the base frame (the hand target).
        config: solver parameters.
        friction: Coulomb coefficient [-]; None: config.friction.
    Raises:
        InvalidInputError: a bad handle, pose or friction; HandleTooLargeError /
            HandleTooSmallError when the pinch cannot take the handle's diameter.
    """
    surface = handle if isinstance(handle, Surface) else surface_from_handle(
        handle, taper_threshold=config.taper_threshold)
    T = check_rigid('T_base_palm', T_base_palm)
    mu = config.friction if friction is None else float(check_finite('friction', friction))
    if mu < 0.0:
        raise InvalidInputError(f'friction must be >= 0, got {mu}')
    d = surface.pinch_diameter
    pinch = solve_pinch(hand, d, config=config)
    n = len(hand.fingers)
    touch, command = np.zeros(n), np.zeros(n)
    contacts: list[FingerContact] = []
    untouched: list[str] = []
    warnings: list[str] = []
    touch[0], touch[1] = pinch.thumb_angle, pinch.index_angle
    for finger, tip in ((hand.fingers[0], pinch.thumb_tip), (hand.fingers[1], pinch.index_tip)):
        contact = _tip_contact(finger, tip, T, surface, config, warnings)
        if contact is not None:
            contacts.append(contact)
    _check_pinch_links(hand, pinch, T, surface, config, warnings)
    _check_palm(hand, T, surface, config, warnings)
    command[0], command[1] = _squeezed_pinch(hand, pinch, d, config)
    for i in range(2, n):
        finger = hand.fingers[i]
        found = _close_finger(finger, T, surface, config)
        if found is None:
            untouched.append(finger.name)
            touch[i] = command[i] = finger.upper if config.close_untouched else finger.lower
            continue
        touch[i], command[i], contact, opened_inside = found
        contacts.append(contact)
        if opened_inside:
            warnings.append(f'{finger.name} is inside the handle already when open '
                            f'({-contact.gap * MM:.1f} mm deep)')
    quality = evaluate_grasp([Contact(c.point, c.normal, _cone_tangent(c.normal, surface))
                              for c in contacts],
                             mu=mu, num_edges=config.num_edges, center=surface.center)
    return FingerSolution(
        finger_names=hand.model.finger_names, joint_names=hand.model.finger_joint_names,
        contact_active=_frozen(touch), active=_frozen(command),
        positions=_frozen(hand.expand(command)), diameter=d,
        thumb_index_distance=pinch.distance, distance_error=pinch.error,
        contacts=tuple(contacts), untouched=tuple(untouched), quality=quality,
        warnings=tuple(warnings),
        message=_summary(pinch, contacts, untouched, quality, warnings))


def _summary(pinch: Pinch, contacts: list[FingerContact], untouched: list[str],
             quality: GraspQuality, warnings: list[str]) -> str:
    verdict = (f'force closure, epsilon {quality.epsilon:.4g}' if quality.force_closure
               else quality.message)
    parts = [f'{verdict}; {len(contacts)} contact(s) '
             f'({", ".join(c.finger for c in contacts) or "none"}); '
             f'|S - d| = {pinch.error * MM:.3f} mm']
    if untouched:
        parts.append(f'{", ".join(untouched)} closed without touching the handle (they flex '
                     'beside or beyond it)')
    parts.extend(warnings)
    return '; '.join(parts)


def _tip_contact(finger: FingerChain, tip_palm: np.ndarray, T: np.ndarray, surface: Surface,
                 config: FingerSolverConfig, warnings: list[str]) -> FingerContact | None:
    tip = T[:3, :3] @ tip_palm + T[:3, 3]
    query = surface.query(tip)
    gap = float(query.distance[0])
    if not np.isfinite(gap):
        warnings.append(f"{finger.name} tip lies beyond the handle's extent")
        return None
    if abs(gap) > config.contact_tolerance:
        side = 'off' if gap > 0 else 'inside'
        warnings.append(f'{finger.name} tip is {abs(gap) * MM:.1f} mm {side} the surface, not '
                        'a contact')
        return None
    return FingerContact(finger.name, finger.links[finger.tip_link], query.points[0],
                         query.normals[0], gap)


def _clearance(finger: FingerChain, angles: np.ndarray, T: np.ndarray, surface: Surface,
               samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Smallest (surface distance - capsule radius) (N,) [m] over the finger's capsules at
    angles (N,), and the sample point (N, 3) [m] on the capsule axes that attains it."""
    ends = finger.capsules(angles) @ T[:3, :3].T + T[:3, 3]          # (N, C, 2, 3)
    weights = np.linspace(0.0, 1.0, samples)[:, None]
    points = ends[:, :, :1, :] * (1.0 - weights) + ends[:, :, 1:, :] * weights  # (N, C, K, 3)
    points = points.reshape(len(angles), -1, 3)
    distance = surface.query(points.reshape(-1, 3)).distance.reshape(points.shape[:2])
    clearance = distance - np.repeat(finger.capsule_radius, samples)[None, :]
    index = np.argmin(clearance, axis=1)
    rows = np.arange(len(angles))
    return clearance[rows, index], points[rows, index]


def _close_finger(finger: FingerChain, T: np.ndarray, surface: Surface,
                  config: FingerSolverConfig
                  ) -> tuple[float, float, FingerContact, bool] | None:
    """(touching angle, commanded angle, contact, already inside when open), or None if the
    finger closes fully without touching."""
    if len(finger.capsule_radius) == 0:
        return None
    samples = config.segment_samples

    def clearance(angles: np.ndarray) -> np.ndarray:
        return _clearance(finger, angles, T, surface, samples)[0]

    lower, upper = finger.lower, finger.upper
    tolerance = config.angle_tolerance
    xs = np.linspace(lower, upper, config.scan_steps + 1)
    values = clearance(xs)
    opened_inside = bool(values[0] <= 0.0)
    if opened_inside:
        touch = command = lower
    else:
        found = _crossing(clearance, lower, upper, steps=config.scan_steps,
                          tolerance=tolerance, grid=(xs, values))
        if found is None:
            return None
        touch, slope = found
        # Pressing on by the margin: along the clearance's slope at the touch (the margin is
        # small against the finger's curvature), no further than the joint allows.
        command = min(upper, touch + config.squeeze_margin / max(-slope, _MIN_SLOPE))
    ends = finger.capsules(np.array([touch]))[0] @ T[:3, :3].T + T[:3, 3]    # (C, 2, 3)
    weights = np.linspace(0.0, 1.0, samples)[:, None]
    points = ends[:, :1, :] * (1.0 - weights) + ends[:, 1:, :] * weights       # (C, K, 3)
    query = surface.query(points.reshape(-1, 3))
    gaps = query.distance - np.repeat(finger.capsule_radius, samples)
    best = int(np.argmin(gaps))
    link = finger.links[int(finger.capsule_link[best // samples])]
    contact = FingerContact(finger.name, link, query.points[best], query.normals[best],
                            float(gaps[best]))
    return touch, command, contact, opened_inside


def _check_pinch_links(hand: HandKinematics, pinch: Pinch, T: np.ndarray, surface: Surface,
                       config: FingerSolverConfig, warnings: list[str]) -> None:
    for finger, angle in ((hand.fingers[0], pinch.thumb_angle),
                          (hand.fingers[1], pinch.index_angle)):
        if len(finger.capsule_radius) == 0:
            continue
        depth = -float(_clearance(finger, np.array([angle]), T, surface,
                                  config.segment_samples)[0][0])
        if depth > config.contact_tolerance:
            warnings.append(f'{finger.name} passes {depth * MM:.1f} mm inside the handle at '
                            'S = d')


def _check_palm(hand: HandKinematics, T: np.ndarray, surface: Surface,
                config: FingerSolverConfig, warnings: list[str]) -> None:
    """Report a palm that lies inside the handle (a handle too thick for the hand's B)."""
    points = hand.rigid_hull_points @ T[:3, :3].T + T[:3, 3]
    depth = -float(np.min(surface.query(points).distance - hand.rigid_hull_radii, initial=0.0))
    if depth > config.contact_tolerance:
        warnings.append(f'the palm is {depth * MM:.1f} mm inside the handle: B sits too close '
                        'to the palm for this diameter')


def _squeezed_pinch(hand: HandKinematics, pinch: Pinch, d: float,
                    config: FingerSolverConfig) -> tuple[float, float]:
    """Thumb and index commanded angles: S = d - 2 squeeze (each tip presses by the margin)."""
    if config.squeeze_margin == 0.0:
        return pinch.thumb_angle, pinch.index_angle
    tau = _pinch_tau(hand, d - 2.0 * config.squeeze_margin, config, start=pinch.tau)
    thumb_angle, index_angle = pinch_angles(hand, tau)
    return float(thumb_angle[0]), float(index_angle[0])


def _crossing(function, low: float, high: float, *, steps: int, tolerance: float,
              grid: tuple[np.ndarray, np.ndarray] | None = None,
              refine_points: int = 16) -> tuple[float, float] | None:
    """The first x in [low, high] where a vectorised function drops to <= 0, and the slope
    of the function there (None if it never does).

    A grid of ``steps`` intervals (or the given (xs, values)) finds the first bracket, nested
    grids of ``refine_points`` narrow it to ``tolerance`` (each level one vectorised call,
    cheaper here than scalar root finding), and linear interpolation ends it: for these
    smooth functions its error is orders of magnitude below the bracket.
    """
    xs, values = grid if grid is not None else (np.linspace(low, high, steps + 1), None)
    values = function(xs) if values is None else values
    hits = np.flatnonzero(values <= 0.0)
    if len(hits) == 0:
        return None
    while True:
        k = max(int(hits[0]), 1)
        x0, x1, f0, f1 = xs[k - 1], xs[k], float(values[k - 1]), float(values[k])
        slope = (f1 - f0) / (x1 - x0)
        if f0 <= 0.0:
            return float(x0), slope
        if x1 - x0 <= tolerance:
            return float(x0 - f0 / slope), slope
        xs = np.linspace(x0, x1, refine_points + 1)
        values = np.concatenate([[f0], function(xs[1:-1]), [f1]])
        hits = np.flatnonzero(values <= 0.0)


def _tau_tolerance(hand: HandKinematics, config: FingerSolverConfig) -> float:
    span = max(hand.fingers[0].upper - hand.fingers[0].lower,
               hand.fingers[1].upper - hand.fingers[1].lower)
    return config.angle_tolerance / span


def _cone_tangent(normal: np.ndarray, surface: Surface) -> np.ndarray:
    """The first friction-cone edge's direction at a contact: the handle's axis, or, on a
    box's end face (touched in a grasp from above), the box's width."""
    axis = np.asarray(surface.axis)
    if isinstance(surface, BoxSurface) and abs(float(axis @ normal)) > _END_FACE_COSINE:
        return np.asarray(surface.pinch_direction)
    return axis
