"""The parameters of a config dataclass: specs from field metadata, validation, ROS YAML files.

A core config is a (frozen) dataclass whose fields carry their documentation and limits::

    @dataclass(frozen=True)
    class HandleConfig:
        min_radius: float = field(default=0.01, metadata={
            'description': 'smallest handle radius accepted [m]', 'range': (0.002, 0.1)})
        method: str = field(default='ransac', metadata={
            'description': 'cylinder fit', 'choices': ('ransac', 'lsq')})

Metadata keys: 'description' (required), 'range' = (lo, hi), inclusive, either end None for
open (float, int and float-array fields, checked per element for arrays; a bool field may
carry (0, 1), which is ignored), 'choices' (float, int, str fields), 'read_only' (bool,
default False). A config's own __post_init__ checks (across fields) run on every build.

Supported field types: float (DOUBLE), int (INTEGER), bool (BOOL), str (STRING),
tuple[float, ...] / list[float] / tuple[float, float, float] (DOUBLE_ARRAY, a fixed length
when the tuple type lists its elements), tuple[str, ...] / list[str] (STRING_ARRAY), and a
nested config dataclass (its fields become '<field>.<name>', as nested YAML maps do in ROS).

Values are checked as strictly as ROS types them, so that a YAML file that loads here loads in
a node too: a float parameter needs a float (``1.0``, not ``1``, which ROS reads as an
integer), floats must be finite, an int is not a bool.

This module imports no rclpy, so the command line and the core can read the nodes' YAML
files without ROS; ``ar601m_grasp.ros.parameters`` declares the same specs on a node.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import re
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import yaml

from ar601m_grasp.errors import InvalidInputError

ConfigT = TypeVar('ConfigT')

METADATA_KEYS = ('description', 'range', 'choices', 'read_only')
ROS_PARAMETERS_KEY = 'ros__parameters'  # the standard ROS 2 parameter file layout
# The key of our parameter files: any node in any namespace (rcl's wildcard), so a file
# applies to its node under a namespace and a rename; each node is given only its own file.
ANY_NODE_KEY = '/**'
# Parameters every rclpy/rclcpp node declares itself; a parameter file may set them for all
# nodes ('/**'), so they are not typos of ours.
ROS_NODE_PARAMETERS = ('use_sim_time', 'start_type_description_service')
ROS_NODE_PARAMETER_PREFIXES = ('qos_overrides.',)


class ParameterKind(enum.Enum):
    """The ROS parameter type a field maps to (values: rcl_interfaces/ParameterType names)."""

    BOOL = 'BOOL'
    INTEGER = 'INTEGER'
    DOUBLE = 'DOUBLE'
    STRING = 'STRING'
    DOUBLE_ARRAY = 'DOUBLE_ARRAY'
    STRING_ARRAY = 'STRING_ARRAY'


_SCALAR_KINDS = {bool: ParameterKind.BOOL, int: ParameterKind.INTEGER,
                 float: ParameterKind.DOUBLE, str: ParameterKind.STRING}
_ELEMENT_ARRAY_KINDS = {float: ParameterKind.DOUBLE_ARRAY, str: ParameterKind.STRING_ARRAY}
_KIND_TEXT = {
    ParameterKind.BOOL: 'a bool (BOOL)', ParameterKind.INTEGER: 'an integer (INTEGER)',
    ParameterKind.DOUBLE: 'a finite float (DOUBLE; write 1.0, not 1)',
    ParameterKind.STRING: 'a string (STRING)',
    ParameterKind.DOUBLE_ARRAY: 'finite floats (DOUBLE_ARRAY; write 1.0, not 1)',
    ParameterKind.STRING_ARRAY: 'strings (STRING_ARRAY)',
}
ARRAY_KINDS = (ParameterKind.DOUBLE_ARRAY, ParameterKind.STRING_ARRAY)
_REQUIRED = object()  # the default of a field that has none


@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """One parameter: a field of a config dataclass with its type, default and limits.

    Attributes:
        name: dotted name relative to the prefix ('min_radius', 'fit.max_iterations').
        kind: the ROS parameter type.
        default: the field's default, or ``_REQUIRED`` when it has none.
        description: what the parameter does, with its unit.
        value_range: inclusive (lo, hi), None at an open end; None for no range.
        choices: the allowed values, or None.
        length: the required number of elements of an array, or None for any.
        container: tuple or list, what an array field holds.
        read_only: whether the parameter may change after it is declared.
    """

    name: str
    kind: ParameterKind
    default: Any
    description: str
    value_range: tuple[Any, Any] | None = None
    choices: tuple[Any, ...] | None = None
    length: int | None = None
    container: type = tuple
    read_only: bool = False

    @property
    def required(self) -> bool:
        """True when the field has no default, so a value must be given."""
        return self.default is _REQUIRED

    def valid_text(self) -> str:
        """What a valid value is, in words ('a finite float (DOUBLE...) in [0.01, 0.2]')."""
        text = _KIND_TEXT[self.kind]
        if self.kind in ARRAY_KINDS:
            count = 'any number of' if self.length is None else f'exactly {self.length}'
            text = f'a list of {count} {text}'
        if self.value_range is not None:
            lo, hi = ('-inf' if self.value_range[0] is None else self.value_range[0],
                      'inf' if self.value_range[1] is None else self.value_range[1])
            each = ', each' if self.kind is ParameterKind.DOUBLE_ARRAY else ''
            text += f'{each} in [{lo}, {hi}]'
        if self.choices is not None:
            text += ', one of ' + ', '.join(repr(choice) for choice in self.choices)
        return text


def full_name(prefix: str, name: str) -> str:
    """The ROS name of parameter ``name`` under ``prefix`` ('' or 'detector', dots stripped)."""
    prefix = prefix.strip('.')
    return f'{prefix}.{name}' if prefix else name


# --- specs from a dataclass ------------------------------------------------------------------

def _kind_of(owner: str, annotation: Any) -> tuple[ParameterKind, int | None, type]:
    """Kind, fixed length and container of a field's type annotation."""
    if annotation in _SCALAR_KINDS:
        return _SCALAR_KINDS[annotation], None, tuple
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (tuple, list) and args:
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            element, length = args[0], None
        elif origin is tuple and len(set(args)) == 1 and Ellipsis not in args:
            element, length = args[0], len(args)
        elif origin is list and len(args) == 1:
            element, length = args[0], None
        else:
            element, length = None, None
        if element in _ELEMENT_ARRAY_KINDS:
            return _ELEMENT_ARRAY_KINDS[element], length, origin
    raise InvalidInputError(
        f'{owner} has type {annotation!r}, which has no ROS parameter type; supported: float, '
        'int, bool, str, tuple[float, ...], tuple[float, float, ...] (fixed length), '
        'list[float], tuple[str, ...], list[str], a nested dataclass')


def _default_of(field: dataclasses.Field[Any], parent_default: Any) -> Any:
    if parent_default is not _REQUIRED:
        return getattr(parent_default, field.name)
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return _REQUIRED


def _bool_range(owner: str, kind: ParameterKind, value_range: Any) -> bool:
    """True for a bool field's range that admits both values ((0, 1), kept by configs that
    give every field a range): it says nothing and is dropped. Any other range on a bool is an
    error."""
    if kind is not ParameterKind.BOOL:
        return False
    if (isinstance(value_range, (tuple, list)) and len(value_range) == 2
            and value_range[0] in (0, None) and value_range[1] in (1, None)):
        return True
    raise InvalidInputError(f"{owner}: a bool field's 'range' can only be (0, 1), which admits "
                            f'both values, got {value_range!r}')


def _checked_range(owner: str, kind: ParameterKind, value_range: Any) -> tuple[Any, Any]:
    numeric = {ParameterKind.DOUBLE: (int, float), ParameterKind.DOUBLE_ARRAY: (int, float),
               ParameterKind.INTEGER: (int,)}
    if kind not in numeric:
        raise InvalidInputError(f"{owner}: 'range' applies to float, int and float-array "
                                f'fields, not {kind.value}')
    ok = (isinstance(value_range, (tuple, list)) and len(value_range) == 2 and all(
        end is None or (isinstance(end, numeric[kind]) and not isinstance(end, bool)
                        and math.isfinite(end)) for end in value_range))
    if not ok:
        ends = 'ints' if kind is ParameterKind.INTEGER else 'numbers'
        raise InvalidInputError(f"{owner}: 'range' must be (lo, hi) of finite {ends}, None for "
                                f'an open end, got {value_range!r}')
    lo, hi = value_range
    if kind is not ParameterKind.INTEGER:
        lo, hi = (None if lo is None else float(lo)), (None if hi is None else float(hi))
    if lo is not None and hi is not None and lo > hi:
        raise InvalidInputError(f"{owner}: 'range' {value_range!r} has lo > hi")
    return lo, hi


def _spec_of(owner: str, name: str, annotation: Any, default: Any,
             metadata: Mapping[str, Any]) -> ParameterSpec:
    unknown = sorted(set(metadata) - set(METADATA_KEYS))
    if unknown:
        raise InvalidInputError(f'{owner}: unknown metadata key(s) {unknown}; '
                                f'valid: {list(METADATA_KEYS)}')
    description = metadata.get('description')
    if not isinstance(description, str) or not description.strip():
        raise InvalidInputError(f"{owner} needs metadata 'description' (a non-empty str, with "
                                'the unit), as every ROS parameter of this package has one')
    kind, length, container = _kind_of(owner, annotation)
    value_range = None
    if metadata.get('range') is not None and not _bool_range(owner, kind, metadata['range']):
        value_range = _checked_range(owner, kind, metadata['range'])
    choices = None
    if metadata.get('choices') is not None:
        if kind not in (ParameterKind.DOUBLE, ParameterKind.INTEGER, ParameterKind.STRING):
            raise InvalidInputError(f"{owner}: 'choices' applies to float, int and str "
                                    f'fields, not {kind.value}')
        choices = tuple(metadata['choices'])
        if not choices:
            raise InvalidInputError(f"{owner}: 'choices' is empty")
    read_only = metadata.get('read_only', False)
    if not isinstance(read_only, bool):
        raise InvalidInputError(f"{owner}: 'read_only' must be a bool, got {read_only!r}")
    spec = ParameterSpec(name=name, kind=kind, default=default, description=description,
                         value_range=value_range, choices=choices, length=length,
                         container=container, read_only=read_only)
    if choices is not None:
        for choice in choices:
            validate_parameter(spec, choice, full_name=f'{owner} choice')
    if not spec.required:
        spec = dataclasses.replace(
            spec, default=validate_parameter(spec, default, full_name=f'{owner} default'))
    return spec


def _type_hints(config_cls: type) -> dict[str, Any]:
    """The resolved field types of a dataclass type (string annotations evaluated)."""
    if not (isinstance(config_cls, type) and dataclasses.is_dataclass(config_cls)):
        raise InvalidInputError(f'config_cls must be a dataclass type, got {config_cls!r}')
    try:
        return typing.get_type_hints(config_cls)
    except NameError as exc:
        raise InvalidInputError(f'cannot resolve the field types of {config_cls.__name__}: '
                                f'{exc} (define the types at module level)') from exc


def _specs(config_cls: type, path: str, parent_default: Any) -> list[ParameterSpec]:
    hints = _type_hints(config_cls)
    specs: list[ParameterSpec] = []
    for field in dataclasses.fields(config_cls):
        if not field.init:
            continue
        name = f'{path}.{field.name}' if path else field.name
        owner = f'{config_cls.__name__}.{field.name}'
        annotation, default = hints[field.name], _default_of(field, parent_default)
        if isinstance(annotation, type) and dataclasses.is_dataclass(annotation):
            specs.extend(_specs(annotation, name, default))
        else:
            specs.append(_spec_of(owner, name, annotation, default, field.metadata))
    return specs


def parameter_specs(config_cls: type) -> tuple[ParameterSpec, ...]:
    """The parameters of a config dataclass, nested dataclasses flattened to dotted names.

    Raises:
        InvalidInputError: a field lacks a description, has an unsupported type, bad metadata,
            or a default outside its own range or choices.
    """
    return tuple(_specs(config_cls, '', _REQUIRED))


# --- values ----------------------------------------------------------------------------------

_TYPE_CHECKS = {
    ParameterKind.BOOL: lambda value: isinstance(value, bool),
    ParameterKind.INTEGER: lambda value: isinstance(value, int) and not isinstance(value, bool),
    ParameterKind.DOUBLE: lambda value: isinstance(value, float) and math.isfinite(value),
    ParameterKind.STRING: lambda value: isinstance(value, str),
}


def _in_range(spec: ParameterSpec, value: Any) -> bool:
    """Whether a number lies in the spec's inclusive range (True without a range)."""
    if spec.value_range is None:
        return True
    lo, hi = spec.value_range
    return (lo is None or value >= lo) and (hi is None or value <= hi)


def validate_parameter(spec: ParameterSpec, value: Any, *, full_name: str) -> Any:
    """``value`` as the field holds it (arrays as the field's tuple or list), or an error.

    Raises:
        InvalidInputError: naming the parameter, the value and what is valid.
    """
    kind = spec.kind
    if kind in ARRAY_KINDS:
        element_kind = (ParameterKind.DOUBLE if kind is ParameterKind.DOUBLE_ARRAY
                        else ParameterKind.STRING)
        # array.array is a Sequence: rclpy hands DOUBLE_ARRAY values over as array('d').
        ok = (isinstance(value, Sequence) and not isinstance(value, (str, bytes))
              and all(_TYPE_CHECKS[element_kind](v) and _in_range(spec, v) for v in value)
              and (spec.length is None or len(value) == spec.length))
        convert = float if kind is ParameterKind.DOUBLE_ARRAY else str
        result: Any = spec.container(convert(v) for v in value) if ok else None
    else:
        ok = (_TYPE_CHECKS[kind](value) and _in_range(spec, value)
              and (spec.choices is None or value in spec.choices))
        result = float(value) if kind is ParameterKind.DOUBLE and ok else value
    if not ok:
        raise InvalidInputError(
            f"parameter '{full_name}' = {value!r} ({type(value).__name__}) is invalid; "
            f'valid: {spec.valid_text()}')
    return result


def _build(config_cls: type[ConfigT], values: Mapping[str, Any], path: str) -> ConfigT:
    hints = _type_hints(config_cls)
    kwargs: dict[str, Any] = {}
    for field in dataclasses.fields(config_cls):  # type: ignore[arg-type]
        name = f'{path}.{field.name}' if path else field.name
        annotation = hints[field.name]
        if isinstance(annotation, type) and dataclasses.is_dataclass(annotation):
            kwargs[field.name] = _build(annotation, values, name)
        elif field.init:
            kwargs[field.name] = values[name]
    return config_cls(**kwargs)


def config_from_values(config_cls: type[ConfigT], values: Mapping[str, Any], *,
                       source: str, prefix: str = '') -> ConfigT:
    """The config from parameter values keyed by full name (prefix included), validated.

    Missing names take the field's default; names outside the config are an error.

    Args:
        source: where the values came from, for messages (a file and node name).
    """
    specs = parameter_specs(config_cls)
    full = {full_name(prefix, spec.name): spec for spec in specs}
    unknown = sorted(set(values) - set(full))
    if unknown:
        raise InvalidInputError(
            f'{source}: unknown parameter(s) {unknown} for {config_cls.__name__}; '
            f'valid: {sorted(full)}')
    checked: dict[str, Any] = {}
    for name, spec in full.items():
        if name in values:
            checked[spec.name] = validate_parameter(spec, values[name], full_name=name)
        elif spec.required:
            raise InvalidInputError(f"{source}: parameter '{name}' has no default and was not "
                                    f'given; valid: {spec.valid_text()}')
        else:
            checked[spec.name] = spec.default
    return _build(config_cls, checked, '')


# --- YAML files ------------------------------------------------------------------------------

class _RosYamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader, also reading '1e-3' as a float, as the ROS (rcl) parser does."""


_RosYamlLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'),
    list('-+0123456789'))


def _flatten(mapping: Mapping[str, Any], path: str = '') -> dict[str, Any]:
    """Nested maps to dotted names, as ROS reads a parameter file."""
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f'{path}.{key}' if path else str(key)
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name))
        else:
            flat[name] = value
    return flat


def _node_pattern(key: str) -> re.Pattern[str]:
    """A YAML node key ('/**', '/ns/*', 'name') as a regex over '/ns/name' (rcl's wildcards)."""
    key = '/' + key.lstrip('/')
    pattern = re.escape(key).replace(r'/\*\*', '(/[^/]+)*').replace(r'\*', '[^/]*')
    return re.compile(f'^{pattern}$')


def load_yaml_config(path: str | Path, node_name: str, config_cls: type[ConfigT], *,
                     prefix: str = '') -> ConfigT:
    """Read a config from a standard ROS 2 parameter file, without ROS.

    The file maps node names to ``{ros__parameters: {...}}``; entries matching ``node_name``
    (a name, or '/namespace/name'; '*' and '/**' wildcards as in ROS) apply in file order.
    With a prefix, only parameters under ``prefix.`` belong to this config. The parameters
    that ROS nodes declare themselves (use_sim_time, qos_overrides.*) are skipped.

    Raises:
        InvalidInputError: unreadable file, no entry for the node, unknown parameter names
            (the valid ones are listed), or an invalid value.
    """
    path = Path(path)
    try:
        document = yaml.load(path.read_text(), Loader=_RosYamlLoader)  # noqa: S506 (safe)
    except (OSError, yaml.YAMLError) as exc:
        raise InvalidInputError(f'cannot read parameter file {path}: {exc}') from exc
    if not isinstance(document, Mapping):
        raise InvalidInputError(f'{path} must map node names to {{{ROS_PARAMETERS_KEY}: ...}}')
    target = '/' + node_name.lstrip('/')
    values: dict[str, Any] = {}
    matched = False
    for key, entry in document.items():
        if not _node_pattern(str(key)).match(target):
            continue
        if not isinstance(entry, Mapping) or not isinstance(entry.get(ROS_PARAMETERS_KEY),
                                                            Mapping):
            raise InvalidInputError(f"{path}: entry '{key}' must hold a map "
                                    f"'{ROS_PARAMETERS_KEY}'")
        matched = True
        values.update(_flatten(entry[ROS_PARAMETERS_KEY]))
    if not matched:
        raise InvalidInputError(
            f"{path} has no parameters for node '{node_name}'; its entries: {list(document)}")
    if prefix.strip('.'):
        start = prefix.strip('.') + '.'
        values = {name: value for name, value in values.items() if name.startswith(start)}
    values = {name: value for name, value in values.items() if not (
        name in ROS_NODE_PARAMETERS or name.startswith(ROS_NODE_PARAMETER_PREFIXES))}
    return config_from_values(config_cls, values, source=f'{path} [{node_name}]',
                              prefix=prefix)
