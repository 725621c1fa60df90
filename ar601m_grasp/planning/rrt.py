"""RRTConnect in the arm's joint space with OMPL (2.x Python bindings), and path shortcutting.

The state validity test is a Python callable, but the work in it is compiled (one
``pinocchio.computeCollisions`` call); OMPL checks each edge at a fixed joint-space step.
Given a batch test (``motion_valid``), an edge's states go to it in one call instead
(``_BatchMotionValidator``): the same states as OMPL's discrete motion validator tests, so
the same answers and the same paths, at a fraction of the Python calls (most of a plan's
collision checks are the edges' of RRTConnect and the shortcutting).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from ar601m_grasp.errors import InvalidInputError, PlanningError, check_finite

# OMPL informs on every solve; our callers report outcomes themselves.
ou.setLogLevel(ou.LOG_WARN)


def seed_ompl(seed: int) -> None:
    """Restart OMPL's process-wide seed generator at ``seed`` (>= 0).

    Every OMPL sampler takes its seed from that generator when it is made, so a planner
    made after this call samples the same sequence whatever ran before it in the process:
    a plan depends on its inputs, not on the process's history. OMPL logs an error when
    the generator restarts after first use (it cannot know the restart is deliberate), so
    its log is silenced for the call; OMPL rejects seed 0, hence the + 1.
    """
    if seed < 0:
        raise InvalidInputError(f'an OMPL seed must be >= 0, got {seed}')
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) + 1)
    finally:
        ou.setLogLevel(level)


class _BatchMotionValidator(ob.MotionValidator):
    """OMPL's DiscreteMotionValidator with the edge's states tested in one batch.

    The states are those OMPL's validator tests: ``validSegmentCount`` pieces, at fractions
    k / count (k = 1..count, the end included; the start is valid by OMPL's contract),
    interpolated as RealVectorStateSpace does (from + (to - from) t). With ``coarsening``
    c > 1, ceil(count / c) pieces instead (a lazy first pass, see JointSpacePlanner). It
    holds the batch test and the state space, not the planner.
    """

    def __init__(self, si: ob.SpaceInformation, space: ob.RealVectorStateSpace, n: int,
                 motion_valid: Callable[[np.ndarray], bool]) -> None:
        super().__init__(si)
        self._space = space
        self._n = n
        self._motion_valid = motion_valid
        self._index = range(n)
        self.coarsening = 1

    def checkMotion(self, s1: ob.State, s2: ob.State) -> bool:  # noqa: N802 (OMPL's name)
        # At least the end state, as OMPL's validator (which tests it first) does.
        count = max(1, -(-int(self._space.validSegmentCount(s1, s2)) // self.coarsening))
        a = np.array([s1[i] for i in self._index])
        b = np.array([s2[i] for i in self._index])
        return bool(self._motion_valid(edge_states(a, b, count)))


def edge_states(a: np.ndarray, b: np.ndarray, count: int) -> np.ndarray:
    """The states (count, n) [rad] OMPL's discrete motion validator tests on the edge from
    ``a`` to ``b`` (n,) in ``count`` pieces, in its order (``_bisection_order``): the end
    ``b`` exactly, first."""
    fractions = _bisection_fractions(count)
    states = a + (b - a) * fractions
    states[0] = b
    return states


@functools.lru_cache(maxsize=1024)
def _bisection_fractions(count: int) -> np.ndarray:
    """``_bisection_order(count) / count`` as a column (count, 1), made once per count per
    process (a plan's edges have a few dozen counts; each order cost ~50 us to build)."""
    fractions = (_bisection_order(count) / count)[:, None]
    fractions.setflags(write=False)
    return fractions


def _bisection_order(count: int) -> np.ndarray:
    """Steps 1..count of an edge, the end first and then by bisection (midpoints of ever
    smaller intervals), as OMPL's discrete motion validator visits them: a collision inside
    the edge is met after a few tests, where a scan from one end would meet it after half."""
    order = [count]
    queue = [(1, count - 1)]
    while queue:
        next_queue = []
        for low, high in queue:
            if low > high:
                continue
            middle = (low + high) // 2
            order.append(middle)
            next_queue += [(low, middle - 1), (middle + 1, high)]
        queue = next_queue
    return np.array(order, dtype=np.float64)


def checked_via_points(via_points, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``via_points`` as an array (K, n) [rad]: finite, a column per joint of the limits
    ``lower``, ``upper`` (n,) and within them (nothing given: (0, n))."""
    points = check_finite('via_points', via_points)
    points = check_finite('via_points', points.reshape(0, len(lower)) if points.size == 0
                          else points, shape=(-1, len(lower)))
    outside = np.flatnonzero(np.any((points < lower) | (points > upper), axis=1))
    if len(outside):
        raise InvalidInputError(f'via points {outside.tolist()} lie outside the joint limits '
                                f'[{lower.tolist()}, {upper.tolist()}]')
    return points


@dataclass(frozen=True)
class JointPath:
    """An RRTConnect result: waypoints (N, n) [rad] from the start to one of the goals.

    goal_index: which goal (row of the goals given) the path ends at; planning_time and
    simplify_time [s]: wall time of the search and of the shortcutting.
    """

    waypoints: np.ndarray
    goal_index: int
    planning_time: float
    simplify_time: float


class JointSpacePlanner:
    """RRTConnect between joint configurations within box limits.

    Args:
        lower, upper: joint limits (n,) [rad].
        is_valid: validity test of one configuration (n floats); it must not hold a reference
            to this planner (OMPL keeps it in C++, out of Python's cycle collector).
        resolution: joint-space step (L2) between validity checks along an edge [rad].
        planner_range: RRTConnect's longest extension [rad].
        motion_valid: optional: True if all of the states (M, n) [rad] are valid (the same
            test as ``is_valid``, in one batch): the edges are then tested with it.
        lazy_coarsening: with ``motion_valid``, an integer c >= 1: RRTConnect and the
            shortcutting first test their edges at c times the resolution, then the path found
            is tested at the resolution itself (the states OMPL's validator would test on each
            of its edges, one batch); only if that fails are both run again at the resolution.
            The answer is a path every edge of which passed the full test, as with c = 1; most
            of a plan's states were the edges of the trees and shortcuts that were valid, which
            the first pass tests at 1/c of the cost.
        via_points: configurations (K, n) [rad] within the limits, tried in order before the
            search (with a batch test): the path start, via point, goal whose two straight
            edges pass the full test is taken (then shortcut) if there is one. A start on one
            side of an obstacle and goals on the other (the arm beside the table, goals above
            it) share such a way round, which costs two edges' states instead of the trees'.
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray,
                 is_valid: Callable[[Sequence[float]], bool], *, resolution: float,
                 planner_range: float,
                 motion_valid: Callable[[np.ndarray], bool] | None = None,
                 lazy_coarsening: int = 1, via_points: np.ndarray | None = None) -> None:
        self.lower = check_finite('lower', lower, shape=(-1,))
        self.upper = check_finite('upper', upper, shape=self.lower.shape)
        if np.any(self.upper <= self.lower):
            raise InvalidInputError('every upper joint limit must exceed its lower limit')
        for name, value in (('resolution', resolution), ('planner_range', planner_range)):
            if not np.isfinite(value) or value <= 0.0:
                raise InvalidInputError(f'{name} must be > 0 rad, got {value}')
        if int(lazy_coarsening) != lazy_coarsening or lazy_coarsening < 1:
            raise InvalidInputError(f'lazy_coarsening must be an integer >= 1, got '
                                    f'{lazy_coarsening}')
        self.n = len(self.lower)
        self.via_points = checked_via_points(() if via_points is None else via_points,
                                             self.lower, self.upper)
        self.lazy_coarsening = int(lazy_coarsening) if motion_valid is not None else 1
        self.planner_range = planner_range
        self._space = ob.RealVectorStateSpace(self.n)
        bounds = ob.RealVectorBounds(self.n)
        for i, (lo, hi) in enumerate(zip(self.lower, self.upper)):
            bounds.setLow(i, float(lo))
            bounds.setHigh(i, float(hi))
        self._space.setBounds(bounds)
        self._si = ob.SpaceInformation(self._space)
        self._si.setStateValidityChecker(is_valid)
        self._si.setStateValidityCheckingResolution(
            min(1.0, resolution / self._space.getMaximumExtent()))
        self._motion_valid = motion_valid
        self._validator: _BatchMotionValidator | None = None
        if motion_valid is not None:
            self._validator = _BatchMotionValidator(self._si, self._space, self.n, motion_valid)
            self._si.setMotionValidator(self._validator)
        self._si.setup()

    def plan(self, start: np.ndarray, goals: np.ndarray, *, timeout: float,
             simplify_time: float, shortcut_passes: int = 6,
             seed: int | None = None) -> JointPath:
        """A collision-free path from ``start`` (n,) to the nearest reachable row of ``goals``
        (K, n) [rad], shortcut for ``simplify_time`` [s]; with a batch test, the straight edge
        to the first goal it reaches free, if there is one (no search then), else the first
        free way through a via point (``_via``; shortcut, no search either).

        With ``seed``, the search and the shortcutting sample from ``seed_ompl(seed)``: the
        same call gives the same path as long as neither runs out of time. Without, they
        continue OMPL's process-wide sequence.

        The start and goals must be valid; the caller checks them (with better messages).
        Raises:
            PlanningError: no path found within ``timeout`` [s].
        """
        start = check_finite('start', start, shape=(self.n,))
        goals = check_finite('goals', goals, shape=(-1, self.n))
        if len(goals) == 0:
            raise InvalidInputError('goals must hold at least one configuration')
        if not np.isfinite(timeout) or timeout <= 0.0:
            raise InvalidInputError(f'timeout must be > 0 s, got {timeout}')
        direct = self._direct(start, goals)
        if direct is not None:
            waypoints = np.stack([start, goals[direct]])
            return JointPath(waypoints=waypoints, goal_index=direct, planning_time=0.0,
                             simplify_time=0.0)
        began = time.perf_counter()
        via = self._via(start, goals)
        if via is not None:
            stage = time.perf_counter()
            path = self._shortcut_checked(via, stage + simplify_time, shortcut_passes, seed)
            return self._joint_path(path, start, goals, planning_time=stage - began,
                                    simplify_time=time.perf_counter() - stage)
        if self._validator is None or self.lazy_coarsening == 1:
            return self._search(start, goals, timeout=timeout, simplify_time=simplify_time,
                                shortcut_passes=shortcut_passes, seed=seed)[0]
        self._validator.coarsening = self.lazy_coarsening
        try:
            lazy, raw = self._search(start, goals, timeout=timeout, simplify_time=simplify_time,
                                     shortcut_passes=shortcut_passes, seed=seed)
        finally:
            self._validator.coarsening = 1
        if self._path_valid(lazy.waypoints):
            # The full test of the path counts as the search's time.
            return dataclasses.replace(lazy, planning_time=time.perf_counter() - began
                                       - lazy.simplify_time)
        # The shortcuts graze obstacles between the coarse states far more often than the
        # tree's edges do (bench problems: 10 of 60 shortcut paths, 3 of 60 trees' paths):
        # the tree's path, if it passes the full test, is shortcut again at the resolution.
        if self._path_valid(raw):
            stage = time.perf_counter()
            path = self._shortcut_from(raw, stage + simplify_time, shortcut_passes, seed)
            simplify_seconds = time.perf_counter() - stage
            return self._joint_path(path, start, goals, planning_time=stage - began,
                                    simplify_time=simplify_seconds)
        spent = time.perf_counter() - began
        if timeout - spent <= 0.0:
            raise PlanningError(f'RRTConnect found no collision-free path to any of '
                                f'{len(goals)} goal configuration(s) within {timeout:.3f} s '
                                '(its coarse first pass took it all)')
        full = self._search(start, goals, timeout=timeout - spent, simplify_time=simplify_time,
                            shortcut_passes=shortcut_passes, seed=seed)[0]
        return dataclasses.replace(full, planning_time=full.planning_time + spent)

    def _search(self, start: np.ndarray, goals: np.ndarray, *, timeout: float,
                simplify_time: float, shortcut_passes: int, seed: int | None
                ) -> tuple[JointPath, np.ndarray]:
        """RRTConnect from ``start`` to ``goals`` and the shortcutting (see plan), with the
        motion validator as it is set; and the tree's path before the shortcutting (N, n)."""
        problem = ob.ProblemDefinition(self._si)
        problem.addStartState(self._state(start))
        goal_states = ob.GoalStates(self._si)
        for goal in goals:
            goal_states.addState(self._state(goal))
        problem.setGoal(goal_states)
        if seed is not None:
            seed_ompl(seed)
        planner = og.RRTConnect(self._si)
        planner.setRange(self.planner_range)
        planner.setProblemDefinition(problem)
        planner.setup()
        began = time.perf_counter()
        status = planner.solve(float(timeout))
        planning_time = time.perf_counter() - began
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION:
            raise PlanningError(f'RRTConnect found no collision-free path to any of {len(goals)} '
                                f'goal configuration(s) within {timeout:.3f} s ({status})')
        path = problem.getSolutionPath()
        raw = self._waypoints(path)
        began = time.perf_counter()
        if simplify_time > 0.0 and shortcut_passes > 0:
            self._shortcut(path, began + simplify_time, shortcut_passes)
        simplify_seconds = time.perf_counter() - began
        return self._joint_path(path, start, goals, planning_time=planning_time,
                                simplify_time=simplify_seconds), raw

    def _joint_path(self, path: og.PathGeometric, start: np.ndarray, goals: np.ndarray, *,
                    planning_time: float, simplify_time: float) -> JointPath:
        """``path`` as a JointPath, its ends exactly ``start`` and the goal it reaches."""
        waypoints = self._waypoints(path)
        goal_index = int(np.argmin(np.linalg.norm(goals - waypoints[-1], axis=1)))
        # The tree connects to the goal state exactly; make that so to the last bit.
        waypoints[-1] = goals[goal_index]
        waypoints[0] = start
        return JointPath(waypoints=waypoints, goal_index=goal_index,
                         planning_time=planning_time, simplify_time=simplify_time)

    def _waypoints(self, path: og.PathGeometric) -> np.ndarray:
        return np.array([[state[i] for i in range(self.n)]
                         for state in (path.getState(k) for k in range(path.getStateCount()))])

    def _geometric(self, waypoints: np.ndarray) -> og.PathGeometric:
        path = og.PathGeometric(self._si)
        for q in waypoints:
            path.append(self._state(q))
        return path

    def _path_valid(self, waypoints: np.ndarray,
                    known: frozenset[tuple[bytes, bytes]] = frozenset()) -> bool:
        """True if every edge of ``waypoints`` (N, n) passes the batch test at the states
        OMPL's motion validator tests on it (one batch for the whole path); the edges in
        ``known``, as the bytes of their ends (``a.tobytes(), b.tobytes()``), passed that
        test already and are not tested again."""
        assert self._motion_valid is not None
        edges = [self._edge(a, b) for a, b in zip(waypoints[:-1], waypoints[1:])
                 if (a.tobytes(), b.tobytes()) not in known]
        return not edges or self._motion_valid(np.vstack(edges))

    def _edge(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The states OMPL's motion validator tests on the edge from ``a`` to ``b`` (n,)."""
        count = max(1, int(self._space.validSegmentCount(self._state(a), self._state(b))))
        return edge_states(a, b, count)

    def _direct(self, start: np.ndarray, goals: np.ndarray) -> int | None:
        """The first of ``goals`` whose straight edge from ``start`` is free (the states
        OMPL's motion validator would test), or None; only with a batch test: then RRTConnect
        and the shortcutting would only find that edge at more cost."""
        if self._motion_valid is None:
            return None
        for index, goal in enumerate(goals):
            if self._motion_valid(self._edge(start, goal)):
                return index
        return None

    def _via(self, start: np.ndarray, goals: np.ndarray) -> np.ndarray | None:
        """start, via point, goal (3, n): the first of ``via_points`` (in order) with a free
        edge to one of ``goals`` (in order) and from ``start``, both at the states OMPL's
        motion validator tests; None if there is none (or no batch test). A via point's
        edges to the goals are tested first: they are where the via points differ, and a
        blocked edge fails after a few states (the bisection order)."""
        if self._motion_valid is None:
            return None
        for via in self.via_points:
            reached: bool | None = None  # whether the edge from the start is free
            for goal in goals:
                if not self._motion_valid(self._edge(via, goal)):
                    continue
                if reached is None:
                    reached = self._motion_valid(self._edge(start, via))
                if not reached:
                    break
                return np.stack([start, via, goal])
        return None

    def _shortcut_checked(self, raw: np.ndarray, deadline: float, max_passes: int,
                          seed: int | None) -> og.PathGeometric:
        """``raw`` (N, n), a path whose edges passed the full test, shortcut: at the lazy
        coarsening, then the result's new edges tested at the full resolution; should that
        fail, shortcut again at the full resolution (as ``plan`` does a tree's path)."""
        if self._validator is None or self.lazy_coarsening == 1:
            return self._shortcut_from(raw, deadline, max_passes, seed)
        began = time.perf_counter()
        self._validator.coarsening = self.lazy_coarsening
        try:
            path = self._shortcut_from(raw, deadline, max_passes, seed)
        finally:
            self._validator.coarsening = 1
        known = frozenset((a.tobytes(), b.tobytes()) for a, b in zip(raw[:-1], raw[1:]))
        if self._path_valid(self._waypoints(path), known):
            return path
        return self._shortcut_from(raw, deadline + (time.perf_counter() - began), max_passes,
                                   seed)

    def _shortcut_from(self, raw: np.ndarray, deadline: float, max_passes: int,
                       seed: int | None) -> og.PathGeometric:
        """``raw`` (N, n) as an OMPL path, shortcut (``_shortcut``) with the motion
        validator as it is set, its sampling from ``seed_ompl(seed)`` when seeded."""
        path = self._geometric(raw)
        if seed is not None:
            seed_ompl(seed)
        self._shortcut(path, deadline, max_passes)
        return path

    def _shortcut(self, path: og.PathGeometric, deadline: float, max_passes: int) -> None:
        """Shortcut ``path`` in place until no pass helps, ``max_passes`` passes ran, or
        ``deadline`` (perf_counter, a guard) passes. Bench paths converged in 3-13 passes
        (3.5-23 ms); a 10 ms wall budget cut them at a load-dependent pass, so the same
        request planned different paths in and out of process.

        OMPL's own ``simplify`` ends with B-spline smoothing, which adds many waypoints; the
        time parameterisation smooths the path instead, so only the shortcutting passes run
        (vertex reduction, partial shortcuts). Repeating them until neither helps made the
        paths here about 20 % shorter than one pass of each, for about 20 % more checks.
        """
        simplifier = og.PathSimplifier(self._si)
        for _ in range(max_passes):
            if time.perf_counter() >= deadline:
                break
            improved = simplifier.reduceVertices(path)
            if time.perf_counter() >= deadline:
                break
            improved = simplifier.partialShortcutPath(path) or improved
            if not improved:
                break
        simplifier.collapseCloseVertices(path)

    def _state(self, q: np.ndarray) -> ob.State:
        state = self._si.allocState()
        for i, value in enumerate(q):
            state[i] = float(value)
        return state
