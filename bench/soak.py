#!/usr/bin/env python3
"""Soak: many consecutive grasps in one process; memory, threads, descriptors, no lost grasp.

Run: python bench/soak.py [--grasps N] [--robot sim|fake] [--objects a,b]. Each grasp is the
product's sequence with the in-process solvers, built once: on the PyBullet robot (``sim``: a
fresh world per grasp, the objects in turn at seeded reachable poses, scored by the ground
truth) or on the fake robot (``fake``: no physics, a synthetic frame of a bottle; the
sequence's and the solvers' own memory, fast enough for thousands). Prints RSS at the start,
after the first grasp and after the 20th, at the end, the growth per grasp after the 20th,
threads and open descriptors, successes and grasps that raised (lost).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ar601m_grasp.pipeline import GraspSequence, LocalSolvers  # noqa: E402

WARM_UP = 20  # grasps after which caches (planners, seed tables) are full


def rss_mb() -> float:
    """Resident set size now [MB] (Linux /proc)."""
    with open('/proc/self/statm') as statm:
        pages = int(statm.read().split()[1])
    return pages * os.sysconf('SC_PAGE_SIZE') / 1e6


def trimmed_rss_mb() -> float:
    """RSS after glibc's malloc_trim(0) hands freed heap pages back to the system [MB]: what
    the process really holds, without the allocator's retained free memory (glibc only)."""
    import ctypes

    try:
        ctypes.CDLL('libc.so.6').malloc_trim(0)
    except OSError:
        pass
    return rss_mb()


def open_fds() -> int:
    return len(os.listdir('/proc/self/fd'))


def _fake_grasp(solvers: LocalSolvers, points: np.ndarray, index: int) -> bool:
    from ar601m_grasp.testing import FakeRobot

    robot = FakeRobot(solvers.model, points)
    return GraspSequence(solvers.model, solvers).run(robot).success


def _sim_grasp(solvers: LocalSolvers, objects: list[str], index: int) -> bool:
    from ar601m_grasp.experiments.trial import run_trial

    name = objects[index % len(objects)]
    return run_trial(name, seed=index // len(objects), noise_seed=index,
                     solvers=solvers).success


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--grasps', type=int, default=1000)
    parser.add_argument('--robot', choices=('sim', 'fake'), default='fake')
    parser.add_argument('--objects', default='bottle,vitamin_box,juice_box,ladle,cup')
    args = parser.parse_args()
    if args.grasps < 1:
        parser.error('--grasps must be >= 1')
    solvers = LocalSolvers()
    if args.robot == 'fake':
        from ar601m_grasp.experiments.synthetic import (
            TabletopScene,
            render_scene,
            upright_cylinder,
        )
        scene = TabletopScene(objects=(upright_cylinder((0.30, -0.20), 0.033, 0.20),))
        points = render_scene(scene, seed=1).points.reshape(-1, 3)

        def grasp(i: int) -> bool:
            return _fake_grasp(solvers, points, i)
    else:
        objects = [o.strip() for o in args.objects.split(',') if o.strip()]

        def grasp(i: int) -> bool:
            return _sim_grasp(solvers, objects, i)

    marks: dict[str, tuple[float, float]] = {'start': (rss_mb(), trimmed_rss_mb())}
    successes, lost, messages = 0, 0, []
    began = time.perf_counter()
    for i in range(args.grasps):
        try:
            successes += grasp(i)
        except Exception as exc:  # noqa: BLE001 - a soak counts every grasp that raised
            lost += 1
            messages.append(f'grasp {i}: {type(exc).__name__}: {exc}')
        if i == 0:
            marks['after 1'] = (rss_mb(), trimmed_rss_mb())
        if i + 1 == WARM_UP:
            marks[f'after {WARM_UP}'] = (rss_mb(), trimmed_rss_mb())
    marks['end'] = (rss_mb(), trimmed_rss_mb())
    seconds = time.perf_counter() - began
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
    print(f'{args.grasps} grasps ({args.robot} robot) in {seconds:.0f} s: {successes} succeeded, '
          f'{lost} raised')
    print()
    print('| when | RSS [MB] | RSS after malloc_trim [MB] |')
    print('|---|---:|---:|')
    for when, (value, trimmed) in marks.items():
        print(f'| {when} | {value:.0f} | {trimmed:.0f} |')
    print(f'| peak | {peak:.0f} | |')
    if args.grasps > WARM_UP:
        for k, label in ((0, 'RSS'), (1, 'RSS after malloc_trim')):
            grown = marks['end'][k] - marks[f'after {WARM_UP}'][k]
            print(f'\n{label}: growth after grasp {WARM_UP}: {grown:.1f} MB '
                  f'({grown / (args.grasps - WARM_UP) * 1e3:.1f} kB per grasp)')
        print(f'\nthreads {threading.active_count()}, open descriptors {open_fds()}')
    for message in messages[:10]:
        print(f'- {message}')
    return 0 if lost == 0 else 1


if __name__ == '__main__':
    raise SystemExit(main())
