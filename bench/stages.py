#!/usr/bin/env python3
"""Profile the grasp's planning stages (target, fingers, plan) on simulated trials.

Run: python bench/stages.py [--objects paper] [--seeds 0 1 2] [--top 25]. Each trial is the
bench's (``run_trial`` with a seeded graspable pose, noise seed = seed; ``--raw-poses``: the
bench's default raw draws), in this process, one after another. The in-process solvers'
``hand_target``, ``solve_fingers`` and ``plan_arm`` are wrapped: each call's wall and CPU
time (thread time: what the stage costs on a shared machine) is recorded, and a cProfile
(CPU clock) per stage is summed over the trials. Printed as markdown: per object and stage
the median wall / CPU time [ms] and the calls per trial, then each stage's functions by
cumulative CPU time (unless --no-profile).

The hand target alone, without the simulation: ``--save-targets FILE`` keeps every
``hand_target`` call's input (the detected handle and the arm's configuration) of the trials;
``--replay-targets FILE`` times the stage on them (``--repeats`` times each, fresh solvers
per repeat with their seed tables built, so each call builds its planner as in a trial) and
prints per call the CPU median, the IK descents and a digest of the answer (the reachable
palm poses and their IK solutions), so that two checkouts' answers can be compared line by
line (``--checkout DIR`` runs another checkout's code).
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import io
import pickle
import pstats
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np

# --checkout DIR runs another checkout's package (e.g. a baseline worktree) with this script;
# read before the imports below, which it decides.
_CHECKOUT = (sys.argv[sys.argv.index('--checkout') + 1] if '--checkout' in sys.argv[:-1]
             else str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, _CHECKOUT)

from ar601m_grasp.errors import GraspError  # noqa: E402
from ar601m_grasp.experiments.trial import run_trial  # noqa: E402
from ar601m_grasp.grasp.target import arm_reach  # noqa: E402
from ar601m_grasp.pipeline.solvers import LocalSolvers  # noqa: E402
from ar601m_grasp.pipeline.target import collision_free_seed_table  # noqa: E402
from ar601m_grasp.robot.ik import IkSolver  # noqa: E402
from ar601m_grasp.sim.objects import NOVEL_OBJECT_NAMES, OBJECT_NAMES  # noqa: E402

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


class TargetInputs:
    """Keeps the input of every ``hand_target`` call of the solvers, labelled by trial."""

    def __init__(self, solvers: LocalSolvers) -> None:
        self.records: list[dict] = []
        self.label: tuple[str, int] = ('', 0)
        inner = solvers.hand_target

        def kept(handle, q_arm):
            self.records.append({'object': self.label[0], 'seed': self.label[1],
                                 'handle': handle, 'q_arm': np.array(q_arm, dtype=float)})
            return inner(handle, q_arm)
        solvers.hand_target = kept


class DescentCounter:
    """Counts ``IkSolver.descend`` calls (all solvers) while installed."""

    def __init__(self) -> None:
        self.count = 0
        self._inner = IkSolver.descend

    def __enter__(self) -> DescentCounter:
        inner, counter = self._inner, self

        def counted(solver, T_target, seed):
            counter.count += 1
            return inner(solver, T_target, seed)
        IkSolver.descend = counted  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc) -> None:
        IkSolver.descend = self._inner  # type: ignore[method-assign]


def _digest(answer) -> str:
    """A short digest of a target answer: its reachable palm poses and IK solutions, in order,
    rounded to 1e-6 (m, rad)."""
    digest = hashlib.sha1()
    for candidate in answer.candidates:
        if candidate.reachable:
            digest.update(np.round(np.asarray(candidate.T_base_palm), 6).tobytes())
            digest.update(np.round(np.asarray(candidate.q_target), 6).tobytes())
    return digest.hexdigest()[:10]


def replay_targets(path: str, repeats: int, *, profile_top: int = 0) -> None:
    """Time the hand target on the inputs saved in ``path`` (see the module docstring);
    ``profile_top`` > 0: then one more repeat, untimed, under cProfile (CPU clock), printed per
    object, that many functions by own time and by cumulative time."""
    with open(path, 'rb') as stream:
        records = pickle.load(stream)
    profiles: dict[str, cProfile.Profile] = {}
    cpu: list[list[float]] = [[] for _ in records]
    answers: list[tuple[str, int, int]] = [('', 0, 0)] * len(records)
    for repeat in range(repeats + (profile_top > 0)):
        profiled = repeat == repeats
        solvers = LocalSolvers()
        # Built once per process, not per call (pipeline.target.prepare_hand_target, spelt
        # out so that older checkouts without it run too).
        for config in solvers.target_configs:
            collision_free_seed_table(solvers.hand, config)
        arm_reach(solvers.hand)
        for index, record in enumerate(records):
            with DescentCounter() as descents:
                profiler = (profiles.setdefault(record['object'],
                                                cProfile.Profile(time.thread_time))
                            if profiled else None)
                began = time.thread_time()
                try:
                    answer = (solvers.hand_target(record['handle'], record['q_arm'])
                              if profiler is None else
                              profiler.runcall(solvers.hand_target, record['handle'],
                                               record['q_arm']))
                    outcome = _digest(answer)
                    reachable = sum(c.reachable for c in answer.candidates)
                except GraspError as exc:
                    outcome, reachable = f'failed ({type(exc).__name__})', 0
                if profiled:
                    continue
                cpu[index].append(time.thread_time() - began)
            answers[index] = (outcome, reachable, descents.count)
    print(f'## The hand target on {len(records)} saved inputs ({path}), median of {repeats}\n')
    print('| object | seed | CPU [ms] | IK descents | reachable | answer |')
    print('|---|---:|---:|---:|---:|---|')
    by_object: dict[str, list[float]] = defaultdict(list)
    for record, times, (outcome, reachable, descents_made) in zip(records, cpu, answers):
        by_object[record['object']].append(float(np.median(times)))
        print(f"| {record['object']} | {record['seed']} | {np.median(times) * 1e3:.1f} | "
              f'{descents_made} | {reachable} | {outcome} |')
    print('\n| object | calls | CPU median [ms] |\n|---|---:|---:|')
    for name, times in by_object.items():
        print(f'| {name} | {len(times)} | {np.median(times) * 1e3:.1f} |')
    for name, profile in profiles.items():
        calls = len(by_object[name])
        for order in ('tottime', 'cumulative'):
            stream = io.StringIO()
            pstats.Stats(profile, stream=stream).sort_stats(order).print_stats(profile_top)
            print(f'\n### {name}: functions by {order} CPU time [s] over {calls} calls '
                  '(the last repeat; cProfile inflates small calls)\n\n```')
            print('\n'.join(line[:150] for line in stream.getvalue().splitlines()
                            if line.strip()))
            print('```')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--objects', default='paper',
                        help="comma-separated object names, or 'paper' for all five")
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    parser.add_argument('--top', type=int, default=25, help='functions listed per stage')
    parser.add_argument('--no-profile', action='store_true',
                        help='times only (cProfile roughly doubles the CPU time of these stages)')
    parser.add_argument('--raw-poses', action='store_true',
                        help="the bench's raw draws instead of its graspable poses")
    parser.add_argument('--save-targets', metavar='FILE',
                        help="keep the trials' hand_target inputs in FILE (a pickle)")
    parser.add_argument('--replay-targets', metavar='FILE',
                        help='time the hand target alone on the inputs in FILE (no trials)')
    parser.add_argument('--repeats', type=int, default=3, help='with --replay-targets')
    parser.add_argument('--profile-top', type=int, default=0, metavar='N',
                        help='with --replay-targets: a cProfile per object, N functions')
    parser.add_argument('--checkout', default=_CHECKOUT,
                        help='the checkout whose package runs [this one]')
    args = parser.parse_args()
    if args.replay_targets:
        if args.repeats < 1:
            parser.error(f'--repeats must be >= 1, got {args.repeats}')
        if args.profile_top < 0:
            parser.error(f'--profile-top must be >= 0, got {args.profile_top}')
        replay_targets(args.replay_targets, args.repeats, profile_top=args.profile_top)
        return
    sets = {'paper': OBJECT_NAMES, 'novel': NOVEL_OBJECT_NAMES}
    objects = sets.get(args.objects) or tuple(args.objects.split(','))

    solvers = LocalSolvers()
    inputs = TargetInputs(solvers) if args.save_targets else None
    profiler = StageProfiler(solvers, profile=not args.no_profile)
    # per object and stage: (wall, cpu) per trial, summed over the trial's calls
    per_trial: dict[str, dict[str, list[tuple[float, float, int]]]] = defaultdict(
        lambda: defaultdict(list))
    outcomes = []
    for name in objects:
        for seed in args.seeds:
            if inputs is not None:
                inputs.label = (name, seed)
            result = run_trial(name, seed=seed, noise_seed=seed, solvers=solvers,
                               graspable=not args.raw_poses)
            outcomes.append(f'{name} seed {seed}: '
                            f'{"success" if result.success else result.failed_stage}')
            for stage, calls in profiler.take().items():
                wall = sum(c[0] for c in calls)
                cpu = sum(c[1] for c in calls)
                per_trial[name][stage].append((wall, cpu, len(calls)))

    if inputs is not None:
        with open(args.save_targets, 'wb') as stream:
            pickle.dump(inputs.records, stream)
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
