"""A necessary test of whether the arm can reach a palm pose, for many poses, without IK.

The hand target IK-checks palm candidates one by one, and about half of those it checks have
no solution at all: every descent fails (measured on the bench's paper objects, seeds 0-3:
561 of 625 checked candidates unreachable, ~0.4 ms a failed descent). This arm has a
spherical shoulder (the first three joint axes meet at S), an elbow, and a wrist whose last
two axes meet at W on the forearm's axis; so for a palm pose (R, p):

- W = p + R w_palm is fixed by the pose (w_palm: W in the palm frame);
- the elbow E lies on a sphere of radius L_u (upper arm) about S, and W at L_f (forearm)
  from E, so |W - S| is set by the elbow angle alone and must lie in that angle's range;
- the forearm's direction f = (E - W) / L_f in the palm frame depends on the two wrist
  joints alone, so some wrist angles within their limits must give the elbow angle:
  u . f = c with u = R^T (S - W) / |S - W| and c = (|W - S|^2 + L_f^2 - L_u^2) /
  (2 L_f |W - S|) (the law of cosines at W).

The wrist directions come from a grid over the two wrist joints' ranges; between grid points
u . f changes by at most the angle between neighbours, which is the test's slack, so a pose
with a solution always passes (the shoulder's and forearm's limits are not tested: it is
necessary, not sufficient). The structure is verified on the model when the test is built; a
model without it gets no test (``ArmReach.from_model`` returns None) and every pose is tried.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ar601m_grasp.arrays import frozen_array as _frozen
from ar601m_grasp.robot.arm_model import shared_arm_model
from ar601m_grasp.robot.model import RobotModel

# The arm's joints by role, in chain order: the shoulder's three, the elbow, the forearm's
# roll and the wrist's two.
_SHOULDER_CENTRE_JOINT = 1   # its origin is S (the first three axes meet there)
_ELBOW_JOINT = 3
_WRIST_CENTRE_JOINT = 5      # its origin is W (the last two axes meet there)
_WRIST_JOINTS = slice(5, 7)
_N_ARM = 7
# Wrist grid points per joint range: steps of ~0.1 rad on this arm, slack ~0.1 in cosine.
_WRIST_GRID = (25, 17)
# Elbow angles sampled for the range of |W - S|.
_ELBOW_SAMPLES = 200
# Structure checks: random configurations, and how far off a constant may be [m].
_CHECK_SAMPLES = 64
_CHECK_TOLERANCE = 1e-9
# |W - S| may exceed its sampled range by this much (the IK's tolerance is 0.1 mm) [m].
_DISTANCE_MARGIN = 1e-3
# The swivel test (see SwivelReach): the shoulder's and the forearm-wrist's three joints
# gridded at about this step [rad]; the elbow's circle sampled this often; poses whose elbow
# circle is smaller than this radius [m] (the arm nearly straight, the elbow plane ill
# defined) pass untested; the rotations may miss by this much more [rad]: an IK solution
# within its tolerances (0.1 mm, 1e-3 rad) moves W by ~0.2 mm, which turns the elbow's
# frames by < 0.2 mm / _MIN_ELBOW_RADIUS = 0.01 rad.
_ROTATION_GRID_STEP = 0.15
_SWIVEL_SAMPLES = 64
# The arcs' screen (``SwivelReach._arcs``) keeps rows this much below its bound: the bound is
# exact, this only absorbs its rounding [-].
_BOUND_SLACK = 1e-9
_MIN_ELBOW_RADIUS = 0.02
_ROTATION_MARGIN = 0.03
_SHOULDER_JOINTS = (0, 1, 2)
_FOREARM_JOINTS = (4, 5, 6)


@dataclass(frozen=True, eq=False)
class ArmReach:
    """The spherical-shoulder, spherical-wrist reach test (see the module docstring).

    Attributes:
        shoulder: (3,) S in the root frame [m]; wrist_palm: (3,) W in the palm frame [m].
        upper_arm, forearm: |E - S| and |W - E| [m].
        min_distance, max_distance: the range of |W - S| over the elbow's range [m].
        forearm_palm: (G, 3) unit directions (E - W) / L_f in the palm frame over the wrist
            joints' grid [-]; slack: how far u . f may miss c between grid points [-].
        swivel: the test over the elbow's circle with every joint's limits (None if the
            model's frames do not have its structure).
    """

    shoulder: np.ndarray
    wrist_palm: np.ndarray
    upper_arm: float
    forearm: float
    min_distance: float
    max_distance: float
    forearm_palm: np.ndarray
    slack: float
    swivel: SwivelReach | None = None

    @classmethod
    def from_model(cls, model: RobotModel, *, seed: int = 0) -> ArmReach | None:
        """The test for ``model``'s arm and palm frame, or None if the arm lacks the structure
        (checked on seeded random configurations)."""
        if model.n_arm != _N_ARM:
            return None
        arm = shared_arm_model(model, model.open_hand())
        data = arm.createData()
        palm = arm.getFrameId(model.palm_frame)
        lower, upper = model.arm_lower, model.arm_upper

        def points(q: np.ndarray) -> tuple[pin.SE3, np.ndarray, np.ndarray, np.ndarray]:
            pin.forwardKinematics(arm, data, q)
            T = pin.updateFramePlacement(arm, data, palm)
            return (T.copy(), data.oMi[_SHOULDER_CENTRE_JOINT + 1].translation.copy(),
                    data.oMi[_ELBOW_JOINT + 1].translation.copy(),
                    data.oMi[_WRIST_CENTRE_JOINT + 1].translation.copy())

        rng = np.random.default_rng(seed)
        samples = rng.uniform(lower, upper, size=(_CHECK_SAMPLES, _N_ARM))
        reference = np.clip(np.zeros(_N_ARM), lower, upper)
        T0, S, E, W = points(reference)
        upper_arm, forearm = float(np.linalg.norm(E - S)), float(np.linalg.norm(W - E))
        wrist_palm = T0.rotation.T @ (W - T0.translation)
        for q in samples:
            T, S_q, E_q, W_q = points(q)
            # The forearm's direction with this configuration's wrist angles, shoulder and
            # elbow from the reference: the same in the palm frame if only the wrist sets it.
            mixed = reference.copy()
            mixed[_WRIST_JOINTS] = q[_WRIST_JOINTS]
            T_m, _, E_m, W_m = points(mixed)
            f_q = T.rotation.T @ (E_q - W_q)
            f_m = T_m.rotation.T @ (E_m - W_m)
            if (np.abs(S_q - S).max() > _CHECK_TOLERANCE
                    or abs(np.linalg.norm(E_q - S_q) - upper_arm) > _CHECK_TOLERANCE
                    or abs(np.linalg.norm(W_q - E_q) - forearm) > _CHECK_TOLERANCE
                    or np.abs(T.rotation.T @ (W_q - T.translation) - wrist_palm).max()
                    > _CHECK_TOLERANCE
                    or np.abs(f_q - f_m).max() > _CHECK_TOLERANCE):
                return None
        distances = []
        for angle in np.linspace(lower[_ELBOW_JOINT], upper[_ELBOW_JOINT], _ELBOW_SAMPLES):
            q = reference.copy()
            q[_ELBOW_JOINT] = angle
            _, S_q, _, W_q = points(q)
            distances.append(float(np.linalg.norm(W_q - S_q)))
        grids = [np.linspace(lower[j], upper[j], n)
                 for j, n in zip(range(_WRIST_JOINTS.start, _WRIST_JOINTS.stop), _WRIST_GRID)]
        directions = []
        for roll in grids[0]:
            for yaw in grids[1]:
                q = reference.copy()
                q[_WRIST_JOINTS] = (roll, yaw)
                T, _, E_q, W_q = points(q)
                directions.append(T.rotation.T @ (E_q - W_q) / forearm)
        # A wrist angle pair within a grid cell is at most half a step in each joint from a
        # grid point, and a unit vector turns by at most the sum of the two angles.
        slack = 0.5 * sum(float(g[1] - g[0]) if len(g) > 1 else 0.0 for g in grids)
        return cls(shoulder=_frozen(S), wrist_palm=_frozen(wrist_palm), upper_arm=upper_arm,
                   forearm=forearm, min_distance=min(distances) - _DISTANCE_MARGIN,
                   max_distance=max(distances) + _DISTANCE_MARGIN,
                   forearm_palm=_frozen(np.array(directions)), slack=slack,
                   swivel=SwivelReach.from_model(model, samples, S, wrist_palm, upper_arm,
                                                 forearm))

    def possible(self, T_base_palm: np.ndarray) -> np.ndarray:
        """(N,) bool: False where no arm configuration can put the palm at the poses
        (N, 4, 4) (root frame); True may still be unreachable (see the module docstring)."""
        T = np.asarray(T_base_palm, dtype=np.float64).reshape(-1, 4, 4)
        R, p = T[:, :3, :3], T[:, :3, 3]
        to_shoulder = self.shoulder - (p + R @ self.wrist_palm)               # (N, 3)
        distance = np.sqrt(np.einsum('ni,ni->n', to_shoulder, to_shoulder))
        safe = np.maximum(distance, np.finfo(float).tiny)
        u = np.einsum('nji,nj->ni', R, to_shoulder / safe[:, None])          # palm frame
        c = (distance ** 2 + self.forearm ** 2 - self.upper_arm ** 2) / (2.0 * self.forearm
                                                                           * safe)
        dots = u @ self.forearm_palm.T                                       # (N, G)
        return ((distance >= self.min_distance) & (distance <= self.max_distance)
                & (dots.min(axis=1) <= c + self.slack) & (dots.max(axis=1) >= c - self.slack))



@dataclass(frozen=True, eq=False)
class SwivelReach:
    """A necessary test with every joint's limits, one palm pose at a time: the pose fixes S,
    W and so the elbow's circle about the line SW; at an elbow point E on it the upper arm's
    frame U (after the shoulder's three joints) is fixed by the directions E - S and the
    elbow's axis (normal to the plane S E W), and so is the forearm's frame F (after the
    elbow); the pose is reachable only if, at one point of the circle, U is a rotation the
    shoulder's joints make within their limits and F^T R_palm one the forearm's and the
    wrist's make.

    Each joint triple's rotations come from a grid; a rotation between grid points is at most
    the sum of the half steps from one (each joint turns it by at most its angle), and moving
    E along the circle by an angle turns U and F by exactly that angle (the arm turns
    rigidly about SW), so the test passes every pose that has a solution (within the IK's
    tolerances: _ROTATION_MARGIN). The trace of A^T B is 1 + 2 cos(angle between A and B):
    per grid rotation, an affine function of (cos, sin) of the elbow's angle on the circle.

    Attributes:
        shoulder_grid: (Gs, 9) U over the shoulder joints' grid, row-major [-].
        wrist_grid: (Gw, 9) F^T R_palm over the forearm and wrist joints' grid [-].
        upper_basis, forearm_basis: (3, 3) columns: the upper arm's (forearm's) direction
            towards the elbow (the wrist), the elbow's axis and their cross product, in U
            (in F) [-].
        threshold: the trace a grid rotation must reach somewhere on the circle [-].
    """

    shoulder: np.ndarray
    wrist_palm: np.ndarray
    upper_arm: float
    forearm: float
    shoulder_grid: np.ndarray
    wrist_grid: np.ndarray
    upper_basis: np.ndarray
    forearm_basis: np.ndarray
    threshold: float

    @classmethod
    def from_model(cls, model: RobotModel, samples: np.ndarray, shoulder: np.ndarray,
                   wrist_palm: np.ndarray, upper_arm: float, forearm: float
                   ) -> SwivelReach | None:
        """The test for ``model``'s arm (whose spherical shoulder and wrist ArmReach has
        verified), or None if its frames lack the structure on the configurations
        ``samples`` (n, 7) [rad]."""
        arm = shared_arm_model(model, model.open_hand())
        data = arm.createData()
        palm = arm.getFrameId(model.palm_frame)
        lower, upper = model.arm_lower, model.arm_upper
        if arm.frames[palm].parentJoint != _N_ARM or arm.nq != _N_ARM:
            return None
        # Each joint's rotation: its placement in its parent, then about its axis (found by
        # turning it alone by 1 rad from zero).
        placements = [arm.jointPlacements[j + 1].rotation.copy() for j in range(_N_ARM)]
        zero = np.clip(np.zeros(_N_ARM), lower, upper)
        axes = []
        for j in range(_N_ARM):
            q = zero.copy()
            q[j] += 1.0
            pin.forwardKinematics(arm, data, q)
            parent = data.oMi[j].rotation if j else np.eye(3)
            axes.append(pin.log3(placements[j].T @ parent.T @ data.oMi[j + 1].rotation))
        steps = [max(int(np.ceil((upper[j] - lower[j]) / _ROTATION_GRID_STEP)) + 1, 2)
                 for j in range(_N_ARM)]

        def grid(joints: tuple[int, ...], last: np.ndarray) -> tuple[np.ndarray, float]:
            product = np.eye(3)[None]
            slack = 0.0
            for j in joints:
                angles = np.linspace(lower[j], upper[j], steps[j])
                slack += 0.5 * float(angles[1] - angles[0])
                turn = placements[j] @ _rotations(axes[j], angles)              # (n, 3, 3)
                product = np.einsum('aij,bjk->abik', product, turn).reshape(-1, 3, 3)
            return (product @ last).reshape(-1, 9), slack

        shoulder_grid, shoulder_slack = grid(_SHOULDER_JOINTS, np.eye(3))
        wrist_grid, wrist_slack = grid(_FOREARM_JOINTS,
                                       arm.frames[palm].placement.rotation.copy())
        bases: list[tuple[np.ndarray, np.ndarray]] = []
        for q in samples:
            pin.forwardKinematics(arm, data, q)
            T = pin.updateFramePlacement(arm, data, palm)
            S, E = data.oMi[_SHOULDER_CENTRE_JOINT + 1].translation, data.oMi[_ELBOW_JOINT + 1]
            W = data.oMi[_WRIST_CENTRE_JOINT + 1].translation
            R_U, R_F = data.oMi[_ELBOW_JOINT].rotation, E.rotation
            u, f = (E.translation - S) / upper_arm, (W - E.translation) / forearm
            normal = np.cross(u, f)
            if np.linalg.norm(normal) < _MIN_ELBOW_RADIUS / upper_arm:
                continue
            normal /= np.linalg.norm(normal)
            basis_U = R_U.T @ np.column_stack([u, normal, np.cross(u, normal)])
            basis_F = R_F.T @ np.column_stack([f, normal, np.cross(f, normal)])
            # The joint products must give FK's frames, and the bases be constants.
            q_s = [q[j] for j in _SHOULDER_JOINTS]
            q_w = [q[j] for j in _FOREARM_JOINTS]
            made_U = _product(placements, axes, _SHOULDER_JOINTS, q_s)
            made_W = _product(placements, axes, _FOREARM_JOINTS, q_w) \
                @ arm.frames[palm].placement.rotation
            if (np.abs(made_U - R_U).max() > _CHECK_TOLERANCE ** 0.5
                    or np.abs(made_W - R_F.T @ T.rotation).max() > _CHECK_TOLERANCE ** 0.5
                    or (bases and (np.abs(basis_U - bases[0][0]).max() > _CHECK_TOLERANCE ** 0.5
                                   or np.abs(basis_F - bases[0][1]).max()
                                   > _CHECK_TOLERANCE ** 0.5))):
                return None
            bases.append((basis_U, basis_F))
        if not bases:
            return None
        angle = max(shoulder_slack, wrist_slack) + np.pi / _SWIVEL_SAMPLES + _ROTATION_MARGIN
        return cls(shoulder=_frozen(shoulder), wrist_palm=_frozen(wrist_palm),
                   upper_arm=upper_arm, forearm=forearm, shoulder_grid=_frozen(shoulder_grid),
                   wrist_grid=_frozen(wrist_grid), upper_basis=_frozen(bases[0][0]),
                   forearm_basis=_frozen(bases[0][1]),
                   threshold=1.0 + 2.0 * float(np.cos(min(angle, np.pi))))

    def possible(self, T_base_palm: np.ndarray) -> bool:
        """False if no arm configuration within the joint limits puts the palm at the pose
        (4, 4) (root frame); True may still be unreachable."""
        R_palm, p = T_base_palm[:3, :3], T_base_palm[:3, 3]
        W = p + R_palm @ self.wrist_palm
        to_wrist = W - self.shoulder
        distance = float(np.sqrt(to_wrist @ to_wrist))
        if distance <= 0.0:
            return True
        n = to_wrist / distance
        along = (self.upper_arm ** 2 - self.forearm ** 2 + distance ** 2) / (2.0 * distance)
        radius_sq = self.upper_arm ** 2 - along ** 2
        if radius_sq < _MIN_ELBOW_RADIUS ** 2:
            return True  # nearly straight (or out of range: ArmReach.possible's verdict)
        e1 = _cross(n, _least_aligned_axis(n))
        e1 /= np.sqrt(e1 @ e1)
        E = self.shoulder + along * n + np.sqrt(radius_sq) * e1
        u, f = (E - self.shoulder) / self.upper_arm, (W - E) / self.forearm
        normal = _cross(u, f)
        normal /= np.sqrt(normal @ normal)
        R_U = np.array([u, normal, _cross(u, normal)]).T @ self.upper_basis.T
        R_F = np.array([f, normal, _cross(f, normal)]).T @ self.forearm_basis.T
        skew = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
        # trace(G^T Rot(n, t) R_U) = a (1 - cos t) + b cos t + c sin t, per grid rotation G;
        # for the wrist, trace(H^T R_F^T Rot(n, -t) R_palm) likewise with -sin t.
        shoulder = self._arcs(self.shoulder_grid, np.column_stack([
            np.outer(n, R_U.T @ n).ravel(), R_U.ravel(), (skew @ R_U).ravel()]))
        if shoulder is None:
            return False
        wrist = self._arcs(self.wrist_grid, np.column_stack([
            np.outer(R_F.T @ n, R_palm.T @ n).ravel(), (R_F.T @ R_palm).ravel(),
            -(R_F.T @ skew @ R_palm).ravel()]))
        return wrist is not None and bool(np.any(shoulder & wrist))

    def _arcs(self, grid: np.ndarray, coefficients: np.ndarray) -> np.ndarray | None:
        """(_SWIVEL_SAMPLES,) bool: where on the circle some grid rotation reaches the
        threshold (None: nowhere), from the traces' coefficients (9, 3) (see possible)."""
        a, b, c = (grid @ coefficients).T
        # a (1 - cos t) + b cos t + c sin t = a + rho cos(t - centre): at least the threshold
        # on the arc |t - centre| <= width, and nowhere where a + rho falls short of it.
        # rho <= |b - a| + |c|: rows short of the threshold even with that bound (~94 % of
        # them) are dropped before the costlier hypot, the same rows as hypot on all of them.
        difference = b - a
        rows = np.flatnonzero(a + np.abs(difference) + np.abs(c)
                              >= self.threshold - _BOUND_SLACK)
        rho = np.hypot(difference[rows], c[rows])
        reaches = a[rows] + rho >= self.threshold
        near = rows[reaches]
        if not len(near):
            return None
        return _arc_samples(a[near], b[near], c[near], rho[reaches], self.threshold)


def _arc_samples(a: np.ndarray, b: np.ndarray, c: np.ndarray, rho: np.ndarray,
                 threshold: float) -> np.ndarray:
    """(_SWIVEL_SAMPLES,) bool: the circle's samples on which a + rho cos(t - centre) reaches
    ``threshold`` for some row (the rows given are those whose a + rho reaches it)."""
    rho = np.maximum(rho, np.finfo(float).tiny)
    centre = np.arctan2(c, b - a)
    width = np.arccos(np.clip((threshold - a) / rho, -1.0, 1.0))
    # The samples t_k = k step on each arc, marked by a difference array over two turns.
    step = 2.0 * np.pi / _SWIVEL_SAMPLES
    first = np.ceil((centre - width) / step).astype(int)
    count = np.floor((centre + width) / step).astype(int) - first + 1
    if np.any(count >= _SWIVEL_SAMPLES):
        return np.ones(_SWIVEL_SAMPLES, dtype=bool)
    first, count = first[count > 0] % _SWIVEL_SAMPLES, count[count > 0]
    length = 2 * _SWIVEL_SAMPLES + 1
    cover = np.cumsum(np.bincount(first, minlength=length)
                      - np.bincount(first + count, minlength=length))
    return (cover[:_SWIVEL_SAMPLES] + cover[_SWIVEL_SAMPLES:2 * _SWIVEL_SAMPLES]) > 0


def _rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations about the unit ``axis`` (3,) by ``angles`` (n,) [rad]."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                  [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angles)[:, None, None] * k \
        + (1.0 - np.cos(angles))[:, None, None] * (k @ k)


def _product(placements: list[np.ndarray], axes: list[np.ndarray], joints: tuple[int, ...],
             angles: list[float]) -> np.ndarray:
    """(3, 3) the rotation of ``joints`` turned by ``angles`` [rad], placements included."""
    R = np.eye(3)
    for j, angle in zip(joints, angles):
        R = R @ placements[j] @ _rotations(axes[j], np.array([angle]))[0]
    return R


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~20 us of argument handling per call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _least_aligned_axis(n: np.ndarray) -> np.ndarray:
    """(3,) the coordinate axis most nearly perpendicular to the unit vector n."""
    axis = np.zeros(3)
    axis[int(np.argmin(np.abs(n)))] = 1.0
    return axis
