"""GraspSolvers: the grasp's computing stages behind one interface, and their in-process form.

The sequence asks four questions: which handles are in this cloud ('perceive'), where must
the palm go ('target'), how do the fingers close there ('fingers'), and how does the arm get
there and lift ('plan'). ``LocalSolvers`` answers them in this process with the core stages;
``ros.graph_robot.RemoteSolvers`` answers them through the handle_detector, hand_target,
finger_solver and arm_planner nodes' services, so each may run in a process of its own.
Both hand back the same values (below), so the sequence cannot tell them apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ar601m_grasp.errors import InvalidInputError, PerceptionError
from ar601m_grasp.grasp.config import FingerSolverConfig, HandTargetConfig
from ar601m_grasp.grasp.fingers import FingerSolution, solve_fingers
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.surfaces import finger_surface
from ar601m_grasp.grasp.target import HandTarget
from ar601m_grasp.perception import Handle, HandleDetectorConfig, detect_handles
from ar601m_grasp.pipeline.config import FALLBACK_PREGRASP_DISTANCE_M, pipeline_target_configs
from ar601m_grasp.pipeline.robot import Cloud
from ar601m_grasp.pipeline.target import checked_hand_target
from ar601m_grasp.planning import ArmPlanner
from ar601m_grasp.planning.cache import PlannerCache
from ar601m_grasp.planning.config import PlannerConfig
from ar601m_grasp.planning.config import SceneConfig as PlanningSceneConfig
from ar601m_grasp.planning.geometry import scene_object_from_handle, table_top
from ar601m_grasp.planning.planner import PlanResult
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.robot.trajectory import Trajectory


@dataclass(frozen=True, eq=False)
class PalmCandidate:
    """A palm pose to grasp at: target and pre-grasp (4, 4) in base_link, score [-], whether
    IK reaches it, and the arm's IK solution there (n_arm,) [rad] to seed the planner with
    (None when the solver did not say)."""

    T_base_palm: np.ndarray
    T_base_pregrasp: np.ndarray
    score: float
    reachable: bool
    q_target: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class TargetAnswer:
    """The 'target' stage's answer: candidates best first, the hand's approach shape (n,)
    [rad] that the candidates' collision checks assumed, the paper's displacement A - B (3,)
    [m], a summary, and the core HandTarget when computed in this process (None from a remote
    solver)."""

    candidates: tuple[PalmCandidate, ...]
    preshape_active: np.ndarray
    message: str
    displacement: np.ndarray | None = None
    detail: HandTarget | None = None

    @property
    def reachable(self) -> tuple[PalmCandidate, ...]:
        return tuple(c for c in self.candidates if c.reachable)


class FingerAnswer(Protocol):
    """What the sequence reads of a finger solution (grasp.fingers.FingerSolution has it)."""

    @property
    def active(self) -> np.ndarray: ...  # commanded active angles (n,) [rad]

    @property
    def force_closure(self) -> bool: ...

    @property
    def epsilon(self) -> float: ...

    @property
    def message(self) -> str: ...


@dataclass(frozen=True, eq=False)
class ArmPlan:
    """The 'plan' stage's answer for one candidate: success and why; the timed arm trajectory
    (transit + approach, then the lift) and the index of its sample at the grasp; planning
    wall time [s]; the core PlanResult when planned in this process."""

    success: bool
    message: str
    trajectory: Trajectory | None = None
    grasp_index: int = -1
    planning_time: float = 0.0
    detail: PlanResult | None = None

    @property
    def approach(self) -> Trajectory:
        """The motion from the start to the grasp."""
        assert self.trajectory is not None
        return self.trajectory.segment(0, self.grasp_index)

    @property
    def lift(self) -> Trajectory | None:
        """The motion after the grasp (None when the plan ends there)."""
        assert self.trajectory is not None
        last = len(self.trajectory.times) - 1
        return None if self.grasp_index >= last else self.trajectory.segment(
            self.grasp_index, last)


class GraspSolvers(Protocol):
    """The computing stages (see the module docstring). A stage that cannot answer raises a
    GraspError saying why; ``plan_arm`` answers a failed plan with ``success`` False, so that
    the sequence can try the next candidate."""

    def detect(self, cloud: Cloud) -> Sequence[Handle]:
        """Handles in ``cloud``, best first, in the robot's base frame."""
        ...

    def hand_target(self, handle: Handle, q_arm: np.ndarray) -> TargetAnswer: ...

    def solve_fingers(self, handle: Handle, T_base_palm: np.ndarray) -> FingerAnswer: ...

    def plan_arm(self, q_arm: np.ndarray, handle: Handle, candidate: PalmCandidate,
                 preshape_active: np.ndarray, *, lift_height: float,
                 timeout: float) -> ArmPlan: ...


class LocalSolvers:
    """GraspSolvers in this process, on the core stages.

    Args:
        model: the robot (default: the shipped AR-601M right arm).
        detector, target, fingers, scene, planner: the stages' configurations (target None:
            the pipeline's choices, config.pipeline_target_configs tried in turn).
        base_frame: the frame clouds must be in.
    """

    def __init__(self, model: RobotModel | None = None, *,
                 detector: HandleDetectorConfig | None = None,
                 target: HandTargetConfig | None = None,
                 fingers: FingerSolverConfig | None = None,
                 scene: PlanningSceneConfig | None = None,
                 planner: PlannerConfig | None = None,
                 base_frame: str = 'base_link') -> None:
        self.model = model or RobotModel()
        self.base_frame = base_frame
        self.detector_config = detector or HandleDetectorConfig()
        self.target_configs = (target,) if target is not None else pipeline_target_configs()
        # Each config is tried again with this pre-grasp when none finds a pose (the
        # hand_target node's parameter of the same name).
        self.fallback_pregrasp_distance = FALLBACK_PREGRASP_DISTANCE_M
        self.finger_config = fingers or FingerSolverConfig()
        self.hand = HandKinematics.from_model(self.model)
        self.planners = PlannerCache(self.model, scene, planner)
        self.scene_config = self.planners.scene_config
        self.planner_config = self.planners.planner_config

    def planner_for(self, finger_active: np.ndarray) -> ArmPlanner:
        """The ArmPlanner whose hand is shaped by ``finger_active`` (n,) [rad] (cached)."""
        return self.planners.for_shape(finger_active)

    # --- GraspSolvers ---------------------------------------------------------------------
    def detect(self, cloud: Cloud, *, rng: np.random.Generator | None = None,
               timings: dict | None = None) -> list[Handle]:
        if cloud.frame_id not in ('', self.base_frame):
            raise PerceptionError(f"the cloud is in '{cloud.frame_id}'; the in-process "
                                  f"detector takes clouds in '{self.base_frame}'")
        return detect_handles(cloud.points, self.detector_config, rng=rng, timings=timings)

    def hand_target(self, handle: Handle, q_arm: np.ndarray) -> TargetAnswer:
        target = checked_hand_target(self.hand, handle, q_arm, configs=self.target_configs,
                                     finger_config=self.finger_config,
                                     fallback_pregrasp_distance=self.fallback_pregrasp_distance,
                                     scene_for=lambda shape: self.planner_for(shape).scene)
        candidates = tuple(PalmCandidate(
            T_base_palm=np.asarray(c.T_base_palm), T_base_pregrasp=np.asarray(c.T_base_pregrasp),
            score=float(c.score), reachable=bool(c.reachable),
            q_target=None if c.q_target is None else np.asarray(c.q_target))
            for c in target.candidates)
        return TargetAnswer(candidates=candidates,
                            preshape_active=np.asarray(target.preshape_active, dtype=float),
                            message=target.message,
                            displacement=np.asarray(target.displacement), detail=target)

    def solve_fingers(self, handle: Handle, T_base_palm: np.ndarray) -> FingerSolution:
        surface = finger_surface(handle, taper_threshold=self.finger_config.taper_threshold,
                                 floor=self.target_configs[0].table_height)
        return solve_fingers(self.hand, surface, np.asarray(T_base_palm),
                             config=self.finger_config)

    def plan_arm(self, q_arm: np.ndarray, handle: Handle, candidate: PalmCandidate,
                 preshape_active: np.ndarray, *, lift_height: float,
                 timeout: float) -> ArmPlan:
        planner = self.planner_for(preshape_active)
        obstacle = scene_object_from_handle(handle, floor=table_top(planner.scene.config))
        result = planner.plan_to_pose(
            q_arm, candidate.T_base_palm, T_pregrasp=candidate.T_base_pregrasp,
            lift_height=lift_height, timeout=timeout, target_object=obstacle,
            ik_seeds=() if candidate.q_target is None else (candidate.q_target,))
        return arm_plan_from_result(result)


def arm_plan_from_result(result: PlanResult) -> ArmPlan:
    """The ArmPlan of a core PlanResult (the grasp is the approach segment's last sample)."""
    if not result.success or result.trajectory is None:
        return ArmPlan(success=False, message=result.message,
                       planning_time=result.planning_time, detail=result)
    trajectory = result.trajectory
    segments = {s.name: s for s in result.segments}
    if 'approach' not in segments:
        raise InvalidInputError(f'the plan has no approach segment (segments: '
                                f'{list(segments)})')
    return ArmPlan(success=True, message=result.message, trajectory=trajectory,
                   grasp_index=segments['approach'].last_sample,
                   planning_time=result.planning_time, detail=result)
