#!/usr/bin/env python3
"""Benchmark the cloud-to-trajectory stages of a first attempt in CPU time.

Run: python bench/first_attempt.py [--objects bottle,cup] [--repeats N]. For each object at
its default pose (sim.placement.DEFAULT_POSES), one noisy Kinect frame per repeat (noise
seed = repeat), then perceive + select + target + fingers + plan as the grasp sequence runs
them (the first reachable palm candidates planned in turn until one plans), timed with
``time.process_time``: on a machine shared with other jobs wall time measures the load more
than the code (issue 16: the change may not add more than 20 % to the first attempt's
median). The first repeat of each object warms the caches (IK seed tables, planners) and is
left out. Prints the median per object and over all, [ms].
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

# --checkout DIR runs another checkout's package (e.g. a baseline worktree) with this script;
# read before the imports below, which it decides.
_CHECKOUT = (sys.argv[sys.argv.index('--checkout') + 1] if '--checkout' in sys.argv[:-1]
             else str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, _CHECKOUT)
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

from ar601m_grasp.pipeline import HandleSelection, LocalSolvers, PipelineConfig  # noqa: E402
from ar601m_grasp.sim.objects import OBJECT_NAMES  # noqa: E402
from ar601m_grasp.sim.placement import DEFAULT_POSES  # noqa: E402
from ar601m_grasp.sim.robot import SimRobot  # noqa: E402
from ar601m_grasp.sim.scene import place  # noqa: E402
from ar601m_grasp.sim.world import SimWorld  # noqa: E402


def first_attempt_cpu(solvers: LocalSolvers, name: str, noise_seed: int,
                      config: PipelineConfig) -> tuple[bool, float]:
    """(planned, CPU seconds) of the planning stages for ``name`` at its default pose."""
    with SimWorld(solvers.model) as world:
        place(world, name, DEFAULT_POSES[name])
        robot = SimRobot(world, np.random.default_rng(noise_seed))
        cloud, q_arm = robot.latest_cloud(), robot.arm_positions()
        began = time.process_time()
        handle = HandleSelection().candidates(list(solvers.detect(cloud)))[0]
        target = solvers.hand_target(handle, q_arm)
        solvers.solve_fingers(handle, target.reachable[0].T_base_palm)
        planned = False
        for candidate in target.reachable[:config.max_plan_candidates]:
            plan = solvers.plan_arm(q_arm, handle, candidate, target.preshape_active,
                                    lift_height=config.lift_height, timeout=config.plan_timeout)
            if plan.success:
                planned = True
                break
        return planned, time.process_time() - began


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--objects', default=','.join(OBJECT_NAMES))
    parser.add_argument('--repeats', type=int, default=4, help='per object, the first a warm-up')
    parser.add_argument('--checkout', default=_CHECKOUT,
                        help='the checkout whose package runs [this one]')
    args = parser.parse_args()
    solvers, config = LocalSolvers(), PipelineConfig()
    every = []
    print('| object | planned | CPU median [ms] | samples [ms] |\n|---|---|---:|---|')
    for name in args.objects.split(','):
        runs = [first_attempt_cpu(solvers, name, seed, config) for seed in range(args.repeats)]
        times = [t for _, t in runs[1:]]
        every += times
        print(f'| {name} | {all(p for p, _ in runs)} | {np.median(times) * 1e3:.0f} | '
              + ', '.join(f'{t * 1e3:.0f}' for t in times) + ' |')
    print(f'\nall: median {np.median(every) * 1e3:.0f} ms over {len(every)} samples')
    return 0


if __name__ == '__main__':
    sys.exit(main())
