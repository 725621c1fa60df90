"""The camera's slip sense: how far the grasped object moved in the hand, from two depth frames.

A box that turns or slides in a pinch leaves the fingers where they were (the large carton
turned 18-27 deg about the thumb-index line with the fingertips still, 2.5 mm of tip travel,
while its centre of mass moved 36-41 mm in the palm frame), so the fingers' angles cannot see
it. The head camera can: one frame after the close (the object on the table, the hand on it)
and one after the hold, each put into the palm frame by the arm's forward kinematics of its
measured joints (what a real robot has: the depth camera and its joint states). The object's
points in both are those near the perceived handle, without the hand's own points (a self
filter on the hand's collision capsules at the measured finger angles, as ROS's
robot_self_filter does) and without the table under the object; an ICP (nearest points,
Kabsch) aligns the second set on the first, and the slip is how far that transform moves the
handle's centre. Nearest points underestimate a slide along the object's own faces (a face's
points match the face wherever along it they lie): 12 % short on a synthetic box sliding or
turning 30 mm (test_slip_view), 16.9 against 21.4 mm on the large carton in the simulator,
3-4 mm on bottles and boxes that held (their true slip 1-6 mm).

The camera cannot always tell: the Kinect returns nothing nearer than 0.5 m, and an object
lifted near the head, its camera-side face behind the hand, leaves no points (large carton,
seed 200); then the verdict is the fingers' alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ar601m_grasp.errors import check_finite
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.perception import Handle

# Points this far beyond the object's half diagonal around the handle's centre may be the
# object's after a slip (the criterion fails at 20 mm; clear slips measured 20-41 mm) [m].
REGION_MARGIN_M = 0.04
# A point this close to a hand capsule (beyond its radius) or to a sample of the palm's
# surface is the hand's: the palm box is sampled every 7.5-25 mm (hand._BOX_GRID) [m].
SELF_FILTER_MARGIN_M = 0.02
# Points within this height of the object's bottom at the close are the table's [m]
# (Kinect depth noise at 1 m is about 2 mm, quantisation a few mm more).
TABLE_MARGIN_M = 0.01
# ICP: at most this many iterations; pairs farther apart than this are not matched [m];
# it stops when an iteration moves the estimate less than this [m].
ICP_ITERATIONS = 30
ICP_MAX_PAIR_M = 0.05
ICP_CONVERGED_M = 1e-4
# After the alignment, a point within this of one before is matched [m]; with fewer than
# MIN_MATCHED of them matched the frames do not show one rigid object and nothing is judged
# (measured: 95-98 % on holds that held and on clear slips of the cartons; 5 % on a mug whose
# 200-280 points around its handle aligned to a 112 mm 'move' while it held).
ICP_INLIER_M = 0.005
MIN_MATCHED = 0.5
# Fewer object points than this in either frame: the camera does not see the object well
# enough to judge (the hand hides it, or it left the view) [1].
MIN_POINTS = 30


@dataclass(frozen=True)
class ViewSlip:
    """What the camera saw: the handle centre's move in the palm frame between the frames
    [m] (NaN when it could not tell), the object points used in each frame, and why (when it
    could not tell)."""

    distance: float
    points_before: int
    points_after: int
    message: str = ''
    matched: float = 0.0  # share of the points after within ICP_INLIER_M of one before

    @property
    def known(self) -> bool:
        """Whether the camera saw enough of the object to measure its move."""
        return bool(np.isfinite(self.distance))


def hand_mask(hand: HandKinematics, finger_active: np.ndarray, points_palm: np.ndarray,
              margin: float = SELF_FILTER_MARGIN_M) -> np.ndarray:
    """(N,) True where a point (N, 3) in the palm frame [m] lies within ``margin`` [m] of the
    hand at the active finger angles (n_fingers,) [rad]: its fingers' capsules and the
    samples of the parts fixed to the palm."""
    angles = check_finite('finger angles', finger_active, shape=(len(hand.fingers),))
    near = np.zeros(len(points_palm), dtype=bool)
    if not len(points_palm):
        return near
    rigid = np.linalg.norm(points_palm[:, None, :] - hand.rigid_hull_points[None], axis=2)
    near |= np.any(rigid < hand.rigid_hull_radii[None] + margin, axis=1)
    for finger, angle in zip(hand.fingers, angles):
        ends = finger.capsules(np.array([angle]))[0]  # (C, 2, 3)
        a, b = ends[:, 0], ends[:, 1]
        ab = b - a
        length2 = np.maximum(np.einsum('ij,ij->i', ab, ab), 1e-12)
        s = np.clip(np.einsum('nij,ij->ni', points_palm[:, None, :] - a[None], ab)
                    / length2[None], 0.0, 1.0)
        closest = a[None] + s[:, :, None] * ab[None]
        distance = np.linalg.norm(points_palm[:, None, :] - closest, axis=2)
        near |= np.any(distance < finger.capsule_radius[None] + margin, axis=1)
    return near


def object_radius(handle: Handle) -> float:
    """Half the diagonal of the perceived object around the handle's centre [m]: its box, or
    its cylinder over the object's span along the axis."""
    if handle.box_size is not None:
        return 0.5 * float(np.linalg.norm(handle.box_size))
    lo, hi = _span(handle)
    return float(np.hypot(max(abs(lo), abs(hi)), handle.radius))


def _span(handle: Handle) -> tuple[float, float]:
    """(lo, hi) [m] of the object along the handle's axis from its centre: its object span,
    or the handle's own extent where perception gave none."""
    return handle.object_span or (-handle.extent / 2.0, handle.extent / 2.0)


@dataclass(frozen=True)
class ObjectView:
    """The object's points in one frame, in the palm frame [m], and how many."""

    points_palm: np.ndarray

    @property
    def count(self) -> int:
        return len(self.points_palm)


def object_view(points_base: np.ndarray, T_base_palm: np.ndarray, finger_active: np.ndarray,
                *, hand: HandKinematics, handle: Handle, centre_palm: np.ndarray,
                floor_palm: tuple[np.ndarray, float]) -> ObjectView:
    """The object's points of one frame (``points_base`` (N, 3) [m] in base_link, NaN: no
    return) in the palm frame of ``T_base_palm`` (4, 4): those within the object's radius
    plus REGION_MARGIN_M of ``centre_palm`` (3,), above the plane ``floor_palm`` (up (3,),
    height [m], palm frame: n . p > height), and not the hand's."""
    points = np.asarray(points_base, dtype=float).reshape(-1, 3)
    points = points[np.all(np.isfinite(points), axis=1)]
    R, t = T_base_palm[:3, :3], T_base_palm[:3, 3]
    palm = (points - t) @ R  # R^T (p - t), row-wise
    near = np.linalg.norm(palm - centre_palm, axis=1) < object_radius(handle) + REGION_MARGIN_M
    palm = palm[near]
    up, height = floor_palm
    palm = palm[palm @ up > height]
    palm = palm[~hand_mask(hand, finger_active, palm)]
    return ObjectView(palm)


def _kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotation (3, 3) and translation (3,) that best map ``source`` onto ``target``."""
    cs, ct = source.mean(axis=0), target.mean(axis=0)
    u, _, vt = np.linalg.svd((source - cs).T @ (target - ct))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    R = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return R, ct - R @ cs


def view_slip(before: ObjectView, after: ObjectView, centre_palm: np.ndarray) -> ViewSlip:
    """How far the object moved in the hand between two views (see the module docstring)."""
    if before.count < MIN_POINTS or after.count < MIN_POINTS:
        return ViewSlip(float('nan'), before.count, after.count,
                        f'the camera sees {before.count} and {after.count} points of the object '
                        f'(fewer than {MIN_POINTS})')
    tree = cKDTree(before.points_palm)
    R, t = np.eye(3), np.zeros(3)
    for _ in range(ICP_ITERATIONS):
        moved = after.points_palm @ R.T + t
        distance, index = tree.query(moved, distance_upper_bound=ICP_MAX_PAIR_M)
        paired = np.isfinite(distance)
        if paired.sum() < MIN_POINTS:
            return ViewSlip(float('nan'), before.count, after.count,
                            f'only {int(paired.sum())} points of the object matched between '
                            f'the frames (within {ICP_MAX_PAIR_M * 1e3:.0f} mm)')
        dR, dt = _kabsch(moved[paired], before.points_palm[index[paired]])
        R, t = dR @ R, dR @ t + dt
        if np.linalg.norm(dR @ centre_palm + dt - centre_palm) < ICP_CONVERGED_M:
            break
    distance, _ = tree.query(after.points_palm @ R.T + t)
    matched = float(np.mean(distance < ICP_INLIER_M))
    if matched < MIN_MATCHED:
        return ViewSlip(float('nan'), before.count, after.count,
                        f'the frames do not align: {matched:.0%} of the points after lie within '
                        f'{ICP_INLIER_M * 1e3:.0f} mm of one before (fewer than '
                        f'{MIN_MATCHED:.0%})', matched=matched)
    # The transform maps the object after onto it before: the centre moved by its inverse.
    return ViewSlip(float(np.linalg.norm(R @ centre_palm + t - centre_palm)), before.count,
                    after.count, matched=matched)


def floor_plane(handle: Handle, T_base_palm: np.ndarray) -> tuple[np.ndarray, float]:
    """The table under the object at the close as a plane in the palm frame: up (3,) and the
    height [m] of the handle's lowest end (its object span) plus TABLE_MARGIN_M."""
    lo, hi = _span(handle)
    ends = handle.center[None] + np.outer([lo, hi], handle.axis)
    bottom = ends[np.argmin(ends[:, 2])]
    if handle.box_size is None and abs(handle.axis[2]) < 0.5:  # lying: its lower side
        bottom = bottom - np.array([0.0, 0.0, handle.radius])
    R, t = T_base_palm[:3, :3], T_base_palm[:3, 3]
    up = R.T @ np.array([0.0, 0.0, 1.0])
    return up, float(up @ (R.T @ (bottom - t))) + TABLE_MARGIN_M
