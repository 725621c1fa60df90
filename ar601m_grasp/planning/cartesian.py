"""Straight palm motions in Cartesian space: the final approach and the lift.

The palm pose is interpolated from one pose to another (position on the line, orientation
by slerp) in steps of at most ``step`` [m] and ``rotation_step`` [rad]; IK at each step is
seeded with the previous step's joints, so the arm follows one IK branch. A step whose
joints jump more than ``max_joint_jump`` (the IK switched branch or met a singularity)
breaks the motion, as does a collision anywhere on the joint-space segments between steps.
"""

from __future__ import annotations

import math
import time

import eigenpy
import numpy as np
import pinocchio as pin

from ar601m_grasp.errors import InvalidInputError, PlanningError, check_finite
from ar601m_grasp.planning.scene import CollisionMode, PlanningScene, densify_with_owner
from ar601m_grasp.robot.ik import IkSolver

# The seeded step solver: iterations before falling back to the full IK, and its damping
# (small: the steps start a few millimetres from the goal, far from singular in practice).
STEP_ITERATIONS = 6
STEP_DAMPING = 1e-6
# A step the step solver cannot make within max_joint_jump is halved up to this many times.
REFINE_DEPTH = 3
# The most interpolation steps of one straight motion: 10 m in 1 mm steps, far beyond an
# arm's reach (an approach or lift has a few dozen).
MAX_INTERPOLATION_STEPS = 10_000


def interpolate_poses(T_from: np.ndarray, T_to: np.ndarray, *, step: float,
                      rotation_step: float) -> np.ndarray:
    """Poses (K, 4, 4) from ``T_from`` to ``T_to`` inclusive, no step longer than ``step`` [m]
    or turning more than ``rotation_step`` [rad]; K >= 2. Positions move on the line,
    orientations about one fixed axis (slerp: R_from exp(f log(R_from^T R_to)))."""
    T_from = check_finite('T_from', T_from, shape=(4, 4))
    T_to = check_finite('T_to', T_to, shape=(4, 4))
    if step <= 0.0 or rotation_step <= 0.0:
        raise InvalidInputError(f'step and rotation_step must be > 0, got {step}, {rotation_step}')
    R_from = T_from[:3, :3]
    rotation = pin.log3(R_from.T @ T_to[:3, :3])  # axis * angle, in T_from's axes
    distance = float(np.linalg.norm(T_to[:3, 3] - T_from[:3, 3]))
    angle = float(np.linalg.norm(rotation))
    steps = max(distance / step, angle / rotation_step)
    # Checked before int(): a lift of 1e308 m made int(inf) raise OverflowError (issue 18),
    # and a finite but huge count would allocate (count, 4, 4) poses.
    if not steps <= MAX_INTERPOLATION_STEPS:
        raise InvalidInputError(
            f'a straight motion of {distance:.3g} m and {angle:.3g} rad needs {steps:.3g} steps '
            f'of {step} m / {rotation_step} rad; at most {MAX_INTERPOLATION_STEPS} are made')
    count = max(1, int(np.ceil(steps)))
    fractions = np.linspace(0.0, 1.0, count + 1)
    poses = np.tile(np.eye(4), (count + 1, 1, 1))
    for k, fraction in enumerate(fractions):
        poses[k, :3, :3] = R_from @ pin.exp3(fraction * rotation)
    poses[-1, :3, :3] = T_to[:3, :3]
    poses[:, :3, 3] = T_from[:3, 3] + fractions[:, None] * (T_to[:3, 3] - T_from[:3, 3])
    return poses


class _StepSolver:
    """Damped Gauss-Newton from the previous step's joints on the scene's 7-joint model: the
    target is a few millimetres away, so a couple of iterations land within the IK solver's
    tolerances at a fraction of a full solve's cost (no restarts, no input checks)."""

    def __init__(self, ik: IkSolver, scene: PlanningScene) -> None:
        self.model = scene.pin_model
        self.data = self.model.createData()
        self.frame_id = self.model.getFrameId(ik.frame)
        self.lower, self.upper = scene.model.arm_lower, scene.model.arm_upper
        self.position_tolerance = ik.config.position_tolerance
        self.orientation_tolerance = ik.config.orientation_tolerance
        self.eye = np.eye(6)

    def solve(self, q: np.ndarray, T: np.ndarray, *,
              hold_limits: bool = False) -> np.ndarray | None:
        """Joints putting the frame at ``T`` near ``q``, or None if the descent stalls.

        Each iteration's step is clipped to the joint limits; with ``hold_limits``, a joint
        on its limit that the step pushes further out is held there instead and the step
        solved again by the other joints (their columns alone): clipping loses part of the
        step each iteration (linear convergence), so on a limit the plain descent often runs
        out of iterations where the held one converges in two or three.
        """
        goal = pin.SE3(T[:3, :3], T[:3, 3])
        goal_translation = goal.translation
        model, data, frame_id = self.model, self.data, self.frame_id
        # Per-iteration constants as locals: the loop's cost is Python's, not the algebra's.
        lower, upper, damped = self.lower, self.upper, STEP_DAMPING * self.eye
        position_tolerance = self.position_tolerance
        orientation_tolerance = self.orientation_tolerance
        jacobians, place, log6 = pin.computeJointJacobians, pin.updateFramePlacement, pin.log6
        frame_jacobian, local, llt = pin.getFrameJacobian, pin.ReferenceFrame.LOCAL, eigenpy.LLT
        for _ in range(STEP_ITERATIONS):
            jacobians(model, data, q)  # forward kinematics included
            current = place(model, data, frame_id)
            error = log6(current.actInv(goal)).vector
            offset = goal_translation - current.translation
            angular = error[3:]
            # sqrt(x . x): what np.linalg.norm computes for a vector, without its overhead.
            if (math.sqrt(float(offset @ offset)) <= position_tolerance
                    and math.sqrt(float(angular @ angular)) <= orientation_tolerance):
                return q
            J = frame_jacobian(model, data, frame_id, local)
            # eigenpy's Cholesky: a third of numpy.linalg.solve's call overhead on 6x6.
            step = J.T @ llt(J @ J.T + damped).solve(error)
            moved = q + step
            blocked = ((moved < lower) & (q <= lower)) | ((moved > upper) & (q >= upper))
            if hold_limits and blocked.any():
                J = J * ~blocked
                moved = q + J.T @ llt(J @ J.T + damped).solve(error)
            q = np.minimum(np.maximum(moved, lower), upper)
        return None


def cartesian_path(ik: IkSolver, scene: PlanningScene, q_start: np.ndarray,
                   T_to: np.ndarray, *, mode: CollisionMode, step: float, rotation_step: float,
                   max_joint_jump: float, resolution: float, deadline: float,
                   rng: np.random.Generator | None = None,
                   min_distance: float | None = None) -> np.ndarray:
    """Joint waypoints (K, n_arm) [rad] moving the IK frame straight from where ``q_start``
    puts it to ``T_to`` (4x4, base_link), collision-checked in ``mode``.

    Each step is first solved by a few Gauss-Newton iterations from the previous step (halving
    the step where they do not converge or move a joint more than ``max_joint_jump``); failing
    that, by the full IK solver (seeded the same way, with restarts), whose answer must not
    jump more than ``max_joint_jump`` either; failing that too, by the few iterations with
    the joints on their limits held there (``_StepSolver.solve``'s ``hold_limits``).

    Args:
        resolution: joint step between collision checks along the path [rad].
        deadline: ``time.perf_counter()`` value by which the motion must be found.
        rng: the IK's restart seeds (default: the IK solver's own, seeded per pose).
        min_distance: if given, the motion may end short of ``T_to``: where IK fails or the
            joints jump once the palm has gone at least this far [m], the path ends at the
            last step reached (a collision still fails it).
    Raises:
        PlanningError: IK fails at a step, the joints jump (before ``min_distance``), a
            collision, or the deadline.
    """
    q_start = check_finite('q_start', q_start, shape=(scene.model.n_arm,))
    T_from = scene.model.forward_kinematics(q_start, ik.frame)
    poses = interpolate_poses(T_from, T_to, step=step, rotation_step=rotation_step)
    stepper = _StepSolver(ik, scene)
    waypoints = [q_start]
    made = [0]  # the interpolation step each waypoint reaches
    for k, T in enumerate(poses[1:], start=1):
        remaining = deadline - time.perf_counter()
        if remaining <= 0.0:
            raise PlanningError(f'{mode.value}: ran out of time at step {k} of {len(poses) - 1}')
        travelled = float(np.linalg.norm(T[:3, 3] - T_from[:3, 3]))
        steps = _follow(stepper, waypoints[-1], poses[k - 1], T, max_joint_jump, REFINE_DEPTH)
        if steps is None:
            # Off the branch (a joint limit, a singularity): the full IK, with restarts.
            result = ik.solve(T, seed=waypoints[-1], rng=rng,
                              time_budget=min(remaining, ik.config.time_budget))
            jump = float(np.abs(result.q - waypoints[-1]).max())
            if result.success and jump <= max_joint_jump:
                steps = [result.q]
            else:
                # Last, the descent with the joints held on their limits: it follows the line
                # where a joint meets its limit and the full IK jumps. Only here, so every
                # motion found without it is unchanged (made first, it changed approaches and
                # lost a marginal grasp of the grasp bench: vitamin box seed 9, slip 20.0 mm
                # against 16.8 mm at a 20 mm limit).
                steps = _follow(stepper, waypoints[-1], poses[k - 1], T, max_joint_jump,
                                REFINE_DEPTH, hold_limits=True)
        if steps is None:
            gone = float(np.linalg.norm(poses[k - 1][:3, 3] - T_from[:3, 3]))
            if min_distance is not None and gone >= min_distance:
                break  # far enough: the motion ends where the branch does
            # A collision before this step is what a step-by-step check met first.
            _check_collisions(scene, waypoints, made, poses, T_from, mode, resolution)
            if not result.success:
                raise PlanningError(
                    f'{mode.value}: no IK solution {travelled * 1e3:.0f} mm along the straight '
                    f'motion (step {k} of {len(poses) - 1}; error '
                    f'{result.position_error * 1e3:.2f} mm)')
            raise PlanningError(
                f'{mode.value}: the joints jump {jump:.2f} rad (> max_joint_jump '
                f'{max_joint_jump} rad) {travelled * 1e3:.0f} mm along the straight '
                'motion: a singularity or a joint limit is in the way')
        waypoints.extend(steps)
        made.extend([k] * len(steps))
    # All segments in one batch (the straight motions are rarely in collision: a check per
    # step cost a call per step).
    _check_collisions(scene, waypoints, made, poses, T_from, mode, resolution)
    return np.array(waypoints)


def _check_collisions(scene: PlanningScene, waypoints: list[np.ndarray], made: list[int],
                      poses: np.ndarray, T_from: np.ndarray, mode: CollisionMode,
                      resolution: float) -> None:
    """Raise PlanningError at the first collision on the polyline ``waypoints`` (checked every
    ``resolution`` [rad]), naming how far along the straight motion its step lies."""
    path = np.array(waypoints)
    dense, owner = densify_with_owner(path, resolution)
    bad = scene.first_invalid_index(dense, mode)
    if bad is None:
        return
    k = made[int(owner[bad])]
    travelled = float(np.linalg.norm(poses[k][:3, 3] - T_from[:3, 3]))
    raise PlanningError(f'{mode.value}: {scene.describe_collision(dense[bad], mode)} '
                        f'{travelled * 1e3:.0f} mm along the straight motion')


def _follow(stepper: _StepSolver, q: np.ndarray, T_from: np.ndarray, T_to: np.ndarray,
            max_joint_jump: float, depth: int,
            hold_limits: bool = False) -> list[np.ndarray] | None:
    """Joints from ``q`` (at ``T_from``) to ``T_to`` by the step solver, the step halved (up
    to ``depth`` times) where it does not converge or moves a joint more than
    ``max_joint_jump``: fast but continuous joint motion passes, a branch switch does not."""
    q_next = stepper.solve(q, T_to, hold_limits=hold_limits)
    if q_next is not None and np.abs(q_next - q).max() <= max_joint_jump:
        return [q_next]
    if depth == 0:
        return None
    T_middle = _middle(T_from, T_to)
    first = _follow(stepper, q, T_from, T_middle, max_joint_jump, depth - 1, hold_limits)
    if first is None:
        return None
    second = _follow(stepper, first[-1], T_middle, T_to, max_joint_jump, depth - 1,
                     hold_limits)
    return None if second is None else first + second


def _middle(T_a: np.ndarray, T_b: np.ndarray) -> np.ndarray:
    """The pose halfway from ``T_a`` to ``T_b`` (position on the line, rotation by slerp)."""
    T = np.eye(4)
    T[:3, :3] = T_a[:3, :3] @ pin.exp3(0.5 * pin.log3(T_a[:3, :3].T @ T_b[:3, :3]))
    T[:3, 3] = 0.5 * (T_a[:3, 3] + T_b[:3, 3])
    return T


# The lift's shapes, tried in turn until one is feasible (issue 16): the palm straight up;
# straight up and back toward the body (base_link -x, where the torso is) at these angles
# from the vertical, which keeps the wrist away from the reach's outer edge where the straight
# lift met a joint limit 40-130 mm up (bench seeds 100-119: 7 'plan' failures); then a joint-
# space lift to an IK solution of each of those raised poses.
LIFT_BACK_ANGLES_RAD = (np.radians(30.0), np.radians(50.0))
# Near the body the elbow folds as the palm rises and up-and-back closes it further (the
# forearm met the upper arm: bench seeds 200-209, juice box and ladle): up and away from the
# shoulder at this angle opens it.
LIFT_OUT_ANGLE_RAD = np.radians(30.0)
_BACK = np.array([-1.0, 0.0, 0.0])
_UP = np.array([0.0, 0.0, 1.0])
# A lift may end short of its height where its line meets a limit, once the palm has risen
# this fraction of it: 0.85 of the pipeline's 0.13 m is 0.11 m, above OBJECTS.md's 0.10 m.
LIFT_MIN_RISE_FRACTION = 0.85
# A joint-space lift is checked at this many points for the palm's rise and turn: the palm
# may not sink by more than LIFT_MAX_SINK_M (it would press the object into the table) nor
# turn more than LIFT_MAX_TURN_RAD from its grasp orientation on the way (the object is held
# by friction; a turning palm swings it out of the fingers).
JOINT_LIFT_CHECKS = 20
_MIN_OUTWARD_M = 0.01  # a palm nearer the shoulder's vertical has no outward direction
LIFT_MAX_SINK_M = 0.005
LIFT_MAX_TURN_RAD = np.radians(20.0)


def lift_directions(outward: np.ndarray | None = None) -> tuple[tuple[str, np.ndarray], ...]:
    """The lift's directions, in the order tried: (name, unit vector (3,) in base_link);
    with ``outward`` (3,), the horizontal direction from the shoulder to the palm, also up
    and out along it at LIFT_OUT_ANGLE_RAD."""
    shapes = [('straight up', _UP.copy())]
    shapes += [(f'up and back {np.degrees(a):.0f} deg', np.cos(a) * _UP + np.sin(a) * _BACK)
               for a in LIFT_BACK_ANGLES_RAD]
    if outward is not None:
        a = LIFT_OUT_ANGLE_RAD
        shapes.append((f'up and out {np.degrees(a):.0f} deg',
                       np.cos(a) * _UP + np.sin(a) * outward))
    return tuple(shapes)


def lift_path(ik: IkSolver, scene: PlanningScene, q_grasp: np.ndarray, *, height: float,
              mode: CollisionMode, step: float, rotation_step: float, max_joint_jump: float,
              resolution: float, deadline: float, rng: np.random.Generator | None = None
              ) -> tuple[np.ndarray, str]:
    """Joint waypoints (K, n_arm) [rad] that raise the palm ``height`` [m] from where
    ``q_grasp`` puts it, its orientation kept, collision-checked in ``mode``; and the shape
    taken, in words.

    Tried in turn (lift_directions): a straight line up, then up and back toward the body,
    each allowed to end short once the palm has risen LIFT_MIN_RISE_FRACTION of ``height``;
    then a joint-space motion to an IK solution (seeded at ``q_grasp``) of each raised pose,
    along which the palm may neither sink LIFT_MAX_SINK_M nor turn LIFT_MAX_TURN_RAD.
    The first shape costs what the straight lift always did; the others run only where it
    fails.

    Raises:
        PlanningError: no shape is feasible (the message gives each one's reason), or the
            deadline passed.
    """
    q_grasp = check_finite('q_grasp', q_grasp, shape=(scene.model.n_arm,))
    if not np.isfinite(height) or height <= 0.0:
        raise InvalidInputError(f'the lift height must be finite and > 0 m, got {height}')
    T_grasp = scene.model.forward_kinematics(q_grasp, ik.frame)
    min_rise = LIFT_MIN_RISE_FRACTION * height
    reasons = []
    raised = []
    for name, direction in lift_directions(_outward(scene, T_grasp[:3, 3])):
        T_to = T_grasp.copy()
        T_to[:3, 3] += (height / float(direction @ _UP)) * direction
        raised.append((name, T_to))
        try:
            path = cartesian_path(ik, scene, q_grasp, T_to, mode=mode, step=step,
                                  rotation_step=rotation_step, max_joint_jump=max_joint_jump,
                                  resolution=resolution, deadline=deadline, rng=rng,
                                  min_distance=min_rise / float(direction @ _UP))
        except PlanningError as exc:
            reasons.append(f'{name}: {exc}')
            continue
        return path, name
    for name, T_to in raised:
        remaining = deadline - time.perf_counter()
        if remaining <= 0.0:
            reasons.append('joint-space lifts: the deadline passed')
            break
        why = _joint_lift_problem(ik, scene, q_grasp, T_grasp, T_to, mode=mode,
                                  min_rise=min_rise, resolution=resolution, rng=rng,
                                  time_budget=min(remaining, ik.config.time_budget))
        if isinstance(why, np.ndarray):
            return why, f'joint-space, to the pose {name}'
        reasons.append(f'joint-space to the pose {name}: {why}')
    raise PlanningError('no lift of the palm by '
                        f'{height * 1e3:.0f} mm (at least {min_rise * 1e3:.0f}): '
                        + '; '.join(reasons))


def _outward(scene: PlanningScene, palm: np.ndarray) -> np.ndarray | None:
    """(3,) the horizontal unit direction from the arm's first joint to ``palm`` (3,) [m] in
    base_link, or None when the palm is above the shoulder."""
    model = scene.pin_model  # the arm's joints only: joint 1 is the first arm joint
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    shoulder = data.oMi[1].translation
    horizontal = (palm - shoulder) * np.array([1.0, 1.0, 0.0])
    norm = float(np.linalg.norm(horizontal))
    return horizontal / norm if norm > _MIN_OUTWARD_M else None


def _joint_lift_problem(ik: IkSolver, scene: PlanningScene, q_grasp: np.ndarray,
                        T_grasp: np.ndarray, T_to: np.ndarray, *, mode: CollisionMode,
                        min_rise: float, resolution: float, rng: np.random.Generator | None,
                        time_budget: float) -> np.ndarray | str:
    """The joint-space lift's waypoints (2, n_arm) [rad] from ``q_grasp`` to an IK solution
    of ``T_to`` (seeded at ``q_grasp``), or why there is none (a string)."""
    result = ik.solve(T_to, seed=q_grasp, rng=rng, time_budget=time_budget)
    if not result.success:
        return f'no IK solution (error {result.position_error * 1e3:.1f} mm)'
    path = np.stack([q_grasp, result.q])
    fractions = np.linspace(0.0, 1.0, JOINT_LIFT_CHECKS + 1)[1:]
    for fraction in fractions:
        T = scene.model.forward_kinematics(q_grasp + fraction * (result.q - q_grasp), ik.frame)
        rise = float(T[2, 3] - T_grasp[2, 3])
        if rise < -LIFT_MAX_SINK_M:
            return f'the palm sinks {-rise * 1e3:.0f} mm on the way'
        turn = float(np.linalg.norm(pin.log3(T_grasp[:3, :3].T @ T[:3, :3])))
        if turn > LIFT_MAX_TURN_RAD:
            return (f'the palm turns {np.degrees(turn):.0f} deg on the way (> '
                    f'{np.degrees(LIFT_MAX_TURN_RAD):.0f})')
    rise = float(scene.model.forward_kinematics(result.q, ik.frame)[2, 3] - T_grasp[2, 3])
    if rise < min_rise:
        return f'the palm rises only {rise * 1e3:.0f} mm'
    bad = scene.first_invalid(path, mode, resolution=resolution)
    if bad is not None:
        return scene.describe_collision(bad, mode)
    return path
