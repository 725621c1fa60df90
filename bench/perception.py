"""Benchmark of detect_handles: time per full Kinect frame, stage by stage, and its growth
with the number of input points. Prints markdown tables.

The scene is synthetic (ar601m_grasp.experiments.synthetic): a table filling the image, a
0.5 l bottle and a juice box on it, seen by the URDF's head Kinect (640 x 480, organised,
NaN where there is no return, Nguyen et al. depth noise). One core: BLAS and OpenMP threads
are limited to 1 before numpy loads. Times are medians over the runs after a warm-up, of the
calling thread's CPU time (time.thread_time: other jobs on a shared machine stretch the wall
clock, which is given beside it). The process keeps freed memory for the next frame as the
handle_detector node does (perception.allocator; --default-allocator: glibc's defaults).

    .venv/bin/python bench/perception.py [--runs 11] [--profile 25 [--scans ...]]
        [--default-allocator]
        [--against ../main [--scans learn33 learn38]]

--profile N [--scans learn33 ...]: instead of the tables, cProfile the frame's runs (or the
real tuning scans') on the thread's CPU clock (time.thread_time, so that waiting for a core
on a shared machine does not count) and print the N functions with the most CPU time of
their own, totals over the runs.
--against CHECKOUT [--scans learn33 ...]: instead of the tables, the detector of another
checkout (its ar601m_grasp copied under another name) and this one called alternately on the
frame (and on the real tuning scans named) in one process, median CPU time of each and
whether their handles agree, then each stage's median CPU time of both: both see the same
contention, so their ratio holds on a busy machine where the absolute times do not.
"""

from __future__ import annotations

import argparse
import os

for _variable in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_variable] = '1'

import cProfile  # noqa: E402
import io  # noqa: E402
import math  # noqa: E402
import pstats  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from functools import partial  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from ar601m_grasp.experiments import synthetic  # noqa: E402
from ar601m_grasp.perception import HandleDetectorConfig, detect_handles  # noqa: E402
from ar601m_grasp.perception.allocator import retain_freed_memory  # noqa: E402
from ar601m_grasp.perception.sensor import KINECT_HEIGHT_PX, KINECT_WIDTH_PX  # noqa: E402

STAGES = ('crop', 'table', 'voxel', 'cluster', 'quadric1', 'quadric2', 'clearance', 'align',
          'refine', 'box', 'retry')
# The points each stage starts from, as detect_handles counts them.
STAGE_POINTS = {'crop': 'n_input', 'table': 'n_cropped', 'voxel': 'n_objects',
                'cluster': 'n_voxels', 'quadric1': 'n_samples', 'quadric2': 'n_curved',
                'clearance': 'n_shells', 'align': 'n_clear', 'refine': 'n_clear',
                'box': 'n_clusters', 'retry': 'n_clusters'}
SIZES = (50_000, 100_000, 200_000, 300_000)  # input points for the scaling table
WARMUP = 2
KINECT_FRAME_S = 1 / 30  # [s] the Kinect v1's 30 Hz


def scene() -> synthetic.TabletopScene:
    """A bottle (r 0.0325, 0.205 m) and a juice box (0.063 x 0.040 x 0.105) on a table
    that fills most of the image; beyond its far edge the Kinect gets no return (NaN)."""
    x, y = synthetic.DEFAULT_OBJECT_XY
    bottle = synthetic.upright_cylinder((x, y), 0.0325, 0.205)
    juice = synthetic.upright_box((x + 0.04, y - 0.15), (0.063, 0.040, 0.105), 0.4)
    return synthetic.TabletopScene(objects=(bottle, juice), table_center_xy=(0.45, -0.1),
                                   table_size_xy=(0.7, 2.0))


def camera_for(points: int) -> synthetic.DepthCamera:
    """A Kinect with the same field of view and about this many pixels."""
    scale = math.sqrt(points / (KINECT_WIDTH_PX * KINECT_HEIGHT_PX))
    return synthetic.DepthCamera(width=round(KINECT_WIDTH_PX * scale),
                                 height=round(KINECT_HEIGHT_PX * scale))


def measure(cloud: np.ndarray, config: HandleDetectorConfig, runs: int):
    """Median stage times [s] (wall '<stage>_s', CPU '<stage>_cpu_s'), the counts and the
    handles."""
    records = []
    handles = []
    for run in range(WARMUP + runs):
        timings: dict = {}
        handles = detect_handles(cloud, config, timings=timings)
        if run >= WARMUP:
            records.append(timings)
    medians = {key: float(np.median([r[key] for r in records]))
               for key in records[0] if key.endswith('_s')}
    counts = {key: value for key, value in records[0].items() if key.startswith('n_')}
    return medians, counts, handles


def profile(frames: list[tuple[str, np.ndarray, np.ndarray | None]],
            config: HandleDetectorConfig, runs: int, top: int) -> str:
    """The top functions by own CPU time (cProfile on time.thread_time) over runs passes
    over the frames (name, cloud, viewpoint or None) after the warm-up, as pstats prints
    them; times there are totals over the runs and frames."""
    for _ in range(WARMUP):
        for _, cloud, viewpoint in frames:
            detect_handles(cloud, config, viewpoint=viewpoint)
    profiler = cProfile.Profile(time.thread_time)
    profiler.enable()
    for _ in range(runs):
        for _, cloud, viewpoint in frames:
            detect_handles(cloud, config, viewpoint=viewpoint)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats('tottime').print_stats(top)
    return out.getvalue()


OTHER_PACKAGE = 'ar601m_grasp_other'  # the --against checkout's package, renamed


def import_other(checkout: Path, into: Path):
    """The other checkout's ar601m_grasp.perception, copied into a folder as OTHER_PACKAGE
    (its imports renamed), so that both versions load in one process."""
    source = checkout / 'ar601m_grasp'
    if not (source / 'perception' / 'detector.py').is_file():
        raise SystemExit(f'--against {checkout}: no ar601m_grasp/perception/detector.py '
                         'there; give the root of a checkout of this project')
    target = into / OTHER_PACKAGE
    shutil.copytree(source, target, ignore=shutil.ignore_patterns('__pycache__'))
    for path in target.rglob('*.py'):
        path.write_text(re.sub(r'\bar601m_grasp\b', OTHER_PACKAGE, path.read_text()))
    sys.path.insert(0, str(into))
    import importlib

    return importlib.import_module(f'{OTHER_PACKAGE}.perception')


DIGITS = 6  # handles compared to 1e-6 (m, rad, score), as bench_clouds.py does


def _rounded(handles) -> list:
    return [(h.kind, h.cluster_id, round(h.score, DIGITS), *np.round(h.center, DIGITS).tolist(),
             *np.round(h.axis, DIGITS).tolist(), round(h.radius, DIGITS),
             round(h.extent, DIGITS)) for h in handles]


def compare(frames: list[tuple[str, np.ndarray, np.ndarray | None]], checkout: Path,
            runs: int) -> list[tuple[str, dict, dict, bool]]:
    """Per frame (name, cloud, viewpoint or None): the median CPU times [s] of the other
    checkout's detector and this one's over runs alternate calls after the warm-up, each
    as {stage: seconds} with 'total' (the stages as detect_handles times them), and
    whether the two gave the same handles."""
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        other = import_other(checkout, Path(folder))
        for name, cloud, viewpoint in frames:
            calls = (partial(other.detect_handles, cloud, other.HandleDetectorConfig(),
                             viewpoint=viewpoint),
                     partial(detect_handles, cloud, HandleDetectorConfig(), viewpoint=viewpoint))
            found = [call() for call in calls]
            for _ in range(WARMUP - 1):
                for call in calls:
                    call()
            records: tuple[list[dict], list[dict]] = ([], [])
            for _ in range(runs):
                for kept, call in zip(records, calls, strict=True):
                    timings: dict = {}
                    call(timings=timings)
                    kept.append(timings)
            medians = [{stage: statistics.median(r.get(f'{stage}_cpu_s', 0.0) for r in kept)
                        for stage in (*STAGES, 'total')} for kept in records]
            rows.append((name, medians[0], medians[1], _rounded(found[0]) == _rounded(found[1])))
    return rows


def print_comparison(rows: list[tuple[str, dict, dict, bool]], checkout: Path) -> None:
    """The totals of compare() with their ratio, then each stage of both, in markdown."""
    print(f'| frame | {checkout} | this checkout | ratio | same handles |')
    print('|---|---:|---:|---:|---|')
    for name, other, this, same in rows:
        print(f'| {name} | {1e3 * other["total"]:.1f} | {1e3 * this["total"]:.1f} | '
              f'{this["total"] / other["total"]:.3f} | {"yes" if same else "NO"} |')
    print()
    print(f'Stage CPU [ms], {checkout} / this checkout:')
    print()
    print('| frame | ' + ' | '.join(STAGES) + ' |')
    print('|---|' + '---:|' * len(STAGES))
    for name, other, this, _ in rows:
        print(f'| {name} | ' + ' | '.join(f'{1e3 * other[s]:.1f} / {1e3 * this[s]:.1f}'
                                          for s in STAGES) + ' |')


def real_frames(names: list[str]) -> list[tuple[str, np.ndarray, np.ndarray | None]]:
    """The named tuning scans levelled as bench/real_scans.py does, with their cameras."""
    import real_scans

    unknown = sorted(set(names) - set(real_scans.TUNING))
    if unknown:
        raise SystemExit(f'--scans {" ".join(unknown)}: valid are the tuning scans '
                         f'{", ".join(real_scans.TUNING)} (the held-out ones are for '
                         'bench/real_scans.py --set held-out only)')
    config = HandleDetectorConfig()
    frames = []
    for name in names:
        scan = real_scans.load(name, real_scans.DATA_DIR, config)
        frames.append((name, scan.cloud_base, scan.camera_base))
    return frames


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=11, help='timed runs per measurement')
    parser.add_argument('--seed', type=int, default=0, help='noise seed of the scene')
    parser.add_argument('--profile', type=int, default=None, metavar='N',
                        help='print the N functions with the most own CPU time instead')
    parser.add_argument('--against', type=Path, default=None, metavar='CHECKOUT',
                        help="compare this checkout's CPU time per frame with another's")
    parser.add_argument('--default-allocator', action='store_true',
                        help="glibc's default malloc settings instead of the node's "
                        '(retain_freed_memory)')
    parser.add_argument('--scans', nargs='+', metavar='NAME',
                        help='with --against: the real tuning scans to compare on too; with '
                        '--profile: these scans instead of the synthetic frame (learn33 ... '
                        'learn40, levelled as bench/real_scans.py does)')
    args = parser.parse_args(argv)
    if args.scans and args.against is None and args.profile is None:
        parser.error('--scans goes with --against CHECKOUT (a comparison) or --profile N')
    if args.runs < 1 or (args.profile is not None and args.profile < 1):
        parser.error(f'--runs and --profile take a count >= 1, got {args.runs} and '
                     f'{args.profile}')
    allocator = 'default' if args.default_allocator or not retain_freed_memory() else 'retained'
    config = HandleDetectorConfig()
    frame = synthetic.render_scene(scene(), seed=args.seed).points
    if args.profile is not None:
        frames = [('synthetic', frame, None)] if not args.scans else real_frames(args.scans)
        print(f'cProfile of {args.runs} x {", ".join(name for name, _, _ in frames)} (CPU '
              f'clock; totals over the runs), load average {os.getloadavg()[0]:.1f}:')
        print(profile(frames, config, args.runs, args.profile))
        return
    if args.against is not None:
        load = os.getloadavg()[0]
        frames = [('synthetic', frame, None), *real_frames(args.scans or [])]
        print(f'CPU per frame [ms], median of {args.runs} alternate calls, '
              f'{allocator} allocator:')
        print()
        print_comparison(compare(frames, args.against, args.runs), args.against)
        print(f'\nload average {load:.1f} -> {os.getloadavg()[0]:.1f}')
        return
    medians, counts, handles = measure(frame, config, args.runs)

    print(f'## detect_handles on one 640 x 480 frame (median of {args.runs} runs, 1 thread, '
          f'{allocator} allocator)')
    print()
    print('| stage | points in | CPU [ms] | wall [ms] |')
    print('|---|---:|---:|---:|')
    for stage in STAGES:
        print(f'| {stage} | {counts[STAGE_POINTS[stage]]:,} | '
              f'{1e3 * medians.get(f"{stage}_cpu_s", 0.0):.1f} | '
              f'{1e3 * medians.get(f"{stage}_s", 0.0):.1f} |')
    print(f'| **total** | {counts["n_input"]:,} | **{1e3 * medians["total_cpu_s"]:.1f}** | '
          f'{1e3 * medians["total_s"]:.1f} |')
    print()
    print(f'CPU {medians["total_cpu_s"] / KINECT_FRAME_S:.2f} x the Kinect\'s frame period '
          f'({1e3 * KINECT_FRAME_S:.0f} ms); load average {os.getloadavg()[0]:.1f} on '
          f'{os.cpu_count()} cores')
    print()
    print('Found: ' + '; '.join(
        f'{h.kind} r={1e3 * h.radius:.1f} mm extent={1e3 * h.extent:.0f} mm '
        f'score={h.score:.2f}' for h in handles))
    print()
    print(f'## Growth with the input size (median of {args.runs} runs)')
    print()
    print('| input points | image | with a return | object points | CPU [ms] | wall [ms] |')
    print('|---:|---|---:|---:|---:|---:|')
    for size in SIZES:
        camera = camera_for(size)
        cloud = synthetic.render_scene(scene(), camera=camera, seed=args.seed).points
        medians, counts, _ = measure(cloud, config, args.runs)
        finite = int(np.isfinite(cloud).all(axis=2).sum())
        print(f'| {counts["n_input"]:,} | {camera.width} x {camera.height} | {finite:,} | '
              f'{counts["n_objects"]:,} | {1e3 * medians["total_cpu_s"]:.1f} | '
              f'{1e3 * medians["total_s"]:.1f} |')


if __name__ == '__main__':
    main()
