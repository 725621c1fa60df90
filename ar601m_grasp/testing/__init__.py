"""Test kit for packages that use ar601m_grasp: a fake robot for the grasp sequence."""

from ar601m_grasp.testing.fake_robot import FakeRobot

__all__ = ['FakeRobot']
