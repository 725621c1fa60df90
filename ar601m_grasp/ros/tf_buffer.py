"""A small TF buffer: the latest transform of every frame, from /tf and /tf_static.

There is no tf2 on these machines. We keep our own rather than pytransform3d's
TransformManager (on the package index, 3.17): TF is a tree (each child has one parent), so
a lookup is two walks to the root and two matrix products, and the buffer only has to tell
static from dynamic edges and answer "which frames are known" in its errors; a dependency
that rebuilds a general graph per update buys nothing here. Like tf2's static buffer and
unlike its time-indexed one, a lookup returns the latest transforms (no interpolation at a
stamp): the frames we look up (a fixed camera) do not move, and the moving ones are
republished at every joint_states message.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.ros.conversions import transform_to_matrix

# tf2's topics, relative: they resolve in the node's namespace (/robot1/tf), where tf2_ros
# tools find them after the usual remap (-r /tf:=tf).
TF_TOPIC = 'tf'
TF_STATIC_TOPIC = 'tf_static'
# tf2_ros's QoS: DynamicBroadcasterQoS (depth 100) and StaticBroadcasterQoS (depth 1,
# transient local: a listener that joins later still gets the fixed transforms). LATCHED_QOS
# serves robot_description too (ROS convention: transient local).
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


class UnknownFrameError(InvalidInputError):
    """A frame that no transform names, or two frames with no chain of transforms between."""


@dataclass(frozen=True)
class _Edge:
    parent: str
    T_parent_child: np.ndarray
    static: bool


class TransformBuffer:
    """Latest transforms, child -> (parent, T_parent_child); thread-safe."""

    def __init__(self) -> None:
        self._edges: dict[str, _Edge] = {}
        self._lock = threading.Lock()

    def set_transform(self, parent: str, child: str, T_parent_child: np.ndarray, *,
                      static: bool) -> None:
        """Store T_parent_child (4x4 [m]); a child keeps one parent (the newest)."""
        parent, child = _frame_name(parent), _frame_name(child)
        if not parent or not child or parent == child:
            raise InvalidInputError(f"a transform needs two different non-empty frames; got "
                                    f"parent '{parent}', child '{child}'")
        matrix = np.array(T_parent_child, dtype=float)
        if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
            raise InvalidInputError(f'T_{parent}_{child} must be a finite 4x4 matrix, got '
                                    f'shape {matrix.shape}')
        with self._lock:
            self._edges[child] = _Edge(parent, matrix, static)

    def add_message(self, msg, *, static: bool) -> None:
        """Store every transform of a tf2_msgs/TFMessage (all or none, if one is invalid)."""
        entries = [(t.header.frame_id, t.child_frame_id, transform_to_matrix(t.transform))
                   for t in msg.transforms]
        for parent, child, matrix in entries:
            self.set_transform(parent, child, matrix, static=static)

    def frames(self) -> list[str]:
        """Every frame a stored transform names, sorted."""
        with self._lock:
            return sorted({*self._edges, *(e.parent for e in self._edges.values())})

    def has_dynamic(self) -> bool:
        """True once a non-static transform has been stored."""
        with self._lock:
            return any(not e.static for e in self._edges.values())

    def can_transform(self, target: str, source: str) -> bool:
        """True if lookup(target, source) would succeed now."""
        try:
            self.lookup(target, source)
        except UnknownFrameError:
            return False
        return True

    def lookup(self, target: str, source: str) -> np.ndarray:
        """T_target_source (4x4 [m]): maps points in ``source`` to ``target``.

        Raises:
            UnknownFrameError: a frame no transform names (the known ones are listed), or
                frames in two trees that no transform joins.
        """
        target, source = _frame_name(target), _frame_name(source)
        with self._lock:
            known = {*self._edges, *(e.parent for e in self._edges.values())}
            for frame in (target, source):
                if frame not in known:
                    raise UnknownFrameError(f"frame '{frame}' is unknown to TF; known frames: "
                                            f'{sorted(known)}')
            if target == source:
                return np.eye(4)
            root_t, T_root_target = self._to_root(target)
            root_s, T_root_source = self._to_root(source)
        if root_t != root_s:
            raise UnknownFrameError(f"frames '{target}' (tree of '{root_t}') and '{source}' "
                                    f"(tree of '{root_s}') are not connected by any transform")
        return np.linalg.solve(T_root_target, T_root_source)

    def _to_root(self, frame: str) -> tuple[str, np.ndarray]:
        """(root, T_root_frame); the lock is held. A loop (a bad publisher) is an error."""
        T = np.eye(4)
        seen = {frame}
        while frame in self._edges:
            edge = self._edges[frame]
            T = edge.T_parent_child @ T
            frame = edge.parent
            if frame in seen:
                raise UnknownFrameError(f"the transforms form a loop through '{frame}'; TF "
                                        'must be a tree')
            seen.add(frame)
        return frame, T


def listen(node, buffer: TransformBuffer, *, callback_group=None) -> None:
    """Fill ``buffer`` from the ``tf`` and ``tf_static`` topics of ``node``'s namespace.

    A message with an invalid transform is logged and dropped (a bad publisher must not stop
    the node's lookups of the others).
    """
    from tf2_msgs.msg import TFMessage

    def receiver(static: bool):
        def receive(msg: TFMessage) -> None:
            try:
                buffer.add_message(msg, static=static)
            except InvalidInputError as exc:
                node.get_logger().warning(f'dropped a TF message: {exc}')
        return receive

    node.create_subscription(TFMessage, TF_TOPIC, receiver(False), TF_QOS,
                             callback_group=callback_group)
    node.create_subscription(TFMessage, TF_STATIC_TOPIC, receiver(True), LATCHED_QOS,
                             callback_group=callback_group)


def _frame_name(frame: str) -> str:
    # tf2 drops a leading slash (ROS 1 style names).
    return frame.lstrip('/')
