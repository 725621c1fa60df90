"""The README's first command: the demo grasps the bottle, reports, and writes its pictures."""

import pytest

from ar601m_grasp.cli import main

pytestmark = pytest.mark.slow


def test_demo_lifts_the_bottle_and_writes_its_pictures(tmp_path, capsys):
    status = main(['demo', '--out', str(tmp_path)])
    output = capsys.readouterr().out
    assert status == 0, output
    for line in ('handle: cylinder', 'force closure: yes', 'LIFTED', 'time per stage'):
        assert line in output, output
    for name in ('camera_before', 'camera_after', 'cloud_handles', 'arm_path'):
        assert (tmp_path / 'demo' / f'{name}.png').stat().st_size > 10_000, name
