"""The region of the table where the right hand can grasp an object: a lazily built, cached grid.

Random object poses must be poses the arm can grasp, and which those are follows from the arm's
workspace and the table, not from hand-picked numbers, nor from our own grasp search (the
bench's raw draws come from here: a pose that our pipeline cannot grasp must still be drawn
when a hand could). The region is the issue's: the object resting on the table where the palm
can reach its centre, with the arm and the hand clear of the table and of the robot's own
body. For each cell of a grid over the table top (and each object yaw, where the yaw matters)
we look for a palm pose that puts the open hand's thumb-index midpoint B (the paper's hand
point, A = B) on the object's centre, with the hand posed as a grasp of that shape would be:

- side grasp (upright objects: bottle, cup, boxes, and user objects taller than wide): the
  object's centre is its vertical axis, at the top of its graspable body less
  SIDE_GRASP_TOP_CLEARANCE (the tips wholly on it) or, failing that, less
  SIDE_GRASP_RIM_CLEARANCE (the tips on its rim: how a short cup is pinched). The handle axis
  vertical along the grasp frame's y (pinky down), the palm normal horizontal towards the
  object. Round objects may be approached from any azimuth (steps of ``yaw_step_deg``); boxes
  only square to a face (yaw + k 90 deg). Only approaches within 90 deg of the natural one
  (fingers pointing away from the shoulder) are tried.
- top grasp (lying objects: the ladle, and user objects wider than tall): the palm normal
  down, or leaning from it about the handle by TOP_APPROACH_LEANS, the handle axis along the
  grasp frame's y (either way round), B on the handle. The ladle's centre is its mass centre
  (LADLE_MASS_CENTRE_X, on the handle): where a hand must take it to lift it level, and what a
  user calls "within reach" of a ladle; a user object's is its bounding box's centre.

A (cell, yaw) counts when the object's footprint lies on the table and some allowed palm pose
has an IK solution clear of the table and of the torso and head (the planner's collision
geometry of the arm and the open hand, no object; and, with ``lift_check``, the same pose
raised by the lift height too). Nothing of our grasp pipeline enters: no perception, no
candidate ranking, no finger solution, no pre-grasp. IK is only tried where the arm's sampled
workspace comes close: ``workspace_samples`` seeded random configurations give hand poses; a
grasp pose with a sample within ``match_distance`` and ``match_angle_deg`` is solved from that
sample's configuration, one without is taken as out of reach.

Measured on the shipped arm: with the table top at z = -0.18 in base_link no side grasp
existed with B lower than about 0.10 m above the top (the wrist's range runs out) and the cup
had no reachable cell at all; hence the robot stands lower (ar601m_grasp.scene: top at -0.13).
Until 2026-12-20 the region left the table out and tried one palm pose per approach (B 15 mm
below the top, the ladle from straight down at its handle's middle); with the table checked
that admitted no cup pose and no ladle pose at all, hence the rim height and the leaning top
grasps (docs/bench.md, 2026-12-20).

The grid of one object kind is built on first use and kept for the process, keyed by what it
depends on (model file, table, region config, grasp spec, footprint).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ar601m_grasp.errors import EmptyRegionError
from ar601m_grasp.robot.hand_frame import HandFrame, measure_hand_frame
from ar601m_grasp.robot.ik import IkConfig, IkResult, IkSolver
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.robot.workspace import BatchedForwardKinematics
from ar601m_grasp.scene import TableConfig
from ar601m_grasp.sim.config import LIFT_HEIGHT_M, RegionConfig
from ar601m_grasp.sim.objects import ObjectInfo, object_urdf_path

SIDE, TOP = 'side', 'top'
# B sits this far below the top of a side-grasped handle, so that the index and thumb tips
# (radius ~0.0085 m) lie on it entirely.
SIDE_GRASP_TOP_CLEARANCE = 0.015  # [m]
# ... or this far, the tips half on the rim: how a short object is pinched when the hand,
# pinky down, would meet the table lower (the cup, 0.095 m tall: the pipeline's grasps put
# B 4 mm below its rim; with B 15 mm below, every side pose of the hand was in the table).
SIDE_GRASP_RIM_CLEARANCE = 0.005  # [m]
# Side approaches are tried within this angle of the natural one [rad].
MAX_APPROACH_DEVIATION = math.pi / 2
# IK descents per grasp pose, from the nearest matching workspace samples.
_MAX_SEEDS = 3
# A top grasp's approach may lean from straight down about the handle's axis by these [rad]:
# a lying handle is taken from above or from above and to one side. Straight down alone, the
# fingers of a hand on the ladle's handle (0.042 m above the table) are in the table at every
# cell (measured: the region was empty once the table was checked).
TOP_APPROACH_LEANS = (0.0, math.radians(30.0), math.radians(-30.0))


@dataclass(frozen=True)
class GraspSpec:
    """Where the palm must reach an object, in its own frame (origin on the table, z up).

    kind: 'side' or 'top'. point: (3,) [m] where B goes; heights: further heights [m] of B
    above the table on the same vertical line (a side grasp's B higher up the handle).
    axis: (3,) the handle axis of a top grasp (horizontal). yaw_period: [rad] the object's
    symmetry about z (0 = round: any approach azimuth; pi/2 for boxes; 2 pi for none).
    """

    kind: str
    point: tuple[float, float, float]
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    yaw_period: float = 2 * math.pi
    heights: tuple[float, ...] = ()

    @property
    def points(self) -> tuple[tuple[float, float, float], ...]:
        """Every point (3,) [m] where B may go, ``point`` first."""
        x, y, _ = self.point
        return (self.point, *((x, y, z) for z in self.heights))


def _side(top: float, *, yaw_period: float, centre: tuple[float, float] = (0.0, 0.0)
          ) -> GraspSpec:
    """A side grasp of an upright object whose graspable body ends at ``top`` [m]."""
    return GraspSpec(SIDE, (*centre, top - SIDE_GRASP_TOP_CLEARANCE), yaw_period=yaw_period,
                     heights=(top - SIDE_GRASP_RIM_CLEARANCE,))


# The ladle's centre, for the region, is its mass centre (its URDF's inertial origin, x
# 0.1146 m along the handle), on the handle's axis there (from x 0.034, z 0.046 to x 0.294,
# z 0.034): the point a hand must reach to lift it level. Its bounding box's centre (x 0.13
# m) is a point of no physical meaning, and the handle's middle (x 0.164 m, the region's
# point before) lies 4.9 cm from where it balances (see grasp.candidates.balance_shift).
LADLE_MASS_CENTRE_X = 0.1146  # [m]
_LADLE_AXIS = ((0.034, 0.046), (0.294, 0.034))  # (x, z) of the handle axis' ends [m]


def _on_ladle_axis(x: float) -> float:
    """z [m] of the ladle's handle axis at x [m] in its frame."""
    (x0, z0), (x1, z1) = _LADLE_AXIS
    return z0 + (x - x0) * (z1 - z0) / (x1 - x0)


# The shipped objects (urdf/objects/generate.py). Side grasps: B high on the handle (see the
# module docstring) - the bottle's cylindrical body ends at 0.150 m, the cup at 0.095 m, the
# boxes at 0.110 and 0.105 m.
_SHIPPED_SPECS = {
    'bottle': _side(0.150, yaw_period=0.0),
    'cup': _side(0.095, yaw_period=0.0),
    'vitamin_box': _side(0.110, yaw_period=math.pi / 2),
    'juice_box': _side(0.105, yaw_period=math.pi / 2),
    'ladle': GraspSpec(TOP, (LADLE_MASS_CENTRE_X, 0.0, _on_ladle_axis(LADLE_MASS_CENTRE_X)),
                       axis=(1.0, 0.0, 0.0)),
}


def grasp_spec(info: ObjectInfo) -> GraspSpec:
    """The grasp of a shipped object, or for a user object one from its bounding box.

    A user object at least as tall as its widest side is taken from the side, B at its top
    less SIDE_GRASP_TOP_CLEARANCE (or SIDE_GRASP_RIM_CLEARANCE), square to its box faces;
    otherwise from the top at its box centre, along its longer side, or above the centre at
    those heights below its top.
    """
    if info.name in _SHIPPED_SPECS and \
            info.path.resolve() == object_urdf_path(info.name).resolve():
        return _SHIPPED_SPECS[info.name]
    low, high = np.asarray(info.bbox_min), np.asarray(info.bbox_max)
    centre, size = (low + high) / 2, high - low
    if size[2] >= max(size[0], size[1]):
        top = max(float(high[2]), float(centre[2]) + SIDE_GRASP_TOP_CLEARANCE)
        return _side(top, yaw_period=math.pi / 2, centre=(float(centre[0]), float(centre[1])))
    axis = (1.0, 0.0, 0.0) if size[0] >= size[1] else (0.0, 1.0, 0.0)
    # Above its centre too, as high as a side grasp's B: with the table checked, the open hand
    # with B at the centre of a low object has its fingers in the table (the lying bottle's
    # and the saucepan's default poses fell out of the region).
    heights = tuple(z for z in (float(high[2]) - SIDE_GRASP_TOP_CLEARANCE,
                                float(high[2]) - SIDE_GRASP_RIM_CLEARANCE)
                    if z > float(centre[2]))
    return GraspSpec(TOP, (float(centre[0]), float(centre[1]), float(centre[2])), axis=axis,
                     heights=heights)


@dataclass(frozen=True, eq=False)
class ReachableRegion:
    """Grid cells (x, y) [m] in base_link and object yaws [rad] that admit a grasp.

    cells: (N, 2) cell centres; yaws: (M,) yaw bins; reachable: (N, M) bool; cell_size [m]
    and yaw_size [rad]: the extent a sample spreads over; any_yaw: the object is round (one
    bin, any yaw); solves: IK solves spent building it; seconds: wall time of the build.
    """

    cells: np.ndarray
    yaws: np.ndarray
    reachable: np.ndarray
    cell_size: float
    yaw_size: float
    any_yaw: bool
    solves: int
    seconds: float

    @property
    def count(self) -> int:
        """Number of reachable (cell, yaw) pairs."""
        return int(self.reachable.sum())

    def sample(self, rng: np.random.Generator) -> tuple[float, float, float]:
        """(x [m], y [m], yaw [rad]) uniform over the reachable (cell, yaw) pairs."""
        pairs = np.argwhere(self.reachable)
        if len(pairs) == 0:
            raise EmptyRegionError(
                'no cell of the table admits a grasp of this object (the reachable region is '
                'empty): the table may be too low or too far for the arm; see '
                'ar601m_grasp.sim.reachability')
        cell, yaw = pairs[rng.integers(len(pairs))]
        x, y = self.cells[cell] + rng.uniform(-0.5, 0.5, size=2) * self.cell_size
        if self.any_yaw:
            angle = rng.uniform(-math.pi, math.pi)
        else:
            angle = self.yaws[yaw] + rng.uniform(-0.5, 0.5) * self.yaw_size
        return float(x), float(y), float(angle)

    def contains(self, x: float, y: float, yaw: float = 0.0) -> bool:
        """Whether (x, y, yaw) falls in a reachable (cell, yaw) pair."""
        distance = np.abs(self.cells - [x, y]).max(axis=1)
        cell = int(np.argmin(distance))
        if distance[cell] > self.cell_size / 2 + 1e-9:
            return False
        if self.any_yaw:
            return bool(self.reachable[cell].any())
        period = self.yaw_size * len(self.yaws)
        offset = (yaw - self.yaws + period / 2) % period - period / 2
        return bool(self.reachable[cell, int(np.argmin(np.abs(offset)))])


def grasp_frames(spec: GraspSpec, x: float, y: float, yaw: float, *, top_z: float,
                 yaw_step: float, shoulder: np.ndarray) -> list[np.ndarray]:
    """Candidate grasp frames G (4, 4) in base_link with their origin at B, most natural first.

    The natural side approach points the fingers away from the shoulder (x_G along the
    shoulder-to-object direction), which a right arm reaches with least twist. A top grasp's
    approach also leans about the handle by TOP_APPROACH_LEANS (straight down first). Every
    frame at ``spec.point`` comes before those at its further heights.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    R_object = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    points = [np.array([x, y, top_z]) + R_object @ np.asarray(p) for p in spec.points]
    point = points[0]
    rotations = []
    if spec.kind == SIDE:
        if spec.yaw_period == 0.0:
            azimuths = np.arange(0.0, 2 * math.pi, yaw_step)
        else:
            azimuths = yaw + np.arange(0.0, 2 * math.pi - 1e-9, spec.yaw_period)
        outward = math.atan2(point[1] - shoulder[1], point[0] - shoulder[0])
        natural = outward + math.pi / 2  # z_G is x_G turned +90 deg about z
        deviation = np.abs((azimuths - natural + math.pi) % (2 * math.pi) - math.pi)
        for k in np.argsort(deviation):
            if deviation[k] > MAX_APPROACH_DEVIATION + 1e-9:
                break
            z_axis = np.array([math.cos(azimuths[k]), math.sin(azimuths[k]), 0.0])
            y_axis = np.array([0.0, 0.0, -1.0])
            rotations.append(np.column_stack([np.cross(y_axis, z_axis), y_axis, z_axis]))
    else:
        handle = R_object @ np.asarray(spec.axis)
        z_axis = np.array([0.0, 0.0, -1.0])
        for lean in TOP_APPROACH_LEANS:
            R_lean = _rotation_about(handle, lean)
            for y_axis in (handle, -handle):
                rotations.append(R_lean @ np.column_stack([np.cross(y_axis, z_axis), y_axis,
                                                           z_axis]))
    return [_frame(R[:, 0], R[:, 1], R[:, 2], at) for at in points for R in rotations]


def _rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` [rad] about the unit ``axis`` (Rodrigues)."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                  [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def _frame(x_axis, y_axis, z_axis, origin) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3] = np.column_stack([x_axis, y_axis, z_axis])
    transform[:3, 3] = origin
    return transform


def palm_target(hand: HandFrame, T_base_grasp_at_b: np.ndarray) -> np.ndarray:
    """The palm pose (4, 4) that puts the open hand's pinch point B at the frame's origin."""
    T_base_grasp = T_base_grasp_at_b.copy()
    T_base_grasp[:3, 3] -= T_base_grasp[:3, :3] @ hand.pinch_grasp
    return hand.palm_pose(T_base_grasp)


class _WorkspaceSample:
    """Seeded random configurations with the pose of their grasp frame G at B."""

    def __init__(self, model: RobotModel, hand: HandFrame, samples: int, seed: int) -> None:
        rng = np.random.default_rng(seed)
        self.q = rng.uniform(model.arm_lower, model.arm_upper, size=(samples, model.n_arm))
        positions, rotations = BatchedForwardKinematics(model)(self.q)
        self.R = rotations @ hand.R_palm_grasp
        self.B = positions + self.R @ hand.pinch_grasp
        self.tree = cKDTree(self.B)

    def seeds(self, T_grasp: np.ndarray, distance: float, angle: float) -> np.ndarray:
        """Configurations (K, n) whose G lies near T_grasp, nearest first."""
        index = np.asarray(self.tree.query_ball_point(T_grasp[:3, 3], distance), dtype=int)
        if index.size == 0:
            return self.q[:0]
        cosine = (np.einsum('kij,ij->k', self.R[index], T_grasp[:3, :3]) - 1.0) / 2.0
        close = index[cosine >= math.cos(angle)]
        order = np.argsort(np.linalg.norm(self.B[close] - T_grasp[:3, 3], axis=1))
        return self.q[close[order]]


@functools.lru_cache(maxsize=4)
def _workspace_sample(path: str, samples: int, seed: int) -> tuple[_WorkspaceSample, HandFrame]:
    model = _model(path)
    hand = measure_hand_frame(model)
    return _WorkspaceSample(model, hand, samples, seed), hand


@dataclass(frozen=True, eq=False)
class GraspPose:
    """A grasp found for an object pose: frames (4, 4) in base_link and joint angles [rad].

    T_base_grasp: G with its origin at B (on the handle); T_base_palm: the palm frame there;
    q: (n_arm,) an IK solution for T_base_palm; q_lifted: one for it raised by the lift
    height, or None when the lift was not checked.
    """

    T_base_grasp: np.ndarray
    T_base_palm: np.ndarray
    q: np.ndarray
    q_lifted: np.ndarray | None


class GraspFinder:
    """Finds a grasp pose with an IK solution for an object standing at (x, y, yaw).

    Tries the allowed grasp frames (grasp_frames) in order; each one with a workspace sample
    nearby is solved from that sample (see the module docstring). ``solves`` counts IK calls.
    """

    def __init__(self, model: RobotModel, spec: GraspSpec, table: TableConfig,
                 config: RegionConfig, *, lift_height: float = LIFT_HEIGHT_M) -> None:
        self.spec, self.table, self.config = spec, table, config
        self.workspace, self.hand = _workspace_sample(str(model.path), config.workspace_samples,
                                                      config.seed)
        self.solver = IkSolver(model, config=IkConfig())  # bounded descents only (_descend)
        self.collision_free = _collision_checker(model, table)
        self.shoulder = _shoulder(model)
        self.lift_height = lift_height
        self.solves = 0
        self._angle = math.radians(config.match_angle_deg)
        self._yaw_step = math.radians(config.yaw_step_deg)

    def find(self, x: float, y: float, yaw: float) -> GraspPose | None:
        """The first allowed grasp at object pose (x [m], y [m], yaw [rad]) that IK reaches."""
        config = self.config
        for T_grasp in grasp_frames(self.spec, x, y, yaw, top_z=self.table.top_z,
                                    yaw_step=self._yaw_step, shoulder=self.shoulder):
            seeds = self.workspace.seeds(T_grasp, config.match_distance, self._angle)
            if len(seeds) == 0:
                continue
            target = palm_target(self.hand, T_grasp)
            result = self._descend(target, seeds[:_MAX_SEEDS])
            if result is None or not self.collision_free(result.q):
                continue
            lifted = None
            if config.lift_check:
                raised = target.copy()
                raised[2, 3] += self.lift_height
                lifted_result = self._descend(raised, [result.q])
                if lifted_result is None or not self.collision_free(lifted_result.q):
                    continue
                lifted = lifted_result.q
            return GraspPose(T_base_grasp=T_grasp, T_base_palm=target, q=result.q,
                             q_lifted=lifted)
        return None

    def _descend(self, target: np.ndarray, seeds) -> IkResult | None:
        """The first successful bounded IK descent to ``target`` from ``seeds``, or None.

        Bounded by iterations, not by a time budget: the region, and with it every seeded
        placement, must not depend on how loaded the machine is (with a 4 ms budget the same
        seed gave different poses on a busy machine)."""
        for seed in seeds:
            self.solves += 1
            result = self.solver.descend(target, seed)
            if result.success:
                return result
        return None


def _collision_checker(model: RobotModel, table: TableConfig):
    """A test of arm configurations (n_arm,) [rad] against the robot's own torso and head and
    the table, with the planner's geometry and paddings (the open hand, no object).

    An IK solution through the torso is no grasp (measured: the cup at y > 0 had only such
    solutions, and every trial there failed at 'target'), nor is one with the palm, a finger
    or the forearm in the table: before the table was checked, the region admitted the cup
    near the body (x 0.24-0.25 m), where its one grasp put the palm into the table and no
    grasp of ours existed. The object itself is left out: the region says where the hand can
    be, the planner finds the way there."""
    from dataclasses import fields

    from ar601m_grasp.planning.config import CollisionTableConfig, SceneConfig
    from ar601m_grasp.planning.scene import CollisionMode, PlanningScene

    top = CollisionTableConfig(**{f.name: getattr(table, f.name) for f in fields(TableConfig)})
    scene = PlanningScene(model, SceneConfig(table=top))
    return scene.state_checker(CollisionMode.TRANSIT)


def build_region(model: RobotModel, spec: GraspSpec, table: TableConfig, config: RegionConfig,
                 *, footprint: tuple[tuple[float, ...], tuple[float, ...]],
                 lift_height: float = LIFT_HEIGHT_M) -> ReachableRegion:
    """Test every (cell, yaw) of the table grid for a grasp pose with an IK solution.

    Args:
        footprint: the object's bounding box (min, max) in its frame [m]; a (cell, yaw) whose
            footprint leaves the table (less ``table_margin`` [m]) is not reachable.
        lift_height: how far the grasp pose must also be reachable raised [m].
    """
    start = time.perf_counter()
    finder = GraspFinder(model, spec, table, config, lift_height=lift_height)
    step = config.grid_step
    xs = np.arange(table.x_min + step / 2, table.x_max, step)
    ys = np.arange(table.y_min + step / 2, table.y_max, step)
    cells = np.array([(x, y) for x in xs for y in ys]).reshape(-1, 2)
    (x0, y0, _), (x1, y1, _) = footprint
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    yaw_step = math.radians(config.yaw_step_deg)
    any_yaw = spec.kind == SIDE and spec.yaw_period == 0.0
    period = 2 * math.pi if spec.kind == TOP else (spec.yaw_period or 2 * math.pi)
    yaws = np.array([0.0]) if any_yaw else np.arange(0.0, period - 1e-9, yaw_step)
    reachable = np.zeros((len(cells), len(yaws)), dtype=bool)
    for i, (x, y) in enumerate(cells):
        for j, yaw in enumerate(yaws):
            if _on_table(corners, x, y, yaw, table, config.table_margin, any_yaw):
                reachable[i, j] = finder.find(x, y, yaw) is not None
    return ReachableRegion(cells=cells, yaws=yaws, reachable=reachable, cell_size=step,
                           yaw_size=2 * math.pi if any_yaw else yaw_step, any_yaw=any_yaw,
                           solves=finder.solves, seconds=time.perf_counter() - start)


def _on_table(corners: np.ndarray, x: float, y: float, yaw: float, table: TableConfig,
              margin: float, any_yaw: bool) -> bool:
    """Whether the footprint's corners (4, 2) at (x, y, yaw) stay ``margin`` inside the top."""
    if any_yaw:  # every yaw: the footprint's circumscribed circle must fit
        radius = float(np.linalg.norm(corners, axis=1).max())
        return bool(table.contains(np.array([[x, y]]), margin + radius)[0])
    c, s = math.cos(yaw), math.sin(yaw)
    placed = corners @ np.array([[c, s], [-s, c]]) + [x, y]
    return bool(table.contains(placed, margin).all())


def _shoulder(model: RobotModel) -> np.ndarray:
    """Position (3,) [m] of the arm's first joint in the root frame."""
    import pinocchio as pin

    data = model.pin_model.createData()
    pin.forwardKinematics(model.pin_model, data, model.configuration(np.zeros(model.n_arm)))
    return data.oMi[model.pin_model.getJointId(model.arm_joint_names[0])].translation.copy()


@functools.lru_cache(maxsize=4)
def _model(path: str) -> RobotModel:
    return RobotModel(path)


_REGIONS: dict[tuple, ReachableRegion] = {}


def reachable_region(info: ObjectInfo, *, table: TableConfig, config: RegionConfig,
                     model: RobotModel | None = None,
                     lift_height: float = LIFT_HEIGHT_M) -> ReachableRegion:
    """The object's reachable region, built on first use and cached for the process."""
    path = str(model.path) if model is not None else str(_model_default_path())
    spec = grasp_spec(info)
    footprint = (tuple(info.bbox_min), tuple(info.bbox_max))
    key = (path, spec, table, config, footprint, lift_height)
    if key not in _REGIONS:
        _REGIONS[key] = build_region(model or _model(path), spec, table, config,
                                     footprint=footprint, lift_height=lift_height)
    return _REGIONS[key]


def find_grasp(info: ObjectInfo, x: float, y: float, yaw: float, *, table: TableConfig,
               config: RegionConfig, model: RobotModel | None = None,
               lift_height: float = LIFT_HEIGHT_M) -> GraspPose | None:
    """A grasp of the object standing at (x, y, yaw) that the arm reaches, or None."""
    path = str(model.path) if model is not None else str(_model_default_path())
    key = (path, grasp_spec(info), table, config, lift_height)
    if key not in _FINDERS:
        _FINDERS[key] = GraspFinder(model or _model(path), key[1], table, config,
                                    lift_height=lift_height)
    return _FINDERS[key].find(x, y, yaw)


_FINDERS: dict[tuple, GraspFinder] = {}


def _model_default_path():
    from ar601m_grasp.paths import urdf_path

    return urdf_path()
