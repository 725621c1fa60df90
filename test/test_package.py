"""The installed package: found through the ament index with its share files and executables.

These tests look at the venv that `make test` has just set up (AMENT_PREFIX_PATH = .venv).
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from ament_index_python.packages import (
    get_package_prefix,
    get_package_share_directory,
    get_resource,
)

REPO = Path(__file__).resolve().parent.parent
NODES = sorted(p.name for p in (REPO / 'nodes').iterdir()) if (REPO / 'nodes').is_dir() else []


@pytest.fixture(scope='module')
def prefix() -> Path:
    if not os.environ.get('AMENT_PREFIX_PATH'):
        pytest.fail('AMENT_PREFIX_PATH is not set: run the tests with `make test`')
    return Path(get_package_prefix('ar601m_grasp'))


def test_package_is_in_the_ament_index(prefix):
    content, _ = get_resource('packages', 'ar601m_grasp')
    assert content == ''
    assert (prefix / 'share' / 'ar601m_grasp' / 'package.xml').is_file()


def test_share_files_are_installed(prefix):
    share = Path(get_package_share_directory('ar601m_grasp'))
    for relative in ('urdf/ar601m_right_arm.urdf', *(
            str(p.relative_to(REPO)) for p in (REPO / 'config').glob('*.yaml')), *(
            str(p.relative_to(REPO)) for p in (REPO / 'urdf' / 'objects').glob('*.urdf'))):
        installed = share / relative
        assert installed.is_file(), relative
        assert installed.read_bytes() == (REPO / relative).read_bytes(), f'{relative} is stale'


@pytest.mark.parametrize('node', NODES)
def test_node_executables_are_where_ros2_run_looks(prefix, node):
    executable = prefix / 'lib' / 'ar601m_grasp' / node
    assert executable.is_file() and os.access(executable, os.X_OK), executable
    # The launcher must name a module whose main() exists in the installed package.
    code = executable.read_text()
    module = code.split('from ', 1)[1].split(' import', 1)[0]
    probe = f'import {module} as m; assert callable(m.main)'
    check = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                           cwd='/')
    assert check.returncode == 0, check.stderr


def test_command_line_entry_point_runs(prefix):
    tool = Path(sys.executable).parent / 'ar601m-grasp'
    result = subprocess.run([str(tool), '--help'], capture_output=True, text=True)
    assert result.returncode == 0 and 'workspace' in result.stdout


def test_the_interfaces_are_installed(prefix):
    share = Path(get_package_share_directory('ar601m_grasp_interfaces'))
    assert (share / 'action' / 'Grasp.action').is_file()


@pytest.mark.parametrize('node', NODES)
def test_each_node_runs_as_its_own_process_and_stops_on_ctrl_c(prefix, node, tmp_path):
    import signal
    import time

    executable = prefix / 'lib' / 'ar601m_grasp' / node
    env = dict(os.environ, PATH=f'{Path(sys.executable).parent}:{os.environ.get("PATH", "")}',
               ROS_DOMAIN_ID=str(100 + os.getpid() % 100), PYTHONUNBUFFERED='1')
    log = tmp_path / f'{node}.log'
    with open(log, 'w') as output:
        process = subprocess.Popen([str(executable)], stdout=output, stderr=subprocess.STDOUT,
                                   env=env, cwd=tmp_path)
        try:
            deadline = time.monotonic() + 60.0
            while 'ready' not in log.read_text() and time.monotonic() < deadline:
                assert process.poll() is None, log.read_text()
                time.sleep(0.2)
            assert 'ready' in log.read_text(), log.read_text()
            process.send_signal(signal.SIGINT)
            assert process.wait(timeout=20.0) == 0, log.read_text()
        finally:
            if process.poll() is None:
                process.kill()
