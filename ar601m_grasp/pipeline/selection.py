"""The stage names, the stage failure, and which handle to grasp."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ar601m_grasp.errors import GraspError, InvalidInputError, check_finite
from ar601m_grasp.grasp.fingers import FingerSolution
from ar601m_grasp.perception import Handle

STAGES = ('perceive', 'select', 'target', 'fingers', 'plan', 'approach', 'close', 'lift',
          'hold')
PLAN_STAGES = STAGES[:5]


class StageError(GraspError):
    """A stage of the grasp failed: ``stage`` (one of STAGES) and the reason in the message."""

    def __init__(self, stage: str, reason: str) -> None:
        super().__init__(f'{stage}: {reason}')
        self.stage = stage
        self.reason = reason
        self.handle: Handle | None = None  # the chosen handle, if the failure came later
        self.fingers: FingerSolution | None = None  # the finger solution, likewise


@dataclass(frozen=True)
class HandleSelection:
    """Which handle to grasp: the best (default), the ``index``-th (best first), or the best
    whose centre lies within ``radius`` [m] of ``point`` (3,) [m] in base_link."""

    index: int | None = None
    point: tuple[float, float, float] | None = None
    radius: float = 0.05

    def __post_init__(self) -> None:
        if self.index is not None and self.point is not None:
            raise InvalidInputError('select a handle by index or by region, not both')
        if self.index is not None and self.index < 0:
            raise InvalidInputError(f'handle index must be >= 0, got {self.index}')
        if self.point is not None:
            point = check_finite('selection point', self.point, shape=(3,))
            object.__setattr__(self, 'point', tuple(float(v) for v in point))
        if not np.isfinite(self.radius) or self.radius <= 0.0:
            raise InvalidInputError(f'selection radius must be > 0 m, got {self.radius}')

    def candidates(self, handles: list[Handle]) -> list[Handle]:
        """The handles to try, in order: every handle (best first), the ``index``-th alone,
        or those within ``radius`` of ``point`` (best first); StageError('select') says why
        none is."""
        first = self.choose(handles)
        if self.index is not None:
            return [first]
        if self.point is not None:
            point = np.array(self.point)
            return [h for h in handles if np.linalg.norm(h.center - point) <= self.radius]
        return list(handles)

    def choose(self, handles: list[Handle]) -> Handle:
        """The selected handle; StageError('select') says why none is."""
        if not handles:
            raise StageError('select', 'no handle was detected: nothing graspable in the '
                                       'workspace (is there an object on the table?)')
        if self.index is not None:
            if self.index >= len(handles):
                raise StageError('select', f'handle index {self.index} asked, but only '
                                           f'{len(handles)} handle(s) were detected (0..'
                                           f'{len(handles) - 1})')
            return handles[self.index]
        if self.point is not None:
            point = np.array(self.point)
            for handle in handles:  # best first
                if np.linalg.norm(handle.center - point) <= self.radius:
                    return handle
            nearest = min(float(np.linalg.norm(h.center - point)) for h in handles)
            raise StageError('select', f'no handle centre within {self.radius:.3f} m of '
                                       f'{np.round(point, 3).tolist()}: the nearest of '
                                       f'{len(handles)} lies {nearest:.3f} m away')
        return handles[0]


# A box whose horizontal sides differ by less than this is taken the same way across either
# [m]: the other side is no new grasp.
MIN_SIDE_DIFFERENCE_M = 0.005


def across_the_other_side(handle: Handle) -> Handle | None:
    """A box handle to be pinched across its longer horizontal side instead of its shorter
    one (the detector's choice), or None (a cylinder, or sides alike).

    Where no palm pose reaches a box across its narrow side, one across its wide side may:
    the vitamin box (60 x 35 mm) near the body's midline (bench seed 207, x 0.225 m) had no
    reachable pose across its 35 mm, and the reachable region's grasp there pinches it
    across its 60 mm (the approach along its narrow side). The hand opens to 118 mm.
    """
    if handle.kind != 'box' or handle.box_size is None:
        return None
    wide, narrow = float(handle.box_size[0]), float(handle.box_size[1])
    if wide - narrow < MIN_SIDE_DIFFERENCE_M:
        return None
    return replace(handle, radius=0.5 * wide)
