"""Shared test fixtures. ROS traffic stays on this machine, on a domain of this run's own."""

import os

import pytest

# Before rclpy is imported anywhere: no traffic off the machine, no cross-talk between runs.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(20 + os.getpid() % 180))


@pytest.fixture(scope='session')
def robot_model():
    """The shipped AR-601M model (built once: loading costs ~50 ms)."""
    from ar601m_grasp.robot.model import RobotModel

    return RobotModel()
