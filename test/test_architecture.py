"""The package's layers, checked on its import statements (every import, at module level or
inside a function): the core imports no ROS and no simulator, the sequence no simulator, the
product never the experiment harness, and module-level imports form no circle."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / 'ar601m_grasp'
CORE = ('robot', 'perception', 'grasp', 'planning', 'pipeline')
# The command line is the edge where `trial` and `bench` hand over to the harness.
HARNESS_CLIENTS = ('ar601m_grasp.cli',)


def _modules() -> dict[str, Path]:
    found = {}
    for path in PACKAGE.rglob('*.py'):
        parts = path.relative_to(PACKAGE.parent).with_suffix('').parts
        name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
        found[name] = path
    return found


def _imports(path: Path, *, module_level_only: bool) -> set[str]:
    tree = ast.parse(path.read_text())
    nodes = tree.body if module_level_only else list(ast.walk(tree))
    names = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f'{node.module}.{alias.name}' for alias in node.names)
    return names


def _top(module: str) -> str:
    return module.split('.')[0]


def test_the_core_imports_no_ros_and_no_simulator():
    for name, path in _modules().items():
        if name.split('.')[1:2] and name.split('.')[1] in CORE:
            bad = {m for m in _imports(path, module_level_only=False)
                   if _top(m) in ('rclpy', 'pybullet', 'ar601m_grasp_interfaces')
                   or m.startswith(('ar601m_grasp.ros', 'ar601m_grasp.sim',
                                    'ar601m_grasp.experiments'))}
            assert not bad, f'{name} imports {sorted(bad)}'


def test_the_product_never_imports_the_experiments():
    for name, path in _modules().items():
        if name.startswith('ar601m_grasp.experiments') or name in HARNESS_CLIENTS:
            continue
        bad = {m for m in _imports(path, module_level_only=False)
               if m.startswith('ar601m_grasp.experiments')}
        assert not bad, f'{name} imports {sorted(bad)}'


def test_module_level_imports_form_no_circle():
    modules = _modules()
    graph = {name: {m for m in _imports(path, module_level_only=True) if m in modules
                    and m != name}
             for name, path in modules.items()}
    # A package imports its submodules through its __init__: an edge into a package counts
    # as an edge into the package module only.
    visiting, done, circles = set(), set(), []

    def visit(node: str, trail: list[str]) -> None:
        if node in done:
            return
        if node in visiting:
            circles.append(trail[trail.index(node):] + [node])
            return
        visiting.add(node)
        for nxt in sorted(graph[node]):
            # A module importing its own package's __init__ (or the reverse) is no circle of
            # ours: Python resolves parents first.
            if nxt.startswith(node + '.') or node.startswith(nxt + '.'):
                continue
            visit(nxt, [*trail, node])
        visiting.discard(node)
        done.add(node)

    for name in sorted(graph):
        visit(name, [])
    assert not circles, circles[:5]
