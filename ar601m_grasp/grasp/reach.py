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


@dataclass(frozen=True, eq=False)
class ArmReach:
    """The spherical-shoulder, spherical-wrist reach test (see the module docstring).

    Attributes:
        shoulder: (3,) S in the root frame [m]; wrist_palm: (3,) W in the palm frame [m].
        upper_arm, forearm: |E - S| and |W - E| [m].
        min_distance, max_distance: the range of |W - S| over the elbow's range [m].
        forearm_palm: (G, 3) unit directions (E - W) / L_f in the palm frame over the wrist
            joints' grid [-]; slack: how far u . f may miss c between grid points [-].
    """

    shoulder: np.ndarray
    wrist_palm: np.ndarray
    upper_arm: float
    forearm: float
    min_distance: float
    max_distance: float
    forearm_palm: np.ndarray
    slack: float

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
                   forearm_palm=_frozen(np.array(directions)), slack=slack)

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

