"""Inverse kinematics of the arm: position and orientation of one frame, joint limits respected.

Levenberg-Marquardt on the frame's pose error (the SE(3) logarithm in the frame's own axes)
with Pinocchio's Jacobian, steps projected onto the joint limits, and random restarts until
the time budget runs out. The damping grows with the squared error (Sugihara 2011, "Solvability-
unconcerned inverse kinematics by the Levenberg-Marquardt method"), which keeps steps short
far from the goal and turns into Gauss-Newton close to it.
"""

from __future__ import annotations

import math
import time
import zlib
from dataclasses import dataclass, field

import eigenpy
import numpy as np
import pinocchio as pin

from ar601m_grasp.errors import InvalidInputError, UnreachableError, check_finite
from ar601m_grasp.robot.arm_model import shared_arm_model
from ar601m_grasp.robot.model import RobotModel

LIMIT_EPSILON = 1e-9  # [rad] a joint this close to a limit counts as on it


@dataclass(frozen=True)
class IkConfig:
    """Tolerances and budget of the IK solver."""

    position_tolerance: float = field(default=1e-4, metadata={
        'description': 'accepted position error of the frame [m]', 'range': (1e-7, 0.05)})
    orientation_tolerance: float = field(default=1e-3, metadata={
        'description': 'accepted orientation error of the frame [rad]', 'range': (1e-6, 0.5)})
    max_attempts: int = field(default=8, metadata={
        'description': 'descents of one solve (the first from the seed, then from random '
                       'configurations) before it gives up; this, not the time budget, bounds '
                       'the work, so a solve gives the same answer on a busier machine. '
                       'Measured: 8 took 5 ms on an unreachable pose; reachable ones took at '
                       'most 6 (150 random poses) [1]', 'range': (1, 10_000)})
    time_budget: float = field(default=0.05, metadata={
        'description': 'wall time for one solve, all restarts included: a guard against a '
                       'stalled machine (max_attempts bounds the work) [s]',
        'range': (1e-4, 10.0)})
    max_iterations: int = field(default=40, metadata={
        'description': 'iterations of one attempt before restarting from a random seed',
        'range': (1, 1000)})
    damping: float = field(default=1e-3, metadata={
        'description': 'LM damping: weight of the squared error [1]', 'range': (0.0, 10.0)})
    damping_floor: float = field(default=1e-6, metadata={
        'description': 'LM damping floor, keeps singular poses solvable [1]',
        'range': (0.0, 1.0)})
    stall_iterations: int = field(default=5, metadata={
        'description': 'restart when the error has not halved over this many iterations',
        'range': (2, 1000)})
    max_step: float = field(default=0.5, metadata={
        'description': 'largest joint step of one iteration [rad]', 'range': (0.01, 3.0)})


@dataclass(frozen=True)
class IkResult:
    """Outcome of one IK solve: joint angles (n_arm,) [rad] and how close they came."""

    q: np.ndarray
    success: bool
    position_error: float
    orientation_error: float
    iterations: int
    attempts: int
    seconds: float


class IkSolver:
    """Solves the arm's IK for one frame of a RobotModel (the palm by default)."""

    def __init__(self, model: RobotModel, *, frame: str | None = None,
                 config: IkConfig | None = None) -> None:
        self.model = model
        self.config = config or IkConfig()
        self.frame = frame or model.palm_frame
        model.frame_id(self.frame)  # a clear error for an unknown frame
        # The arm alone with the hand open (the full model's configuration for every frame):
        # the descent's forward kinematics and Jacobian on 7 joints instead of 20.
        self._pin_model = shared_arm_model(model, model.open_hand())
        self._frame_id = self._pin_model.getFrameId(self.frame)
        self._data = self._pin_model.createData()
        self._eye = np.eye(6)
        # A joint this close to a limit is on it (LIMIT_EPSILON).
        self._lower_on = model.arm_lower + LIMIT_EPSILON
        self._upper_on = model.arm_upper - LIMIT_EPSILON

    def solve(self, T_target: np.ndarray, *, seed: np.ndarray | None = None,
              rng: np.random.Generator | None = None,
              time_budget: float | None = None) -> IkResult:
        """Joint angles that put the frame at ``T_target`` (4x4, root frame).

        Args:
            T_target: the frame's wanted pose in the model's root frame.
            seed: first guess (n_arm,) [rad]; later attempts start from random configurations.
            rng: source of the restart seeds (default: seeded from the target, so a solve
                is repeatable).
            time_budget: overrides the configured budget [s].
        Returns the best result found; ``success`` says whether it is within tolerance.
        """
        target = check_finite('T_target', T_target, shape=(4, 4))
        rotation = target[:3, :3]
        if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6) or \
                np.linalg.det(rotation) < 0:
            raise InvalidInputError('T_target must be a rigid transform (orthonormal rotation, '
                                    'det +1)')
        goal = pin.SE3(rotation, target[:3, 3])
        model = self.model
        budget = self.config.time_budget if time_budget is None else time_budget
        if rng is None:
            rng = np.random.default_rng(zlib.crc32(target.tobytes()))  # hash() is salted
        start = time.perf_counter()
        # Without a seed, start mid-range: the zero pose is singular (straight elbow).
        q = (np.clip(check_finite('seed', seed, shape=(model.n_arm,)), model.arm_lower,
                     model.arm_upper) if seed is not None
             else 0.5 * (model.arm_lower + model.arm_upper))
        best = None
        iterations = 0
        attempts = 0
        while True:
            attempts += 1
            q, pos_err, rot_err, used = self._attempt(q, goal, start + budget)
            iterations += used
            if best is None or pos_err + rot_err < best[1] + best[2]:
                best = (q.copy(), pos_err, rot_err)
            done = (pos_err <= self.config.position_tolerance
                    and rot_err <= self.config.orientation_tolerance)
            if done or attempts >= self.config.max_attempts \
                    or time.perf_counter() - start > budget:
                break
            q = model.random_arm_configuration(rng)
        q_best, pos_err, rot_err = best
        return IkResult(q=q_best, success=bool(done), position_error=float(pos_err),
                        orientation_error=float(rot_err), iterations=iterations,
                        attempts=attempts, seconds=time.perf_counter() - start)

    def descend(self, T_target: np.ndarray, seed: np.ndarray) -> IkResult:
        """One descent from ``seed`` (n_arm,) [rad], no restarts and no time budget.

        Bounded by ``max_iterations`` (and the stall test), so the answer does not depend on
        the machine's load: for callers that seed well and need repeatable answers.
        """
        target = check_finite('T_target', T_target, shape=(4, 4))
        start = np.clip(check_finite('seed', seed, shape=(self.model.n_arm,)),
                        self.model.arm_lower, self.model.arm_upper)
        started = time.perf_counter()
        q, pos_err, rot_err, used = self._attempt(
            start, pin.SE3(target[:3, :3], target[:3, 3]), math.inf)
        return IkResult(q=q, success=bool(pos_err <= self.config.position_tolerance
                                          and rot_err <= self.config.orientation_tolerance),
                        position_error=float(pos_err), orientation_error=float(rot_err),
                        iterations=used, attempts=1, seconds=time.perf_counter() - started)

    def solve_or_raise(self, T_target: np.ndarray, **kwargs) -> np.ndarray:
        """Like ``solve`` but returns only q, raising UnreachableError when it fails."""
        result = self.solve(T_target, **kwargs)
        if not result.success:
            raise UnreachableError(
                f'no IK solution for {self.frame} at {np.round(T_target[:3, 3], 4).tolist()} '
                f'within {result.seconds * 1e3:.1f} ms ({result.attempts} attempts): best error '
                f'{result.position_error * 1e3:.2f} mm / '
                f'{np.degrees(result.orientation_error):.2f} deg, tolerance '
                f'{self.config.position_tolerance * 1e3:.2f} mm / '
                f'{np.degrees(self.config.orientation_tolerance):.3f} deg')
        return result.q

    def _attempt(self, q: np.ndarray, goal: pin.SE3, deadline: float
                 ) -> tuple[np.ndarray, float, float, int]:
        """One LM descent from q; returns (q, position error, orientation error, iterations)."""
        model, data, config = self._pin_model, self._data, self.config
        lower, upper = self.model.arm_lower, self.model.arm_upper
        # Per-iteration constants as locals: the loop's cost is Python's, not the algebra's.
        lower_on, upper_on = self._lower_on, self._upper_on
        frame_id, eye, local = self._frame_id, self._eye, pin.ReferenceFrame.LOCAL
        position_tolerance = config.position_tolerance
        orientation_tolerance = config.orientation_tolerance
        stall, max_step = config.stall_iterations, config.max_step
        damping_gain, damping_floor = config.damping, config.damping_floor
        jacobians, place, log6 = pin.computeJointJacobians, pin.updateFramePlacement, pin.log6
        frame_jacobian, llt, clock = pin.getFrameJacobian, eigenpy.LLT, time.perf_counter
        pos_err = rot_err = np.inf
        history: list[float] = []
        for iteration in range(1, config.max_iterations + 1):
            jacobians(model, data, q)  # forward kinematics included
            offset = place(model, data, frame_id).actInv(goal)  # the goal seen from the frame
            error_local = log6(offset).vector
            # |R^T (p_goal - p)| = |p_goal - p|, and log6's angular part is the rotation angle.
            translation = offset.translation
            pos_err = math.sqrt(float(translation @ translation))
            angular = error_local[3:]
            rot_err = math.sqrt(float(angular @ angular))
            if pos_err <= position_tolerance and rot_err <= orientation_tolerance:
                return q, pos_err, rot_err, iteration
            # A descent that stops making progress sits in a local minimum or on a joint
            # limit: a fresh random start is cheaper than more iterations (TRAC-IK's lesson).
            history.append(pos_err + rot_err)
            if len(history) > stall and history[-1] > 0.5 * history[-1 - stall]:
                return q, pos_err, rot_err, iteration
            if clock() > deadline:
                return q, pos_err, rot_err, iteration
            J = frame_jacobian(model, data, frame_id, local)
            damping = damping_gain * float(error_local @ error_local) + damping_floor
            # eigenpy's Cholesky: a third of numpy.linalg.solve's call overhead on 6x6.
            step = J.T @ llt(J @ J.T + damping * eye).solve(error_local)
            # Joints the step would push through a limit are held there, and the others
            # take over their share (an active set): clipping alone stalls at limits.
            at_lower, at_upper = q <= lower_on, q >= upper_on
            if at_lower.any() or at_upper.any():
                moved = q + step
                blocked = (at_lower & (moved < lower)) | (at_upper & (moved > upper))
                if blocked.any():
                    J = J.copy()
                    J[:, blocked] = 0.0
                    step = J.T @ llt(J @ J.T + damping * eye).solve(error_local)
            largest = float(abs(step).max())
            if largest > max_step:
                step *= max_step / largest
            q = np.minimum(np.maximum(q + step, lower), upper)  # np.clip is slower here
        return q, pos_err, rot_err, config.max_iterations
