"""The grasp sequence, once, and the interfaces it drives (no ROS, no simulator in here).

``GraspSequence(model, solvers, config).run(robot, selection)`` runs perceive, select,
target, fingers, plan, approach, close, lift and hold on any ``GraspRobot`` (pipeline.robot:
the latest cloud, the joints, motions, the fingers' sense) with any ``GraspSolvers``
(pipeline.solvers: ``LocalSolvers`` in this process, or the ROS nodes' services). The
PyBullet robot is ``ar601m_grasp.sim.robot.SimRobot``, the ROS 2 graph's
``ar601m_grasp.ros.graph_robot``; trials and the bench are in ``ar601m_grasp.experiments``.
"""

from ar601m_grasp.pipeline.config import (
    PREGRASP_DISTANCE_M,
    PRESHAPE_CLEARANCES_M,
    PipelineConfig,
    pipeline_target_config,
)
from ar601m_grasp.pipeline.robot import Cloud, FingerState, GraspRobot, MotionResult
from ar601m_grasp.pipeline.selection import PLAN_STAGES, STAGES, HandleSelection, StageError
from ar601m_grasp.pipeline.sequence import GraspOutcome, GraspSequence, StageRecord
from ar601m_grasp.pipeline.solvers import (
    ArmPlan,
    GraspSolvers,
    LocalSolvers,
    PalmCandidate,
    TargetAnswer,
)

__all__ = ['PLAN_STAGES', 'PREGRASP_DISTANCE_M', 'PRESHAPE_CLEARANCES_M', 'STAGES', 'ArmPlan',
           'Cloud', 'FingerState', 'GraspOutcome', 'GraspRobot', 'GraspSequence',
           'GraspSolvers', 'HandleSelection', 'LocalSolvers', 'MotionResult', 'PalmCandidate',
           'PipelineConfig', 'StageError', 'StageRecord', 'TargetAnswer',
           'pipeline_target_config']
