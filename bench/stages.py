#!/usr/bin/env python3
"""Profile the grasp's planning stages (target, fingers, plan) on simulated trials.

Run: python bench/stages.py [--objects paper] [--seeds 0 1 2] [--top 25]. Each trial is the
bench's (``run_trial`` with a seeded graspable pose, noise seed = seed), in this process, one
after another. The in-process solvers' ``hand_target``, ``solve_fingers`` and ``plan_arm``
are wrapped: each call's wall and CPU time (thread time: what the stage costs on a shared
machine) is recorded, and a cProfile (CPU clock) per stage is summed over the trials.
Printed as markdown: per object and stage the median wall / CPU time [ms] and the calls per
trial, then each stage's functions by cumulative CPU time (unless --no-profile).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ar601m_grasp.experiments.trial import run_trial  # noqa: E402
from ar601m_grasp.pipeline.solvers import LocalSolvers  # noqa: E402
from ar601m_grasp.sim.objects import OBJECT_NAMES  # noqa: E402

STAGES = {'target': 'hand_target', 'fingers': 'solve_fingers', 'plan': 'plan_arm'}


class StageProfiler:
    """Wraps the solvers' stage methods: per-call times and one cProfile per stage."""

    def __init__(self, solvers: LocalSolvers, *, profile: bool = True) -> None:
        self.profile = profile
        self.profiles = {stage: cProfile.Profile(time.thread_time) for stage in STAGES}
        self.calls: dict[str, list[tuple[float, float]]] = defaultdict(list)
        for stage, method in STAGES.items():
            setattr(solvers, method, self._wrap(stage, getattr(solvers, method)))

    def _wrap(self, stage: str, method: Callable) -> Callable:
        profile = self.profiles[stage]

        def timed(*args, **kwargs):
            wall, cpu = time.perf_counter(), time.thread_time()
            try:
                if not self.profile:
                    return method(*args, **kwargs)
                return profile.runcall(method, *args, **kwargs)
            finally:
                self.calls[stage].append((time.perf_counter() - wall, time.thread_time() - cpu))
        return timed

    def take(self) -> dict[str, list[tuple[float, float]]]:
        """The calls since the last take, by stage."""
        calls, self.calls = self.calls, defaultdict(list)
        return calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--objects', default='paper',
                        help="comma-separated object names, or 'paper' for all five")
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    parser.add_argument('--top', type=int, default=25, help='functions listed per stage')
    parser.add_argument('--no-profile', action='store_true',
                        help='times only (cProfile roughly doubles the CPU time of these stages)')
    args = parser.parse_args()
    objects = OBJECT_NAMES if args.objects == 'paper' else tuple(args.objects.split(','))

    solvers = LocalSolvers()
    profiler = StageProfiler(solvers, profile=not args.no_profile)
    # per object and stage: (wall, cpu) per trial, summed over the trial's calls
    per_trial: dict[str, dict[str, list[tuple[float, float, int]]]] = defaultdict(
        lambda: defaultdict(list))
    outcomes = []
    for name in objects:
        for seed in args.seeds:
            result = run_trial(name, seed=seed, noise_seed=seed, solvers=solvers,
                               graspable=True)
            outcomes.append(f'{name} seed {seed}: '
                            f'{"success" if result.success else result.failed_stage}')
            for stage, calls in profiler.take().items():
                wall = sum(c[0] for c in calls)
                cpu = sum(c[1] for c in calls)
                per_trial[name][stage].append((wall, cpu, len(calls)))

    print(f'## Planning stages on {len(outcomes)} trials (seeds {args.seeds})\n')
    print('| object | stage | trials | calls per trial | wall median [ms] | CPU median [ms] |')
    print('|---|---|---:|---:|---:|---:|')
    for name in objects:
        for stage in STAGES:
            rows = per_trial[name].get(stage, [])
            if not rows:
                continue
            wall, cpu, calls = (np.array(column) for column in zip(*rows))
            print(f'| {name} | {stage} | {len(rows)} | {np.mean(calls):.1f} | '
                  f'{np.median(wall) * 1e3:.1f} | {np.median(cpu) * 1e3:.1f} |')
    print('\nOutcomes: ' + '; '.join(outcomes))
    for stage, profile in profiler.profiles.items() if profiler.profile else ():
        stream = io.StringIO()
        pstats.Stats(profile, stream=stream).sort_stats('cumulative').print_stats(args.top)
        print(f'\n### {stage}: functions by cumulative CPU time [s] over all trials\n')
        print('```')
        print('\n'.join(line[:150] for line in stream.getvalue().splitlines()
                        if line.strip())[:12000])
        print('```')


if __name__ == '__main__':
    main()
