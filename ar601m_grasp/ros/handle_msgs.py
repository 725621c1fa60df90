"""Handles <-> messages: our HandleArray for other nodes, a MarkerArray for RViz/Foxglove."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from ar601m_grasp_interfaces.msg import Cylinder as CylinderMsg
from ar601m_grasp_interfaces.msg import Handle as HandleMsg
from ar601m_grasp_interfaces.msg import HandleArray
from ar601m_grasp_interfaces.msg import ObjectPart as ObjectPartMsg
from geometry_msgs.msg import Point, Pose
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.perception.handles import Handle, HandleKind, ObjectPart
from ar601m_grasp.perception.shells import ShellArray
from ar601m_grasp.ros.conversions import (
    MAX_ABS_VALUE,
    array_to_point,
    array_to_vector3,
    direction_to_array,
    matrix_to_quaternion,
    point_to_array,
    quaternion_to_matrix,
    vector3_to_array,
)

KIND_TO_MSG: dict[HandleKind, int] = {'cylinder': HandleMsg.KIND_CYLINDER,
                                      'box': HandleMsg.KIND_BOX}
MSG_TO_KIND: dict[int, HandleKind] = {value: key for key, value in KIND_TO_MSG.items()}
MARKER_NAMESPACE = 'handles'
HANDLE_COLOUR = (0.1, 0.8, 0.2, 0.6)   # the handle's cylinder or box: translucent green
SHELL_COLOUR = (0.9, 0.6, 0.1, 0.8)    # its aligned shells: orange
AXIS_WIDTH = 0.004                     # [m] width of the axis line
# The most shells and object parts a Handle message may carry: the detector makes a few
# dozen shells per handle and a part or two; ten thousand would take the solvers seconds.
MAX_SHELLS = 10_000
MAX_OBJECT_PARTS = 64


def handle_to_msg(handle: Handle, header: Header) -> HandleMsg:
    """A Handle message (in ``header.frame_id``) of a core Handle."""
    msg = HandleMsg(header=header, kind=KIND_TO_MSG[handle.kind],
                    center=array_to_point(handle.center), axis=array_to_vector3(handle.axis),
                    radius=float(handle.radius), extent=float(handle.extent),
                    score=float(handle.score), cluster_id=int(handle.cluster_id),
                    num_points=int(handle.num_points))
    if handle.object_span is not None:
        msg.object_span_min, msg.object_span_max = (float(v) for v in handle.object_span)
    if handle.box_size is not None and handle.box_rotation is not None:
        msg.box_size = array_to_vector3(handle.box_size)
        msg.box_orientation = matrix_to_quaternion(handle.box_rotation)
    msg.object_parts = [
        ObjectPartMsg(pose=Pose(position=array_to_point(part.center),
                                orientation=matrix_to_quaternion(part.rotation)),
                      size=array_to_vector3(part.size))
        for part in handle.object_parts]
    shells = handle.shells
    if shells is not None:
        msg.cylinders = [
            CylinderMsg(center=array_to_point(shells.center[i]),
                        axis=array_to_vector3(shells.axis[i]), radius=float(shells.radius[i]),
                        extent=float(shells.extent[i]))
            for i in range(len(shells))]
    return msg


def handles_to_msg(handles: Sequence[Handle], header: Header) -> HandleArray:
    """A HandleArray, best first as given."""
    return HandleArray(header=header, handles=[handle_to_msg(h, header) for h in handles])


def handles_to_markers(handles: Sequence[Handle], header: Header) -> MarkerArray:
    """Markers: each handle's cylinder (or box), its axis, its shells; a DELETEALL first."""
    markers = [Marker(header=header, ns=MARKER_NAMESPACE, action=Marker.DELETEALL)]
    marker_id = 0
    for handle in handles:
        rotation = _frame_with_z(handle.axis) if handle.box_rotation is None else \
            handle.box_rotation
        body = Marker(header=header, ns=MARKER_NAMESPACE, id=marker_id, action=Marker.ADD)
        body.pose.position = array_to_point(handle.center)
        body.pose.orientation = matrix_to_quaternion(rotation)
        if handle.kind == 'box' and handle.box_size is not None:
            body.type = Marker.CUBE
            body.scale.x, body.scale.y, body.scale.z = (float(v) for v in handle.box_size)
        else:
            body.type = Marker.CYLINDER
            body.scale.x = body.scale.y = 2.0 * float(handle.radius)
            body.scale.z = float(handle.extent)
        body.color = ColorRGBA(r=HANDLE_COLOUR[0], g=HANDLE_COLOUR[1], b=HANDLE_COLOUR[2],
                               a=HANDLE_COLOUR[3])
        marker_id += 1
        axis = Marker(header=header, ns=MARKER_NAMESPACE, id=marker_id, action=Marker.ADD,
                      type=Marker.LINE_LIST)
        half = 0.5 * float(handle.extent) * np.asarray(handle.axis)
        axis.points = [array_to_point(handle.center - half), array_to_point(handle.center + half)]
        axis.scale.x = AXIS_WIDTH
        axis.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
        marker_id += 1
        markers += [body, axis]
        shells = handle.shells
        if shells is not None and len(shells):
            centres = Marker(header=header, ns=MARKER_NAMESPACE, id=marker_id,
                             action=Marker.ADD, type=Marker.SPHERE_LIST)
            centres.points = [Point(x=float(c[0]), y=float(c[1]), z=float(c[2]))
                              for c in shells.center]
            centres.scale.x = centres.scale.y = centres.scale.z = 2.0 * AXIS_WIDTH
            centres.color = ColorRGBA(r=SHELL_COLOUR[0], g=SHELL_COLOUR[1], b=SHELL_COLOUR[2],
                                      a=SHELL_COLOUR[3])
            marker_id += 1
            markers.append(centres)
    return MarkerArray(markers=markers)


def _frame_with_z(axis: np.ndarray) -> np.ndarray:
    """A rotation whose z column is ``axis`` (a cylinder marker's length runs along z)."""
    z = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def handle_from_msg(msg: HandleMsg, *, base_frame: str) -> Handle:
    """The core Handle of a Handle message; its frame must be ``base_frame`` (or empty).

    Lengths must be finite and at most MAX_ABS_VALUE (radius and extent > 0), axes non-zero
    (they are normalised; a box's zero axis is its own z), the box orientation a finite
    non-zero quaternion (normalised), at most MAX_SHELLS shells and MAX_OBJECT_PARTS parts.

    Raises:
        InvalidInputError: an unknown kind, another frame, NaN/inf or out-of-range values,
            too many shells or parts; the message names the field.
    """
    if msg.header.frame_id not in ('', base_frame):
        raise InvalidInputError(f"handle is in frame '{msg.header.frame_id}'; this node needs "
                                f"handles in '{base_frame}' (the robot's base frame)")
    if msg.kind not in MSG_TO_KIND:
        raise InvalidInputError(
            f'handle kind {msg.kind} is unknown; valid: {HandleMsg.KIND_CYLINDER} (cylinder), '
            f'{HandleMsg.KIND_BOX} (box)')
    kind = MSG_TO_KIND[msg.kind]
    count = len(msg.cylinders)
    if count > MAX_SHELLS or len(msg.object_parts) > MAX_OBJECT_PARTS:
        raise InvalidInputError(
            f'handle has {count} cylinders and {len(msg.object_parts)} object_parts; at most '
            f'{MAX_SHELLS} and {MAX_OBJECT_PARTS} accepted')
    shells = ShellArray(
        center=np.array([point_to_array(c.center, name=f'handle cylinders[{i}].center')
                         for i, c in enumerate(msg.cylinders)]).reshape(count, 3),
        axis=np.array([direction_to_array(c.axis, name=f'handle cylinders[{i}].axis')
                       for i, c in enumerate(msg.cylinders)]).reshape(count, 3),
        radius=np.array([_length(f'handle cylinders[{i}].radius', c.radius)
                         for i, c in enumerate(msg.cylinders)], dtype=float),
        half_length=np.array([_length(f'handle cylinders[{i}].extent', c.extent) / 2.0
                              for i, c in enumerate(msg.cylinders)], dtype=float),
        rms=np.zeros(count), num_points=np.ones(count, dtype=int),
        cluster=np.full(count, msg.cluster_id))
    box = kind == 'box'
    span = (float(msg.object_span_min), float(msg.object_span_max))
    if (not np.all(np.isfinite(span)) or span[0] > 0.0 or span[1] < 0.0
            or max(-span[0], span[1]) > MAX_ABS_VALUE):
        raise InvalidInputError(f'handle object_span [{span[0]}, {span[1]}] m must be finite '
                                f'with -{MAX_ABS_VALUE:g} <= min <= 0 <= max <= '
                                f'{MAX_ABS_VALUE:g} (both 0: unknown)')
    if not np.isfinite(msg.score):
        raise InvalidInputError(f'handle score must be finite, got {msg.score}')
    box_size = vector3_to_array(msg.box_size, name='handle box_size') if box else None
    if box_size is not None and not np.all(box_size > 0.0):
        raise InvalidInputError(f'handle box_size must be > 0 m on every side for a box, got '
                                f'{box_size.tolist()}')
    box_rotation = quaternion_to_matrix(msg.box_orientation) if box else None
    if box_rotation is not None and not vector3_to_array(msg.axis, name='handle axis').any():
        axis = box_rotation[:, 2]  # a box's axis runs along its vertical edges (its own z)
    else:
        axis = direction_to_array(msg.axis, name='handle axis')
    parts = tuple(_part_from_msg(index, part) for index, part in enumerate(msg.object_parts))
    return Handle(kind=kind, center=point_to_array(msg.center, name='handle center'), axis=axis,
                  radius=_length('handle radius', msg.radius),
                  extent=_length('handle extent', msg.extent), score=float(msg.score),
                  shells=shells, cluster_id=int(msg.cluster_id), num_points=int(msg.num_points),
                  box_size=box_size, box_rotation=box_rotation,
                  object_span=None if span == (0.0, 0.0) else span, object_parts=parts)


def _length(name: str, value: float) -> float:
    """A length [m] of a Handle message: finite, > 0 and at most MAX_ABS_VALUE."""
    value = float(value)
    if not 0.0 < value <= MAX_ABS_VALUE:  # NaN fails too
        raise InvalidInputError(f'{name} = {value} m must be > 0 and <= {MAX_ABS_VALUE:g} m')
    return value


def _part_from_msg(index: int, msg: ObjectPartMsg) -> ObjectPart:
    try:
        size = vector3_to_array(msg.size, name='size')
        part = ObjectPart(center=point_to_array(msg.pose.position, name='center'),
                          rotation=quaternion_to_matrix(msg.pose.orientation), size=size)
    except InvalidInputError as exc:
        raise InvalidInputError(f'handle object_parts[{index}]: {exc}') from exc
    if not np.all(size > 0.0):
        raise InvalidInputError(f'handle object_parts[{index}]: its size must be > 0 m on '
                                f'every side, got {size.tolist()}')
    return part
