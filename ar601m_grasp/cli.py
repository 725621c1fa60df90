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


def _demo(args: argparse.Namespace) -> int:
    # Until the whole grasp exists, the demo runs what does: the reachable workspace.
    print('ar601m_grasp demo: reachable workspace of the right arm (the grasp demo is to come)')
    args.samples, args.seed, args.frame, args.urdf = 1_000_000, 0, None, None
    args.table_height = TABLE_TOP_Z_M
    return _workspace(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='ar601m-grasp', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)

    demo = sub.add_parser('demo', help='run the demo and write its pictures under --out')
    demo.add_argument('--out', default=str(DEFAULT_OUT), help='output folder [out]')
    demo.set_defaults(run=_demo)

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
