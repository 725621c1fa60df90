"""Write a node's parameter file (config/<node>.yaml) from its config dataclass: every
parameter with its default and, as a comment, its description, range and read-only flag.

Usage: python scripts/write_params_yaml.py NODE [NODE ...]  (node names of ros/graph.py)
"""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

from ar601m_grasp.ros.graph import NODES
from ar601m_grasp.ros.parameter_schema import ANY_NODE_KEY, parameter_specs

WIDTH = 99


def _value(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, tuple | list):
        return '[' + ', '.join(_value(v) for v in value) + ']'
    return repr(value)


def render(config_cls: type, header: str) -> str:
    lines = [f'# {line}' if line else '#' for line in header.splitlines()]
    lines += [f'# Keyed {ANY_NODE_KEY} (any namespace, any node name): give this file to this '
              'node only (ros/graph.py).', f'{ANY_NODE_KEY}:', '  ros__parameters:']
    tree: dict = {}
    for spec in parameter_specs(config_cls):
        *groups, leaf = spec.name.split('.')
        node = tree
        for group in groups:
            node = node.setdefault(group, {})
        node[leaf] = spec

    def emit(node: dict, indent: int) -> None:
        pad = ' ' * indent
        for key, item in node.items():
            if isinstance(item, dict):
                lines.append(f'{pad}{key}:')
                emit(item, indent + 2)
                continue
            note = item.description
            if item.value_range is not None:
                lo, hi = item.value_range
                note += f'; range [{lo}, {hi}]'
            if item.read_only:
                note += '; read-only'
            for text in textwrap.wrap(note, WIDTH - len(pad) - 2):
                lines.append(f'{pad}# {text}')
            lines.append(f'{pad}{key}: {_value(item.default)}')

    emit(tree, 4)
    return '\n'.join(lines) + '\n'


def main(names: list[str]) -> int:
    specs = {spec.name: spec for spec in NODES}
    for name in names:
        spec = specs[name]
        cls = spec.node_class().PARAMETERS
        path = Path(__file__).resolve().parent.parent / 'config' / Path(spec.params_file).name
        header = (f'Parameters of the {name} node: the fields of {cls.__name__} '
                  f'({cls.__module__}),\nwith their descriptions, units and ranges there '
                  '(written by scripts/write_params_yaml.py).')
        path.write_text(render(cls, header))
        print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
