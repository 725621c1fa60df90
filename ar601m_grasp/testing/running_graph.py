"""The node graph started for a test, in this process or as processes, and waited for.

``start_graph(GraphOptions(...))`` starts the graph's nodes (all, or some) under a namespace
with ROS arguments, either in this process (``ros.graph.start_in_process``, one executor) or
each node as its own process (its installed launcher, as ``ros2 run`` starts it), adds a
client node in the same namespace, and returns once every node is on the graph and, for the
whole pipeline, the sim's reset, the detector and the Grasp action answer. Everything it
started is stopped when the block ends; node processes must then end with status 0.

In process mode a node can be killed (SIGKILL, as a crash) and started again
(``RunningGraph.kill`` / ``restart``, over ProcessGraph): the fault tests and bench/faults.py.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ar601m_grasp.errors import GraspError, InvalidInputError
from ar601m_grasp.ros.graph import (
    UNWATCHED_PARAMETERS,
    ParameterValues,
    check_namespace,
    check_parameter_nodes,
    check_ros_args,
    launcher_dir,
    process_command,
    select,
    spinning,
    start_in_process,
)

Mode = Literal['in_process', 'processes']
MODES: tuple[Mode, ...] = ('in_process', 'processes')
# Every node up and answering: processes import open3d, pinocchio, pybullet... (measured
# 10-40 s on 2 loaded cores) [s].
STARTUP = 120.0
STOP_WAIT = 20.0  # a node process ending after SIGINT [s]
STACK_DUMP_WAIT = 1.0  # for a node that did not end to write its stacks before the kill [s]
POLL = 0.1  # the readiness checks run this often [s]
CLIENT_THREADS = 4  # the client's executor in process mode
CLIENT_NODE = 'ar601m_grasp_test_client'
LOG_TAIL = 3000  # characters of a dead node's output in an error [-]
# A started graph's endpoints unchanged this long: discovery has brought them all [s].
ENDPOINTS_SETTLE = 0.5
# The nodes GraspClient talks to: with all three the graph is ready when they answer.
PIPELINE_NODES = ('sim', 'handle_detector', 'grasp_server')


class GraphStartError(GraspError):
    """The graph did not come up: a node process ended, or a node or server did not appear."""


@dataclass(frozen=True)
class GraphOptions:
    """How to start the graph for a test.

    Attributes:
        mode: 'in_process' (one executor in this process) or 'processes' (one per node).
        namespace: the nodes' (and the client's) namespace, '' the root.
        ros_args: ROS arguments for every node (remaps, ``-p``...), after ours.
        parameters: {node: {parameter: value}} over the parameter files (default: the
            unwatched run's: the sim as fast as it can, detection on request).
        nodes: the nodes to start (None: all of ros.graph.NODES).
        startup: how long the nodes may take to come up [s].
    """

    mode: Mode = 'in_process'
    namespace: str = ''
    ros_args: tuple[str, ...] = ()
    parameters: ParameterValues = field(default_factory=lambda: UNWATCHED_PARAMETERS)
    nodes: tuple[str, ...] | None = None
    startup: float = STARTUP

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidInputError(f"mode '{self.mode}' is not one of {MODES}")
        object.__setattr__(self, 'namespace', check_namespace(self.namespace))
        object.__setattr__(self, 'ros_args', tuple(check_ros_args(self.ros_args)))
        check_parameter_nodes(self.parameters)
        if self.nodes is not None:
            object.__setattr__(self, 'nodes', tuple(s.name for s in select(self.nodes)))
        if not self.startup > 0.0:
            raise InvalidInputError(f'startup must be > 0 s, got {self.startup}')


@dataclass
class RunningGraph:
    """A started graph: its client node (in its namespace, spun), a GraspClient on it; in
    process mode the node processes and their logs, in this process the InProcessGraph (add
    a node of your own with ``in_process.add_node``)."""

    options: GraphOptions
    context: Any
    node: Any
    client: Any
    in_process: Any = None
    processes: dict[str, subprocess.Popen] = field(default_factory=dict)
    logs: dict[str, Path] = field(default_factory=dict)
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    node_processes: ProcessGraph | None = None

    @property
    def namespace(self) -> str:
        """The graph's namespace ('' the root)."""
        return self.options.namespace

    def names(self) -> tuple[str, ...]:
        """The names of the graph's nodes."""
        return tuple(spec.name for spec in select(self.options.nodes))

    def name(self, relative: str) -> str:
        """``relative`` (a service, action or topic name) in the graph's namespace."""
        return f'{self.namespace}/{relative.lstrip("/")}'

    def dead(self) -> str:
        """'' while every node process runs; else which ended, with the end of its output."""
        ended = [name for name, p in self.processes.items() if p.poll() is not None]
        return '; '.join(f'{name} exited {self.processes[name].returncode}: '
                         f'{self.logs[name].read_text()[-LOG_TAIL:]}' for name in ended)

    def kill(self, name: str) -> None:
        """SIGKILL node ``name``'s process (as a crash: no clean shutdown) and reap it."""
        self._processes().kill(name)

    def restart(self, name: str) -> None:
        """Start node ``name``'s process again (after ``kill``); its output is appended to
        its log. Not waited for: call ``wait_ready`` for that."""
        self._processes().start(name)

    def _processes(self) -> ProcessGraph:
        if self.node_processes is None:
            raise InvalidInputError(f"kill and restart need mode 'processes'; this graph's "
                                    f'mode is {self.options.mode!r}')
        return self.node_processes

    def endpoints(self, name: str) -> set[str]:
        """The services, action servers, publishers and subscriptions node ``name`` shows on
        the ROS graph, without the ones every rclpy node has (parameter services, rosout,
        parameter events); empty while it is not (yet) on the graph."""
        from rclpy.action import get_action_server_names_and_types_by_node

        namespace = self.namespace or '/'
        if (name, namespace) not in set(self.node.get_node_names_and_namespaces()):
            return set()
        try:
            found = {f'service {n}' for n, _ in
                     self.node.get_service_names_and_types_by_node(name, namespace)
                     if not n.endswith(PARAMETER_SERVICE_SUFFIXES)}
            found |= {f'action {n}' for n, _ in
                      get_action_server_names_and_types_by_node(self.node, name, namespace)}
            found |= {f'publisher {n}' for n, _ in
                      self.node.get_publisher_names_and_types_by_node(name, namespace)
                      if n not in DEFAULT_TOPICS}
            found |= {f'subscription {n}' for n, _ in
                      self.node.get_subscriber_names_and_types_by_node(name, namespace)
                      if n not in DEFAULT_TOPICS}
        except Exception:  # noqa: BLE001 - rclpy's NodeNameNonExistentError has no public type
            return set()  # it left the graph between the two questions
        return found

    def service_names(self) -> list[str]:
        """The services the graph's nodes serve (parameter services left out)."""
        return sorted({e.split(' ', 1)[1] for name in self.names()
                       for e in self.endpoints(name) if e.startswith('service ')})

    def action_names(self) -> list[str]:
        """The actions the graph's nodes serve."""
        return sorted({e.split(' ', 1)[1] for name in self.names()
                       for e in self.endpoints(name) if e.startswith('action ')})

    def wait_ready(self, timeout: float) -> None:
        """Until every node shows its endpoints and, with the whole pipeline, the sim's
        reset, the detector and the Grasp action are ready; GraphStartError naming what is
        missing (and a dead node's output) after ``timeout`` [s].

        rclpy puts a node on the graph with its parameter services before the constructor
        of our node class has run; every node of ours makes its endpoints together at the
        end of its constructor (after its model, world or planners). So a node is up once
        it shows an endpoint of its own, and the graph once these stopped changing for
        ENDPOINTS_SETTLE (the rest of the burst reaching us through discovery).
        """
        from ar601m_grasp.ros.grasp_client import NoAnswerError

        deadline = time.monotonic() + timeout
        pipeline = all(name in self.names() for name in PIPELINE_NODES)
        seen: dict[str, set[str]] = {}
        stable_since = time.monotonic()
        while True:
            if self.dead():
                raise GraphStartError(f'a node process ended while starting: {self.dead()}')
            now = {name: self.endpoints(name) for name in self.names()}
            if now != seen:
                seen, stable_since = now, time.monotonic()
            missing = [f'node {name}' for name, found in now.items() if not found]
            if not missing and time.monotonic() - stable_since >= ENDPOINTS_SETTLE:
                if not pipeline:
                    return
                try:
                    self.client.wait_for_servers(POLL)
                    return
                except NoAnswerError as exc:
                    missing = [str(exc)]
            if time.monotonic() > deadline:
                raise GraphStartError(
                    f'the graph in namespace {self.namespace or "/"!r} was not ready within '
                    f'{timeout:.0f} s: missing {missing or ["a settled set of endpoints"]}')
            time.sleep(POLL)


class ProcessGraph:
    """The graph's nodes (``options.nodes``), each its own process from its installed
    launcher (as ``ros2 run`` starts it), all started on construction; each one can be
    killed and started again. Node ``name`` writes its output to ``<log_dir>/<name>.log``.
    """

    def __init__(self, options: GraphOptions, log_dir: Path) -> None:
        self.options = options
        self.log_dir = log_dir
        self.specs = {spec.name: spec for spec in select(options.nodes)}
        self.launchers = launcher_dir()
        # The launchers start with '#!/usr/bin/env python3': this interpreter's.
        self.environ = dict(os.environ, PYTHONUNBUFFERED='1', PATH=(
            f'{Path(sys.executable).parent}{os.pathsep}{os.environ.get("PATH", "")}'))
        self.processes: dict[str, subprocess.Popen] = {}
        self.logs = {name: log_dir / f'{name}.log' for name in self.specs}
        try:
            for name in self.specs:
                self.start(name)
        except BaseException:
            self.stop()
            raise

    def start(self, name: str) -> None:
        """Start node ``name`` (again: its output appended to its log); InvalidInputError if
        it is not one of this graph's nodes or its process still runs."""
        if name not in self.specs:
            raise InvalidInputError(f"unknown node '{name}'; this graph has {list(self.specs)}")
        running = self.processes.get(name)
        if running is not None and running.poll() is None:
            raise InvalidInputError(f"node '{name}' is running (pid {running.pid}): kill it "
                                    'before starting it again')
        with open(self.logs[name], 'a' if running else 'w') as output:  # the child has a copy
            self.processes[name] = subprocess.Popen(
                process_command(self.specs[name], self.launchers, self.options.parameters,
                                namespace=self.options.namespace,
                                ros_args=self.options.ros_args),
                stdout=output, stderr=subprocess.STDOUT, env=self.environ, cwd=self.log_dir)

    def kill(self, name: str) -> None:
        """SIGKILL node ``name``'s process and reap it; InvalidInputError for an unknown or
        never started node."""
        if name not in self.processes:
            raise InvalidInputError(f"unknown node '{name}'; this graph has "
                                    f'{list(self.processes)}')
        self.processes[name].kill()
        self.processes[name].wait()

    def stop(self) -> dict[str, int | None]:
        """SIGINT every process (as Ctrl-C does), wait up to STOP_WAIT, kill what is left;
        the exit codes (None: killed)."""
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        codes: dict[str, int | None] = {}
        deadline = time.monotonic() + STOP_WAIT
        for name, process in self.processes.items():
            try:
                codes[name] = process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                # Its threads' stacks into its log first (ros/spin.py registers SIGUSR1 with
                # faulthandler): what it waits on is then in the failure's log tail.
                process.send_signal(signal.SIGUSR1)
                time.sleep(STACK_DUMP_WAIT)
                process.kill()
                process.wait()
                codes[name] = None
        return codes


# What every rclpy node has: services for its parameters and type descriptions, topics.
DEFAULT_TOPICS = ('/rosout', '/parameter_events', '/clock')
PARAMETER_SERVICE_SUFFIXES = ('describe_parameters', 'get_parameter_types', 'get_parameters',
                              'get_type_description', 'list_parameters', 'set_parameters',
                              'set_parameters_atomically')


@contextmanager
def start_graph(options: GraphOptions = GraphOptions(), *,
                log_dir: str | Path | None = None) -> Iterator[RunningGraph]:
    """The graph started as ``options`` say, ready (RunningGraph.wait_ready), until the block
    ends; then everything is stopped (GraphStartError if a node process did not exit 0).

    Args:
        log_dir: where node processes write their output (None: a temporary folder).
    """
    with ExitStack() as stack:
        if log_dir is None:
            log_dir = stack.enter_context(tempfile.TemporaryDirectory(prefix='graph_'))
        if options.mode == 'in_process':
            graph = stack.enter_context(_in_process(options))
        else:
            graph = stack.enter_context(_as_processes(options, Path(log_dir)))
        graph.wait_ready(options.startup)
        yield graph


@contextmanager
def _in_process(options: GraphOptions) -> Iterator[RunningGraph]:
    import rclpy

    from ar601m_grasp.ros.grasp_client import GraspClient

    with start_in_process(options.nodes, parameters=options.parameters,
                          namespace=options.namespace, ros_args=options.ros_args) as graph:
        node = rclpy.create_node(CLIENT_NODE, namespace=options.namespace or None,
                                 context=graph.context)
        graph.add_node(node)
        client = GraspClient(node)
        try:
            yield RunningGraph(options, graph.context, node, client, in_process=graph)
        finally:
            client.destroy()


@contextmanager
def _as_processes(options: GraphOptions, log_dir: Path) -> Iterator[RunningGraph]:
    import rclpy
    from rclpy.context import Context

    from ar601m_grasp.ros.grasp_client import GraspClient
    from ar601m_grasp.ros.spin import MultiThreadedExecutor, use_dds_profile

    use_dds_profile()  # the children inherit it, and this process's client uses it too
    nodes = ProcessGraph(options, log_dir)
    context = Context()
    graph: RunningGraph | None = None
    try:
        rclpy.init(context=context)
        executor = MultiThreadedExecutor(num_threads=CLIENT_THREADS, context=context)
        node = rclpy.create_node(CLIENT_NODE, namespace=options.namespace or None,
                                 context=context)
        executor.add_node(node)
        client = GraspClient(node)
        # processes and logs are the ProcessGraph's own: a restart shows in them.
        graph = RunningGraph(options, context, node, client, processes=nodes.processes,
                             logs=nodes.logs, node_processes=nodes)
        try:
            with spinning(executor):
                yield graph
        finally:
            client.destroy()
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        codes = nodes.stop()
        if graph is not None:
            graph.exit_codes = codes
    failed = {name: code for name, code in codes.items() if code != 0}
    if failed:
        tails = '; '.join(f'{name}: {nodes.logs[name].read_text()[-LOG_TAIL:]}'
                          for name in failed)
        raise GraphStartError(f'node processes did not exit 0 after SIGINT: {failed}; {tails}')
