"""IK seeds from a table of sampled palm poses: which candidate poses look reachable, and
from where to start the IK.

The arm's reachable orientations at a given point are a thin set (its wrist has a limited
range), so random-restart IK spends its whole budget on many candidate palm poses. A table of
random configurations with their palm poses (batched FK) answers two questions at once for
each candidate: how far the nearest sampled pose is (a cheap reachability estimate, used to
order the IK checks) and which configuration to start the IK from (the nearest sample's,
which the solver refines in a few iterations). Poses are compared as 9-vectors: the
position and the first two rotation columns scaled by a length [m per unit of rotation].
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.robot.workspace import BatchedForwardKinematics

APPROXIMATION = 0.5
"""cKDTree's eps: a returned neighbour is within (1 + eps) of the nearest's distance; the
distance only orders the IK checks, and the sample only seeds them."""


def pose_features(position: np.ndarray, rotation: np.ndarray, rotation_scale: float
                  ) -> np.ndarray:
    """(N, 9): positions (N, 3) [m] and the first two columns of rotations (N, 3, 3), the
    latter times rotation_scale [m]."""
    rotation = np.asarray(rotation).reshape(-1, 3, 3)
    return np.hstack([np.asarray(position).reshape(-1, 3),
                      rotation_scale * rotation[:, :, 0], rotation_scale * rotation[:, :, 1]])


@dataclass(frozen=True, eq=False)
class SeedTable:
    """Sampled arm configurations q (N, n_arm) [rad] and a KD-tree of their palm poses."""

    q: np.ndarray
    tree: cKDTree
    rotation_scale: float

    @classmethod
    def build(cls, model: RobotModel, *, samples: int, rotation_scale: float,
              seed: int, keep: Callable[[Sequence[float]], bool] | None = None) -> SeedTable:
        """Sample ``samples`` configurations uniformly within the limits (seeded); with
        ``keep``, only those it accepts (e.g. collision-free ones) stay in the table."""
        rng = np.random.default_rng(seed)
        q = rng.uniform(model.arm_lower, model.arm_upper, size=(samples, model.n_arm))
        if keep is not None:
            q = q[np.fromiter((keep(row.tolist()) for row in q), dtype=bool, count=len(q))]
        position, rotation = BatchedForwardKinematics(model)(q)
        return cls(q=q, tree=cKDTree(pose_features(position, rotation, rotation_scale)),
                   rotation_scale=rotation_scale)

    def nearest(self, T_base_palm: np.ndarray) -> tuple[float, np.ndarray]:
        """(distance in feature space [m], the nearest sample's configuration (n_arm,))."""
        features = pose_features(T_base_palm[:3, 3], T_base_palm[:3, :3], self.rotation_scale)
        distance, index = self.tree.query(features[0])
        return float(distance), self.q[int(index)].copy()

    def nearest_many(self, T_base_palm: np.ndarray, *, k: int = 1
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Approximately nearest ``k`` samples of poses (N, 4, 4) in one query: the nearest's
        distance (N,) [m] and the configurations (N, k, n_arm), nearest first. Within a factor
        1 + APPROXIMATION of the exact distances (hundreds of candidates: a third of the exact
        query's time)."""
        T = np.asarray(T_base_palm).reshape(-1, 4, 4)
        features = pose_features(T[:, :3, 3], T[:, :3, :3], self.rotation_scale)
        distance, index = self.tree.query(features, k=[*range(1, k + 1)], eps=APPROXIMATION)
        return distance[:, 0], self.q[index]
