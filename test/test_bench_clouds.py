"""bench/bench_clouds.py's diff: how far handles moved between two detect outputs."""

import json
import math

import pytest

from bench import bench_clouds


def _row(kind, centre, axis, radius):
    return [kind, 0, 0.9, *centre, *axis, radius, 0.1]


def test_handle_deltas_measure_radius_centre_and_axis_of_same_kind_pairs():
    tilt = math.radians(10.0)
    old = [_row('cylinder', (0.4, 0.0, -0.1), (0.0, 0.0, 1.0), 0.030)]
    new = [_row('cylinder', (0.4, 0.003, -0.1), (0.0, -math.sin(tilt), math.cos(tilt)), 0.032)]
    moved, unmatched = bench_clouds.handle_deltas(old, new)
    assert unmatched == 0
    (radius_mm, centre_mm, axis_deg), = moved
    assert radius_mm == pytest.approx(2.0)
    assert centre_mm == pytest.approx(3.0)
    assert axis_deg == pytest.approx(10.0)


def test_handle_deltas_count_other_kinds_and_missing_partners():
    box = _row('box', (0.4, 0.0, -0.1), (0.0, 0.0, 1.0), 0.03)
    cylinder = _row('cylinder', (0.4, 0.0, -0.1), (0.0, 0.0, 1.0), 0.03)
    moved, unmatched = bench_clouds.handle_deltas([cylinder, box], [box])
    assert moved == []
    assert unmatched == 2


def test_diff_prints_the_deltas_and_fails_on_a_difference(tmp_path, capsys):
    old = _row('cylinder', (0.4, 0.0, -0.1), (0.0, 0.0, 1.0), 0.030)
    new = _row('cylinder', (0.4, 0.0, -0.1), (0.0, 0.0, 1.0), 0.031)
    a, b = tmp_path / 'a.json', tmp_path / 'b.json'
    a.write_text(json.dumps({'cup_0': [['check', [old]], ['trial', [old]]]}))
    b.write_text(json.dumps({'cup_0': [['check', [old]], ['trial', [new]]]}))
    assert bench_clouds.diff(a, a) == 0
    assert bench_clouds.diff(a, b) == 1
    out = capsys.readouterr().out
    assert '1 inputs with the same handles, 1 different' in out
    assert 'radius [mm]: median 1.00, max 1.00' in out
