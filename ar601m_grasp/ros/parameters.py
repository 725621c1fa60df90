"""ROS parameters declared from a config dataclass, validated, and read back into it.

The fields' metadata (see ``ar601m_grasp.ros.parameter_schema``) gives each parameter its
description, type and range; this module puts them on a node as ParameterDescriptors, turns
ROS's rejections into InvalidInputError, and keeps runtime updates inside the same limits.
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable
from typing import Any, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.ros.parameter_schema import (
    ARRAY_KINDS,
    ParameterKind,
    ParameterSpec,
    config_from_values,
    full_name,
    load_yaml_config,
    parameter_specs,
    validate_parameter,
)

__all__ = ['ParameterKind', 'ParameterSpec', 'add_validation_callback', 'check_request_value',
           'declare_from_dataclass', 'load_yaml_config', 'parameter_descriptor',
           'parameter_specs', 'read_config', 'validate_parameter']

ConfigT = TypeVar('ConfigT')
# IntegerRange bounds are int64; an open end of an integer range is stored as these.
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


def parameter_descriptor(spec: ParameterSpec, *, name: str) -> ParameterDescriptor:
    """The rcl_interfaces ParameterDescriptor of a spec: description, type, range, constraints.

    Ranges of scalars go into FloatingPointRange / IntegerRange (so ROS tools show and enforce
    them); ranges of arrays and choices are only in ``additional_constraints`` and enforced by
    the callback of ``add_validation_callback``.
    """
    descriptor = ParameterDescriptor(
        name=name, type=getattr(ParameterType, f'PARAMETER_{spec.kind.value}'),
        description=spec.description, additional_constraints=spec.valid_text(),
        read_only=spec.read_only, dynamic_typing=False)
    if spec.value_range is not None and spec.kind is ParameterKind.DOUBLE:
        lo, hi = spec.value_range
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if lo is None else lo,
            to_value=math.inf if hi is None else hi, step=0.0)]
    if spec.value_range is not None and spec.kind is ParameterKind.INTEGER:
        lo, hi = spec.value_range
        descriptor.integer_range = [IntegerRange(
            from_value=INT64_MIN if lo is None else lo,
            to_value=INT64_MAX if hi is None else hi, step=0)]
    return descriptor


def declare_from_dataclass(node: Node, config_cls: type[ConfigT], *, prefix: str = '',
                           reject_invalid_updates: bool = True) -> ConfigT:
    """Declare one ROS parameter per config field, read the values back, return the config.

    Values come from the node's overrides (its parameter YAML) or the fields' defaults.

    Args:
        prefix: namespace of the parameters ('detector' declares 'detector.min_radius').
        reject_invalid_updates: also install ``add_validation_callback`` for later updates.
    Raises:
        InvalidInputError: an override has the wrong type or an invalid value (the message
            names the parameter, the value and what is valid), or a required one is missing.
    """
    specs = parameter_specs(config_cls)
    for spec in specs:
        name = full_name(prefix, spec.name)
        ros_type = getattr(Parameter.Type, spec.kind.value)
        is_array = spec.kind in ARRAY_KINDS
        # A required field has no value and an empty list has no ROS type of its own: both are
        # declared by type, and an empty default is set below unless an override gave a value.
        by_type = spec.required or (is_array and not spec.default)
        value = ros_type if by_type else (list(spec.default) if is_array else spec.default)
        try:
            node.declare_parameter(name, value, parameter_descriptor(spec, name=name))
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            # exc.args[0] is ROS's message, which names the rejected value.
            raise InvalidInputError(
                f"parameter '{name}' of node '{node.get_name()}' rejected: {exc.args[0]}; "
                f'valid: {spec.valid_text()}') from exc
        if by_type and not spec.required:
            try:
                node.get_parameter(name)
            except ParameterUninitializedException:
                node.set_parameters([Parameter(name, ros_type, [])])
    config = read_config(node, config_cls, prefix=prefix)
    if reject_invalid_updates:
        add_validation_callback(node, config_cls, prefix=prefix)
    return config


def read_config(node: Node, config_cls: type[ConfigT], *, prefix: str = '') -> ConfigT:
    """The config from a node's current (declared) parameters, validated.

    Call it again after a parameter update to get the new frozen config.
    """
    return config_from_values(config_cls, _node_values(node, config_cls, prefix),
                              source=f"node '{node.get_name()}'", prefix=prefix)


def _plain(value: Any) -> Any:
    """A parameter value as validate_parameter takes it (rclpy gives arrays as array.array)."""
    return list(value) if isinstance(value, array.array) else value


def _node_values(node: Node, config_cls: type, prefix: str) -> dict[str, Any]:
    """The node's values of the config's parameters, by full name; unset ones left out."""
    values: dict[str, Any] = {}
    for spec in parameter_specs(config_cls):
        name = full_name(prefix, spec.name)
        try:
            values[name] = _plain(node.get_parameter(name).value)
        except ParameterUninitializedException:
            continue  # config_from_values reports the missing required value
    return values


def add_validation_callback(node: Node, config_cls: type, *,
                            prefix: str = '') -> Callable[[list[Parameter]], SetParametersResult]:
    """Reject updates of the config's parameters that would make an invalid config.

    Each update is checked as ``validate_parameter`` checks it, and the config is built with it
    (so the config's own __post_init__ checks run). A rejection is answered with
    SetParametersResult(successful=False, reason=<the error message>); parameters outside the
    config pass through. Scalar ranges are also enforced by ROS itself
    from the descriptor, before this callback runs, with ROS's own reason.

    Returns:
        the installed callback, for ``node.remove_on_set_parameters_callback``.
    """
    names = {full_name(prefix, spec.name) for spec in parameter_specs(config_cls)}

    def check(parameters: list[Parameter]) -> SetParametersResult:
        proposed = {p.name: _plain(p.value) for p in parameters if p.name in names}
        if not proposed:
            return SetParametersResult(successful=True)
        values = {**_node_values(node, config_cls, prefix), **proposed}
        try:
            # The whole config is built, so its own cross-field checks (__post_init__) run too.
            config_from_values(config_cls, values, source=f"node '{node.get_name()}'",
                               prefix=prefix)
        except ValueError as exc:  # InvalidInputError, or a config's own ValueError
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)
    return check


def check_request_value(what: str, value: Any, config_cls: type, parameter: str) -> Any:
    """A request field's ``value`` checked as parameter ``parameter`` of ``config_cls`` is
    (its type, finiteness and range): the limits of a value live with its parameter.

    Args:
        what: the field, for the message ('SolveFingers friction').
    Raises:
        InvalidInputError: naming the field, the value and what is valid.
    """
    specs = {spec.name: spec for spec in parameter_specs(config_cls)}
    spec = specs[parameter]  # a KeyError here is a bug of the caller, not of the request
    try:
        return validate_parameter(spec, value, full_name=parameter)
    except InvalidInputError:
        raise InvalidInputError(f'{what} = {value!r} is invalid; valid: {spec.valid_text()} '
                                f'(the range of the parameter {parameter!r})') from None
