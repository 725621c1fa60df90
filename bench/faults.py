#!/usr/bin/env python3
"""Fault run: each node killed in the middle of a goal and restarted, every node its own
process; prints the time from the kill to the goal's failure and from the restart to the
next successful goal, per node.

Run (after `make setup`, with AMENT_PREFIX_PATH=.venv as `make` sets it):
    python bench/faults.py [--nodes sim,arm_planner,...]
Each node is killed (SIGKILL) as the goal's feedback reports the stage that uses it.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ar601m_grasp_interfaces.action import Grasp  # noqa: E402
from ar601m_grasp_interfaces.srv import ResetScene  # noqa: E402

from ar601m_grasp.ros.grasp_client import GraspClient  # noqa: E402
from ar601m_grasp.testing.running_graph import GraphOptions, start_graph  # noqa: E402

# The stage during which each node is at work.
STAGE_OF = {'handle_detector': 'perceive', 'hand_target': 'target', 'finger_solver': 'fingers',
            'arm_planner': 'plan', 'sim': 'approach'}
STARTUP = 90.0  # every node up, at the start and after a restart [s]
VIEW_TIMEOUT = 60.0  # [s]
GOAL_TIMEOUT = 120.0  # [s]
RECOVERY_TRIES = 3  # goals after the restart until one succeeds


def _goal(client: GraspClient, **kwargs):
    reset = client.reset(ResetScene.Request(object='bottle'), timeout=VIEW_TIMEOUT)
    client.wait_for_view(reset, timeout=VIEW_TIMEOUT)
    return client.grasp(Grasp.Goal(mode=Grasp.Goal.MODE_BEST, lift=True),
                        timeout=GOAL_TIMEOUT, **kwargs)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--nodes', default=','.join(STAGE_OF))
    args = parser.parse_args()
    names = [n.strip() for n in args.nodes.split(',') if n.strip()]
    unknown = sorted(set(names) - set(STAGE_OF))
    if unknown:
        parser.error(f'unknown nodes {unknown}; valid: {", ".join(STAGE_OF)}')
    rows = []
    options = GraphOptions(mode='processes', startup=STARTUP)
    with start_graph(options, log_dir=tempfile.mkdtemp(prefix='faults_')) as graph:
        client = graph.client
        for name in names:
            stage, killed = STAGE_OF[name], {}

            def kill_at_stage(feedbacks, name=name, stage=stage, killed=killed) -> bool:
                if not killed and any(f.stage == stage for f in feedbacks):
                    graph.kill(name)
                    killed['at'] = time.monotonic()
                return False

            outcome = _goal(client, cancel_when=kill_at_stage)
            failed_after = time.monotonic() - killed.get('at', float('nan'))
            result = outcome.result
            restarted = time.monotonic()
            if killed:  # a goal that never reached the stage killed nothing
                graph.restart(name)
            graph.wait_ready(STARTUP)
            recovered = float('nan')
            for _ in range(RECOVERY_TRIES):
                if _goal(client).result.success:
                    recovered = time.monotonic() - restarted
                    break
            rows.append((name, stage, result.failed_stage, failed_after, recovered,
                         result.message))
        # Printed before the graph stops: a node not ending cleanly must not lose the table.
        _print(rows)
    return 0


def _print(rows: list) -> None:
    print('| node killed | during | failed stage | kill to failure [s] | restart to the next '
          'success [s] |')
    print('|---|---|---|---:|---:|')
    for name, stage, failed, after, recovered, _ in rows:
        print(f'| {name} | {stage} | {failed or "(succeeded)"} | {after:.2f} | {recovered:.1f} |')
    print()
    for name, *_, message in rows:
        print(f'- {name}: {message[:200]}')


if __name__ == '__main__':
    raise SystemExit(main())
