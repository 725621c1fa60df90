"""The whole grasp as one ROS-free composition of the stages (issue 7).

cloud -> handles ('perceive') -> the handle to grasp ('select') -> hand target and palm
orientation candidates ('target') -> fingers ('fingers') -> IK + arm plan ('plan'), then in
simulation: hand to its preshape and arm transit + approach ('approach') -> fingers closed
('close') -> arm lift ('lift') -> OBJECTS.md's lift check ('hold'). Every stage's wall time is
recorded [s]; a failure raises StageError naming its stage and why (run_trial turns it into a
TrialResult).

``GraspPipeline.plan`` needs only a cloud in base_link and the arm's configuration;
``execute_in_sim`` runs a plan in a SimWorld; ``run_trial`` does both on a fresh world with
one object at a given, seeded random or default pose, seen by one simulated Kinect frame.
"""

from ar601m_grasp.pipeline.config import (
    PREGRASP_DISTANCE_M,
    PRESHAPE_CLEARANCES_M,
    PipelineConfig,
    pipeline_target_config,
)
from ar601m_grasp.pipeline.core import GraspPipeline, GraspPlan, SimExecution
from ar601m_grasp.pipeline.selection import PLAN_STAGES, STAGES, HandleSelection, StageError
from ar601m_grasp.pipeline.trial import TrialResult, capture_cloud_base, run_trial

__all__ = ['PLAN_STAGES', 'PREGRASP_DISTANCE_M', 'PRESHAPE_CLEARANCES_M',
           'STAGES', 'GraspPipeline', 'GraspPlan',
           'HandleSelection', 'PipelineConfig', 'SimExecution', 'StageError', 'TrialResult',
           'capture_cloud_base', 'pipeline_target_config', 'run_trial']
