"""The hand in the Grasp action, on messages, no rclpy: the closing command (the squeeze
added to the finger solution's angles) and the planner's start state with the hand in its
approach shape."""

from __future__ import annotations

import numpy as np
from ar601m_grasp_interfaces.msg import Handle as HandleMsg
from sensor_msgs.msg import JointState

from ar601m_grasp.pipeline.sequence import squeezed, wrap_squeeze_for
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.ros.conversions import (
    arrays_to_joint_state,
    pick_joint_positions,
    vector3_to_array,
)
from ar601m_grasp.ros.grasp_goal import GraspStageError
from ar601m_grasp.ros.handle_msgs import MSG_TO_KIND


def close_angles(model: RobotModel, active_angles, squeeze: float, handle: HandleMsg,
                 wrap_squeeze: float) -> np.ndarray:
    """The closing command (5,) [rad] on ``handle``, as the pipeline's
    (pipeline.core.squeezed, wrap_squeeze_for); GraspStageError('close') if the solution
    has the wrong number of angles."""
    active = np.array(active_angles, dtype=float)
    if active.shape != (len(model.finger_active_names),):
        raise GraspStageError('close', f'the finger solution has {active.size} active angles; '
                              f'{len(model.finger_active_names)} are needed')
    wrap = wrap_squeeze_for(MSG_TO_KIND.get(handle.kind, 'box'), vector3_to_array(handle.axis),
                            wrap_squeeze)
    return squeezed(model, active, squeeze, wrap)


def start_state(model: RobotModel, joints: JointState, shape: np.ndarray) -> JointState:
    """The arm's joints of ``joints`` and the hand's active joints at ``shape`` (5,) [rad]:
    the planner then checks the hand that will move."""
    arm = pick_joint_positions(joints, model.arm_joint_names)
    return arrays_to_joint_state([*model.arm_joint_names, *model.finger_active_names],
                                 np.concatenate([arm, np.asarray(shape, dtype=float)]),
                                 stamp=0.0)
