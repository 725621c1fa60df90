"""Test kit for packages that use ar601m_grasp: a fake robot for the grasp sequence, the node
graph started for a test (in this process or as processes, under a namespace, with ROS
arguments, waited for), and pytest fixtures (``pytest_plugins =
['ar601m_grasp.testing.pytest_plugin']``). See docs/testing_kit.md.

The graph's names load on first use (PEP 562): code that only needs FakeRobot, as the grasp
sequence's tests, imports no ROS.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ar601m_grasp.testing.environment import isolate_ros
from ar601m_grasp.testing.fake_robot import FakeRobot

if TYPE_CHECKING:
    from ar601m_grasp.testing.ros import executor_on, own_context, spin_until
    from ar601m_grasp.testing.running_graph import (
        MODES,
        GraphOptions,
        GraphStartError,
        ProcessGraph,
        RunningGraph,
        start_graph,
    )

_LAZY = {'executor_on': 'ros', 'own_context': 'ros', 'spin_until': 'ros',
         'MODES': 'running_graph', 'GraphOptions': 'running_graph',
         'GraphStartError': 'running_graph', 'ProcessGraph': 'running_graph',
         'RunningGraph': 'running_graph', 'start_graph': 'running_graph'}

__all__ = ['MODES', 'FakeRobot', 'GraphOptions', 'GraphStartError', 'ProcessGraph',
           'RunningGraph', 'executor_on', 'isolate_ros', 'own_context', 'spin_until',
           'start_graph']


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'ar601m_grasp.testing' has no attribute '{name}'; it "
                             f'has {__all__}')
    return getattr(importlib.import_module(f'ar601m_grasp.testing.{_LAZY[name]}'), name)
