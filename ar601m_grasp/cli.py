"""The command line: ``ar601m-grasp <command>``. Commands parse and print; the work is in the core.

Exit status: 0 success, 1 the task ran and failed, 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from ar601m_grasp.errors import GraspError, InvalidInputError
from ar601m_grasp.scene import TABLE_TOP_Z_M
from ar601m_grasp.sim.objects import OBJECT_NAMES

DEFAULT_OUT = Path('out')


def _workspace(args: argparse.Namespace) -> int:
    from ar601m_grasp.robot.model import RobotModel
    from ar601m_grasp.robot.workspace import plot_workspace, sample_workspace, summarise, write_ply

    model = RobotModel(args.urdf)
    frame = args.frame or model.palm_frame
    started = time.perf_counter()
    points = sample_workspace(model, samples=args.samples, rng=np.random.default_rng(args.seed),
                              frame=frame)
    summary = summarise(points, frame=frame, seconds=time.perf_counter() - started)
    out = Path(args.out) / 'workspace'
    out.mkdir(parents=True, exist_ok=True)
    write_ply(out / 'workspace.ply', points)
    rest = np.clip(np.zeros(model.n_arm), model.arm_lower, model.arm_upper)
    shoulder_xyz = model.forward_kinematics(rest, frame=model.arm_joint_names[0])[:3, 3]
    plot_workspace(out / 'workspace.png', points, summary, shoulder=shoulder_xyz,
                   table_height=args.table_height)
    for line in summary.lines():
        print(line)
    print(f'  wrote {out / "workspace.ply"} and {out / "workspace.png"}')
    return 0


def load_cloud_file(path: Path) -> np.ndarray:
    """Points (N, 3) [m] from a PCD or PLY file (open3d) or a .npy array (N, 3) or (H, W, 3).

    Raises:
        InvalidInputError: the file is missing, of another kind, or not a cloud of x, y, z.
    """
    if not path.is_file():
        raise InvalidInputError(f'cloud file not found: {path}')
    suffix = path.suffix.lower()
    if suffix == '.npy':
        try:
            points = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise InvalidInputError(f'{path}: not a numpy array file ({exc})') from exc
        if points.ndim not in (2, 3) or points.shape[-1] != 3 or \
                not np.issubdtype(points.dtype, np.number):
            raise InvalidInputError(f'{path}: need an (N, 3) or (H, W, 3) array of x, y, z in '
                                    f'metres, got shape {points.shape} of {points.dtype}')
        return points.reshape(-1, 3).astype(np.float64)
    if suffix in ('.pcd', '.ply'):
        import open3d as o3d

        cloud = o3d.io.read_point_cloud(path, format='auto', remove_nan_points=False,
                                        remove_infinite_points=False)
        points = np.asarray(cloud.points, dtype=np.float64)
        if len(points) == 0:
            raise InvalidInputError(f'{path}: no points could be read (a {suffix} point cloud '
                                    'with x, y, z fields is needed)')
        return points
    raise InvalidInputError(f'{path}: unknown cloud format {suffix!r}; valid: .pcd, .ply, .npy')


def _detect(args: argparse.Namespace) -> int:
    import json

    from ar601m_grasp.errors import PerceptionError
    from ar601m_grasp.perception import HandleDetectorConfig, detect_handles
    from ar601m_grasp.ros.parameter_schema import load_yaml_config

    config = (load_yaml_config(Path(args.config), 'handle_detector', HandleDetectorConfig)
              if args.config else HandleDetectorConfig())
    points = load_cloud_file(Path(args.cloud))
    timings: dict = {}
    try:
        handles = detect_handles(points, config, timings=timings)
    except PerceptionError as exc:
        raise InvalidInputError(f'{args.cloud}: {exc}') from exc
    rows = [{'kind': h.kind, 'center': np.round(h.center, 5).tolist(),
             'axis': np.round(h.axis, 5).tolist(), 'radius': round(float(h.radius), 5),
             'extent': round(float(h.extent), 5), 'score': round(float(h.score), 4)}
            for h in handles]
    if args.json:
        print(json.dumps({'cloud': args.cloud, 'points': len(points), 'handles': rows,
                          'seconds': round(timings.get('total_s', 0.0), 4)}))
    else:
        print(f'{len(handles)} handle(s) in {args.cloud} ({len(points):,} points, '
              f'{timings.get("total_s", 0.0) * 1e3:.0f} ms), base_link frame:')
        for i, row in enumerate(rows):
            print(f'  {i}: {row["kind"]:8s} centre {row["center"]} axis {row["axis"]} '
                  f'radius {row["radius"] * 1e3:.1f} mm extent {row["extent"] * 1e3:.0f} mm '
                  f'score {row["score"]:.2f}')
    return 0 if handles else 1


def _trial(args: argparse.Namespace) -> int:
    import json

    from ar601m_grasp.experiments.trial import run_trial
    from ar601m_grasp.sim.objects import ObjectUrdfError
    from ar601m_grasp.sim.placement import TablePose

    given = [name for name in ('x', 'y', 'yaw') if getattr(args, name) is not None]
    if given and args.seed is not None:
        raise InvalidInputError('give either a pose (--x --y [--yaw]) or --seed, not both')
    if given and (args.x is None or args.y is None):
        raise InvalidInputError('a pose needs both --x and --y [m] (--yaw is optional, 0 rad)')
    pose = TablePose(args.x, args.y, args.yaw or 0.0) if given else None
    try:
        result = run_trial(args.object, pose=pose, seed=args.seed, noise_seed=args.noise_seed,
                           graspable=not args.region_poses)
    except ObjectUrdfError as exc:
        raise InvalidInputError(str(exc)) from exc
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        verdict = 'SUCCESS' if result.success else f'FAILED at {result.failed_stage}'
        print(f'{verdict}: {result.object_source} at {result.to_dict()["pose"]}: '
              f'{result.message}')
        print('  stage times: ' + ', '.join(f'{k} {v * 1e3:.0f} ms'
                                            for k, v in result.stage_times.items()))
    return 0 if result.success else 1


def _bench(args: argparse.Namespace) -> int:
    import json

    from ar601m_grasp.experiments.bench import BenchRecord, progress_line, run_bench

    if args.min_success is not None and not 0.0 <= args.min_success <= 1.0:
        raise InvalidInputError(f'--min-success must be a fraction in [0, 1] (0.8 = 80 %), '
                                f'got {args.min_success}')
    objects = [name.strip() for name in args.objects.split(',') if name.strip()]

    def progress(record: BenchRecord, done: int, total: int) -> None:
        print(progress_line(record, done, total), file=sys.stderr, flush=True)

    report = run_bench(objects, args.trials, args.jobs, first_seed=args.first_seed,
                       graspable=not args.region_poses,
                       progress=progress)
    print(json.dumps(report.to_dict()) if args.json else report.markdown())
    if args.min_success is None:
        return 0
    low = [row for row in report.rows()[:-1] if row.success_rate < args.min_success]
    for row in low:
        print(f'{row.object}: success {row.success_rate:.0%} < --min-success '
              f'{args.min_success:.0%}', file=sys.stderr)
    return 1 if low else 0


def _demo(args: argparse.Namespace) -> int:
    from ar601m_grasp.demo import run_demo

    return run_demo(object_name=args.object, out=Path(args.out), gui=args.gui)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='ar601m-grasp', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)

    demo = sub.add_parser('demo', help='run the demo and write its pictures under --out')
    demo.add_argument('--out', default=str(DEFAULT_OUT), help='output folder [out]')
    demo.add_argument('--object', default='bottle',
                      help='one of the five objects, or an object URDF [bottle]')
    demo.add_argument('--gui', action='store_true',
                      help='open the PyBullet window and run in real time (needs a display)')
    demo.set_defaults(run=_demo)

    detect = sub.add_parser('detect', help='find handles in a point cloud file (base_link, m)')
    detect.add_argument('cloud', help='a .pcd, .ply or .npy (N x 3) cloud in base_link [m]')
    detect.add_argument('--json', action='store_true', help='machine-readable output')
    detect.add_argument('--config', default=None,
                        help='a handle_detector parameter file [the defaults]')
    detect.set_defaults(run=_detect)

    trial = sub.add_parser('trial', help='one grasp in simulation: detect, plan, close, lift')
    trial.add_argument('--object', required=True,
                       help='a shipped object name (bottle, vitamin_box, juice_box, cup, ladle) '
                            'or the path of an object URDF')
    trial.add_argument('--x', type=float, default=None, help='object x in base_link [m]')
    trial.add_argument('--y', type=float, default=None, help='object y in base_link [m]')
    trial.add_argument('--yaw', type=float, default=None, help='object yaw about z [rad]')
    trial.add_argument('--seed', type=int, default=None,
                       help='a random reachable pose from this seed [the default pose]')
    trial.add_argument('--noise-seed', type=int, default=0, help="the Kinect noise's seed")
    trial.add_argument('--json', action='store_true', help='machine-readable output')
    trial.add_argument('--region-poses', action='store_true',
                       help="take the reachable region's random draws as they are, without "
                            'checking that a grasp pose exists there (pipeline.poses)')
    trial.set_defaults(run=_trial)

    bench = sub.add_parser('bench', help='seeded grasp trials of each object, in parallel: '
                                         'success rates, failures and times per stage')
    bench.add_argument('--trials', type=int, default=20, help='trials per object [20]')
    bench.add_argument('--jobs', type=int, default=None,
                       help='worker processes [the number of CPUs]')
    bench.add_argument('--objects', default=','.join(OBJECT_NAMES),
                       help='comma-separated object names or URDFs [all five]')
    bench.add_argument('--first-seed', type=int, default=0,
                       help='trial i uses pose and noise seed FIRST_SEED + i [0]')
    bench.add_argument('--json', action='store_true', help='machine-readable output')
    bench.add_argument('--region-poses', action='store_true',
                       help="take the reachable region's random draws as they are, without "
                            'checking that a grasp pose exists there (pipeline.poses)')
    bench.add_argument('--min-success', type=float, default=None, metavar='RATE',
                       help='exit 1 if an object succeeds in fewer than this fraction of '
                            'its trials (e.g. 0.8)')
    bench.set_defaults(run=_bench)

    workspace = sub.add_parser('workspace', help="sample the arm's reachable workspace")
    workspace.add_argument('--samples', type=int, default=1_000_000)
    workspace.add_argument('--seed', type=int, default=0)
    workspace.add_argument('--frame', default=None, help='frame to sample [the palm]')
    workspace.add_argument('--urdf', default=None, help='robot URDF [the shipped AR-601M]')
    workspace.add_argument('--table-height', type=float, default=TABLE_TOP_Z_M,
                           help='table top z in base_link, drawn in the plot [m]')
    workspace.add_argument('--out', default=str(DEFAULT_OUT), help='output folder [out]')
    workspace.set_defaults(run=_workspace)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except InvalidInputError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except GraspError as exc:
        print(f'failed: {exc}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
