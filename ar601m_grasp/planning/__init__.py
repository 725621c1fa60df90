"""Arm motion planning: collision scene (coal via Pinocchio), RRTConnect (OMPL), straight
approach and lift, smoothing and TOPP-RA time parameterisation.

Typical use::

    planner = ArmPlanner(RobotModel(), SceneConfig(), PlannerConfig())
    result = planner.plan_to_pose(q_start, T_base_palm, lift_height=0.1,
                                  target_object=SceneObject.cylinder(c, axis, r, length))
    if result.success:
        result.trajectory.times, result.trajectory.positions  # (K,), (K, 7)
"""

from ar601m_grasp.planning.cartesian import cartesian_path, interpolate_poses
from ar601m_grasp.planning.config import CollisionTableConfig, PlannerConfig, SceneConfig
from ar601m_grasp.planning.geometry import SceneObject
from ar601m_grasp.planning.planner import ArmPlanner, PlanResult, Segment
from ar601m_grasp.planning.rrt import JointPath, JointSpacePlanner
from ar601m_grasp.planning.scene import CollisionMode, CollisionPair, PlanningScene, densify
from ar601m_grasp.planning.timing import (
    SmoothPath,
    TrajectoryTimer,
    limit_violations,
    time_parameterize,
)
from ar601m_grasp.robot.hand_frame import palm_normal, pinch_point

__all__ = [
    'ArmPlanner', 'CollisionMode', 'CollisionPair', 'JointPath', 'JointSpacePlanner',
    'PlanResult', 'PlannerConfig', 'PlanningScene', 'SceneConfig', 'SceneObject', 'Segment',
    'SmoothPath', 'CollisionTableConfig', 'TrajectoryTimer', 'cartesian_path',
    'densify', 'interpolate_poses', 'limit_violations', 'palm_normal', 'pinch_point',
    'time_parameterize',
]
