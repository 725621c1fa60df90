"""The handle detector's parameters: one frozen dataclass, each field with a description and a
valid range (``field.metadata['description']``, ``['range']``), mirrored one to one in
config/handle_detector.yaml (ROS 2 format, node ``handle_detector``).

Defaults start from handle_detector (ten Pas and Platt, ISER 2014) where it has one, adapted
to our pipeline: the original counts raw Kinect points, we count points of voxel grids whose
cell grows with the neighbourhood (``points_per_radius``), so counts mean the same at every
scale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.perception.sensor import HEAD_CAMERA_XYZ

# The open hand's thumb-index tip distance (ROBOT.md) caps the graspable diameter.
HAND_MAX_APERTURE = 0.118  # [m]


def _param(default: Any, description: str, lo: float, hi: float) -> Any:
    return field(default=default, metadata={'description': description, 'range': (lo, hi)})


@dataclass(frozen=True)
class HandleDetectorConfig:
    """Every threshold of detect_handles. Lengths in metres in base_link, angles in degrees."""

    # --- input cloud ---
    max_points: int = _param(
        2_000_000, 'More points inside the workspace are randomly subsampled to this many', 1_000,
        50_000_000)
    workspace_x_min: float = _param(0.0, 'Workspace box in base_link: x min [m]', -5.0, 5.0)
    workspace_x_max: float = _param(1.2, 'Workspace box in base_link: x max [m]', -5.0, 5.0)
    workspace_y_min: float = _param(-0.9, 'Workspace box in base_link: y min [m]', -5.0, 5.0)
    workspace_y_max: float = _param(0.7, 'Workspace box in base_link: y max [m]', -5.0, 5.0)
    workspace_z_min: float = _param(-0.6, 'Workspace box in base_link: z min [m]', -5.0, 5.0)
    workspace_z_max: float = _param(0.6, 'Workspace box in base_link: z max [m]', -5.0, 5.0)
    max_range: float = _param(
        1.5, 'Points farther than this from the base_link origin are dropped [m]', 0.1, 20.0)
    viewpoint_x: float = _param(
        HEAD_CAMERA_XYZ[0], 'The camera in base_link, x [m] (noise and view angles; the URDF '
        "head camera's; detect_handles' viewpoint overrides it)", -5.0, 5.0)
    viewpoint_y: float = _param(HEAD_CAMERA_XYZ[1], 'The camera in base_link, y [m]', -5.0, 5.0)
    viewpoint_z: float = _param(HEAD_CAMERA_XYZ[2], 'The camera in base_link, z [m]', -5.0, 5.0)
    seed: int = _param(0, 'Seed of the random sampling (same cloud + seed = same handles)', 0,
                       2**31 - 1)
    # --- table plane ---
    table_distance: float = _param(
        0.008, 'RANSAC inlier distance of the table plane [m]', 0.001, 0.05)
    table_ransac_iterations: int = _param(
        100, 'Plane hypotheses tried by the table RANSAC', 1, 10_000)
    table_ransac_points: int = _param(
        2_000, 'Random points the table RANSAC scores each hypothesis on', 100, 100_000)
    table_max_tilt_deg: float = _param(
        25.0, 'Largest angle between the table normal and base_link z [deg]', 0.0, 90.0)
    table_min_fraction: float = _param(
        0.15, 'Least fraction of the cropped points on the plane for it to be the table', 0.0,
        1.0)
    object_min_height: float = _param(
        0.01, 'Points this high above the table or higher belong to objects [m]', 0.0, 0.1)
    object_max_height: float = _param(
        0.5, 'Points higher above the table are ignored [m]', 0.01, 3.0)
    table_margin: float = _param(
        0.07, 'Table points this close to an object (xy) take part in the clearance test [m]',
        0.0, 0.5)
    # --- voxel grid and clusters ---
    voxel_size: float = _param(
        0.003, 'Cell of the voxel grid of object points [m]', 0.0005, 0.05)
    max_object_voxels: int = _param(
        100_000, 'More object voxels are randomly subsampled to this many (bounds the time '
        'a cluttered or garbage cloud takes; a table-top scene has about 10,000)', 100,
        10_000_000)
    cluster_distance: float = _param(
        0.01, 'DBSCAN neighbour distance between points of one object [m]', 0.001, 0.2)
    cluster_min_neighbours: int = _param(
        4, 'DBSCAN core points have at least this many neighbours (itself included)', 1, 100)
    cluster_min_points: int = _param(
        40, 'Clusters with fewer voxel points are dropped as noise', 1, 100_000)
    # --- samples and quadrics ---
    num_samples: int = _param(
        400, 'Sample points on the objects, shared by their sizes (all points if fewer)', 10,
        100_000)
    cluster_min_samples: int = _param(
        120, 'Each object (cluster) gets at least this many of the samples (all its points if '
        'fewer)', 1, 100_000)
    neighbourhood_radius: float = _param(
        0.025, 'Neighbourhood radius of the first quadric pass [m] (original: 0.025)', 0.003,
        0.2)
    adaptive_scale: float = _param(
        2.0, 'Second pass neighbourhood radius = this x the first pass curvature radius', 0.2,
        5.0)
    neighbourhood_radius_min: float = _param(
        0.02, 'Smallest second pass neighbourhood radius [m]', 0.003, 0.2)
    neighbourhood_radius_max: float = _param(
        0.06, 'Largest second pass neighbourhood radius [m]', 0.003, 0.2)
    scale_level_ratio: float = _param(
        1.45, 'Ratio of successive neighbourhood radii of the scale levels', 1.05, 4.0)
    points_per_radius: float = _param(
        4.5, 'Neighbourhood radius / voxel cell of its scale level', 2.0, 20.0)
    min_neighbours: int = _param(
        10, 'Neighbourhoods with fewer points are rejected (original: 10)', 6, 1_000)
    max_neighbours: int = _param(
        64, 'At most this many nearest points make a neighbourhood', 10, 2_000)
    # --- shells ---
    target_radius_min: float = _param(
        0.005, 'Smallest handle radius [m]', 0.001, 0.2)
    target_radius_max: float = _param(
        0.05, 'Largest handle radius [m] (open hand 0.118 m across, minus margins)', 0.001,
        HAND_MAX_APERTURE / 2)
    curvature_radius_factor: float = _param(
        2.0, 'First pass keeps curvature radii within [min / f, max x f] of the target', 1.0,
        20.0)
    shell_max_rms: float = _param(
        0.003, "Shells whose circle fit residual (rms) exceeds this are dropped: a box's "
        'cross-section is no circle [m]', 0.0002, 0.05)
    shell_rms_noise: float = _param(
        1.5, 'Or this x the depth noise at the range of the shell from the camera, if more '
        '(sensor.depth_sigma)', 0.0, 10.0)
    affordance_gap: float = _param(
        0.008, 'Width of the ring around a shell that must be empty [m] (original: 0.008)',
        0.001, 0.1)
    gap_max_points: int = _param(
        4, 'A clear shell has at most this many points in its gap ring (original: < 5)', 0,
        1_000)
    shell_min_points: int = _param(
        40, 'A clear shell has at least this many points inside it (original: > 40)', 1,
        10_000)
    clearance_step: float = _param(
        0.002, 'Step by which the clearance test grows the inner radius [m]', 0.0005, 0.05)
    clearance_max_growth: float = _param(
        0.008, 'Largest growth of the inner radius in the clearance test [m]', 0.0, 0.1)
    clearance_upright_deg: float = _param(
        45.0, 'An object without a cylinder handle tries again with its shells within this '
        'angle of the table normal ignoring the table in the clearance test [deg]', 0.0, 90.0)
    # --- alignment into handles ---
    alignment_distance: float = _param(
        0.02, 'Shells whose centre lies within this of a seed shell axis align [m]', 0.001, 0.2)
    alignment_orientation: float = _param(
        0.3, 'Shells whose axes differ by at most this sine of the angle align', 0.0, 1.0)
    alignment_radius: float = _param(
        0.006, 'Shells whose radii differ by at most this align [m] (original: 0.003)', 0.0005,
        0.05)
    alignment_min_shells: int = _param(
        8, 'A handle needs at least this many aligned shells (original: 5-15)', 1, 10_000)
    alignment_max_shells: int = _param(
        1_500, 'At most this many clear shells are aligned (random subset beyond)', 10,
        100_000)
    max_handles: int = _param(
        10, 'At most this many cylinder handles (alignment runs; original: 3-15)', 1, 1_000)
    refine_iterations: int = _param(
        6, "Gauss-Newton iterations of the cylinder fit to a handle's points", 0, 100)
    refine_silhouette: bool = _param(
        True, "A cylinder's radius is corrected by its width across the view when narrower "
        '(real depth cameras flatten curved surfaces)', 0, 1)
    refine_band: float = _param(
        0.006, 'Points within this of the handle surface join its cylinder fit [m]', 0.0005,
        0.05)
    # --- boxes ---
    box_enabled: bool = _param(
        True, 'Objects without a cylinder handle get a box handle if they fit a box', 0, 1)
    box_side_normal_cos: float = _param(
        0.35, 'Points whose |normal . up| is at most this are on a box side', 0.0, 1.0)
    box_fit_distance: float = _param(
        0.006, 'Points within this of the fitted box surface count as fitting [m]', 0.0005, 0.05)
    box_min_fit_fraction: float = _param(
        0.7, "Least fraction of an object's points that fit its box", 0.0, 1.0)
    box_max_width: float = _param(
        0.1, 'Widest graspable box (its smaller horizontal side) [m]', 0.005,
        HAND_MAX_APERTURE)
    box_min_height: float = _param(
        0.02, 'Lowest box that makes a handle [m]', 0.0, 1.0)
    box_score_scale: float = _param(
        0.7, 'A box handle scores its fit fraction times this: it is a fallback, so a '
        'cylinder handle of the same quality ranks first', 0.0, 1.0)

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            lo, hi = item.metadata['range']
            if isinstance(value, bool) or item.type in ('bool', bool):
                if not isinstance(value, bool):
                    raise InvalidInputError(f'{item.name} must be a bool, got {value!r}')
                continue
            if item.type in ('int', int) and not isinstance(value, int):
                raise InvalidInputError(f'{item.name} must be an int, got {value!r}')
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise InvalidInputError(f'{item.name} must be a finite number, got {value!r}')
            if not lo <= value <= hi:
                raise InvalidInputError(
                    f'{item.name} = {value} is outside its valid range [{lo}, {hi}]')
        for low, high in (('workspace_x_min', 'workspace_x_max'),
                          ('workspace_y_min', 'workspace_y_max'),
                          ('workspace_z_min', 'workspace_z_max'),
                          ('target_radius_min', 'target_radius_max'),
                          ('neighbourhood_radius_min', 'neighbourhood_radius_max'),
                          ('object_min_height', 'object_max_height')):
            if getattr(self, low) >= getattr(self, high):
                raise InvalidInputError(
                    f'{low} ({getattr(self, low)}) must be less than {high} '
                    f'({getattr(self, high)})')

    @property
    def workspace_min(self) -> tuple[float, float, float]:
        """Lower corner of the workspace box [m] in base_link."""
        return (self.workspace_x_min, self.workspace_y_min, self.workspace_z_min)

    @property
    def viewpoint(self) -> tuple[float, float, float]:
        """The camera's position [m] in base_link."""
        return (self.viewpoint_x, self.viewpoint_y, self.viewpoint_z)

    @property
    def workspace_max(self) -> tuple[float, float, float]:
        """Upper corner of the workspace box [m] in base_link."""
        return (self.workspace_x_max, self.workspace_y_max, self.workspace_z_max)


def parameter_descriptions() -> dict[str, tuple[str, tuple[float, float]]]:
    """Each parameter's description and valid range, for ROS parameter descriptors."""
    return {item.name: (item.metadata['description'], item.metadata['range'])
            for item in fields(HandleDetectorConfig)}
