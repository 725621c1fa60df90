#!/usr/bin/env python3
"""Benchmark the arm planner on seeded table-top reach problems.

Run: python bench/planning.py [--problems 100] [--seed 0] [--timeout 1.0]. Each problem puts a
handle at a random (seeded) place on the reachable part of the table: a lying handle (the
ladle's, 18 mm thick) taken from above at a random azimuth, or a standing one (24 mm) taken
from the side. A problem counts as reachable when, for some of a few hand orientations, the
grasp, the pre-grasp (6 cm back) and the lifted pose (10 cm up) have collision-free IK
solutions (budget 10 ms each); draws without one are redrawn (and counted). Every plan starts
from the arm hanging beside the table and ends with the lift. The grasp pose's IK solution
found in the draw is the plan's IK seed, as the pipeline passes its hand target's collision-
free solution (``--no-seeds``: the planner solves the goals from scratch).

Printed as markdown: success rate at the timeout, median and 95th percentile planning time
(wall time of the whole plan_to_pose: IK goals, RRTConnect, shortcutting, straight approach
and lift, smoothing and TOPP-RA; and the CPU time, which is what a plan costs when the
machine is shared), the stages' medians, and collision checks per second (the raw checker on
random states, and as used while planning).

``--baseline ROOT`` compares with the code of another checkout (e.g. a worktree of the
commit before a change): the problems are drawn once (with this checkout's code), then two
worker processes, one importing ``ar601m_grasp`` from ROOT and one from this checkout, plan
them alternately, problem by problem, so that both see the same machine load; one table
gives both columns and their ratio.

``--learn-via-points K1,K2 --seed 1,2`` learns the planner's transit via points
(``planner.VIA_POINTS``) on the problems of the seeds given (tuning seeds, not the reported
seed 0) and prints them: each plan is made without via points; then K1 via points, each the one
under which the most problems left have both straight edges (from the start, to the goal) free
and a transit no slower than ``VIA_DURATION_RATIO`` times RRTConnect's (greedy cover: the best of
the plans' waypoints, then ``VIA_SEARCH_STEPS`` random steps kept where they cover more); then
K2 more by free edges alone, for the problems still left (fewer where one would cover none).
The plans it learns from are made under time budgets, so a busy machine can change a few of
them and with them the later picks: two runs at load 16-27 gave the same first via point.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pickle
import pstats
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent
# A worker imports the package of the checkout it is given (--worker ROOT, or --code ROOT for a
# profile of another checkout), else this one's.
_CODE_FLAG = next((flag for flag in ('--worker', '--code') if flag in sys.argv), None)
CODE = Path(sys.argv[sys.argv.index(_CODE_FLAG) + 1]) if _CODE_FLAG else HERE
sys.path.insert(0, str(CODE))

from ar601m_grasp.planning import (  # noqa: E402
    ArmPlanner,
    CollisionMode,
    PlannerConfig,
    SceneConfig,
    SceneObject,
)
from ar601m_grasp.planning.rrt import edge_states  # noqa: E402
from ar601m_grasp.planning.timing import SmoothPath  # noqa: E402
from ar601m_grasp.robot.ik import IkConfig, IkSolver  # noqa: E402
from ar601m_grasp.robot.model import RobotModel  # noqa: E402

# Where on the table the right hand can grasp (x, y in base_link) [m]: the part of the table
# within the arm's reach, found with the IK (sim/reachability.py maps it finely).
REGION_LOW, REGION_HIGH = (0.15, -0.5), (0.45, 0.1)
LYING = dict(radius=0.009, length=0.2, height=(0.03, 0.10))   # the ladle's handle
STANDING = dict(radius=0.012, length=0.2, height=(0.10, 0.10))  # a thin upright handle
ORIENTATIONS = 12  # hand orientations tried per draw (evenly spaced, random offset)
LIFT = 0.1  # [m], OBJECTS.md: lift by at least 0.10 m
REACH_IK = IkConfig(time_budget=0.01)  # the reachability test's IK: more time than planning's
TARGET_MEDIAN_MS = 10.0  # issue 17 (p95: TARGET_P95_MS)
TARGET_P95_MS = 25.0
CHECKER_SAMPLES = 5000
# --learn-via-points: see the module docstring.
VIA_DURATION_RATIO = 1.03
VIA_MARGIN = 0.1  # [rad] via points kept this far inside the joint limits
VIA_SEARCH_STEPS = 150
VIA_STEP_RAD = (0.3, 0.1)  # random step size, in the first and the second half of the search


@dataclass(frozen=True)
class Problem:
    """A reach problem: start joints, palm grasp pose and the object, how it is grasped, and
    the collision-free IK solution of the grasp pose that the draw found (what a hand target
    hands the planner: the pipeline passes its candidate's ``q_target`` as ``ik_seeds``)."""

    start: np.ndarray
    T_target: np.ndarray
    target_object: SceneObject
    kind: str
    q_grasp: np.ndarray


def hand_axes(planner: ArmPlanner) -> np.ndarray:
    """R_palm_G: the grasp frame's axes in the palm frame (x fingers, z palm normal)."""
    model = planner.model
    fingers = [f.tip_frame for f in model.fingers if f.name in SceneConfig().palm_hull_fingers]
    poses = model.frame_poses(np.zeros(model.n_arm), [model.palm_frame, *fingers])
    T = poses[model.palm_frame]
    along = T[:3, :3].T @ (np.mean([poses[f][:3, 3] for f in fingers], axis=0) - T[:3, 3])
    z = planner.palm_normal
    x = along - (along @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def grasp_pose(planner: ArmPlanner, R_palm_G: np.ndarray, center: np.ndarray,
               y_axis: np.ndarray, z_axis: np.ndarray) -> np.ndarray:
    """Palm pose with the grasp frame's y (handle axis) and z (palm normal) as given and the
    open hand's pinch point on ``center``."""
    R = np.column_stack([np.cross(y_axis, z_axis), y_axis, z_axis]) @ R_palm_G.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = center - R @ planner.pinch_palm
    return T


def reachable(planner: ArmPlanner, ik: IkSolver, T: np.ndarray,
              obj: SceneObject) -> np.ndarray | None:
    """The grasp pose's IK solution if grasp, pre-grasp and lifted pose all have
    collision-free ones, else None."""
    scene = planner.scene.with_object(obj)
    T_pre = T.copy()
    T_pre[:3, 3] -= planner.config.approach_distance * (T[:3, :3] @ planner.palm_normal)
    T_lift = T.copy()
    T_lift[2, 3] += LIFT
    checks = ((T, CollisionMode.APPROACH), (T_pre, CollisionMode.TRANSIT),
              (T_lift, CollisionMode.LIFT))
    solutions = []
    for pose, mode in checks:
        result = ik.solve(pose)
        if not result.success or not scene.is_valid(result.q, mode):
            return None
        solutions.append(result.q)
    return solutions[0]


def make_problems(planner: ArmPlanner, count: int, seed: int) -> tuple[list[Problem], int]:
    """``count`` reachable problems and the number of draws it took."""
    rng = np.random.default_rng(seed)
    ik = IkSolver(planner.model, config=REACH_IK)
    R_palm_G = hand_axes(planner)
    top_z = planner.scene.config.table.top_z
    start = np.zeros(planner.model.n_arm)
    problems: list[Problem] = []
    draws = 0
    while len(problems) < count:
        draws += 1
        kind = 'lying' if rng.random() < 0.5 else 'standing'
        spec = LYING if kind == 'lying' else STANDING
        xy = rng.uniform(REGION_LOW, REGION_HIGH)
        center = np.array([*xy, top_z + rng.uniform(*spec['height'])])
        offset = rng.uniform(0.0, 2.0 * np.pi)
        for angle in offset + 2.0 * np.pi * np.arange(ORIENTATIONS) / ORIENTATIONS:
            across = np.array([np.cos(angle), np.sin(angle), 0.0])
            if kind == 'lying':  # from above, the handle along `across`
                axis, normal = across, np.array([0.0, 0.0, -1.0])
                y_axis = across
            else:  # from the side, palm normal along `across`, pinky down
                axis, normal = np.array([0.0, 0.0, 1.0]), across
                y_axis = np.array([0.0, 0.0, -1.0])
            obj = SceneObject.cylinder(center, axis, spec['radius'], spec['length'])
            T = grasp_pose(planner, R_palm_G, center, y_axis, normal)
            q_grasp = reachable(planner, ik, T, obj)
            if q_grasp is not None:
                problems.append(Problem(start, T, obj, kind, q_grasp))
                break
    return problems, draws


def checker_rate(planner: ArmPlanner, seed: int) -> tuple[float, float]:
    """States per second of the compiled checker on random states, and its mean cost [us]."""
    rng = np.random.default_rng(seed)
    model = planner.model
    states = np.array([model.random_arm_configuration(rng) for _ in range(CHECKER_SAMPLES)])
    scene = planner.scene.with_object(SceneObject.cylinder(
        [0.3, -0.2, planner.scene.config.table.top_z + 0.08], [0, 0, 1], 0.03, 0.16))
    check = scene.state_checker(CollisionMode.TRANSIT)
    began = time.perf_counter()
    for q in states:
        check(q)
    seconds = time.perf_counter() - began
    return CHECKER_SAMPLES / seconds, seconds / CHECKER_SAMPLES * 1e6


STAGES = ('ik', 'rrt', 'simplify', 'cartesian', 'smoothing')


def learn_via_points(problems: list[Problem], counts: tuple[int, int], seed: int = 0
                     ) -> list[np.ndarray]:
    """Via points for the transit (see the module docstring): ``counts[0]`` that keep the
    transit within VIA_DURATION_RATIO of RRTConnect's, then ``counts[1]`` by free edges."""
    model = RobotModel()
    planner = ArmPlanner(model, SceneConfig(), PlannerConfig(),
                         via_points=np.empty((0, model.n_arm)))
    resolution = planner.config.collision_resolution
    goals, durations, waypoints, checkers = [], [], [], []
    for problem in problems:
        result = plan(planner, problem, 1.0, True)
        if not result.success:
            continue
        transit = result.segments[0]
        goals.append(transit.waypoints[-1])
        durations.append(float(result.trajectory.times[transit.last_sample]))
        waypoints += list(transit.waypoints[1:-1])
        checkers.append(planner.scene.with_object(problem.target_object).batch_checker(
            CollisionMode.TRANSIT))
    start = problems[0].start
    low, high = model.arm_lower + VIA_MARGIN, model.arm_upper - VIA_MARGIN
    candidates = [q for q in waypoints if np.all(q >= low) and np.all(q <= high)]

    def free(checker, a: np.ndarray, b: np.ndarray) -> bool:
        count = max(1, int(np.ceil(np.linalg.norm(b - a) / resolution)))
        return checker.all_free(edge_states(a, b, count))

    def covers(via: np.ndarray, left: np.ndarray, timed: bool) -> np.ndarray:
        out = np.zeros(len(goals), dtype=bool)
        if np.any(via < low) or np.any(via > high):
            return out
        for j in np.flatnonzero(left):
            if free(checkers[j], via, goals[j]) and free(checkers[j], start, via):
                out[j] = not timed or planner.timer.time(SmoothPath(np.stack(
                    [start, via, goals[j]]))).duration <= VIA_DURATION_RATIO * durations[j]
        return out

    rng = np.random.default_rng(seed)
    covered = np.zeros(len(goals), dtype=bool)
    chosen = []
    for timed in [True] * counts[0] + [False] * counts[1]:
        gains = [int(covers(q, ~covered, timed).sum()) for q in candidates]
        best, gain = candidates[int(np.argmax(gains))], max(gains)
        for step in range(VIA_SEARCH_STEPS):
            sigma = VIA_STEP_RAD[0] if step < VIA_SEARCH_STEPS // 2 else VIA_STEP_RAD[1]
            trial = best + rng.normal(0.0, sigma, model.n_arm)
            trial_gain = int(covers(trial, ~covered, timed).sum())
            if trial_gain > gain:
                best, gain = trial, trial_gain
        if gain == 0:
            break  # none covers any problem left
        covered |= covers(best, ~covered, timed)
        chosen.append(np.round(best, 3))
        print(f'via point {np.round(best, 3).tolist()}: {gain} more problems '
              f'({"timed" if timed else "free edges"}), {int(covered.sum())} of {len(goals)}',
              flush=True)
    return chosen


def plan(planner: ArmPlanner, problem: Problem, timeout: float, seeded: bool):
    """``problem`` planned (with the grasp's IK solution as a seed if ``seeded``)."""
    return planner.plan_to_pose(problem.start, problem.T_target, lift_height=LIFT,
                                timeout=timeout, target_object=problem.target_object,
                                ik_seeds=(problem.q_grasp,) if seeded else ())


def plan_one(planner: ArmPlanner, problem: Problem, timeout: float, seeded: bool) -> dict:
    """One plan's figures: success, wall and CPU (thread) time [s], stages [s], checks, and
    the motion's durations [s] (the whole trajectory, the transit; NaN on failure)."""
    cpu = time.thread_time()
    result = plan(planner, problem, timeout, seeded)
    cpu = time.thread_time() - cpu
    motion = transit = float('nan')
    if result.success and result.trajectory is not None:
        motion = result.trajectory.duration
        transit = float(result.trajectory.times[result.segments[0].last_sample])
    return {'success': result.success, 'wall': result.planning_time,
            'cpu': cpu, 'checks': result.collision_checks,
            'stages': {name: result.timings[name] for name in STAGES},
            'motion': motion, 'transit': transit, 'message': result.message}


def save_problems(problems: list[Problem], path: Path) -> None:
    """The problems as plain arrays (a worker of other code reads them)."""
    rows = [(p.start, p.T_target, p.target_object.kind, np.array(p.target_object.center),
             np.array(p.target_object.rotation), np.array(p.target_object.size), p.kind,
             p.q_grasp) for p in problems]
    path.write_bytes(pickle.dumps(rows))


def load_problems(path: Path) -> list[Problem]:
    return [Problem(start, T, SceneObject(kind, center, rotation, size), problem_kind, q_grasp)
            for start, T, kind, center, rotation, size, problem_kind, q_grasp
            in pickle.loads(path.read_bytes())]


def worker(problems_file: Path, timeout: float, seeded: bool) -> None:
    """Plan the problems whose indices arrive on stdin, one JSON line out per problem."""
    planner = ArmPlanner(RobotModel(), SceneConfig(), PlannerConfig(timeout=timeout))
    problems = load_problems(problems_file)
    print(json.dumps({'ready': True}), flush=True)
    for line in sys.stdin:
        print(json.dumps(plan_one(planner, problems[int(line)], timeout, seeded)), flush=True)


def compare(baseline: Path, problems: list[Problem], timeout: float,
            seeded: bool) -> dict[str, list[dict]]:
    """Each problem planned by a worker on ``baseline``'s code and one on this checkout's,
    alternately (which goes first alternates too)."""
    results: dict[str, list[dict]] = {'baseline': [], 'this': []}
    with tempfile.TemporaryDirectory() as folder:
        problems_file = Path(folder) / 'problems.pkl'
        save_problems(problems, problems_file)
        workers = {}
        for name, root in (('baseline', baseline), ('this', HERE)):
            workers[name] = subprocess.Popen(
                [sys.executable, __file__, '--worker', str(root), str(problems_file),
                 '--timeout', str(timeout)] + ([] if seeded else ['--no-seeds']),
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        try:
            for process in workers.values():
                assert process.stdout is not None
                json.loads(process.stdout.readline())  # ready
            for index in range(len(problems)):
                order = ('baseline', 'this') if index % 2 == 0 else ('this', 'baseline')
                for name in order:
                    process = workers[name]
                    assert process.stdin is not None and process.stdout is not None
                    process.stdin.write(f'{index}\n')
                    process.stdin.flush()
                    results[name].append(json.loads(process.stdout.readline()))
        finally:
            for process in workers.values():
                if process.stdin is not None:
                    process.stdin.close()
                process.wait(timeout=60)
    return results


def summary(runs: list[dict]) -> dict[str, float]:
    """Success count, wall and CPU median / p95 [ms], stage medians [ms], checks median."""
    ok = [r for r in runs if r['success']]
    wall = np.array([r['wall'] for r in runs]) * 1e3
    cpu = np.array([r['cpu'] for r in runs]) * 1e3
    figures = {'success': float(len(ok)), 'wall median': float(np.median(wall)),
               'wall p95': float(np.percentile(wall, 95)),
               'CPU median': float(np.median(cpu)), 'CPU p95': float(np.percentile(cpu, 95)),
               'checks median': float(np.median([r['checks'] for r in runs]))}
    for name in STAGES:
        figures[f'stage {name} median'] = float(
            np.median([r['stages'][name] for r in ok]) * 1e3) if ok else float('nan')
    # The motions planned (a faster plan of a slower motion is no gain): in seconds.
    for name in ('motion', 'transit'):
        figures[f'{name} duration mean'] = float(np.mean([r[name] for r in ok])) \
            if ok and name in ok[0] else float('nan')
    return figures


def print_comparison(baseline: Path, results: dict[str, list[dict]], problems: list[Problem],
                     timeout: float, seeded: bool) -> None:
    base, this = summary(results['baseline']), summary(results['this'])
    count = len(problems)
    print(f'## Arm planning, baseline ({baseline}) and this checkout ({HERE}), alternately: '
          f'{count} problems, {timeout:g} s timeout, '
          + ("seeded with the grasp's IK solution\n" if seeded else 'no IK seeds\n'))
    print('| metric | baseline | this | this / baseline |')
    print('|---|---:|---:|---:|')
    for key in base:
        unit = '' if key in ('success', 'checks median') else (
            ' s' if 'duration' in key else ' ms')
        b, t = base[key], this[key]
        ratio = f'{t / b:.2f}' if b > 0 else '-'
        if key == 'success':
            print(f'| success | {b:.0f}/{count} | {t:.0f}/{count} | |')
        elif unit == ' s':
            print(f'| {key} | {b:.3f}{unit} | {t:.3f}{unit} | {ratio} |')
        else:
            print(f'| {key} | {b:.1f}{unit} | {t:.1f}{unit} | {ratio} |')
    lost = [k for k, (b, t) in enumerate(zip(results['baseline'], results['this']))
            if b['success'] and not t['success']]
    print(f'\nProblems the baseline solves and this does not: {lost or "none"}')
    for name in results:
        for k, run in enumerate(results[name]):
            if not run['success']:
                print(f'- {name} problem {k}: {run["message"]}')


# The parts of a plan the profile reports: (label, module file, function, 'cumulative' or
# 'self' time), as shares of plan_to_pose's cumulative CPU time.
PROFILE_PARTS = (
    ('smoothing: splines, verification, timing (`_timed`)', 'planner.py', '_timed', 'cumulative'),
    ('- time parameterisation (`TrajectoryTimer.time`)', 'timing.py', 'time', 'cumulative'),
    ('- - its profile solver (`reachability_profile`)', 'timing.py', 'reachability_profile',
     'cumulative'),
    ('- splines and their verification (`_verified_spline`)', 'planner.py', '_verified_spline',
     'cumulative'),
    ('goals: IK and the straight approach / lift (`_candidates`)', 'planner.py', '_candidates',
     'cumulative'),
    ('- straight motions (`cartesian_path`)', 'cartesian.py', 'cartesian_path', 'cumulative'),
    ('RRTConnect and shortcutting (`JointSpacePlanner.plan`)', 'rrt.py', 'plan', 'cumulative'),
    ('- the shortcutting (`_shortcut`)', 'rrt.py', '_shortcut', 'cumulative'),
    ("- the lazy pass's full test of its path (`_path_valid`)", 'rrt.py', '_path_valid',
     'cumulative'),
    ('the scene with the object (`with_object`)', 'scene.py', 'with_object', 'cumulative'),
    ("coal's collision checks (`BatchChecker.first_collision`, self time)", 'scene.py',
     'first_collision', 'self'),
)


def profile(planner: ArmPlanner, problems: list[Problem], timeout: float, seeded: bool) -> None:
    """cProfile on the CPU clock around plan_to_pose over ``problems``: the parts'
    shares (the profiler inflates Python-heavy code, so the shares count, not the total)."""
    profiler = cProfile.Profile(time.process_time)
    profiler.enable()
    for problem in problems:
        plan(planner, problem, timeout, seeded)
    profiler.disable()
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]

    def seconds(file: str, function: str, kind: str) -> float:
        return sum((tottime if kind == 'self' else cumtime)
                   for (path, _, name), (_, _, tottime, cumtime, _) in stats.items()
                   if name == function and path.endswith(f'/{file}'))

    total = seconds('planner.py', 'plan_to_pose', 'cumulative')
    print(f'## Profile of plan_to_pose ({CODE}): {len(problems)} problems, CPU clock\n')
    print('| part of plan_to_pose | share of CPU |')
    print('|---|---:|')
    for label, file, function, kind in PROFILE_PARTS:
        print(f'| {label} | {100.0 * seconds(file, function, kind) / total:.0f} % |')
    print(f'| profiled CPU per plan | {total / len(problems) * 1e3:.0f} ms |')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--problems', type=int, default=100)
    parser.add_argument('--seed', type=str, default='0',
                        help='problem seed; with --learn-via-points, several: 1,2')
    parser.add_argument('--timeout', type=float, default=1.0, help='per plan [s]')
    parser.add_argument('--baseline', type=Path, default=None, metavar='ROOT',
                        help='another checkout to compare with, alternately')
    parser.add_argument('--no-seeds', action='store_true',
                        help="plan without the grasp's IK solution as a seed (from scratch)")
    parser.add_argument('--profile', action='store_true',
                        help="cProfile the plans (CPU clock) and print the parts' shares")
    parser.add_argument('--code', type=Path, default=None, metavar='ROOT',
                        help='with --profile: the checkout whose code is profiled')
    parser.add_argument('--learn-via-points', type=str, default=None, metavar='K1,K2',
                        help='learn K1 timed and K2 free-edge via points (module docstring)')
    parser.add_argument('--worker', nargs=2, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    seeded = not args.no_seeds
    seeds = [int(seed) for seed in args.seed.split(',')]
    if args.learn_via_points is not None:
        first, second = (int(k) for k in args.learn_via_points.split(','))
        drafter = ArmPlanner(RobotModel(), SceneConfig(), PlannerConfig())
        problems = [p for seed in seeds for p in make_problems(drafter, args.problems, seed)[0]]
        via_points = learn_via_points(problems, (first, second))
        print('VIA_POINTS = (\n' + ''.join(f'    {tuple(q.tolist())},\n' for q in via_points)
              + ')')
        return
    if len(seeds) != 1:
        parser.error('--seed takes one seed unless --learn-via-points is given')
    args.seed = seeds[0]
    if args.worker is not None:
        worker(Path(args.worker[1]), args.timeout, seeded)
        return

    model = RobotModel()
    planner = ArmPlanner(model, SceneConfig(), PlannerConfig(timeout=args.timeout))
    began = time.perf_counter()
    problems, draws = make_problems(planner, args.problems, args.seed)
    setup_seconds = time.perf_counter() - began
    if args.profile:
        profile(planner, problems, args.timeout, seeded)
        return
    if args.baseline is not None:
        print_comparison(args.baseline, compare(args.baseline, problems, args.timeout, seeded),
                         problems, args.timeout, seeded)
        return
    rate, cost_us = checker_rate(planner, args.seed)

    results, cpu = [], []
    for problem in problems:
        cpu_began = time.process_time()
        results.append(plan(planner, problem, args.timeout, seeded))
        cpu.append(time.process_time() - cpu_began)
    ok = [r for r in results if r.success]
    wall_ms = np.array([r.planning_time for r in results]) * 1e3
    cpu_ms = np.array(cpu) * 1e3
    checks = np.array([r.collision_checks for r in results])
    stages = {name: np.median([r.timings[name] for r in ok]) * 1e3
              for name in ('ik', 'rrt', 'simplify', 'cartesian', 'smoothing')} if ok else {}
    kinds = {kind: sum(p.kind == kind for p in problems) for kind in ('lying', 'standing')}

    print(f'## Arm planning: {len(problems)} reachable table-top problems '
          f'(seed {args.seed}; ' + ('IK seeded; ' if seeded else 'no IK seeds; ')
          + f'{draws} draws, {kinds["lying"]} lying handles from above, '
          f'{kinds["standing"]} standing from the side; set up in {setup_seconds:.1f} s)\n')
    print('| metric | value | target |')
    print('|---|---|---|')
    print(f'| success at {args.timeout:g} s timeout | {len(ok)}/{len(results)} '
          f'({100.0 * len(ok) / max(1, len(results)):.0f} %) | 100 % |')
    print(f'| planning time, median (wall) | {np.median(wall_ms):.1f} ms | '
          f'< {TARGET_MEDIAN_MS:.0f} ms |')
    print(f'| planning time, 95th percentile (wall) | {np.percentile(wall_ms, 95):.1f} ms | '
          f'< {TARGET_P95_MS:.0f} ms |')
    print(f'| planning time, median / 95th pct (CPU) | {np.median(cpu_ms):.1f} / '
          f'{np.percentile(cpu_ms, 95):.1f} ms | |')
    for name, value in stages.items():
        print(f'| stage {name}, median | {value:.1f} ms | |')
    print(f'| collision checks per plan, median | {np.median(checks):.0f} | |')
    if ok:
        print(f'| motion duration, mean (whole trajectory) | '
              f'{np.mean([r.trajectory.duration for r in ok if r.trajectory]):.3f} s | |')
    print(f'| collision checks per second, checker alone | {rate:,.0f} ({cost_us:.1f} us '
          'per state) | |')
    print(f'| collision checks per second, while planning | '
          f'{checks.sum() / (wall_ms.sum() / 1e3):,.0f} | |')
    failures = [r.message for r in results if not r.success]
    if failures:
        print('\nFailures:')
        for message in failures:
            print(f'- {message}')


if __name__ == '__main__':
    main()
