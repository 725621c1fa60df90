"""The node graph: which nodes make the pipeline, their classes and parameter files.

One list serves every way of running them: ``run_in_process`` / ``start_in_process`` (all
nodes in one process on a multi-threaded executor, the embedded default), the launchers in
``nodes/`` (one process per node, as ``ros2 run`` starts them; ``process_command`` gives the
command line with the parameter files), and ``launch/ar601m_grasp.launch.py`` (for a full
ROS 2 install), which reads this list, so none of them can drift from the others.

``UNWATCHED_PARAMETERS`` are the settings of a run nobody watches live (the tests, the
headless demo): the simulation runs as fast as the CPU allows instead of in real time.
"""

from __future__ import annotations

import importlib
import re
import sys
import threading
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.paths import PACKAGE, config_path

ParameterValues = Mapping[str, Mapping[str, Any]]
"""Parameters of named nodes: {node name: {parameter name: value}}."""

# A run nobody watches live. Measured here (2 cores, 640 x 480 Kinect): a physics step costs
# ~0.9 ms against its 4.2 ms of simulated time, so the sim can run ~4x real time, but a cloud
# render holds the simulation ~0.2 s and a detection on every cloud (2 Hz) kept a core busy,
# so with the defaults a Grasp goal's motions ran at ~0.6x real time (a goal took 17 s).
# Here the sim steps as fast as it can (the factor is a ceiling it does not reach), renders
# every 2 s (and at every reset), and the detector detects when asked (the Grasp action asks;
# its answer also goes out on the handles topic, where the arm_planner takes the object from).
UNWATCHED_REAL_TIME_FACTOR = 100.0
# Executor threads of start_in_process: callbacks that block while a grasp runs (the Grasp
# goal, the sim's arm and hand trajectories, a service answer in progress) each hold one,
# and the others (timers, subscriptions, the answers they wait for) need theirs.
IN_PROCESS_THREADS = 8
# The background spin looks for its stop request this often [s].
SPIN_SLICE = 0.05
UNWATCHED_CLOUD_RATE = 0.5  # [Hz]
# One name of a namespace (rcl's rules: rmw_validate_namespace).
NAMESPACE_TOKEN = re.compile(r'(?!.*__)[A-Za-z_][A-Za-z0-9_]*')
UNWATCHED_PARAMETERS: ParameterValues = {
    'sim': {'real_time_factor': UNWATCHED_REAL_TIME_FACTOR,
            'cloud_rate': UNWATCHED_CLOUD_RATE},
    'handle_detector': {'detect_on_receive': False},
}


@dataclass(frozen=True)
class NodeSpec:
    """A node of the graph: its executable/node name, module, class and parameter file."""

    name: str
    module: str
    class_name: str
    params_file: str

    def node_class(self) -> type:
        """The node's class (imported on demand: each pulls in its own core)."""
        return getattr(importlib.import_module(self.module), self.class_name)


NODES: tuple[NodeSpec, ...] = (
    NodeSpec('sim', 'ar601m_grasp.ros.sim_node', 'SimNode', 'sim.yaml'),
    NodeSpec('state_publisher', 'ar601m_grasp.ros.state_publisher_node', 'StatePublisherNode',
             'state_publisher.yaml'),
    NodeSpec('handle_detector', 'ar601m_grasp.ros.handle_detector_node', 'HandleDetectorNode',
             'handle_detector.yaml'),
    NodeSpec('hand_target', 'ar601m_grasp.ros.hand_target_node', 'HandTargetNode',
             'hand_target.yaml'),
    NodeSpec('finger_solver', 'ar601m_grasp.ros.finger_solver_node', 'FingerSolverNode',
             'finger_solver.yaml'),
    NodeSpec('arm_planner', 'ar601m_grasp.ros.arm_planner_node', 'ArmPlannerNode',
             'arm_planner.yaml'),
    NodeSpec('grasp_server', 'ar601m_grasp.ros.grasp_server_node', 'GraspServerNode',
             'grasp_server.yaml'),
)


def select(names: Sequence[str] | None = None) -> tuple[NodeSpec, ...]:
    """The specs of ``names`` (all when None), in graph order; unknown names are an error."""
    if names is None:
        return NODES
    known = {spec.name: spec for spec in NODES}
    unknown = [name for name in names if name not in known]
    if unknown:
        raise InvalidInputError(f'unknown node(s) {unknown}; the graph has {list(known)}')
    return tuple(spec for spec in NODES if spec.name in set(names))


def params_arguments(specs: Sequence[NodeSpec]) -> list[str]:
    """ROS arguments that load the parameter files of ``specs``.

    The files are keyed ``/**`` (they apply under any namespace and node name), so give a
    process (or, in one process, a node's own ``cli_args``: see node_arguments) only the file
    of the node it runs: two files on one context would give each node both.
    """
    arguments = ['--ros-args']
    for spec in specs:
        arguments += ['--params-file', str(config_path(spec.params_file))]
    return arguments


def _parameter_text(value: Any) -> str:
    """A value as a ROS command line reads it (YAML): floats keep their point."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, Sequence):
        return '[' + ', '.join(_parameter_text(item) for item in value) + ']'
    raise InvalidInputError(f'parameter value {value!r} ({type(value).__name__}) has no ROS '
                            'type; valid: bool, int, float, str or a list of them')


def check_parameter_nodes(parameters: ParameterValues | None) -> None:
    """InvalidInputError if ``parameters`` name a node the graph does not have."""
    known = {spec.name for spec in NODES}
    unknown = sorted(set(parameters or {}) - known)
    if unknown:
        raise InvalidInputError(f'parameters for unknown node(s) {unknown}; the graph has '
                                f'{sorted(known)}')


def check_namespace(namespace: str) -> str:
    """``namespace`` as an absolute ROS namespace ('' and '/' are the root: ''; 'robot1'
    becomes '/robot1'); InvalidInputError naming what is valid."""
    if not isinstance(namespace, str):
        raise InvalidInputError(f'namespace must be a str, got {type(namespace).__name__}')
    absolute = '/' + namespace.strip('/') if namespace.strip('/') else ''
    tokens = absolute.split('/')[1:]
    if any(not token or not NAMESPACE_TOKEN.fullmatch(token) for token in tokens):
        raise InvalidInputError(
            f"namespace '{namespace}' is not a ROS namespace; valid: '' (the root) or names "
            "joined by '/' (e.g. '/robot1' or '/lab/robot1'), each of letters, digits and "
            "'_', not starting with a digit, with no '__'")
    return absolute


def check_ros_args(ros_args: Sequence[str]) -> list[str]:
    """``ros_args`` as a list of ROS arguments without a leading ``--ros-args`` (remaps,
    ``-p``, ``--log-level``, ...); InvalidInputError for a bare string or a non-str."""
    if isinstance(ros_args, str) or not all(isinstance(a, str) for a in ros_args):
        raise InvalidInputError(f"ros_args must be a sequence of str (e.g. ['-r', "
                                f"'/tf:=tf']), got {ros_args!r}")
    arguments = list(ros_args)
    return arguments[1:] if arguments[:1] == ['--ros-args'] else arguments


def node_arguments(spec: NodeSpec, parameters: ParameterValues | None = None, *,
                   namespace: str = '') -> list[str]:
    """The ROS arguments of one node: its parameter file, then its values in ``parameters``
    (``-p name:=value``, unprefixed: they are the node's own, whatever it is renamed to; of two
    assignments ROS keeps the last, so these override the file), then its namespace
    (``-r __ns:=/robot1``; '' keeps the root)."""
    check_parameter_nodes(parameters)
    arguments = params_arguments([spec])
    for name, value in (parameters or {}).get(spec.name, {}).items():
        arguments += ['-p', f'{name}:={_parameter_text(value)}']
    absolute = check_namespace(namespace)
    if absolute:
        arguments += ['-r', f'__ns:={absolute}']
    return arguments


def process_command(spec: NodeSpec, launcher_dir: str | Path,
                    parameters: ParameterValues | None = None, *, namespace: str = '',
                    ros_args: Sequence[str] = ()) -> list[str]:
    """The command that runs one node as its own process, as ``ros2 run`` would, with its
    parameter file and ``parameters`` (only those of this node are passed).

    Args:
        launcher_dir: where the launchers are installed (``<prefix>/lib/ar601m_grasp``,
            ``launcher_dir()``).
        namespace: the node's namespace ('' the root).
        ros_args: further ROS arguments (remaps, ``-p``, ``--log-level``...), after ours, so
            they take precedence.
    """
    return [str(Path(launcher_dir) / spec.name),
            *node_arguments(spec, parameters, namespace=namespace), *check_ros_args(ros_args)]


def launcher_dir() -> Path:
    """Where the node launchers are installed (``<prefix>/lib/ar601m_grasp``): through the
    ament index (a ROS workspace, or the venv with AMENT_PREFIX_PATH set), else in this
    interpreter's prefix; InvalidInputError saying what to set when neither has them."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_prefix

        candidates.append(Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE)
    except (ImportError, LookupError, ValueError):
        pass
    candidates.append(Path(sys.prefix) / 'lib' / PACKAGE)
    for candidate in candidates:
        if all((candidate / spec.name).is_file() for spec in NODES):
            return candidate
    raise InvalidInputError(
        f'the node launchers are not installed in {[str(c) for c in candidates]}; install the '
        'package (make setup, or colcon build) and set AMENT_PREFIX_PATH to its prefix')


def create_nodes(context, specs: Sequence[NodeSpec],
                 parameters: ParameterValues | None = None, *, namespace: str = '') -> list:
    """The nodes of ``specs`` on ``context``, each given its own file, ``parameters`` and
    ``namespace`` as node-local arguments (node_arguments)."""
    return [spec.node_class()(context=context,
                              cli_args=node_arguments(spec, parameters, namespace=namespace))
            for spec in specs]


def run_in_process(names: Sequence[str] | None = None, args: list[str] | None = None, *,
                   threads: int | None = None,
                   parameters: ParameterValues | None = None, namespace: str = '') -> None:
    """Run the graph's nodes (all, or ``names``) in this process until Ctrl-C.

    Args:
        args: process-wide ROS arguments (remaps, use_sim_time...); a node's own file and
            ``parameters`` (node-local arguments) take precedence over their values.
        parameters: values that override the parameter files (see node_arguments).
        namespace: the nodes' namespace ('' the root).
    The process gets config/dds_profile.xml unless a profile is set (spin.use_dds_profile).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException

    from ar601m_grasp.ros.spin import MultiThreadedExecutor, shut_down, use_dds_profile

    specs = select(names)
    check_parameter_nodes(parameters)  # before ROS starts
    check_namespace(namespace)
    use_dds_profile()
    context = Context()
    rclpy.init(args=args or [], context=context)
    executor = MultiThreadedExecutor(num_threads=threads, context=context)
    nodes = []
    try:
        nodes = create_nodes(context, specs, parameters, namespace=namespace)
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        shut_down(executor, nodes)
        rclpy.try_shutdown(context=context)


@dataclass
class InProcessGraph:
    """Nodes on one rclpy context, spun by a multi-threaded executor in a background thread.

    Add a node of your own (a client) with ``add_node``; wait on its futures with events
    (never spin: the background thread does).
    """

    context: Any
    executor: Any
    nodes: list = field(default_factory=list)
    namespace: str = ''  # the graph's nodes' ('' the root)

    def add_node(self, node) -> None:
        """Spin ``node`` (created on ``context``) with the graph's nodes."""
        self.executor.add_node(node)
        self.nodes.append(node)

    def node(self, name: str):
        """The graph's node called ``name``; InvalidInputError if there is none."""
        for node in self.nodes:
            if node.get_name() == name:
                return node
        raise InvalidInputError(f"no node '{name}' runs here; running: "
                                f'{[n.get_name() for n in self.nodes]}')


@contextmanager
def start_in_process(names: Sequence[str] | None = None, *,
                     parameters: ParameterValues | None = None,
                     threads: int = IN_PROCESS_THREADS, namespace: str = '',
                     ros_args: Sequence[str] = ()) -> Iterator[InProcessGraph]:
    """The graph's nodes (all, or ``names``) running in this process until the block ends.

    Args:
        parameters: values that override the parameter files (e.g. UNWATCHED_PARAMETERS).
        threads: executor threads.
        namespace: the nodes' namespace ('' the root; 'robot1' is '/robot1').
        ros_args: ROS arguments of the context (remaps, ``-p``...: every node on it, a
            client added with add_node too); a node's own file, ``parameters`` and namespace
            take precedence.
    The process gets config/dds_profile.xml unless a profile is set (spin.use_dds_profile;
    Fast DDS reads it at the process's first participant).
    """
    import rclpy
    from rclpy.context import Context

    from ar601m_grasp.ros.spin import MultiThreadedExecutor, shut_down, use_dds_profile

    specs = select(names)
    check_parameter_nodes(parameters)  # before ROS starts
    absolute = check_namespace(namespace)
    arguments = check_ros_args(ros_args)
    use_dds_profile()
    context = Context()
    rclpy.init(args=['--ros-args', *arguments] if arguments else [], context=context)
    executor = MultiThreadedExecutor(num_threads=threads, context=context)
    graph = InProcessGraph(context, executor, namespace=absolute)
    try:
        for spec in specs:  # one by one: a node that fails to start leaves the others to clean
            graph.add_node(spec.node_class()(
                context=context, cli_args=node_arguments(spec, parameters, namespace=absolute)))
        with spinning(executor):
            yield graph
    finally:
        # The spin thread has stopped (spinning's block ended); a goal still running ends
        # when its node is destroyed (see shut_down for the order).
        shut_down(executor, graph.nodes)
        rclpy.try_shutdown(context=context)


@contextmanager
def spinning(executor) -> Iterator[None]:
    """``executor`` spun by a background thread until the block ends (then the thread has
    stopped: the executor may be shut down; shutting it down under a running spin() races
    with the callbacks it is dispatching)."""
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set() and executor.context.ok():
            executor.spin_once(timeout_sec=SPIN_SLICE)

    thread = threading.Thread(target=spin, name='executor-spin', daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
