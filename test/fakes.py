"""Test data for the grasp sequence with no simulator: a synthetic Kinect frame of a bottle,
and the package's FakeRobot (ar601m_grasp.testing)."""

from __future__ import annotations

import numpy as np

from ar601m_grasp.experiments.synthetic import TabletopScene, render_scene, upright_cylinder
from ar601m_grasp.testing import FakeRobot

BOTTLE_XY = (0.30, -0.20)  # base_link [m]
BOTTLE_RADIUS = 0.033
BOTTLE_HEIGHT = 0.20


def bottle_cloud(seed: int = 1) -> np.ndarray:
    """A synthetic Kinect frame (N, 3) [m] in base_link of a bottle-sized cylinder."""
    scene = TabletopScene(objects=(upright_cylinder(BOTTLE_XY, BOTTLE_RADIUS, BOTTLE_HEIGHT),))
    return render_scene(scene, seed=seed).points.reshape(-1, 3)


__all__ = ['FakeRobot', 'bottle_cloud']
