#!/usr/bin/env python3
"""IK benchmark: our solver against PyBullet's and ikpy's on the same seeded reachable targets.

Targets: FK of random in-limit configurations (seeded), palm frame, position + orientation.
A solve counts when it lands within 1e-4 m and 1e-3 rad inside the 5 ms budget (checked by our
FK, the same judge for all); the table also shows the rate at any time and at 1 mm / 0.01 rad.
PyBullet's calculateInverseKinematics gets the same budget: it is called repeatedly from its
last answer, restarting from a random configuration when it stalls.
ikpy (scipy optimisation) gets one call from the mid-range configuration.

    .venv/bin/python bench/ik.py [--targets 1000] [--seed 0] [--skip-ikpy]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pybullet as pb

from ar601m_grasp.robot.ik import IkConfig, IkSolver
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.sim.mimic import joint_indices

POSITION_TOLERANCE = 1e-4  # [m], the targets
ORIENTATION_TOLERANCE = 1e-3  # [rad]
BUDGET = 0.005  # [s] per solve
BUDGET_SLACK = 1.1  # a solve may overrun its budget by one iteration
LOOSE_POSITION = 1e-3  # [m], a looser tolerance to show how close the others come
LOOSE_ORIENTATION = 1e-2  # [rad]


def pose_error(model: RobotModel, q: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    reached = model.forward_kinematics(np.clip(q, model.arm_lower, model.arm_upper))
    position = float(np.linalg.norm(reached[:3, 3] - target[:3, 3]))
    cosine = (np.trace(reached[:3, :3].T @ target[:3, :3]) - 1.0) / 2.0
    return position, float(np.arccos(np.clip(cosine, -1.0, 1.0)))


def run_ours(model, targets):
    solver = IkSolver(model, config=IkConfig(time_budget=BUDGET))
    times, errors = [], []
    for target in targets:
        started = time.perf_counter()
        result = solver.solve(target)
        times.append(time.perf_counter() - started)
        errors.append(pose_error(model, result.q, target))
    return np.array(times), np.array(errors)


def run_pybullet(model, targets, rng):
    client = pb.connect(pb.DIRECT)
    body = pb.loadURDF(str(model.path), useFixedBase=True, physicsClientId=client)
    index = joint_indices(client, body)
    palm = next(i for i in range(pb.getNumJoints(body, physicsClientId=client))
                if pb.getJointInfo(body, i, physicsClientId=client)[12].decode() == 'r_palm')
    movable = [i for i in range(pb.getNumJoints(body, physicsClientId=client))
               if pb.getJointInfo(body, i, physicsClientId=client)[2] != pb.JOINT_FIXED]
    arm_columns = [movable.index(index[j]) for j in model.arm_joint_names]
    lower = [pb.getJointInfo(body, i, physicsClientId=client)[8] for i in movable]
    upper = [pb.getJointInfo(body, i, physicsClientId=client)[9] for i in movable]
    ranges = [u - lo for lo, u in zip(lower, upper)]
    times, errors = [], []
    for target in targets:
        position = target[:3, 3].tolist()
        quaternion = _quaternion_xyzw(target[:3, :3])
        q = 0.5 * (model.arm_lower + model.arm_upper)
        started = time.perf_counter()
        calls = 0
        best = (np.inf, np.inf)
        while time.perf_counter() - started < BUDGET:
            for joint, value in zip(model.arm_joint_names, q):
                pb.resetJointState(body, index[joint], value, physicsClientId=client)
            answer = pb.calculateInverseKinematics(
                body, palm, position, quaternion, lowerLimits=lower, upperLimits=upper,
                jointRanges=ranges, restPoses=[0.0] * len(movable), maxNumIterations=50,
                residualThreshold=1e-6, physicsClientId=client)
            q = np.array(answer)[arm_columns]
            calls += 1
            error = pose_error(model, q, target)
            if sum(error) < sum(best):
                best = error
            if error[0] <= POSITION_TOLERANCE and error[1] <= ORIENTATION_TOLERANCE:
                break
            if calls % 4 == 0:  # stalled: restart
                q = model.random_arm_configuration(rng)
        times.append(time.perf_counter() - started)
        errors.append(best)
    pb.disconnect(client)
    return np.array(times), np.array(errors)


def run_ikpy(model, targets):
    import warnings

    from ikpy.chain import Chain

    chain_elements = ['base_link']
    for joint in model.arm_joint_names:
        info = next(j for j in _urdf_joints(model) if j[0] == joint)
        chain_elements += [joint, info[1]]
    chain_elements += ['r_palm_joint', 'r_palm']
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        chain = Chain.from_urdf_file(str(model.path), base_elements=chain_elements,
                                     symbolic=False)
    active = [link.name in model.arm_joint_names for link in chain.links]
    chain.active_links_mask = np.array(active)
    initial = np.zeros(len(chain.links))
    initial[np.array(active)] = 0.5 * (model.arm_lower + model.arm_upper)
    times, errors = [], []
    for target in targets:
        started = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            answer = chain.inverse_kinematics(target[:3, 3], target[:3, :3],
                                              orientation_mode='all', initial_position=initial)
        times.append(time.perf_counter() - started)
        errors.append(pose_error(model, np.asarray(answer)[np.array(active)], target))
    return np.array(times), np.array(errors)


def _urdf_joints(model):
    import yourdfpy

    description = yourdfpy.URDF.load(str(model.path), build_scene_graph=False,
                                     load_meshes=False)
    return [(j.name, j.child) for j in description.joint_map.values()]


def _quaternion_xyzw(rotation: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rotation).as_quat().tolist()  # scipy: x, y, z, w


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--targets', type=int, default=1000)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--skip-ikpy', action='store_true')
    args = parser.parse_args()
    model = RobotModel()
    rng = np.random.default_rng(args.seed)
    targets = [model.forward_kinematics(model.random_arm_configuration(rng))
               for _ in range(args.targets)]
    rows = [('ours (LM + active set + restarts)', *run_ours(model, targets)),
            ('pybullet calculateInverseKinematics', *run_pybullet(
                model, targets, np.random.default_rng(args.seed + 1)))]
    if not args.skip_ikpy:
        rows.append(('ikpy inverse_kinematics', *run_ikpy(model, targets)))
    print(f'IK on {args.targets} seeded reachable palm poses of the AR-601M right arm '
          f'(seed {args.seed}); tolerance 1e-4 m / 1e-3 rad, budget 5 ms\n')
    print('| solver | solved in 5 ms | solved, any time | within 1 mm / 0.01 rad | '
          'median [ms] | p95 [ms] |')
    print('|---|---|---|---|---|---|')
    for name, times, errors in rows:
        accurate = (errors[:, 0] <= POSITION_TOLERANCE) & (errors[:, 1] <= ORIENTATION_TOLERANCE)
        loose = (errors[:, 0] <= LOOSE_POSITION) & (errors[:, 1] <= LOOSE_ORIENTATION)
        in_budget = accurate & (times <= BUDGET * BUDGET_SLACK)
        print(f'| {name} | {100 * in_budget.mean():.1f} % | {100 * accurate.mean():.1f} % | '
              f'{100 * loose.mean():.1f} % | {1e3 * np.median(times):.3f} | '
              f'{1e3 * np.percentile(times, 95):.3f} |')


if __name__ == '__main__':
    main()
