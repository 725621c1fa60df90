"""What the detector knows of its sensor: the Kinect v1's depth noise and where the head
camera sits in base_link (urdf/ar601m_right_arm.urdf). Thresholds that must hold on real
scans scale with the noise at the objects' range from the camera.
"""

from __future__ import annotations

import numpy as np

# The Kinect v1 (OBJECTS.md): 640 x 480 pixels, about 57 x 43 degrees, returns from 0.5 to 4 m.
# The one definition of these facts: the simulated Kinect (sim/kinect.py) and the synthetic
# one (experiments/synthetic.py) take them from here.
KINECT_WIDTH_PX = 640
KINECT_HEIGHT_PX = 480
KINECT_HFOV_DEG = 57.0
KINECT_VFOV_DEG = 43.0
KINECT_MIN_RANGE_M = 0.5
KINECT_MAX_RANGE_M = 4.0

# Axial depth noise sigma_z = SIGMA0 + QUADRATIC (z - DEPTH0)^2 [m] (Nguyen, Izadi, Lovell,
# "Modeling Kinect sensor noise for improved 3D reconstruction and tracking", 3DIMPVT 2012).
NOISE_SIGMA0 = 0.0012  # [m]
NOISE_QUADRATIC = 0.0019  # [1/m]
NOISE_DEPTH0 = 0.4  # [m]

# The head camera of urdf/ar601m_right_arm.urdf: head 0.415 m above base_link, camera_link
# at (0.06, 0, 0.07) from the head with rpy (0, 55 deg, -20 deg), optical rpy (-pi/2, 0, -pi/2).
HEAD_CAMERA_XYZ = (0.06, 0.0, 0.485)  # [m] in base_link


def depth_sigma(depth) -> np.ndarray:
    """The Kinect v1's axial noise [m] at depth [m] (array or scalar)."""
    return NOISE_SIGMA0 + NOISE_QUADRATIC * (np.asarray(depth, dtype=float) - NOISE_DEPTH0) ** 2
