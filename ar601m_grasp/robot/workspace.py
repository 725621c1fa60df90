"""The arm's reachable workspace (the paper's Fig. 3): batched forward kinematics of many samples.

Pinocchio answers one configuration in about a microsecond, but a Python loop over a million
samples costs seconds of interpreter overhead; composing the chain's transforms for all
samples at once with numpy does it in a fraction of that. The batched FK here is tested
against Pinocchio.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.robot.model import RobotModel

CHUNK = 100_000  # samples per batch: ~30 MB of temporaries


@dataclass(frozen=True)
class _ChainLink:
    rotation: np.ndarray     # (3,3) joint placement in its parent joint's frame
    translation: np.ndarray  # (3,)
    axis: np.ndarray         # (3,) unit rotation axis in the joint's own frame


class BatchedForwardKinematics:
    """Position and orientation of one frame for many arm configurations at once."""

    def __init__(self, model: RobotModel, frame: str | None = None) -> None:
        pm = model.pin_model
        frame_id = model.frame_id(frame or model.palm_frame)
        pin_frame = pm.frames[frame_id]
        arm_ids = [pm.getJointId(j) for j in model.arm_joint_names]
        chain = []
        joint_id = pin_frame.parentJoint
        while joint_id > 0:
            chain.append(joint_id)
            joint_id = pm.parents[joint_id]
        chain.reverse()
        if chain != arm_ids:
            raise InvalidInputError(f'frame {frame!r} does not hang on the arm chain alone')
        self._links = [
            _ChainLink(pm.jointPlacements[j].rotation.copy(),
                       pm.jointPlacements[j].translation.copy(), _revolute_axis(pm.joints[j]))
            for j in chain]
        self._frame_rotation = pin_frame.placement.rotation.copy()
        self._frame_translation = pin_frame.placement.translation.copy()
        self.n_arm = model.n_arm

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Frame positions (N,3) [m] and rotations (N,3,3) in the root frame for q (N, n_arm)."""
        q = np.asarray(q, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.n_arm:
            raise InvalidInputError(f'q must have shape (N, {self.n_arm}), got {q.shape}')
        n = q.shape[0]
        rotation = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        position = np.zeros((n, 3))
        for k, link in enumerate(self._links):
            position += rotation @ link.translation
            rotation = rotation @ link.rotation @ _rodrigues(link.axis, q[:, k])
        position += rotation @ self._frame_translation
        return position, rotation @ self._frame_rotation


@dataclass(frozen=True)
class WorkspaceSummary:
    """What the sampled workspace looks like [m, m^3]."""

    samples: int
    frame: str
    minimum: np.ndarray
    maximum: np.ndarray
    voxel_size: float
    volume: float
    seconds: float

    def lines(self) -> list[str]:
        lo, hi = self.minimum, self.maximum
        return [
            f'reachable workspace of {self.frame}: {self.samples:,} samples in '
            f'{self.seconds:.2f} s',
            f'  x {lo[0]:+.3f} .. {hi[0]:+.3f} m, y {lo[1]:+.3f} .. {hi[1]:+.3f} m, '
            f'z {lo[2]:+.3f} .. {hi[2]:+.3f} m (base_link)',
            f'  volume {self.volume:.4f} m^3 ({self.voxel_size * 100:.0f} cm voxels reached)',
        ]


def sample_workspace(model: RobotModel, *, samples: int, rng: np.random.Generator,
                     frame: str | None = None) -> np.ndarray:
    """Positions (samples, 3) [m] of ``frame`` for configurations uniform within limits."""
    if samples < 1:
        raise InvalidInputError(f'samples must be >= 1, got {samples}')
    fk = BatchedForwardKinematics(model, frame)
    points = np.empty((samples, 3))
    for start in range(0, samples, CHUNK):
        stop = min(samples, start + CHUNK)
        q = rng.uniform(model.arm_lower, model.arm_upper, size=(stop - start, model.n_arm))
        points[start:stop], _ = fk(q)
    return points


def summarise(points: np.ndarray, *, frame: str, voxel_size: float = 0.02,
              seconds: float = 0.0) -> WorkspaceSummary:
    """Extent and volume (occupied voxels of ``voxel_size`` [m]) of sampled points."""
    voxels = np.unique(np.floor(points / voxel_size).astype(np.int64), axis=0)
    return WorkspaceSummary(samples=len(points), frame=frame, minimum=points.min(axis=0),
                            maximum=points.max(axis=0), voxel_size=voxel_size,
                            volume=len(voxels) * voxel_size ** 3, seconds=seconds)


def write_ply(path: Path, points: np.ndarray) -> None:
    """Write points as a binary little-endian PLY file (readable by open3d, MeshLab...)."""
    data = np.ascontiguousarray(points, dtype='<f4')
    header = ('ply\nformat binary_little_endian 1.0\n'
              f'element vertex {len(data)}\nproperty float x\nproperty float y\n'
              'property float z\nend_header\n')
    with open(path, 'wb') as handle:
        handle.write(header.encode('ascii'))
        handle.write(data.tobytes())


def plot_workspace(path: Path, points: np.ndarray, summary: WorkspaceSummary, *,
                   shoulder: np.ndarray | None = None, table_height: float | None = None
                   ) -> None:
    """Three projections of the workspace as a PNG, in the manner of the paper's Fig. 3."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    shown = points[:: max(1, len(points) // 200_000)]
    fig, axes = plt.subplots(1, 3, figsize=(15, 5))
    for ax, (i, j, title) in zip(axes, ((0, 1, 'top view (x-y)'), (0, 2, 'side view (x-z)'),
                                        (1, 2, 'front view (y-z)'))):
        ax.hexbin(shown[:, i], shown[:, j], gridsize=80, bins='log', cmap='viridis', mincnt=1)
        if shoulder is not None:
            ax.plot(shoulder[i], shoulder[j], 'r+', markersize=14, label='shoulder')
        if table_height is not None and j == 2:
            ax.axhline(table_height, color='tab:brown', linestyle='--', label='table top')
        ax.set_xlabel('xyz'[i] + ' [m]')
        ax.set_ylabel('xyz'[j] + ' [m]')
        ax.set_title(title)
        ax.set_aspect('equal')
        ax.legend(loc='upper right', fontsize=8)
    fig.suptitle(f'AR-601M right arm: reachable positions of {summary.frame} '
                 f'({summary.samples:,} samples, {summary.volume:.3f} m^3)')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _revolute_axis(joint_model) -> np.ndarray:
    name = joint_model.shortname()
    fixed_axes = {'JointModelRX': (1.0, 0.0, 0.0), 'JointModelRY': (0.0, 1.0, 0.0),
                  'JointModelRZ': (0.0, 0.0, 1.0)}
    if name in fixed_axes:
        return np.array(fixed_axes[name])
    if name == 'JointModelRevoluteUnaligned':
        return np.asarray(joint_model.extract().axis, dtype=np.float64).copy()
    raise InvalidInputError(f'batched FK handles revolute joints only, not {name}')


def _rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (N,3,3) about a fixed unit axis by N angles [rad]."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)
