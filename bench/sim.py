"""Benchmark of the simulator: time per rendered Kinect cloud, physics steps per second.

Run: ``.venv/bin/python bench/sim.py [--clouds N] [--seconds S]``. Prints one table. The
cloud rows split a capture into the depth render (PyBullet's TinyRenderer), the noise model
and the back-projection, at the Kinect's 640 x 480 and at a quarter of it; the step rows run
the world with the arm holding still, with the bottle on the table, and with the hand pinching
the bottle (contacts between fingers and object), and the reachable-region build of the bottle.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import numpy as np

from ar601m_grasp.robot.hand_frame import measure_hand_frame
from ar601m_grasp.robot.ik import IkConfig, IkSolver
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.scene import TableConfig
from ar601m_grasp.sim.config import RegionConfig
from ar601m_grasp.sim.kinect import (
    KinectConfig,
    add_noise,
    depth_to_cloud,
    intrinsics,
    render_depth,
)
from ar601m_grasp.sim.objects import object_info
from ar601m_grasp.sim.placement import DEFAULT_POSES
from ar601m_grasp.sim.reachability import grasp_spec, palm_target, reachable_region
from ar601m_grasp.sim.world import SimWorld

PINCH = 0.8  # thumb and index targets [rad], as in test_sim_grasp


def _time(function, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return times


def _row(rows: list[tuple[str, str, str]], what: str, times: list[float], unit: str = 'ms'
         ) -> None:
    scale = 1e3 if unit == 'ms' else 1.0
    rows.append((what, f'{statistics.median(times) * scale:.1f} {unit}',
                 f'{min(times) * scale:.1f} .. {max(times) * scale:.1f} {unit}'))


def bench_clouds(world: SimWorld, repeats: int, rows: list) -> None:
    rng = np.random.default_rng(0)
    T_world_optical = world.camera_pose_world()
    for scale in (1, 2):
        config = KinectConfig()
        config = dataclasses.replace(config, width=config.width // scale,
                                     height=config.height // scale)
        camera = intrinsics(config)
        size = f'{config.width}x{config.height}'
        depth = render_depth(world.client, T_world_optical, config)
        _row(rows, f'render depth {size}', _time(
            lambda c=config: render_depth(world.client, T_world_optical, c), repeats))
        _row(rows, f'noise model {size}', _time(
            lambda c=config, d=depth: add_noise(d, c, rng), repeats))
        _row(rows, f'depth to cloud {size}', _time(
            lambda d=depth, k=camera: depth_to_cloud(d, k), repeats))
        _row(rows, f'whole capture {size}', _time(
            lambda c=config, k=camera: depth_to_cloud(add_noise(render_depth(
                world.client, T_world_optical, c), c, rng), k), repeats))


def bench_steps(world: SimWorld, seconds: float, what: str, rows: list) -> None:
    steps = int(seconds / world.time_step)
    start = time.perf_counter()
    world.step(steps)
    wall = time.perf_counter() - start
    rows.append((f'steps/s: {what}', f'{steps / wall:,.0f} /s',
                 f'real-time factor {steps * world.time_step / wall:.1f}'))


def _pinch_bottle(world: SimWorld) -> None:
    """Teleport the open hand beside the bottle (as test_sim_grasp reaches it) and pinch."""
    model = world.model
    pose = DEFAULT_POSES['bottle']
    spec = grasp_spec(object_info('bottle'))
    T_grasp = np.eye(4)
    T_grasp[:3, :3] = np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    T_grasp[:3, 3] = [pose.x, pose.y, world.scene.table.top_z + spec.point[2]]
    target = palm_target(measure_hand_frame(model), T_grasp)
    q = IkSolver(model, config=IkConfig(time_budget=0.05)).solve_or_raise(target)
    world.reset_robot(q)
    close = model.open_hand()
    close[[model.finger_names.index('thumb'), model.finger_names.index('index')]] = PINCH
    world.command_fingers(close)
    world.run(1.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--clouds', type=int, default=5, help='captures per row')
    parser.add_argument('--seconds', type=float, default=2.0, help='simulated seconds per row')
    args = parser.parse_args()
    rows: list[tuple[str, str, str]] = []
    model = RobotModel()
    with SimWorld(model) as world:
        bench_steps(world, args.seconds, 'arm holding, empty table', rows)
        world.place_object('bottle', DEFAULT_POSES['bottle'])
        bench_steps(world, args.seconds, 'bottle on the table', rows)
        bench_clouds(world, args.clouds, rows)
        _pinch_bottle(world)
        bench_steps(world, args.seconds, 'hand pinching the bottle', rows)
    start = time.perf_counter()
    region = reachable_region(object_info('bottle'), table=TableConfig(), config=RegionConfig())
    rows.append(('reachable region, bottle', f'{time.perf_counter() - start:.2f} s',
                 f'{len(region.cells)} cells, {region.count} reachable, {region.solves} IK'))
    width = max(len(r[0]) for r in rows)
    print(f'{"what":<{width}}  {"median":>12}  range / note')
    print('-' * (width + 40))
    for what, median, note in rows:
        print(f'{what:<{width}}  {median:>12}  {note}')


if __name__ == '__main__':
    main()
