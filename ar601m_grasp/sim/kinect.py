"""A simulated Kinect v1: PyBullet depth render, the sensor's noise, an organised cloud.

The optical frame is REP-103's: z forward, x right, y down. Depth is the z coordinate of the
surface point in that frame [m], NaN where the sensor gets no return (nothing there, or
outside its range). Rendering uses PyBullet's CPU TinyRenderer, so it runs headless (DIRECT).

Noise model, in the order the sensor forms it:
1. lateral: each pixel reports the depth of a neighbour found at a Gaussian offset of
   ``lateral_noise_px`` (Nguyen et al. 2012: about 0.8 px at incidence angles below ~60 deg);
2. axial: Gaussian with sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 [m] (Nguyen, Izadi, Lovell,
   "Modeling Kinect sensor noise for improved 3D reconstruction and tracking", 3DIMPVT 2012);
3. disparity quantisation: the sensor measures disparity d = f b / z to 1/8 px (Khoshelham and
   Elberink, "Accuracy and resolution of Kinect depth data", Sensors 12, 2012: b about 0.075 m,
   f about 580 px), so depth comes in steps dz = z^2 q / (f b) (about 2.9 mm at 1 m). We round
   the disparity itself, which is that step exactly at every depth.
Nguyen's sigma_z was measured on a real sensor and so already holds some quantisation; adding
both overstates the spread a little (at 1 m: 2.06 mm instead of 1.88 mm) - the cautious side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from ar601m_grasp.config_fields import param as _param
from ar601m_grasp.errors import InvalidInputError, SimulationError, check_finite, check_rigid
from ar601m_grasp.perception.sensor import (
    KINECT_HEIGHT_PX,
    KINECT_HFOV_DEG,
    KINECT_MAX_RANGE_M,
    KINECT_MIN_RANGE_M,
    KINECT_VFOV_DEG,
    KINECT_WIDTH_PX,
    NOISE_DEPTH0,
    NOISE_QUADRATIC,
    NOISE_SIGMA0,
)

# Kinect v1 facts (sources in the module docstring); the sensor's own in perception.sensor.
NGUYEN_AXIAL_BASE_M = NOISE_SIGMA0
NGUYEN_AXIAL_QUADRATIC_PER_M = NOISE_QUADRATIC
NGUYEN_AXIAL_OFFSET_M = NOISE_DEPTH0
NGUYEN_LATERAL_PX = 0.8
KINECT_DISPARITY_STEP_PX = 1.0 / 8.0
KINECT_BASELINE_M = 0.075
KINECT_DISPARITY_FOCAL_PX = 580.0

# The shortest cross product of the view direction and up that still gives look_at a frame.
_PARALLEL_TOLERANCE = 1e-6
# The optical frame (z forward, y down) seen from OpenGL's camera frame (z back, y up).
_T_OPTICAL_GL = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class KinectConfig:
    """Parameters of the simulated Kinect v1; each is checked against its range."""

    width: int = _param(KINECT_WIDTH_PX, 'image width [px]', 16, 4096)
    height: int = _param(KINECT_HEIGHT_PX, 'image height [px]', 16, 4096)
    horizontal_fov_deg: float = _param(KINECT_HFOV_DEG, 'horizontal field of view [deg]',
                                       10.0, 120.0)
    vertical_fov_deg: float = _param(KINECT_VFOV_DEG, 'vertical field of view [deg]',
                                     10.0, 120.0)
    min_range_m: float = _param(KINECT_MIN_RANGE_M, 'nearest depth with a return [m]',
                                0.05, 10.0)
    max_range_m: float = _param(KINECT_MAX_RANGE_M, 'farthest depth with a return [m]',
                                0.1, 20.0)
    render_near_m: float = _param(0.1, 'near clipping plane of the render, < min_range_m [m]',
                                  0.01, 5.0)
    render_far_m: float = _param(5.0, 'far clipping plane of the render, > max_range_m [m]',
                                 0.2, 50.0)
    noise: bool = _param(True, 'apply the noise model in capture()', False, True)
    axial_noise_base_m: float = _param(NGUYEN_AXIAL_BASE_M,
                                       'sigma_z = base + quadratic (z - offset)^2: base [m]',
                                       0.0, 0.05)
    axial_noise_quadratic_per_m: float = _param(NGUYEN_AXIAL_QUADRATIC_PER_M,
                                                'sigma_z quadratic coefficient [1/m]', 0.0, 0.1)
    axial_noise_offset_m: float = _param(NGUYEN_AXIAL_OFFSET_M, 'sigma_z depth offset [m]',
                                         0.0, 5.0)
    lateral_noise_px: float = _param(NGUYEN_LATERAL_PX,
                                     'std of the pixel offset a depth is read from [px]',
                                     0.0, 5.0)
    disparity_step_px: float = _param(KINECT_DISPARITY_STEP_PX,
                                      'disparity resolution, 0 = no quantisation [px]', 0.0, 1.0)
    baseline_m: float = _param(KINECT_BASELINE_M, 'projector-camera baseline [m]', 0.01, 0.5)
    disparity_focal_px: float = _param(KINECT_DISPARITY_FOCAL_PX,
                                       'IR camera focal length for disparity [px]',
                                       100.0, 5000.0)

    def __post_init__(self) -> None:
        for spec in fields(self):
            value = getattr(self, spec.name)
            low, high = spec.metadata['range']
            want = type(spec.default)
            if not _has_type(value, want):
                raise InvalidInputError(f'KinectConfig.{spec.name} must be a {want.__name__}, '
                                        f'got {value!r}')
            if not low <= value <= high:
                raise InvalidInputError(f'KinectConfig.{spec.name} = {value} is outside '
                                        f'[{low}, {high}] ({spec.metadata["description"]})')
        if not (self.render_near_m < self.min_range_m < self.max_range_m < self.render_far_m):
            raise InvalidInputError(
                'KinectConfig needs render_near_m < min_range_m < max_range_m < render_far_m, '
                f'got {self.render_near_m}, {self.min_range_m}, {self.max_range_m}, '
                f'{self.render_far_m}')


def _has_type(value, want: type) -> bool:
    """Whether a parameter value is of its field's type (an int is a valid float)."""
    if want is bool or isinstance(value, bool):
        return want is bool and isinstance(value, bool)
    if want is int:
        return isinstance(value, int)
    return isinstance(value, int | float)


class Intrinsics(NamedTuple):
    """Pinhole intrinsics [px]; pixel (u, v) = column, row of the pixel's centre."""

    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def matrix(self) -> np.ndarray:
        """The camera matrix K (3, 3), as in sensor_msgs/CameraInfo."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def intrinsics(config: KinectConfig) -> Intrinsics:
    """Intrinsics (fx, fy, cx, cy) [px] of the rendered image: centred principal point.

    fx and fy follow from the two fields of view; with 57 x 43 deg they differ (589 / 609 px),
    so pixels are not square, unlike the real sensor (about 580 px both ways).
    """
    fx = config.width / 2.0 / math.tan(math.radians(config.horizontal_fov_deg) / 2.0)
    fy = config.height / 2.0 / math.tan(math.radians(config.vertical_fov_deg) / 2.0)
    return Intrinsics(fx, fy, (config.width - 1) / 2.0, (config.height - 1) / 2.0)


def projection_matrix(config: KinectConfig) -> np.ndarray:
    """The OpenGL projection matrix (4, 4) of the render (row-major, for column vectors)."""
    near, far = config.render_near_m, config.render_far_m
    matrix = np.zeros((4, 4))
    matrix[0, 0] = 1.0 / math.tan(math.radians(config.horizontal_fov_deg) / 2.0)
    matrix[1, 1] = 1.0 / math.tan(math.radians(config.vertical_fov_deg) / 2.0)
    # TinyRenderer samples pixel u at NDC 2u/W - 1 and returns the rows bottom-up flipped,
    # which alone puts the principal point at (W/2, H/2 - 1) (measured). These shear terms
    # move it to the image centre ((W - 1)/2, (H - 1)/2), for a field of view symmetric
    # about the optical axis.
    matrix[0, 2] = 1.0 / config.width
    matrix[1, 2] = 1.0 / config.height
    matrix[2, 2] = -(far + near) / (far - near)
    matrix[2, 3] = -2.0 * far * near / (far - near)
    matrix[3, 2] = -1.0
    return matrix


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_world_optical (4, 4) of a camera at ``eye`` [m] looking at ``target`` [m].

    The image's x axis (right) is horizontal with respect to ``up``; y points down.
    """
    eye = check_finite('eye', eye, shape=(3,))
    target = check_finite('target', target, shape=(3,))
    up = check_finite('up', up, shape=(3,))
    forward = target - eye
    if np.linalg.norm(forward) == 0.0:
        raise InvalidInputError('look_at: eye and target coincide')
    z_axis = forward / np.linalg.norm(forward)
    right = np.cross(z_axis, up)
    if np.linalg.norm(right) < _PARALLEL_TOLERANCE:
        raise InvalidInputError(f'look_at: the view direction {z_axis} is parallel to up {up}')
    x_axis = right / np.linalg.norm(right)
    transform = np.eye(4)
    transform[:3, :3] = np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])
    transform[:3, 3] = eye
    return transform


def render_depth(client_id: int, T_world_optical, config: KinectConfig) -> np.ndarray:
    """Noise-free depth image (H, W) float32 [m] seen from the optical frame; NaN = no return."""
    import pybullet

    T_world_optical = check_rigid('T_world_optical', T_world_optical)
    if not pybullet.isConnected(physicsClientId=client_id):
        raise SimulationError(f'PyBullet client {client_id} is not connected')
    view = np.linalg.inv(T_world_optical @ _T_OPTICAL_GL)
    # PyBullet takes OpenGL's column-major 16-float matrices.
    _, _, _, depth_buffer, _ = pybullet.getCameraImage(
        config.width, config.height, viewMatrix=view.T.ravel().tolist(),
        projectionMatrix=projection_matrix(config).T.ravel().tolist(), shadow=0,
        renderer=pybullet.ER_TINY_RENDERER, flags=pybullet.ER_NO_SEGMENTATION_MASK,
        physicsClientId=client_id)
    buffer = np.asarray(depth_buffer, dtype=np.float64).reshape(config.height, config.width)
    near, far = config.render_near_m, config.render_far_m
    depth = far * near / (far - (far - near) * buffer)  # linearised z-buffer [m]
    return _clip_range(depth, config)


def add_noise(depth: np.ndarray, config: KinectConfig, rng: np.random.Generator) -> np.ndarray:
    """The Kinect's lateral, axial and quantisation noise applied to a depth image (H, W) [m].

    A coefficient of 0 switches its part off. NaN stays NaN; results outside the range are NaN.
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise InvalidInputError(f'depth must be an image (H, W), got shape {depth.shape}')
    rows, cols = depth.shape
    if config.lateral_noise_px > 0.0:
        # Nearest-pixel resampling: whole-pixel offsets, clamped at the image border.
        jitter = rng.standard_normal((2, rows, cols), dtype=np.float32)
        jitter *= config.lateral_noise_px
        offsets = np.rint(jitter).astype(np.intp)
        source_rows = np.clip(offsets[0] + np.arange(rows)[:, None], 0, rows - 1)
        source_cols = np.clip(offsets[1] + np.arange(cols)[None, :], 0, cols - 1)
        depth = depth.ravel()[source_rows * cols + source_cols]
    noisy = depth + axial_sigma(depth, config) * rng.standard_normal(depth.shape)
    if config.disparity_step_px > 0.0:
        focal_baseline = config.disparity_focal_px * config.baseline_m  # [px m]
        with np.errstate(divide='ignore', invalid='ignore'):
            steps = np.rint(focal_baseline / (noisy * config.disparity_step_px))
            noisy = focal_baseline / (steps * config.disparity_step_px)
    return _clip_range(noisy, config)


def axial_sigma(depth, config: KinectConfig) -> np.ndarray:
    """Axial noise std sigma_z [m] at depth [m] (Nguyen et al. 2012), elementwise."""
    offset = np.asarray(depth, dtype=np.float64) - config.axial_noise_offset_m
    return config.axial_noise_base_m + config.axial_noise_quadratic_per_m * offset**2


def depth_step(depth, config: KinectConfig) -> np.ndarray:
    """Depth quantisation step dz = z^2 q / (f b) [m] at depth [m], elementwise."""
    z = np.asarray(depth, dtype=np.float64)
    return z**2 * config.disparity_step_px / (config.disparity_focal_px * config.baseline_m)


def depth_to_cloud(depth: np.ndarray, camera: Intrinsics) -> np.ndarray:
    """Organised cloud (H, W, 3) float32 [m] in the optical frame; NaN depth gives NaN points."""
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise InvalidInputError(f'depth must be an image (H, W), got shape {depth.shape}')
    rows, cols = np.indices(depth.shape, dtype=np.float64)
    cloud = np.empty((*depth.shape, 3), dtype=np.float32)
    cloud[..., 0] = (cols - camera.cx) * depth / camera.fx
    cloud[..., 1] = (rows - camera.cy) * depth / camera.fy
    cloud[..., 2] = depth
    return cloud


def project(points_optical, camera: Intrinsics) -> np.ndarray:
    """Pixel coordinates (N, 2) as (u, v) [px] of points (N, 3) [m] in the optical frame."""
    points = check_finite('points_optical', points_optical, shape=(-1, 3))
    if np.any(points[:, 2] <= 0.0):
        raise InvalidInputError('project: every point needs z > 0 (in front of the camera)')
    u = camera.fx * points[:, 0] / points[:, 2] + camera.cx
    v = camera.fy * points[:, 1] / points[:, 2] + camera.cy
    return np.column_stack([u, v])


class SimulatedKinect:
    """The Kinect v1 of the robot's head: render, noise and cloud in one call."""

    def __init__(self, config: KinectConfig | None = None) -> None:
        self._config = KinectConfig() if config is None else config
        self._intrinsics = intrinsics(self._config)

    @property
    def config(self) -> KinectConfig:
        return self._config

    @property
    def intrinsics(self) -> Intrinsics:
        return self._intrinsics

    def capture(
        self, client_id: int, T_world_optical, rng: np.random.Generator | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One frame: depth (H, W) float32 [m] and organised cloud (H, W, 3) float32 [m].

        The cloud is in the optical frame. ``rng`` may be None only with the noise off.
        """
        depth = render_depth(client_id, T_world_optical, self._config)
        if self._config.noise:
            if rng is None:
                raise InvalidInputError('SimulatedKinect.capture needs a numpy Generator when '
                                        'the noise is on (KinectConfig.noise=True)')
            depth = add_noise(depth, self._config, rng)
        return depth, depth_to_cloud(depth, self._intrinsics)


def _clip_range(depth: np.ndarray, config: KinectConfig) -> np.ndarray:
    """Float32 copy with NaN wherever depth lies outside [min_range_m, max_range_m]."""
    with np.errstate(invalid='ignore'):
        outside = ~((depth >= config.min_range_m) & (depth <= config.max_range_m))
    result = depth.astype(np.float32)
    result[outside] = np.nan
    return result
