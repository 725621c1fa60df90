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


def load_cloud_file(path: Path, *, max_points: int | None = None) -> np.ndarray:
    """x, y, z [m] of a .npy, .pcd or .ply file (perception.files, imported when needed)."""
    from ar601m_grasp.perception.files import MAX_FILE_POINTS
    from ar601m_grasp.perception.files import load_cloud_file as load

    return load(path, max_points=MAX_FILE_POINTS if max_points is None else max_points)


class _StdoutToStderr:
    """While active, what libraries print on fd 1 (open3d writes its warnings there) goes to
    stderr, so that --json leaves nothing but the JSON on stdout."""

    def __init__(self, active: bool) -> None:
        self.active = active
        self.saved: int | None = None

    def __enter__(self) -> None:
        if self.active:
            import os

            sys.stdout.flush()
            self.saved = os.dup(1)
            os.dup2(2, 1)

    def __exit__(self, *exc_info) -> None:
        if self.saved is not None:
            import os

            sys.stdout.flush()
            os.dup2(self.saved, 1)
            os.close(self.saved)
            self.saved = None


def _rounded(values, digits: int = 5) -> list:
    return np.round(np.asarray(values, dtype=float), digits).tolist()


def _handle_row(handle) -> dict:
    """Every field of a Handle but its shells (their count), JSON-ready, lengths [m]."""
    span = None if handle.object_span is None else _rounded(handle.object_span)
    return {
        'kind': handle.kind, 'center': _rounded(handle.center), 'axis': _rounded(handle.axis),
        'radius': round(float(handle.radius), 5), 'extent': round(float(handle.extent), 5),
        'object_span': span, 'num_points': int(handle.num_points),
        'box_size': None if handle.box_size is None else _rounded(handle.box_size),
        'box_rotation': None if handle.box_rotation is None else _rounded(handle.box_rotation),
        'object_parts': [{'center': _rounded(part.center), 'rotation': _rounded(part.rotation),
                          'size': _rounded(part.size)} for part in handle.object_parts],
        'score': round(float(handle.score), 4), 'cluster_id': int(handle.cluster_id),
        'num_shells': len(handle.shells),
    }


def _detect(args: argparse.Namespace) -> int:
    import json

    from ar601m_grasp.errors import PerceptionError
    from ar601m_grasp.perception import HandleDetectorConfig
    from ar601m_grasp.perception.frames import (
        camera_pose_argument,
        detect_in_frame,
        pose_from_transform,
        stage_counts,
    )

    if args.config:
        from ar601m_grasp.ros.parameter_schema import load_yaml_config

        config = load_yaml_config(Path(args.config), 'handle_detector', HandleDetectorConfig)
    else:
        config = HandleDetectorConfig()
    T_base_camera = None if args.camera_pose is None else camera_pose_argument(args.camera_pose)
    if args.frame == 'camera' and T_base_camera is None and not args.level_on_table:
        raise InvalidInputError('--frame camera needs the camera pose: --camera-pose x y z qx '
                                'qy qz qw or --level-on-table')
    with _StdoutToStderr(args.json):
        started = time.perf_counter()
        points = load_cloud_file(Path(args.cloud), max_points=args.max_file_points)
        read_s = time.perf_counter() - started
        try:
            found = detect_in_frame(points, config, T_base_camera=T_base_camera,
                                    level=args.level_on_table, frame=args.frame)
        except PerceptionError as exc:
            raise InvalidInputError(f'{args.cloud}: {exc}') from exc
    count = points.size // 3
    source = ('levelled' if found.levelling is not None else
              'given' if T_base_camera is not None else 'identity (the cloud is in base_link)')
    position, quaternion = pose_from_transform(found.T_base_cloud)
    rows = [_handle_row(h) for h in found.handles]
    seconds = float(found.timings.get('total_s', 0.0))
    if args.json:
        levelling = found.levelling
        print(json.dumps({
            'cloud': args.cloud, 'points': count, 'shape': list(points.shape),
            'frame': found.frame,
            'camera_pose': {'source': source, 'position': _rounded(position),
                            'quaternion_xyzw': _rounded(quaternion, 6)},
            'levelling': None if levelling is None else {
                'normal_camera': _rounded(levelling.normal_camera, 6),
                'inliers': levelling.inliers, 'scored': levelling.scored,
                'objects_median': _rounded(levelling.objects_median),
                'message': levelling.describe()},
            'handles': rows, 'stages': stage_counts(found.timings),
            'empty': None if found.handles else {'stage': found.empty_stage,
                                                 'reason': found.empty_reason},
            'seconds': round(seconds, 4), 'read_seconds': round(read_s, 4)}))
        return 0 if rows else 1
    if found.levelling is not None:
        print(found.levelling.describe())
    print(f'{len(rows)} handle(s) in {args.cloud} ({count:,} points, read {read_s * 1e3:.0f} '
          f'ms, detected {seconds * 1e3:.0f} ms), {found.frame} frame:')
    for i, row in enumerate(rows):
        span = row['object_span']
        print(f'  {i}: {row["kind"]:8s} centre {row["center"]} axis {row["axis"]} '
              f'radius {row["radius"] * 1e3:.1f} mm extent {row["extent"] * 1e3:.0f} mm '
              + ('' if span is None else
                 f'object span [{span[0] * 1e3:.0f}, {span[1] * 1e3:.0f}] mm ')
              + f'points {row["num_points"]} score {row["score"]:.2f}'
              + ('' if row['box_size'] is None else
                 f' box {np.round(np.array(row["box_size"]) * 1e3).astype(int).tolist()} mm'))
    if not rows:
        print(f'  nothing after stage {found.empty_stage}: {found.empty_reason}')
        print('  left after each stage: ' + ', '.join(
            f'{key[2:]} {value:,}' for key, value in stage_counts(found.timings).items()))
    return 0 if rows else 1


def _open_trial_recording(args: argparse.Namespace):
    """The MCAP recording of ``trial --record`` (ros.recording), created now so that a bad
    path fails before the grasp; None without --record."""
    if args.record is None:
        return None
    from ar601m_grasp.ros.recording import GraspRecording

    return GraspRecording(Path(args.record), metadata={
        'command': 'trial', 'object': str(args.object), 'clock': 'simulated time'})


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
    recording = _open_trial_recording(args)
    try:
        recorder = None
        if recording is not None:
            from ar601m_grasp.experiments.trial_recording import TrialRecorder

            recorder = TrialRecorder(recording)
        result = run_trial(args.object, pose=pose, seed=args.seed, noise_seed=args.noise_seed,
                           graspable=args.graspable_poses, recorder=recorder)
    except ObjectUrdfError as exc:
        raise InvalidInputError(str(exc)) from exc
    finally:
        if recording is not None:
            recording.close()
    if recording is not None:  # stderr with --json: stdout holds the JSON alone
        print(f'  {recording.summary()}', file=sys.stderr if args.json else sys.stdout)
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
    from ar601m_grasp.sim.objects import NOVEL_OBJECT_NAMES, OBJECT_NAMES

    sets = {'paper': OBJECT_NAMES, 'novel': NOVEL_OBJECT_NAMES}
    objects = [item for name in args.objects.split(',') if name.strip()
               for item in sets.get(name.strip(), (name.strip(),))]

    def progress(record: BenchRecord, done: int, total: int) -> None:
        print(progress_line(record, done, total), file=sys.stderr, flush=True)

    report = run_bench(objects, args.trials, args.jobs, first_seed=args.first_seed,
                       graspable=args.graspable_poses,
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

    return run_demo(object_name=args.object, out=Path(args.out), gui=args.gui,
                    record=None if args.record is None else Path(args.record))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='ar601m-grasp', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)

    demo = sub.add_parser('demo', help='run the demo and write its pictures under --out')
    demo.add_argument('--out', default=str(DEFAULT_OUT), help='output folder [out]')
    demo.add_argument('--object', default='bottle',
                      help='one of the five objects, or an object URDF [bottle]')
    demo.add_argument('--gui', action='store_true',
                      help='open the PyBullet window and run in real time (needs a display)')
    demo.add_argument('--record', default=None, metavar='FILE.mcap',
                      help="record the graph's cloud, handles, markers, joint_states, tf, "
                           'tf_static, robot_description and the planned trajectory into an '
                           'MCAP file (Foxglove plays it back)')
    demo.set_defaults(run=_demo)

    detect = sub.add_parser('detect', help='find handles in a point cloud file [m]')
    detect.add_argument('cloud', help='a .pcd (ascii, binary, binary_compressed), .ply (ascii, '
                                      'binary) or .npy (N x 3, H x W x 3) cloud [m], in '
                                      'base_link unless a camera pose or levelling is given')
    detect.add_argument('--json', action='store_true', help='machine-readable output')
    detect.add_argument('--config', default=None,
                        help='a handle_detector parameter file [the defaults]')
    pose = detect.add_mutually_exclusive_group()
    pose.add_argument('--camera-pose', type=float, nargs=7, default=None,
                      metavar=('X', 'Y', 'Z', 'QX', 'QY', 'QZ', 'QW'),
                      help="the cloud is in a camera's frame: its pose in base_link, position "
                           '[m] and unit quaternion in the order x, y, z, w')
    pose.add_argument('--level-on-table', action='store_true',
                      help="the cloud is in a camera's frame: estimate its pose from the "
                           'dominant plane (the table: its normal +z, its top at z = '
                           f'{TABLE_TOP_Z_M} m, x the view direction, objects mid-workspace)')
    detect.add_argument('--frame', choices=('base_link', 'camera'), default='base_link',
                        help='the frame of the handles printed [base_link]')
    detect.add_argument('--max-file-points', type=int, default=None, metavar='N',
                        help='refuse a file declaring more points, before reading it '
                             '[perception.files.MAX_FILE_POINTS]')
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
    trial.add_argument('--graspable-poses', action='store_true',
                       help='draw again where our own grasp search finds no grasp (the figure '
                            'is then conditional on it; default: the raw draw, and no grasp '
                            'found is a failure)')
    trial.add_argument('--record', default=None, metavar='FILE.mcap',
                       help='record the trial as the ROS graph would publish it (cloud, '
                            'handles, markers, joint_states and tf through the motions, '
                            'tf_static, robot_description, planned trajectory; simulated time) '
                            'into an MCAP file')
    trial.set_defaults(run=_trial)

    bench = sub.add_parser('bench', help='seeded grasp trials of each object, in parallel: '
                                         'success rates, failures and times per stage')
    bench.add_argument('--trials', type=int, default=20, help='trials per object [20]')
    bench.add_argument('--jobs', type=int, default=None,
                       help='worker processes [the number of CPUs]')
    bench.add_argument('--objects', default='paper',
                       help="comma-separated object names or URDFs; 'paper' is the paper's "
                            "five, 'novel' the novel set [paper]")
    bench.add_argument('--first-seed', type=int, default=0,
                       help='trial i uses pose and noise seed FIRST_SEED + i [0]')
    bench.add_argument('--json', action='store_true', help='machine-readable output')
    bench.add_argument('--graspable-poses', action='store_true',
                       help='draw again where our own grasp search finds no grasp (labelled '
                            'as such; default: the raw draws, no grasp found a failure)')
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
        _failure(args, 'error', exc)
        return 2
    except GraspError as exc:
        _failure(args, 'failed', exc)
        return 1


def _failure(args: argparse.Namespace, kind: str, exc: Exception) -> None:
    """The one line on stderr and, with --json, one JSON object on stdout too: a caller that
    parses stdout always gets one."""
    print(f'{kind}: {exc}', file=sys.stderr)
    if getattr(args, 'json', False):
        import json

        print(json.dumps({'success': False, 'failed_stage': None, 'error': kind,
                          'message': str(exc)}))


if __name__ == '__main__':
    sys.exit(main())
