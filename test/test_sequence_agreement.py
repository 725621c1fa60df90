"""The in-process run and the grasp_server run of the same goal agree: the same handle, the
same palm target, the same plan, the same verdict.

Both see the bottle at its default pose through a noise-free Kinect (so both detectors get
the same frame; the noise would make them differ by design, not by drift): the in-process
run is the sequence on a SimRobot with LocalSolvers, the ROS run is the Grasp action of the
graph, every node in this process, its stages through the other nodes' services.
"""

import numpy as np
import pytest

pytest.importorskip('ar601m_grasp_interfaces')

import rclpy  # noqa: E402
from ar601m_grasp_interfaces.action import Grasp  # noqa: E402
from ar601m_grasp_interfaces.srv import ResetScene  # noqa: E402

from ar601m_grasp.pipeline import GraspSequence, LocalSolvers  # noqa: E402
from ar601m_grasp.ros.conversions import (  # noqa: E402
    msg_to_trajectory,
    point_to_array,
    pose_stamped_to_matrix,
    vector3_to_array,
)
from ar601m_grasp.ros.graph import UNWATCHED_PARAMETERS, start_in_process  # noqa: E402
from ar601m_grasp.ros.grasp_client import GraspClient  # noqa: E402
from ar601m_grasp.sim.kinect import KinectConfig, SimulatedKinect  # noqa: E402
from ar601m_grasp.sim.robot import SimRobot  # noqa: E402
from ar601m_grasp.sim.scene import SceneRequest, reset_scene  # noqa: E402
from ar601m_grasp.sim.world import SimWorld  # noqa: E402

pytestmark = pytest.mark.slow
STARTUP = 60.0  # [s]
GOAL_TIMEOUT = 120.0  # [s]


def _in_process(robot_model):
    solvers = LocalSolvers(robot_model)
    with SimWorld(robot_model) as world:
        reset_scene(world, SceneRequest('bottle'))
        robot = SimRobot(world, None, kinect=SimulatedKinect(KinectConfig(noise=False)))
        return GraspSequence(robot_model, solvers).run(robot)


def _through_the_server():
    parameters = {name: dict(values) for name, values in UNWATCHED_PARAMETERS.items()}
    parameters['sim']['kinect.noise'] = False
    with start_in_process(parameters=parameters) as graph:
        node = rclpy.create_node('agreement_client', context=graph.context)
        graph.add_node(node)
        client = GraspClient(node)
        client.wait_for_servers(STARTUP)
        reset = client.reset(ResetScene.Request(object='bottle'), timeout=STARTUP)
        client.wait_for_view(reset, timeout=STARTUP)
        outcome = client.grasp(Grasp.Goal(mode=Grasp.Goal.MODE_BEST, lift=True),
                               timeout=GOAL_TIMEOUT)
        client.destroy()
        return outcome.result


def test_the_same_goal_in_process_and_through_the_server_agrees(robot_model):
    local = _in_process(robot_model)
    remote = _through_the_server()
    assert local.success and remote.success, (local.message, remote.message)
    assert [r.stage for r in local.records] == [t.stage for t in remote.timings]
    # The same handle: the in-process frame is float64 in base_link, the graph's a float32
    # PointCloud2 in the camera's frame, so they differ in the last bits (0.12 mm seen).
    handle = local.handle
    np.testing.assert_allclose(point_to_array(remote.handle.center), handle.center, atol=1e-3)
    np.testing.assert_allclose(vector3_to_array(remote.handle.axis), handle.axis, atol=1e-3)
    assert remote.handle.radius == pytest.approx(handle.radius, abs=1e-3)
    # The same palm target (the candidate that planned) and pre-grasp.
    np.testing.assert_allclose(pose_stamped_to_matrix(remote.target.palm_target),
                               local.candidate.T_base_palm, atol=5e-3)
    np.testing.assert_allclose(pose_stamped_to_matrix(remote.target.palm_pregrasp),
                               local.candidate.T_base_pregrasp, atol=5e-3)
    # The same plan: the same joints, about as long, through the same grasp to the same end.
    planned = msg_to_trajectory(remote.arm_trajectory)
    mine = local.plan.trajectory
    assert planned.joint_names == mine.joint_names
    assert planned.duration == pytest.approx(mine.duration, rel=0.03)
    grasp = mine.positions[local.plan.grasp_index]
    assert np.min(np.abs(planned.positions - grasp).max(axis=1)) < 0.02
    np.testing.assert_allclose(planned.positions[-1], mine.positions[-1], atol=0.02)
    np.testing.assert_allclose(planned.positions[0], mine.positions[0], atol=0.02)
    # The same closing command and verdict.
    np.testing.assert_allclose(remote.fingers.active_angles, local.fingers.active, atol=0.01)
