"""Style is checked with the tests: ruff with the ROS settings (line length 99, single quotes)."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_ruff_is_clean():
    result = subprocess.run(
        [sys.executable, '-m', 'ruff', 'check', '--no-cache', 'ar601m_grasp', 'test', 'bench',
         'examples', 'urdf', 'nodes', 'launch'], cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_mypy_is_clean():
    result = subprocess.run([sys.executable, '-m', 'mypy', '--no-incremental', 'ar601m_grasp'],
                            cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
