"""The grasp bench's perception inputs, captured once, for checking a detector change on
them in seconds instead of re-running the bench (minutes): a change that gives the same
handles on every input leaves the bench's trials as they were.

    capture DIR [--trials 12] [--first-seed 0]   every detect_handles input of the bench's
        trials (``bench --trials N --graspable-poses``: the pose checks' noise-free frames and
        each trial's first noisy frame), one pickle per object and seed; a trial stops at its
        first detection (later ones, after a regrasp, are not captured)
    detect DIR OUT.json    the handles of the code on the path for every captured input
    diff A.json B.json     which inputs' handles differ and how far they moved (exit 1 if any)

The code detected with is the one Python imports: run ``detect`` once with this checkout and
once with ``PYTHONPATH=<other checkout>`` to compare two versions. One thread.
"""

from __future__ import annotations

import os

for _variable in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_variable] = '1'

import argparse  # noqa: E402
import json  # noqa: E402
import pickle  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

DIGITS = 6  # handles compared to 1 um / 1e-6


class _Stop(BaseException):
    """Raised by the capture hook at a trial's first detection (not an Exception: the
    sequence must not catch it)."""


def capture(out: Path, trials: int, first_seed: int) -> None:
    """Every detect_handles input of the bench's graspable-pose trials, into out/."""
    import ar601m_grasp.experiments.poses as poses_module
    import ar601m_grasp.pipeline.solvers as solvers_module
    from ar601m_grasp.experiments.trial import run_trial
    from ar601m_grasp.pipeline.solvers import LocalSolvers
    from ar601m_grasp.sim.objects import OBJECT_NAMES

    detect = solvers_module.detect_handles
    calls: list = []

    def record(kind: str):
        def hook(points, config, rng=None, **kwargs):
            state = None if rng is None else rng.bit_generator.state
            calls.append((kind, np.asarray(points), state))
            if kind == 'trial':
                raise _Stop
            return detect(points, config, rng=rng, **kwargs)
        return hook

    poses_module.detect_handles = record('check')
    solvers_module.detect_handles = record('trial')
    out.mkdir(parents=True, exist_ok=True)
    solvers = LocalSolvers()
    for seed in range(first_seed, first_seed + trials):
        for name in OBJECT_NAMES:
            calls.clear()
            try:
                run_trial(name, seed=seed, noise_seed=seed, solvers=solvers, graspable=True)
            except _Stop:
                pass
            with open(out / f'{name}_{seed}.pkl', 'wb') as handle:
                pickle.dump(list(calls), handle)
            print(f'{name} seed {seed}: {len(calls)} inputs', flush=True)


def detect(folder: Path, out: Path) -> None:
    """The handles of every captured input, rounded, into out (JSON)."""
    from ar601m_grasp.perception import HandleDetectorConfig, detect_handles

    config = HandleDetectorConfig()
    results, cpu = {}, 0.0
    for path in sorted(folder.glob('*.pkl')):
        with open(path, 'rb') as handle:
            calls = pickle.load(handle)
        rows = []
        for kind, points, state in calls:
            rng = None
            if state is not None:
                rng = np.random.default_rng()
                rng.bit_generator.state = state
            start = time.process_time()
            handles = detect_handles(points, config, rng=rng)
            cpu += time.process_time() - start
            rows.append([kind, [[h.kind, h.cluster_id, round(h.score, DIGITS),
                                 *np.round(h.center, DIGITS).tolist(),
                                 *np.round(h.axis, DIGITS).tolist(), round(h.radius, DIGITS),
                                 round(h.extent, DIGITS)] for h in handles]])
        results[path.stem] = rows
    out.write_text(json.dumps(results))
    count = sum(len(rows) for rows in results.values())
    print(f'{count} inputs of {len(results)} trials; detect_handles CPU {cpu:.2f} s')


# A handle's row in the detect output: kind, cluster, score, centre (3), axis (3), radius,
# extent.
_CENTRE, _AXIS, _RADIUS = slice(3, 6), slice(6, 9), 9


def handle_deltas(old: list, new: list) -> tuple[list[tuple[float, float, float]], int]:
    """How far one input's handles moved, handle by handle in rank order: ((radius [mm],
    centre [mm], axis [deg]) per pair of the same kind, pairs of another kind or without a
    partner)."""
    moved, unmatched = [], abs(len(old) - len(new))
    for first, second in zip(old, new, strict=False):
        if first[0] != second[0]:
            unmatched += 1
            continue
        cos = abs(float(np.dot(first[_AXIS], second[_AXIS])))
        moved.append((abs(first[_RADIUS] - second[_RADIUS]) * 1e3,
                      float(np.linalg.norm(np.subtract(first[_CENTRE], second[_CENTRE]))) * 1e3,
                      float(np.degrees(np.arccos(min(1.0, cos))))))
    return moved, unmatched


def diff(a_path: Path, b_path: Path) -> int:
    """Print the inputs whose handles differ, and by how much; 1 if any do."""
    a, b = json.loads(a_path.read_text()), json.loads(b_path.read_text())
    same = differ = unmatched = 0
    moved: list[tuple[float, float, float]] = []
    for trial in sorted(set(a) | set(b)):
        if trial not in a or trial not in b:
            print(f'{trial}: only in {a_path if trial in a else b_path}')
            differ += 1
            continue
        for (kind, old), (_, new) in zip(a[trial], b[trial], strict=True):
            if old == new:
                same += 1
            else:
                differ += 1
                print(f'{trial} ({kind}):\n  {a_path.name}: {old}\n  {b_path.name}: {new}')
                pairs, lone = handle_deltas(old, new)
                moved += pairs
                unmatched += lone
    print(f'{same} inputs with the same handles, {differ} different')
    if differ:
        print(f'in those: {len(moved)} handles of the same kind and rank, {unmatched} of '
              'another kind or without a partner')
    if moved:
        table = np.array(moved)
        for name, column in zip(('radius [mm]', 'centre [mm]', 'axis [deg]'), table.T,
                                strict=True):
            print(f'  {name}: median {np.median(column):.2f}, max {column.max():.2f}')
    return 1 if differ else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest='command', required=True)
    take = commands.add_parser('capture')
    take.add_argument('folder', type=Path)
    take.add_argument('--trials', type=int, default=12)
    take.add_argument('--first-seed', type=int, default=0)
    run = commands.add_parser('detect')
    run.add_argument('folder', type=Path)
    run.add_argument('out', type=Path)
    compare = commands.add_parser('diff')
    compare.add_argument('a', type=Path)
    compare.add_argument('b', type=Path)
    args = parser.parse_args(argv)
    if args.command == 'capture':
        capture(args.folder, args.trials, args.first_seed)
        return 0
    if args.command == 'detect':
        detect(args.folder, args.out)
        return 0
    return diff(args.a, args.b)


if __name__ == '__main__':
    sys.exit(main())
