"""PlannerCache: one ArmPlanner per hand shape, the last few kept.

The hand moves in its preshape, not open (the open thumb's hull hit the table under the
ladle's handle), and the preshape follows each handle's diameter, so a long-running grasp
sees many shapes; each planner (collision scene with that hand) costs ~5 ms to build (16 ms
before the pair verdicts were shared, docs/speed.md). The in-process solvers, the
hand_target node (its scenes) and the arm_planner node share this one cache type, so the
same shape gives the same scene everywhere.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from ar601m_grasp.planning.config import PlannerConfig, SceneConfig
from ar601m_grasp.planning.planner import MAX_HAND_SHAPES, ArmPlanner
from ar601m_grasp.robot.model import RobotModel

# Hand shapes [rad] are told apart to this many decimals.
HAND_SHAPE_DECIMALS = 6


class PlannerCache:
    """ArmPlanners by hand shape (at most ``size`` kept, least recently used dropped)."""

    def __init__(self, model: RobotModel, scene: SceneConfig | None = None,
                 planner: PlannerConfig | None = None, *, size: int = MAX_HAND_SHAPES) -> None:
        self.model = model
        self.scene_config = scene or SceneConfig()
        self.planner_config = planner or PlannerConfig()
        self.size = size
        self._planners: OrderedDict[tuple[float, ...], ArmPlanner] = OrderedDict()

    def for_shape(self, finger_active: np.ndarray) -> ArmPlanner:
        """The planner whose hand is shaped by ``finger_active`` (n_fingers,) [rad]."""
        key = tuple(np.round(np.asarray(finger_active, dtype=float),
                             HAND_SHAPE_DECIMALS).tolist())
        if key in self._planners:
            self._planners.move_to_end(key)
        else:
            self._planners[key] = ArmPlanner(self.model, self.scene_config,
                                             self.planner_config, finger_active=np.array(key))
            while len(self._planners) > self.size:
                self._planners.popitem(last=False)
        return self._planners[key]
