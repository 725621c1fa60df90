"""Where an object stands on the table: named defaults, explicit poses, seeded random poses.

A pose is (x, y, yaw) of the object's link origin in base_link: the shipped objects put that
origin at the bottom centre of their resting footprint (objects.py), so the object stands on
the table top at z = TableConfig.top_z. Explicit poses are checked: the footprint (the
collision bounding box, turned by yaw) must lie on the table top. Random poses come from the
reachable region of the object's grasp (reachability.py), so that every drawn pose is one the
right hand can grasp and lift; ``out_of_view`` tests a pose's bounding box against a
camera's frustum (``CameraView``), for draws that must be wholly in view.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ar601m_grasp.errors import InvalidInputError, UnreachableError, check_finite
from ar601m_grasp.scene import TableConfig
from ar601m_grasp.sim.config import RegionConfig
from ar601m_grasp.sim.objects import ObjectInfo

RANDOM_POSE_ATTEMPTS = 100


@dataclass(frozen=True)
class TablePose:
    """An object's pose on the table: link origin at (x, y) [m] in base_link, yaw [rad] about z."""

    x: float
    y: float
    yaw: float = 0.0

    def __post_init__(self) -> None:
        values = check_finite('TablePose (x, y, yaw)', [self.x, self.y, self.yaw], shape=(3,))
        object.__setattr__(self, 'x', float(values[0]))
        object.__setattr__(self, 'y', float(values[1]))
        object.__setattr__(self, 'yaw', float(values[2]))

    def position(self, table: TableConfig) -> np.ndarray:
        """The link origin in base_link (3,) [m]: on the table top."""
        return np.array([self.x, self.y, table.top_z])

    def pose_in_base(self, table: TableConfig) -> np.ndarray:
        """The object's pose in base_link (4, 4) as placed (before it settles)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        transform = np.eye(4)
        transform[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        transform[:3, 3] = self.position(table)
        return transform


# Default poses (base_link): inside the right hand's reachable region (checked by
# test_sim_world against reachability.py), in front of the right shoulder (y -0.123) where
# the head camera sees them. The ladle lies with its handle across the table (OBJECTS.md),
# pointing to the right (-y), the arm's side, with the handle's middle near the shoulder's
# line; its bowl is further left.
_PAPER_SPOT = (0.30, -0.20)  # [m] where the paper's upright objects stand
_HANDLE_TO_RIGHT = -math.pi / 2  # [rad] turns an object's +x handle to -y, the arm's side
_ONE_YAW_STEP = math.radians(RegionConfig.yaw_step_deg)  # [rad] the region's yaw bin, default
_DEFAULT_POSES: dict[str, TablePose] = {
    'bottle': TablePose(*_PAPER_SPOT, 0.0),
    'vitamin_box': TablePose(*_PAPER_SPOT, 0.0),
    'juice_box': TablePose(*_PAPER_SPOT, 0.0),
    'cup': TablePose(*_PAPER_SPOT, 0.0),
    'ladle': TablePose(0.30, -0.05, _HANDLE_TO_RIGHT),
    # The novel set (sim/objects.py NOVEL_OBJECT_NAMES, docs/objects.md): upright objects on
    # the paper's spot; a side handle (mug, tin) turned to the arm's side where the camera
    # sees it; the saucepan like the ladle, its body left and its handle to the right; lying
    # objects across the table like the ladle. The wide bottle and the hammer are taken as
    # boxes by the region's generic rule (square approaches only), and square to the table
    # axes no approach reaches there: they stand turned by 30 deg (one yaw step), which
    # changes nothing for the round bottle (test_novel_objects checks every pose against the
    # reachable region).
    'mug': TablePose(*_PAPER_SPOT, _HANDLE_TO_RIGHT),
    'wire_handle_tin': TablePose(*_PAPER_SPOT, _HANDLE_TO_RIGHT),
    'slim_can': TablePose(*_PAPER_SPOT, 0.0),
    'soda_can': TablePose(*_PAPER_SPOT, 0.0),
    'food_tin': TablePose(*_PAPER_SPOT, 0.0),
    'spray_can': TablePose(*_PAPER_SPOT, 0.0),
    'wide_bottle': TablePose(*_PAPER_SPOT, _ONE_YAW_STEP),
    'narrow_bottle': TablePose(*_PAPER_SPOT, 0.0),
    'jar': TablePose(*_PAPER_SPOT, 0.0),
    'small_carton': TablePose(*_PAPER_SPOT, 0.0),
    'medium_carton': TablePose(*_PAPER_SPOT, 0.0),
    'large_carton': TablePose(*_PAPER_SPOT, 0.0),
    'hammer': TablePose(*_PAPER_SPOT, _ONE_YAW_STEP),
    # 15 mm farther and 25 mm right of the ladle's spot: since the region checks the table,
    # (0.30, -0.05) is no longer in it (the nearest cell that is).
    'saucepan': TablePose(0.315, -0.075, _HANDLE_TO_RIGHT),
    'lying_bottle': TablePose(*_PAPER_SPOT, _HANDLE_TO_RIGHT),
    'thin_rod': TablePose(*_PAPER_SPOT, _HANDLE_TO_RIGHT),
}
DEFAULT_POSES: Mapping[str, TablePose] = MappingProxyType(_DEFAULT_POSES)


def default_pose(name: str) -> TablePose:
    """The named default pose of a shipped object (either set); InvalidInputError lists the
    known names."""
    if name not in DEFAULT_POSES:
        raise InvalidInputError(f'no default pose for {name!r}; objects with one: '
                                f'{", ".join(DEFAULT_POSES)} (give a pose or a random seed)')
    return DEFAULT_POSES[name]


def footprint_xy(info: ObjectInfo, pose: TablePose) -> np.ndarray:
    """Corners (4, 2) [m] in base_link of the object's bounding box seen from above, at pose."""
    (x0, y0, _), (x1, y1, _) = info.bbox_min, info.bbox_max
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return corners @ np.array([[c, s], [-s, c]]) + [pose.x, pose.y]


def box_corners_base(info: ObjectInfo, pose: TablePose, table: TableConfig) -> np.ndarray:
    """Corners (8, 3) [m] in base_link of the object's collision bounding box standing at
    ``pose`` on the table top (before it settles)."""
    low, high = np.asarray(info.bbox_min), np.asarray(info.bbox_max)
    corners = np.array([[(low, high)[i][0], (low, high)[j][1], (low, high)[k][2]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    T = pose.pose_in_base(table)
    return corners @ T[:3, :3].T + T[:3, 3]


@dataclass(frozen=True, eq=False)
class CameraView:
    """A pinhole camera's view as a frustum: optical frame (z forward, x right, y down) in
    base_link, intrinsics [px], image size [px] and the depth range with a return [m]."""

    T_base_optical: np.ndarray
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    min_range: float
    max_range: float

    def optical(self, points_base: np.ndarray) -> np.ndarray:
        """Points (N, 3) [m] in base_link expressed in the optical frame."""
        points = check_finite('points_base', points_base, shape=(-1, 3))
        T_optical_base = np.linalg.inv(self.T_base_optical)
        return points @ T_optical_base[:3, :3].T + T_optical_base[:3, 3]

    def in_image(self, points_base: np.ndarray) -> np.ndarray:
        """(N,) bool: the points (N, 3) [m] in base_link lie in front of the camera and
        project inside its image (the frustum's four side planes)."""
        optical = self.optical(points_base)
        z = optical[:, 2]
        ahead = z > 0.0
        safe = np.where(ahead, z, 1.0)
        u = self.fx * optical[:, 0] / safe + self.cx
        v = self.fy * optical[:, 1] / safe + self.cy
        # Pixel centres run from 0 to width - 1: the image covers -0.5 .. width - 0.5.
        return ahead & (u >= -0.5) & (u <= self.width - 0.5) & (v >= -0.5) \
            & (v <= self.height - 0.5)

    def depth(self, points_base: np.ndarray) -> np.ndarray:
        """(N,) [m] the points' depth (optical z) from base_link points (N, 3) [m]."""
        return self.optical(points_base)[:, 2]


# The near plane is tested at the box's corners moved this fraction of the way to its centre:
# the nearest top corners of tall objects' boxes come nearer the head Kinect than its 0.5 m
# minimum range at poses in front of the shoulder (docs/objects.md: hammer 0.40 m, the
# paper's bottle 0.48 m), and what is lost there is a corner of the box, not of the object
# (an upright cylinder's box corners lie outside it; halfway in, they lie on its axis' ends).
NEAR_PLANE_CORNER_FRACTION = 0.5


def out_of_view(info: ObjectInfo, pose: TablePose, table: TableConfig, view: CameraView
                ) -> str:
    """Why the object at ``pose`` is not wholly in the camera's view ('' if it is).

    A geometric test of the object's collision bounding box against the camera's frustum,
    independent of any grasp or perception: every corner of the box inside the image (the
    frustum's side planes) and nearer than the farthest range; the corners moved
    NEAR_PLANE_CORNER_FRACTION of the way to the box's centre farther than the nearest
    range. Occlusion is not tested: the arm starts out of the camera's way.
    """
    corners = box_corners_base(info, pose, table)
    inner = corners + NEAR_PLANE_CORNER_FRACTION * (corners.mean(axis=0) - corners)
    counts = ((int(np.count_nonzero(~view.in_image(corners))), 'box corners outside the image'),
              (int(np.count_nonzero(view.depth(corners) > view.max_range)),
               f'box corners beyond the {view.max_range} m range'),
              (int(np.count_nonzero(view.depth(inner) < view.min_range)),
               f'inner box points nearer than the {view.min_range} m range'))
    return '; '.join(f'{n} of 8 {what}' for n, what in counts if n)


def check_on_table(info: ObjectInfo, pose: TablePose, table: TableConfig,
                   margin: float = 0.0) -> None:
    """InvalidInputError unless the object's footprint at ``pose`` lies on the table top.

    Args:
        margin: least distance of the footprint from the table's edges [m].
    """
    corners = footprint_xy(info, pose)
    inside = table.contains(corners, margin)
    if not inside.all():
        worst = corners[~inside][0]
        raise InvalidInputError(
            f'pose (x {pose.x:.3f}, y {pose.y:.3f}, yaw {pose.yaw:.3f}) puts {info.name!r} off '
            f'the table: footprint corner ({worst[0]:.3f}, {worst[1]:.3f}) m lies outside the '
            f'top x [{table.x_min + margin:.3f}, {table.x_max - margin:.3f}], y '
            f'[{table.y_min + margin:.3f}, {table.y_max - margin:.3f}] m (base_link)')


def random_pose(info: ObjectInfo, rng: np.random.Generator, *, table: TableConfig,
                region: RegionConfig | None = None, model=None,
                accept: Callable[[TablePose], bool] | None = None) -> TablePose:
    """A pose drawn uniformly from the object's reachable region (reachability.py).

    The pose lies within half a grid cell and half a yaw step of a (cell, yaw) of the region,
    and a grasp at the pose itself is verified by IK (reachability.find_grasp).

    Args:
        info: the object (its name picks the grasp; unknown names get the generic rule).
        rng: source of the draw (the region itself is built once per object kind, seeded).
        model: the RobotModel to reach with (default: the shipped one).
        accept: a further test of a drawn pose (e.g. pipeline.poses.GraspableCheck); a
            pose it rejects is drawn again.
    Raises:
        UnreachableError: no cell of the table admits a grasp of this object (or none of
            RANDOM_POSE_ATTEMPTS draws passed).
    """
    from ar601m_grasp.sim.reachability import find_grasp, reachable_region

    region_config = region or RegionConfig()
    grid = reachable_region(info, table=table, config=region_config, model=model)
    # A draw spreads over its cell and yaw bin, which at the region's edge can leave the
    # grasp's reach (or the table): such draws are verified and drawn again.
    for _ in range(RANDOM_POSE_ATTEMPTS):
        x, y, yaw = grid.sample(rng)
        pose = TablePose(x, y, yaw)
        try:
            check_on_table(info, pose, table)
        except InvalidInputError:
            continue
        if find_grasp(info, x, y, yaw, table=table, config=region_config,
                      model=model) is not None and (accept is None or accept(pose)):
            return pose
    raise UnreachableError(f'no random pose of {info.name!r} in {RANDOM_POSE_ATTEMPTS} draws '
                           'from its reachable region both lies on the table and is reachable')
