"""The graph's nodes as processes, each one killable and restartable, for the benches.

Every node runs from its installed launcher (``lib/ar601m_grasp/<node>``, as ``ros2 run``
starts it) with the unwatched parameters; its output goes to ``<log_dir>/<node>.log``.
A bench of its own (not the tests' fixtures): a bench must not import a test module.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from ament_index_python.packages import get_package_prefix

from ar601m_grasp.ros.graph import NODES, UNWATCHED_PARAMETERS, process_command
from ar601m_grasp.ros.grasp_client import GraspClient, NoAnswerError

STOP_TIMEOUT = 10.0  # a node's wait to end after SIGINT before it is killed [s]
SERVER_POLL = 1.0  # one wait for the servers, repeated until the deadline [s]


class ProcessGraph:
    """Every node of the graph as its own process (started on construction)."""

    def __init__(self, log_dir: Path) -> None:
        if not os.environ.get('AMENT_PREFIX_PATH'):
            raise SystemExit('AMENT_PREFIX_PATH is not set: run with `make` or set it to the '
                             'venv (.venv) as the Makefile does')
        self.launchers = Path(get_package_prefix('ar601m_grasp')) / 'lib' / 'ar601m_grasp'
        self.log_dir = log_dir
        # The launchers' #! finds this venv's python on PATH.
        self.env = dict(os.environ, PYTHONUNBUFFERED='1',
                        PATH=f'{Path(sys.executable).parent}:{os.environ.get("PATH", "")}')
        self.specs = {spec.name: spec for spec in NODES}
        self.processes: dict[str, subprocess.Popen] = {}
        for name in self.specs:
            self.start(name)

    def start(self, name: str) -> None:
        """Start (or restart) node ``name``."""
        if name not in self.specs:
            raise ValueError(f'unknown node {name!r}; the graph has {list(self.specs)}')
        with open(self.log_dir / f'{name}.log', 'a') as log:  # the child keeps its own copy
            self.processes[name] = subprocess.Popen(
                process_command(self.specs[name], self.launchers, UNWATCHED_PARAMETERS),
                stdout=log, stderr=subprocess.STDOUT, env=self.env, cwd=self.log_dir)

    def kill(self, name: str) -> None:
        """SIGKILL node ``name`` and reap it."""
        process = self.processes[name]
        process.kill()
        process.wait()

    def stop(self) -> None:
        """SIGINT every node still running; kill what has not ended after STOP_TIMEOUT."""
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in self.processes.values():
            try:
                process.wait(timeout=STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def wait_for_graph(client: GraspClient, timeout: float) -> None:
    """Wait until every server ``client`` calls answers; NoAnswerError after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            client.wait_for_servers(SERVER_POLL)
            return
        except NoAnswerError:
            if time.monotonic() > deadline:
                raise
