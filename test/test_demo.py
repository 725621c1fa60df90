"""The README's first command: the demo grasps the bottle through the nodes, shows the stages
as they run, reports from the Grasp result (and the sim's ground truth after it) and writes its
pictures; --gui without a display
fails at once with the reason."""

import re

import pytest

from ar601m_grasp.cli import main
from ar601m_grasp.pipeline import STAGES

pytestmark = pytest.mark.slow


def test_demo_lifts_the_bottle_through_the_nodes_and_writes_its_pictures(tmp_path, capsys):
    status = main(['demo', '--out', str(tmp_path)])
    output = capsys.readouterr().out
    assert status == 0, output
    for line in ('nodes up after', 'handle: cylinder', 'target: palm at', 'plan: ',
                 'force closure: yes', 'LIFTED', "the sim's ground truth: lift ",
                 'time per stage'):
        assert line in output, output
    # A line as each stage starts, in order, and as it ends.
    started = re.findall(r'^\s+\[\s*[\d.]+ s\] (\w+): ', output, flags=re.MULTILINE)
    assert started == list(STAGES), output
    for stage in STAGES:
        assert re.search(rf'{stage} done \([\d.]+ s\)', output), (stage, output)
    lift = float(re.search(r'ground truth: lift (\d+) mm', output).group(1))
    assert lift >= 100.0
    for name in ('camera_before', 'camera_after', 'cloud_handles', 'arm_path'):
        assert (tmp_path / 'demo' / f'{name}.png').stat().st_size > 10_000, name


def test_demo_with_the_gui_but_no_display_fails_with_the_reason(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv('DISPLAY', raising=False)
    status = main(['demo', '--gui', '--out', str(tmp_path)])
    output = capsys.readouterr().out
    assert status == 2, output
    assert 'error: SimulationError' in output and 'DISPLAY is not set' in output
    assert not (tmp_path / 'demo').exists()
