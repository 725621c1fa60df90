"""The one helper for config dataclasses: a field with its description, valid range and
read-only flag (the metadata ``ros.parameter_schema`` turns into ROS parameter descriptors),
and the check of those ranges on construction."""

from __future__ import annotations

from dataclasses import field, fields, is_dataclass
from typing import Any

import numpy as np

from ar601m_grasp.errors import InvalidInputError


def param(default: Any, description: str, low: float | None = None,
          high: float | None = None, *, read_only: bool = False) -> Any:
    """A dataclass field: ``default``, its one-line ``description`` (with the unit), the
    inclusive valid range [low, high] (None: open), and whether it may change at run time."""
    metadata: dict[str, Any] = {'description': description}
    if read_only:
        metadata['read_only'] = True
    if low is not None or high is not None:
        metadata['range'] = (low, high)
    return field(default=default, metadata=metadata)


def check_ranges(config: Any) -> None:
    """InvalidInputError if a field of a config dataclass lies outside its metadata 'range'."""
    for spec in fields(config):
        value = getattr(config, spec.name)
        if is_dataclass(value):
            continue  # nested configs check themselves on construction
        bounds = spec.metadata.get('range')
        if bounds is None or isinstance(value, bool):
            continue
        low, high = bounds
        values = value if isinstance(value, tuple) else (value,)
        for item in values:
            if not isinstance(item, int | float) or not np.isfinite(item) or (
                    low is not None and item < low) or (high is not None and item > high):
                raise InvalidInputError(
                    f'{type(config).__name__}.{spec.name} = {value!r} is outside '
                    f'[{low}, {high}] ({spec.metadata["description"]})')
