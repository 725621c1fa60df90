"""The node graph: which nodes make the pipeline, their classes and parameter files.

One list serves every way of running them: ``run_in_process`` (all nodes in one process on a
multi-threaded executor, the embedded default), the launchers in ``nodes/`` (one process
per node, as ``ros2 run`` starts them), and ``launch/ar601m_grasp.launch.py`` (for a full
ROS 2 install), which reads this list, so none of them can drift from the others.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.paths import config_path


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
    """ROS arguments that load each node's parameter file (each file is keyed by its node)."""
    arguments = ['--ros-args']
    for spec in specs:
        arguments += ['--params-file', str(config_path(spec.params_file))]
    return arguments


def create_nodes(context, specs: Sequence[NodeSpec]) -> list:
    """The nodes of ``specs`` on ``context`` (whose arguments should carry params_arguments)."""
    return [spec.node_class()(context=context) for spec in specs]


def run_in_process(names: Sequence[str] | None = None, args: list[str] | None = None, *,
                   threads: int | None = None) -> None:
    """Run the graph's nodes (all, or ``names``) in this process until Ctrl-C."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

    specs = select(names)
    context = Context()
    rclpy.init(args=[*(args or []), *params_arguments(specs)], context=context)
    executor = MultiThreadedExecutor(num_threads=threads, context=context)
    nodes = []
    try:
        nodes = create_nodes(context, specs)
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
