#!/usr/bin/env python3
"""Benchmark the arm planner on seeded table-top reach problems.

Run: python bench/planning.py [--problems 100] [--seed 0] [--timeout 1.0]. Each problem puts a
handle at a random (seeded) place on the reachable part of the table: a lying handle (the
ladle's, 18 mm thick) taken from above at a random azimuth, or a standing one (24 mm) taken
from the side. A problem counts as reachable when, for some of a few hand orientations, the
grasp, the pre-grasp (6 cm back) and the lifted pose (10 cm up) have collision-free IK
solutions (budget 10 ms each); draws without one are redrawn (and counted). Every plan starts
from the arm hanging beside the table and ends with the lift.

Printed as markdown: success rate at the timeout, median and 95th percentile planning time
(wall time of the whole plan_to_pose: IK goals, RRTConnect, shortcutting, straight approach
and lift, smoothing and TOPP-RA; and the CPU time, which is what a plan costs when the
machine is shared), the stages' medians, and collision checks per second (the raw checker on
random states, and as used while planning).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ar601m_grasp.planning import (  # noqa: E402
    ArmPlanner,
    CollisionMode,
    PlannerConfig,
    SceneConfig,
    SceneObject,
)
from ar601m_grasp.robot.ik import IkConfig, IkSolver  # noqa: E402
from ar601m_grasp.robot.model import RobotModel  # noqa: E402

# Where on the table the right hand can grasp (x, y in base_link) [m]: the part of the table
# within the arm's reach, found with the IK (sim/reachability.py maps it finely).
REGION_LOW, REGION_HIGH = (0.15, -0.5), (0.45, 0.1)
LYING = dict(radius=0.009, length=0.2, height=(0.03, 0.10))   # the ladle's handle
STANDING = dict(radius=0.012, length=0.2, height=(0.10, 0.10))  # a thin upright handle
ORIENTATIONS = 12  # hand orientations tried per draw (evenly spaced, random offset)
LIFT = 0.1  # [m], OBJECTS.md: lift by at least 0.10 m
REACH_IK = IkConfig(time_budget=0.01)  # the reachability test's IK: more time than planning's
TARGET_MEDIAN_MS = 50.0
CHECKER_SAMPLES = 5000


@dataclass(frozen=True)
class Problem:
    """A reach problem: start joints, palm grasp pose and the object, and how it is grasped."""

    start: np.ndarray
    T_target: np.ndarray
    target_object: SceneObject
    kind: str


def hand_axes(planner: ArmPlanner) -> np.ndarray:
    """R_palm_G: the grasp frame's axes in the palm frame (x fingers, z palm normal)."""
    model = planner.model
    fingers = [f.tip_frame for f in model.fingers if f.name in SceneConfig().palm_hull_fingers]
    poses = model.frame_poses(np.zeros(model.n_arm), [model.palm_frame, *fingers])
    T = poses[model.palm_frame]
    along = T[:3, :3].T @ (np.mean([poses[f][:3, 3] for f in fingers], axis=0) - T[:3, 3])
    z = planner.palm_normal
    x = along - (along @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def grasp_pose(planner: ArmPlanner, R_palm_G: np.ndarray, center: np.ndarray,
               y_axis: np.ndarray, z_axis: np.ndarray) -> np.ndarray:
    """Palm pose with the grasp frame's y (handle axis) and z (palm normal) as given and the
    open hand's pinch point on ``center``."""
    R = np.column_stack([np.cross(y_axis, z_axis), y_axis, z_axis]) @ R_palm_G.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = center - R @ planner.pinch_palm
    return T


def reachable(planner: ArmPlanner, ik: IkSolver, T: np.ndarray, obj: SceneObject) -> bool:
    """Grasp, pre-grasp and lifted pose all have collision-free IK solutions."""
    scene = planner.scene.with_object(obj)
    T_pre = T.copy()
    T_pre[:3, 3] -= planner.config.approach_distance * (T[:3, :3] @ planner.palm_normal)
    T_lift = T.copy()
    T_lift[2, 3] += LIFT
    checks = ((T, CollisionMode.APPROACH), (T_pre, CollisionMode.TRANSIT),
              (T_lift, CollisionMode.LIFT))
    for pose, mode in checks:
        result = ik.solve(pose)
        if not result.success or not scene.is_valid(result.q, mode):
            return False
    return True


def make_problems(planner: ArmPlanner, count: int, seed: int) -> tuple[list[Problem], int]:
    """``count`` reachable problems and the number of draws it took."""
    rng = np.random.default_rng(seed)
    ik = IkSolver(planner.model, config=REACH_IK)
    R_palm_G = hand_axes(planner)
    top_z = planner.scene.config.table.top_z
    start = np.zeros(planner.model.n_arm)
    problems: list[Problem] = []
    draws = 0
    while len(problems) < count:
        draws += 1
        kind = 'lying' if rng.random() < 0.5 else 'standing'
        spec = LYING if kind == 'lying' else STANDING
        xy = rng.uniform(REGION_LOW, REGION_HIGH)
        center = np.array([*xy, top_z + rng.uniform(*spec['height'])])
        offset = rng.uniform(0.0, 2.0 * np.pi)
        for angle in offset + 2.0 * np.pi * np.arange(ORIENTATIONS) / ORIENTATIONS:
            across = np.array([np.cos(angle), np.sin(angle), 0.0])
            if kind == 'lying':  # from above, the handle along `across`
                axis, normal = across, np.array([0.0, 0.0, -1.0])
                y_axis = across
            else:  # from the side, palm normal along `across`, pinky down
                axis, normal = np.array([0.0, 0.0, 1.0]), across
                y_axis = np.array([0.0, 0.0, -1.0])
            obj = SceneObject.cylinder(center, axis, spec['radius'], spec['length'])
            T = grasp_pose(planner, R_palm_G, center, y_axis, normal)
            if reachable(planner, ik, T, obj):
                problems.append(Problem(start, T, obj, kind))
                break
    return problems, draws


def checker_rate(planner: ArmPlanner, seed: int) -> tuple[float, float]:
    """States per second of the compiled checker on random states, and its mean cost [us]."""
    rng = np.random.default_rng(seed)
    model = planner.model
    states = np.array([model.random_arm_configuration(rng) for _ in range(CHECKER_SAMPLES)])
    scene = planner.scene.with_object(SceneObject.cylinder(
        [0.3, -0.2, planner.scene.config.table.top_z + 0.08], [0, 0, 1], 0.03, 0.16))
    check = scene.state_checker(CollisionMode.TRANSIT)
    began = time.perf_counter()
    for q in states:
        check(q)
    seconds = time.perf_counter() - began
    return CHECKER_SAMPLES / seconds, seconds / CHECKER_SAMPLES * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--problems', type=int, default=100)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--timeout', type=float, default=1.0, help='per plan [s]')
    args = parser.parse_args()

    model = RobotModel()
    planner = ArmPlanner(model, SceneConfig(), PlannerConfig(timeout=args.timeout))
    began = time.perf_counter()
    problems, draws = make_problems(planner, args.problems, args.seed)
    setup_seconds = time.perf_counter() - began
    rate, cost_us = checker_rate(planner, args.seed)

    results, cpu = [], []
    for problem in problems:
        cpu_began = time.process_time()
        results.append(planner.plan_to_pose(problem.start, problem.T_target, lift_height=LIFT,
                                            timeout=args.timeout,
                                            target_object=problem.target_object))
        cpu.append(time.process_time() - cpu_began)
    ok = [r for r in results if r.success]
    wall_ms = np.array([r.planning_time for r in results]) * 1e3
    cpu_ms = np.array(cpu) * 1e3
    checks = np.array([r.collision_checks for r in results])
    stages = {name: np.median([r.timings[name] for r in ok]) * 1e3
              for name in ('ik', 'rrt', 'simplify', 'cartesian', 'smoothing')} if ok else {}
    kinds = {kind: sum(p.kind == kind for p in problems) for kind in ('lying', 'standing')}

    print(f'## Arm planning: {len(problems)} reachable table-top problems '
          f'(seed {args.seed}; {draws} draws, {kinds["lying"]} lying handles from above, '
          f'{kinds["standing"]} standing from the side; set up in {setup_seconds:.1f} s)\n')
    print('| metric | value | target |')
    print('|---|---|---|')
    print(f'| success at {args.timeout:g} s timeout | {len(ok)}/{len(results)} '
          f'({100.0 * len(ok) / max(1, len(results)):.0f} %) | 100 % |')
    print(f'| planning time, median (wall) | {np.median(wall_ms):.1f} ms | '
          f'< {TARGET_MEDIAN_MS:.0f} ms |')
    print(f'| planning time, 95th percentile (wall) | {np.percentile(wall_ms, 95):.1f} ms | |')
    print(f'| planning time, median / 95th pct (CPU) | {np.median(cpu_ms):.1f} / '
          f'{np.percentile(cpu_ms, 95):.1f} ms | |')
    for name, value in stages.items():
        print(f'| stage {name}, median | {value:.1f} ms | |')
    print(f'| collision checks per plan, median | {np.median(checks):.0f} | |')
    print(f'| collision checks per second, checker alone | {rate:,.0f} ({cost_us:.1f} us '
          'per state) | |')
    print(f'| collision checks per second, while planning | '
          f'{checks.sum() / (wall_ms.sum() / 1e3):,.0f} | |')
    failures = [r.message for r in results if not r.success]
    if failures:
        print('\nFailures:')
        for message in failures:
            print(f'- {message}')


if __name__ == '__main__':
    main()
