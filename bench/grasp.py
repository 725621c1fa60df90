#!/usr/bin/env python3
"""Benchmark the grasp synthesis: hand target (with IK), finger solver, force closure.

Run: python bench/grasp.py [--trials N] [--seed S]. For each scene, handles are placed at
random (seeded) within a region the AR-601M right arm reaches; each trial times
compute_hand_target (candidates, IK of target and pre-grasp, and the finger check that
ranks force-closure grasps first), solve_fingers alone at the best target (pinch, closing,
contacts; force closure included: what the finger_solver node does) and the force-closure
test alone. The total is target + fingers + force closure as a pipeline runs them: the
target's own finger solution is reused when it has one. Printed as a table of median and
95th percentile [ms] of wall time, and the median CPU time of the whole (process time: what
the solve costs when the machine is shared, as CI machines are). The IK seed table is built
before timing (once per process, ~0.1 s).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ar601m_grasp.errors import GraspError  # noqa: E402
from ar601m_grasp.grasp.config import FingerSolverConfig, HandTargetConfig  # noqa: E402
from ar601m_grasp.grasp.fingers import solve_fingers  # noqa: E402
from ar601m_grasp.grasp.force_closure import Contact, evaluate_grasp  # noqa: E402
from ar601m_grasp.grasp.hand import HandKinematics  # noqa: E402
from ar601m_grasp.grasp.target import compute_hand_target, seed_table  # noqa: E402
from ar601m_grasp.perception.handles import Handle  # noqa: E402
from ar601m_grasp.perception.shells import ShellArray  # noqa: E402
from ar601m_grasp.robot.model import RobotModel  # noqa: E402
from ar601m_grasp.scene import TABLE_TOP_Z_M  # noqa: E402

TABLE_Z = TABLE_TOP_Z_M  # base_link (ar601m_grasp.scene)
TARGET_BUDGET_MS = 20.0  # the issue: target + fingers + force closure under 20 ms
NO_SHELLS = ShellArray(center=np.zeros((0, 3)), axis=np.zeros((0, 3)), radius=np.zeros(0),
                       half_length=np.zeros(0), rms=np.zeros(0), num_points=np.zeros(0, int),
                       cluster=np.zeros(0, int))


@dataclass(frozen=True)
class Scene:
    """Handles of one kind at random centres in a box [m] (base_link)."""

    name: str
    axis: tuple[float, float, float]
    diameter: float
    extent: float
    low: tuple[float, float, float]
    high: tuple[float, float, float]


SCENES = (
    Scene('ladle lying on the table', (0.0, 1.0, 0.0), 0.018, 0.20,
          (0.25, -0.35, TABLE_Z + 0.04), (0.35, -0.15, TABLE_Z + 0.04)),
    Scene('bottle upright on a shelf', (0.0, 0.0, 1.0), 0.065, 0.14,
          (0.25, -0.40, -0.05), (0.35, -0.25, 0.05)),
    Scene('thin upright rod', (0.0, 0.0, 1.0), 0.02, 0.14,
          (0.25, -0.40, -0.05), (0.35, -0.25, 0.05)),
)


def percentiles(values: list[float]) -> str:
    if not values:
        return f'{"-":>8} {"-":>8}'
    data = 1e3 * np.asarray(values)
    return f'{np.median(data):8.2f} {np.percentile(data, 95):8.2f}'


def run(trials: int, seed: int) -> int:
    model = RobotModel()
    hand = HandKinematics.from_model(model)
    target_config, finger_config = HandTargetConfig(), FingerSolverConfig()
    started = time.perf_counter()
    seed_table(hand, target_config)
    print(f'seed table: {target_config.seed_samples} samples in '
          f'{time.perf_counter() - started:.2f} s')
    q_current = np.clip(np.array([0.6, 0.0, 0.0, 1.2, 0.0, 0.0, 0.0]), model.arm_lower,
                        model.arm_upper)
    rng = np.random.default_rng(seed)
    header = (f'{"scene":28} {"ok":>7} {"FC":>5} | {"target":>17} | {"fingers+FC":>17} | '
              f'{"FC alone":>17} | {"total":>17} | {"CPU":>8}')
    print(header)
    print(f'{"":28} {"":>7} {"":>5} | {"median":>8} {"p95":>8} | {"median":>8} {"p95":>8} | '
          f'{"median":>8} {"p95":>8} | {"median":>8} {"p95":>8} | {"median":>8}  [ms]')
    print('-' * len(header))
    totals: list[float] = []
    cpu: list[float] = []
    for scene in SCENES:
        times: dict[str, list[float]] = {'target': [], 'fingers': [], 'fc': [], 'total': [],
                                         'cpu': []}
        solved = closed = 0
        for _ in range(trials):
            centre = rng.uniform(scene.low, scene.high)
            handle = Handle(kind='cylinder', center=centre, axis=np.array(scene.axis),
                            radius=scene.diameter / 2, extent=scene.extent, score=1.0,
                            shells=NO_SHELLS, cluster_id=0, num_points=100)
            c0 = time.process_time()
            t0 = time.perf_counter()
            try:
                target = compute_hand_target(hand, handle, q_current, config=target_config,
                                             finger_config=finger_config)
            except GraspError:
                times['target'].append(time.perf_counter() - t0)
                continue
            t1 = time.perf_counter()
            c1 = time.process_time()
            solution = solve_fingers(hand, handle, np.asarray(target.best.T_base_palm),
                                     config=finger_config)
            t2 = time.perf_counter()
            c2 = time.process_time()
            contacts = [Contact(c.point, c.normal, handle.axis) for c in solution.contacts]
            t3 = time.perf_counter()
            evaluate_grasp(contacts, mu=finger_config.friction,
                           num_edges=finger_config.num_edges, center=handle.center)
            t4 = time.perf_counter()
            solved += 1
            closed += solution.force_closure
            times['target'].append(t1 - t0)
            times['fingers'].append(t2 - t1)
            times['fc'].append(t4 - t3)
            # The target closes the fingers at its best pose already (check_fingers): a
            # pipeline reuses that solution, so the whole costs the target alone then.
            reuse = target.fingers is not None
            times['total'].append((t1 - t0) if reuse else (t2 - t0))
            times['cpu'].append((c1 - c0) if reuse else (c2 - c0))
        totals.extend(times['total'])
        cpu.extend(times['cpu'])
        print(f'{scene.name:28} {solved:3d}/{trials:<3d} {closed:5d} | '
              f'{percentiles(times["target"])} | {percentiles(times["fingers"])} | '
              f'{percentiles(times["fc"])} | {percentiles(times["total"])} | '
              f'{percentiles(times["cpu"]).split()[0]:>8}')
    median = 1e3 * float(np.median(totals)) if totals else float('nan')
    verdict = 'under' if median < TARGET_BUDGET_MS else 'OVER'
    cpu_median = 1e3 * float(np.median(cpu)) if cpu else float('nan')
    print(f'all solved trials: target + fingers + force closure median {median:.2f} ms wall, '
          f'{cpu_median:.2f} ms CPU ({verdict} the {TARGET_BUDGET_MS:.0f} ms budget, wall)')
    if hasattr(os, 'getloadavg'):
        print(f'load average during the run: {os.getloadavg()[0]:.2f} on {os.cpu_count()} '
              'cores')
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--trials', type=int, default=40, help='handles per scene')
    parser.add_argument('--seed', type=int, default=0, help='placement seed')
    args = parser.parse_args(argv)
    return run(args.trials, args.seed)


if __name__ == '__main__':
    sys.exit(main())
