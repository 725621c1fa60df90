"""The planning scene: the arm's collision geometry, the table and the target object, in coal.

The robot's shapes come from the URDF (``pinocchio.buildGeomFromUrdf``). The hand keeps one
configuration while the arm moves (open by default), so the scene's kinematics is the arm alone
(7 joints; the fingers locked at the planned angles, see ``robot.arm_model``) and the hand's links
are merged into convex hulls fixed to the last arm joint: the palm with the fingers
of ``SceneConfig.palm_hull_fingers`` in one hull, each other finger (the thumb) in its own, so
the space between thumb and palm, where the handle goes, stays free. The palm's own box is
kept as well, for the final approach, where only it may not touch the object; so are the
fingers' own links, which on the final approach may touch the handle but not the object's
other parts (``SceneObject.parts``: a ladle's bowl, a mug's loop).

Collision pairs (each checked by coal with a positive security margin, the padding):
  - robot vs table: ``padding``;
  - arm body vs arm body, torso, head and camera: ``self_padding`` (the robot's own links are
    known better than the table; at the zero pose the shoulder roll link is only 11 mm from
    the torso);
  - robot vs target object (each of its shapes: ``SceneObject.shapes``): ``object_padding``.
Excluded: bodies on the same joint or on parent and child joints (adjacent: they meet at the
joint; this also drops the first shoulder link against the torso, which it turns inside),
and robot-robot pairs already in collision in the reference pose (the zero pose clipped to
the limits, hand as planned): such a pair can never be separated, so checking it would forbid
every state (none in the shipped URDF; ``allowed_pairs`` lists them).

Modes (one GeometryData each, sharing the GeometryModel):
  - TRANSIT: every pair; the hull-object pairs use ``object_padding``.
  - APPROACH: the straight final approach: the finger hulls may touch the object (not
    checked); the palm box against the object, and each finger link against the object's
    parts beyond its handle, with ``contact_padding``; the rest as TRANSIT.
  - LIFT: the object is in the hand and moves with it: object pairs not checked.
"""

from __future__ import annotations

import copy
import enum
import functools
import itertools
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ar601m_grasp.errors import InvalidInputError, check_finite
from ar601m_grasp.planning.config import SceneConfig
from ar601m_grasp.planning.geometry import SceneObject, convex_hull, outer_points, table_shape
from ar601m_grasp.robot.arm_model import arm_model
from ar601m_grasp.robot.model import RobotModel

TABLE_NAME = 'table'
OBJECT_NAME = 'object'
PALM_HULL_NAME = 'palm_hull'


class CollisionMode(enum.Enum):
    """Which pairs count, by stage of the motion (see the module docstring)."""

    TRANSIT = 'transit'
    APPROACH = 'approach'
    LIFT = 'lift'


class _Role(enum.Enum):
    STATIC = 'static'      # fixed robot links (torso, head, camera) and the table
    ARM = 'arm'            # links moved by the arm joints, up to the wrist
    HAND = 'hand'          # convex hulls of the palm and fingers
    PALM = 'palm'          # the palm's own shapes (final approach only)
    FINGER = 'finger'      # the fingers' own links (final approach, the object's parts only)
    OBJECT = 'object'      # the target object


@dataclass(frozen=True)
class _Body:
    name: str
    role: _Role
    geometry: pin.GeometryObject


@dataclass(frozen=True)
class CollisionPair:
    """One checked pair: body names, its padding [m] and the modes it is checked in."""

    first: str
    second: str
    padding: float
    modes: frozenset[CollisionMode]


class _CheckCounter:
    """A count the scene's checkers share (see PlanningScene.checks)."""

    def __init__(self) -> None:
        self.count = 0


class _SharedPool:
    """One broad-phase manager pool (one thread) of a scene's geometry, shared by its batch
    checkers: building a pool costs ~150 us and a plan uses six (three modes, full and
    scaled paddings); switching its paddings and active pairs to another checker's costs a
    few microseconds (one call for the margins, one per pair whose activity differs)."""

    def __init__(self, model: pin.Model, geometry_model: pin.GeometryModel) -> None:
        self.pool = pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager(
            model, geometry_model, 1)
        self.data = self.pool.getGeometryData(0)
        self.geometry_model = geometry_model
        self.active = np.ones(len(geometry_model.collisionPairs), dtype=bool)
        # Which checker's paddings and pairs are set: a token, not the checker (which holds
        # this pool: a reference back would make a cycle, and coal's data would wait for the
        # cyclic collector).
        self.owner = -1
        self._tokens = itertools.count()

    def token(self) -> int:
        """A new checker's token for ``select``."""
        return next(self._tokens)

    def select(self, owner: int, margins: np.ndarray, active: np.ndarray) -> None:
        """Set the margins (a symmetric matrix over the geometries [m]) and active pairs (a
        mask over the collision pairs) of the checker ``owner`` (its token), unless they are
        set already."""
        if self.owner is owner:
            return
        data = self.data
        data.setSecurityMargins(self.geometry_model, margins, True, False)
        for k in np.flatnonzero(active != self.active).tolist():
            if active[k]:
                data.activateCollisionPair(k)
            else:
                data.deactivateCollisionPair(k)
        self.active = active.copy()
        self.pool.update(data)
        self.owner = owner


class BatchChecker:
    """Collision tests of many arm configurations in one compiled call.

    Pinocchio's ``computeCollisionsInParallel`` over a broad-phase manager pool of one
    (one thread: the machine is shared, and the Python call, not the test, was the cost: a
    state checked through ``PlanningScene.state_checker`` costs ~14 us, ~4 us of it coal's;
    here the Python overhead is paid once per batch). The same pairs, paddings and broad
    phase as ``state_checker``, so the same answers (compared on random states in the tests).
    The pool is the scene's (``_SharedPool``), set to this checker's paddings and pairs
    before each call. Joint limits are not tested. It holds no reference to a scene or
    planner.
    """

    def __init__(self, shared: _SharedPool, margins: np.ndarray, active: np.ndarray,
                 counter: _CheckCounter) -> None:
        """``margins``: the paddings as a symmetric matrix over the pool's geometries [m]
        (``_margins_of``); ``active`` (bool) per collision pair."""
        self._margins = margins
        self._active = np.array(active, dtype=bool)
        self._shared = shared
        self._token = shared.token()
        self._counter = counter

    def first_collision(self, states: np.ndarray) -> int | None:
        """The index of the first of ``states`` (M, n) [rad] in collision, or None; the
        states after it are not tested."""
        if len(states) == 0:
            return None
        shared = self._shared
        shared.select(self._token, self._margins, self._active)
        columns = np.asfortranarray(np.asarray(states, dtype=np.float64).T)
        hits = np.asarray(pin.computeCollisionsInParallel(1, shared.pool, columns, True, True))
        first = int(np.argmax(hits)) if hits.any() else None
        self._counter.count += len(states) if first is None else first + 1
        return first

    def all_free(self, states: np.ndarray) -> bool:
        """True if none of ``states`` (M, n) [rad] is in collision."""
        return self.first_collision(states) is None


class PlanningScene:
    """Collision checks of arm configurations against the scene, compiled (coal via Pinocchio).

    Args:
        model: the robot.
        config: table, paddings and hull groups.
        target_object: the object to be grasped, or None.
        finger_active: the hand's active finger angles while the arm moves (5,) [rad];
            default: the open hand.
    """

    def __init__(self, model: RobotModel, config: SceneConfig | None = None, *,
                 target_object: SceneObject | None = None,
                 finger_active: np.ndarray | None = None) -> None:
        self.model = model
        self.config = config or SceneConfig()
        self.target_object = target_object
        self.finger_active = (model.open_hand() if finger_active is None else
                              check_finite('finger_active', finger_active,
                                           shape=(len(model.fingers),)))
        unknown = sorted(set(self.config.palm_hull_fingers) - set(model.finger_names))
        if unknown:
            raise InvalidInputError(f'palm_hull_fingers {unknown} are not fingers of the model; '
                                    f'fingers: {list(model.finger_names)}')
        self.pin_model, urdf_geometry = arm_model(model, self.finger_active)
        self._q_reference = np.clip(np.zeros(model.n_arm), model.arm_lower, model.arm_upper)
        self._data = self.pin_model.createData()
        stat = os.stat(model.path)
        self._pair_memo = _pair_memo(str(model.path), stat.st_mtime_ns, stat.st_size,
                                     model.arm_joint_names, self.config)
        every = self._bodies(urdf_geometry)
        # The finger links join a scene only with an object of several parts (their only
        # pairs): a scene without parts keeps the broad phase it had.
        self._robot_bodies = [b for b in every if b.role is not _Role.FINGER]
        self._finger_bodies = [b for b in every if b.role is _Role.FINGER]
        # Robot-robot pairs in collision in the reference pose cannot ever be separated.
        robot_pairs = self._candidate_pairs(self._robot_bodies)
        self.allowed_pairs = tuple((p.first, p.second) for p, hit in zip(
            robot_pairs, self._probe(self._robot_bodies, robot_pairs)) if hit)
        # States checked by is_valid and the fast checkers of state_checker: a counter the
        # checkers hold instead of the scene (a checker kept in _checkers that held the scene
        # made a reference cycle per scene, and coal's data waited for the cyclic collector:
        # 85 MB over 1,000 grasps).
        self._check_counter = _CheckCounter()
        self._assemble()

    def with_object(self, target_object: SceneObject | None) -> PlanningScene:
        """This scene with another target object (or none); the robot's shapes are reused."""
        scene = copy.copy(self)
        scene.target_object = target_object
        scene._check_counter = _CheckCounter()
        scene._data = self.pin_model.createData()
        scene._assemble()
        return scene

    def _assemble(self) -> None:
        """The geometry model, the pairs and the per-mode data, from the robot's bodies, the
        table and the object."""
        bodies = list(self._robot_bodies)
        if self.target_object is not None and self.target_object.parts:
            bodies += self._finger_bodies
        if self.config.table.enabled:
            shape, placement = table_shape(self.config.table)
            bodies.append(_Body(TABLE_NAME, _Role.STATIC,
                                pin.GeometryObject(TABLE_NAME, 0, placement, shape)))
        if self.target_object is not None:
            for index, part in enumerate(self.target_object.shapes()):
                name = OBJECT_NAME if index == 0 else f'{OBJECT_NAME}_part_{index}'
                bodies.append(_Body(name, _Role.OBJECT, pin.GeometryObject(
                    name, 0, part.placement, part.shape())))
        self.geometry_model = pin.GeometryModel()
        for body in bodies:
            self.geometry_model.addGeometryObject(body.geometry)
        self.body_names = tuple(body.name for body in bodies)
        allowed = set(self.allowed_pairs)
        self.pairs = [p for p in self._candidate_pairs(bodies)
                      if (p.first, p.second) not in allowed]
        # Indices by a dict and modes by each pair's (shared) frozenset: a scene per plan, and
        # tuple.index and enum hashing per pair were half of its ~0.4 ms.
        position = {name: k for k, name in enumerate(self.body_names)}
        first = [position[pair.first] for pair in self.pairs]
        second = [position[pair.second] for pair in self.pairs]
        for a, b in zip(first, second):
            self.geometry_model.addCollisionPair(pin.CollisionPair(a, b))
        self._pair_paddings = np.array([pair.padding for pair in self.pairs])
        self._margins = _margins_of(len(bodies), first, second, self._pair_paddings)
        flags = {modes: [mode in modes for mode in CollisionMode]
                 for modes in {pair.modes for pair in self.pairs}}
        table = np.array([flags[pair.modes] for pair in self.pairs],
                         dtype=bool).reshape(-1, len(CollisionMode))
        self._pair_modes = {mode: table[:, k].copy() for k, mode in enumerate(CollisionMode)}
        # Made on first use (a scene per plan uses one or two of the three modes here).
        self._geometry_data: dict[CollisionMode, pin.GeometryData] = {}
        self._batch_checkers: dict[tuple[CollisionMode, float], BatchChecker] = {}
        self._shared_pool: _SharedPool | None = None

    # --- queries -----------------------------------------------------------------------------
    def is_valid(self, q_arm: np.ndarray, mode: CollisionMode = CollisionMode.TRANSIT) -> bool:
        """True if ``q_arm`` (n_arm,) [rad] is within the limits and collides with nothing."""
        q_arm = check_finite('q_arm', q_arm, shape=(self.model.n_arm,))
        if not self.model.within_limits(q_arm):
            return False
        # Its own GeometryData per mode, not the batch checker's pool: the hand target tests
        # many states alternating modes, and switching the pool's paddings costs more than
        # this (measured: 23 vs 29 us a state, alternating).
        self._check_counter.count += 1
        return not pin.computeCollisions(self.pin_model, self._data, self.geometry_model,
                                         self._mode_data_of(mode), q_arm, True)

    def colliding_pairs(self, q_arm: np.ndarray,
                        mode: CollisionMode = CollisionMode.TRANSIT) -> list[tuple[str, str]]:
        """The pairs closer than their padding at ``q_arm`` (n_arm,) [rad], by body name."""
        q = check_finite('q_arm', q_arm, shape=(self.model.n_arm,))
        data = self._mode_data_of(mode)
        pin.computeCollisions(self.pin_model, self._data, self.geometry_model, data, q, False)
        names = self.body_names
        return [(names[pair.first], names[pair.second])
                for k, pair in enumerate(self.geometry_model.collisionPairs)
                if data.activeCollisionPairs[k] and data.collisionResults[k].isCollision()]

    def describe_collision(self, q_arm: np.ndarray,
                           mode: CollisionMode = CollisionMode.TRANSIT) -> str:
        """Why ``q_arm`` is invalid, in words (limits or colliding pairs)."""
        q_arm = check_finite('q_arm', q_arm, shape=(self.model.n_arm,))
        outside = [name for name, q, lo, hi in zip(self.model.arm_joint_names, q_arm,
                                                  self.model.arm_lower, self.model.arm_upper)
                   if not lo <= q <= hi]
        if outside:
            return f'joints {outside} outside their limits'
        pairs = self.colliding_pairs(q_arm, mode)
        if not pairs:
            return 'no collision'
        return 'collision of ' + ', '.join(f'{a}-{b}' for a, b in pairs)

    def state_checker(self, mode: CollisionMode = CollisionMode.TRANSIT, *,
                      padding_scale: float = 1.0) -> Callable[[Sequence[float]], bool]:
        """A fast validity test of one configuration given as n_arm floats (e.g. an OMPL state),
        with every pair's padding multiplied by ``padding_scale`` (in (0, 1]).

        It does not test joint limits (OMPL keeps its samples inside the bounds). It has data of
        its own and culls pairs by bounding boxes first (Pinocchio's broad phase over a dynamic
        AABB tree, with the same pairs and paddings: about 1.5 times faster here than testing
        each pair). It holds no reference to a planner, so OMPL may keep it without a cycle.
        """
        model, data = self.pin_model, self.pin_model.createData()
        geometry_model = self.geometry_model
        geometry_data = self._mode_data(mode, padding_scale)
        manager = pin.BroadPhaseManager_DynamicAABBTreeCollisionManager(
            model, geometry_model, geometry_data)
        # The manager points into these without holding them: the checker must, or a checker
        # that outlives its scene reads freed memory (a segfault in the fuzz test).
        keep_alive = (geometry_model, geometry_data)
        q = np.zeros(self.model.n_arm)
        index = range(self.model.n_arm)
        compute = pin.computeCollisions
        counter = self._check_counter

        def is_valid(state: Sequence[float], _keep=keep_alive) -> bool:
            for i in index:
                q[i] = state[i]
            counter.count += 1
            return not compute(model, data, manager, q, True)

        return is_valid

    def batch_checker(self, mode: CollisionMode = CollisionMode.TRANSIT, *,
                      padding_scale: float = 1.0) -> BatchChecker:
        """The scene's BatchChecker for ``mode`` with every padding times ``padding_scale``
        (in (0, 1]), built once per scene and key."""
        key = (mode, padding_scale)
        checker = self._batch_checkers.get(key)
        if checker is None:
            if not 0.0 < padding_scale <= 1.0:
                raise InvalidInputError(f'padding_scale must be in (0, 1], got {padding_scale}')
            if self._shared_pool is None:
                self._shared_pool = _SharedPool(self.pin_model, self.geometry_model)
            checker = self._batch_checkers[key] = BatchChecker(
                self._shared_pool, self._margins * padding_scale,
                self._pair_modes[mode], self._check_counter)
        return checker

    def first_invalid(self, path: np.ndarray, mode: CollisionMode = CollisionMode.TRANSIT, *,
                      resolution: float) -> np.ndarray | None:
        """The first invalid configuration on the polyline ``path`` (N, n_arm) [rad], or None.

        Each segment is checked at steps of at most ``resolution`` [rad] in every joint, the
        waypoints included; limits are checked too.
        """
        path = check_finite('path', path, shape=(-1, self.model.n_arm))
        return self.first_invalid_state(densify(path, resolution), mode)

    def first_invalid_state(self, states: np.ndarray,
                            mode: CollisionMode = CollisionMode.TRANSIT, *,
                            padding_scale: float = 1.0) -> np.ndarray | None:
        """The first of ``states`` (M, n_arm) [rad] outside the limits or in collision (paddings
        times ``padding_scale``), or None."""
        states = check_finite('states', states, shape=(-1, self.model.n_arm))
        index = self.first_invalid_index(states, mode, padding_scale=padding_scale)
        return None if index is None else states[index]

    def first_invalid_index(self, states: np.ndarray,
                            mode: CollisionMode = CollisionMode.TRANSIT, *,
                            padding_scale: float = 1.0) -> int | None:
        """The index of the first of ``states`` (M, n_arm) [rad] outside the limits or in
        collision (paddings times ``padding_scale``), or None; the states are not checked
        for shape or finiteness (see first_invalid_state)."""
        outside = np.any((states < self.model.arm_lower) | (states > self.model.arm_upper),
                         axis=1)
        # Up to the first state outside the limits: no state after it is tested.
        end = int(np.argmax(outside)) if outside.any() else len(states)
        first = self.batch_checker(mode, padding_scale=padding_scale).first_collision(
            states[:end])
        if first is not None:
            return first
        return end if end < len(states) else None

    @property
    def checks(self) -> int:
        """States checked so far by is_valid and this scene's fast checkers."""
        return self._check_counter.count

    # --- construction ------------------------------------------------------------------------
    def _bodies(self, urdf: pin.GeometryModel) -> list[_Body]:
        model = self.model
        hand_joint = self.pin_model.njoints - 1  # the last arm joint carries the hand
        finger_of_joint = {joint: finger.name for finger in model.fingers
                           for joint in finger.joints}
        hull_points: dict[str, list[np.ndarray]] = {}
        bodies: list[_Body] = []
        for geometry in urdf.geometryObjects:
            joint = geometry.parentJoint
            if joint == 0:
                bodies.append(_Body(geometry.name, _Role.STATIC, geometry))
                continue
            if joint != hand_joint:
                bodies.append(_Body(geometry.name, _Role.ARM, geometry))
                continue
            # The hand (the fingers are locked onto the hand joint): shapes in its frame.
            finger = self._finger_of(geometry, finger_of_joint)
            group = (PALM_HULL_NAME if finger is None or finger in self.config.palm_hull_fingers
                     else f'{finger}_hull')
            placement = geometry.placement
            points = outer_points(geometry.geometry) @ placement.rotation.T + \
                placement.translation
            hull_points.setdefault(group, []).append(points)
            bodies.append(_Body(geometry.name, _Role.PALM if finger is None else _Role.FINGER,
                                geometry))
        for group, points in hull_points.items():
            hull = pin.GeometryObject(group, hand_joint, pin.SE3.Identity(),
                                      convex_hull(np.vstack(points)))
            bodies.append(_Body(group, _Role.HAND, hull))
        return bodies

    def _finger_of(self, geometry: pin.GeometryObject,
                   finger_of_joint: dict[str, str]) -> str | None:
        """The finger a hand shape belongs to (up its frame tree), or None for the palm."""
        frames = self.pin_model.frames
        hand_joint = self.model.arm_joint_names[-1]
        index = geometry.parentFrame
        while index > 0:
            frame = frames[index]
            if frame.name in finger_of_joint:
                return finger_of_joint[frame.name]
            if frame.name == hand_joint:
                return None
            index = frame.parentFrame
        return None

    def _candidate_pairs(self, bodies: list[_Body]) -> list[CollisionPair]:
        """Every pair that can collide, with its padding and modes (see the module docstring).

        A pair's verdict depends only on the two bodies' names, roles and joints and on the
        config, alike in every scene that shares the memo (``with_object`` copies): a scene
        with another object (two per plan) then costs a lookup per pair.
        """
        memo = self._pair_memo
        candidates: list[CollisionPair] = []
        for a, b in itertools.combinations(bodies, 2):
            key = (a.name, b.name)
            if key not in memo:
                memo[key] = self._pair_verdict(a, b)
            pair = memo[key]
            if pair is not None:
                candidates.append(pair)
        return candidates

    def _pair_verdict(self, a: _Body, b: _Body) -> CollisionPair | None:
        """The pair of ``a`` and ``b`` if it can collide (padding and modes), else None."""
        parents = self.pin_model.parents
        config = self.config
        ja, jb = a.geometry.parentJoint, b.geometry.parentJoint
        roles = {a.role, b.role}
        if ja == jb or parents[ja] == jb or parents[jb] == ja:
            return None  # the same body, or adjacent bodies
        if _Role.FINGER in roles:
            # A finger is inside its hull for everything but the approach's parts check.
            part = b if a.role is _Role.FINGER else a
            if part.role is _Role.OBJECT and part.name != OBJECT_NAME:
                return CollisionPair(a.name, b.name, config.contact_padding,
                                     frozenset({CollisionMode.APPROACH}))
            return None
        if _Role.OBJECT in roles:
            other = b.role if a.role is _Role.OBJECT else a.role
            if other is _Role.PALM:
                return CollisionPair(a.name, b.name, config.contact_padding,
                                     frozenset({CollisionMode.APPROACH}))
            if other is _Role.HAND:
                return CollisionPair(a.name, b.name, config.object_padding,
                                     frozenset({CollisionMode.TRANSIT}))
            if other is _Role.ARM:
                return CollisionPair(a.name, b.name, config.object_padding,
                                     frozenset({CollisionMode.TRANSIT, CollisionMode.APPROACH}))
            return None
        if _Role.PALM in roles or not roles & {_Role.ARM, _Role.HAND}:
            return None  # the palm is inside its hull; static-static never changes
        # The table is known less well than the robot's own links (torso, head included).
        padding = config.padding if TABLE_NAME in (a.name, b.name) else config.self_padding
        return CollisionPair(a.name, b.name, padding, frozenset(CollisionMode))

    def _probe(self, bodies: list[_Body], pairs: list[CollisionPair]) -> list[bool]:
        """Whether each pair is in collision (within its padding) in the reference pose."""
        geometry_model = pin.GeometryModel()
        names = [body.name for body in bodies]
        for body in bodies:
            geometry_model.addGeometryObject(body.geometry)
        for pair in pairs:
            geometry_model.addCollisionPair(pin.CollisionPair(names.index(pair.first),
                                                              names.index(pair.second)))
        data = pin.GeometryData(geometry_model)
        for k, pair in enumerate(pairs):
            data.collisionRequests[k].security_margin = pair.padding
        pin.computeCollisions(self.pin_model, self._data, geometry_model, data,
                              self._q_reference, False)
        return [data.collisionResults[k].isCollision() for k in range(len(pairs))]

    def _mode_data_of(self, mode: CollisionMode) -> pin.GeometryData:
        """The scene's own GeometryData of ``mode`` (full paddings), made once."""
        data = self._geometry_data.get(mode)
        if data is None:
            data = self._geometry_data[mode] = self._mode_data(mode)
        return data

    def _mode_data(self, mode: CollisionMode, padding_scale: float = 1.0) -> pin.GeometryData:
        if not 0.0 < padding_scale <= 1.0:
            raise InvalidInputError(f'padding_scale must be in (0, 1], got {padding_scale}')
        data = pin.GeometryData(self.geometry_model)
        # The paddings in one call (a Python assignment per pair request cost ~0.1 ms a mode,
        # three modes a plan); the pairs of other modes off one by one (a few).
        data.setSecurityMargins(self.geometry_model, self._margins * padding_scale, True,
                                False)
        for k in np.flatnonzero(~self._pair_modes[mode]).tolist():
            data.deactivateCollisionPair(k)
        return data


@functools.lru_cache(maxsize=8)
def _pair_memo(urdf: str, mtime_ns: int, size: int, arm_joints: tuple[str, ...],
               config: SceneConfig) -> dict[tuple[str, str], CollisionPair | None]:
    """The collision-pair verdicts (PlanningScene._candidate_pairs) of the scenes of one URDF
    version, arm and config, whatever the hand shape or object: a verdict depends on the
    bodies' names, roles and joints and on the config only, alike in all of them (each
    planner per hand shape computed ~1,000 verdicts again: ~3 ms of its ~16 ms build)."""
    return {}


def _margins_of(count: int, first: Sequence[int], second: Sequence[int],
                paddings: np.ndarray) -> np.ndarray:
    """The symmetric matrix over ``count`` geometries (G, G) [m] whose entry of each
    collision pair (geometry indices ``first``, ``second`` (P,)) is its padding
    (``paddings`` (P,)): the form ``GeometryData.setSecurityMargins`` takes."""
    matrix = np.zeros((count, count))
    matrix[np.asarray(first, dtype=int), np.asarray(second, dtype=int)] = paddings
    matrix[np.asarray(second, dtype=int), np.asarray(first, dtype=int)] = paddings
    return matrix


def densify(path: np.ndarray, resolution: float) -> np.ndarray:
    """The polyline ``path`` (N, n) sampled so that no joint moves more than ``resolution``
    between consecutive rows; the waypoints are kept. Returns (M, n)."""
    return densify_with_owner(path, resolution)[0]


def densify_with_owner(path: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """``densify(path, resolution)`` and, per row, the index of the waypoint that ends its
    segment (0 for the first row) (M,)."""
    if not np.isfinite(resolution) or resolution <= 0.0:
        raise InvalidInputError(f'resolution must be > 0 rad, got {resolution}')
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return path.copy(), np.zeros(len(path), dtype=int)
    deltas = np.diff(path, axis=0)
    counts = np.maximum(1, np.ceil(np.abs(deltas).max(axis=1) / resolution).astype(int))
    segment = np.repeat(np.arange(len(deltas)), counts)
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    fractions = (np.arange(len(segment)) - starts + 1) / np.repeat(counts, counts)
    rows = path[segment] + fractions[:, None] * deltas[segment]
    return (np.vstack([path[:1], rows]),
            np.concatenate([[0], segment + 1]))
