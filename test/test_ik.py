"""Inverse kinematics: round trips on seeded reachable targets, limits, and failures."""

import numpy as np
import pytest

from ar601m_grasp.errors import InvalidInputError, UnreachableError
from ar601m_grasp.robot.ik import IkConfig, IkSolver


@pytest.fixture(scope='module')
def solver(robot_model):
    # A generous budget: the speed target is checked by bench/ik.py, not by a timed test.
    return IkSolver(robot_model, config=IkConfig(time_budget=0.1))


def test_round_trip_on_random_reachable_targets(robot_model, solver):
    rng = np.random.default_rng(2019)
    solved = 0
    for _ in range(200):
        target = robot_model.forward_kinematics(robot_model.random_arm_configuration(rng))
        result = solver.solve(target)
        if not result.success:
            continue
        solved += 1
        reached = robot_model.forward_kinematics(result.q)
        assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) <= 1e-4
        angle = np.arccos(np.clip((np.trace(reached[:3, :3].T @ target[:3, :3]) - 1) / 2, -1, 1))
        assert angle <= 1e-3
        assert robot_model.within_limits(result.q)
    assert solved >= 199


def test_seed_near_the_answer_gives_a_nearby_solution(robot_model, solver):
    rng = np.random.default_rng(5)
    q_true = robot_model.random_arm_configuration(rng)
    target = robot_model.forward_kinematics(q_true)
    seed = np.clip(q_true + 0.05, robot_model.arm_lower, robot_model.arm_upper)
    result = solver.solve(target, seed=seed)
    assert result.success and result.attempts == 1
    assert np.max(np.abs(result.q - q_true)) < 0.2


def test_out_of_reach_target_raises_a_clear_error(robot_model):
    far = np.eye(4)
    far[:3, 3] = [1.5, -0.2, 0.3]  # 1.5 m ahead: the arm is ~0.7 m long
    quick = IkSolver(robot_model, config=IkConfig(time_budget=0.01))
    with pytest.raises(UnreachableError, match='no IK solution for r_palm'):
        quick.solve_or_raise(far)


def test_non_rigid_or_nan_target_is_rejected(solver):
    with pytest.raises(InvalidInputError, match='rigid'):
        solver.solve(np.diag([2.0, 1.0, 1.0, 1.0]))
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(InvalidInputError, match='NaN'):
        solver.solve(bad)
    with pytest.raises(InvalidInputError, match='shape'):
        solver.solve(np.eye(3))


def test_descend_is_one_repeatable_attempt(robot_model, solver):
    rng = np.random.default_rng(8)
    q_true = robot_model.random_arm_configuration(rng)
    target = robot_model.forward_kinematics(q_true)
    near = np.clip(q_true + 0.05, robot_model.arm_lower, robot_model.arm_upper)
    first, again = solver.descend(target, near), solver.descend(target, near)
    assert first.success and first.attempts == 1
    np.testing.assert_array_equal(first.q, again.q)
    far = solver.descend(target, robot_model.arm_lower)  # from a corner: may not get there
    assert far.attempts == 1 and far.iterations <= solver.config.max_iterations


def test_a_solve_is_bounded_by_attempts_not_by_the_clock(robot_model):
    far = np.eye(4)
    far[:3, 3] = [1.5, -0.2, 0.3]  # out of reach: every attempt fails
    patient = IkSolver(robot_model, config=IkConfig(max_attempts=3, time_budget=10.0))
    first, again = patient.solve(far), patient.solve(far)
    assert not first.success and first.attempts == again.attempts == 3
    np.testing.assert_array_equal(first.q, again.q)  # the same answer, whatever the load
    assert first.seconds < 1.0
