"""Real Kinect scans: the mOSD fixture (two mugs of learn33) detected within tolerances, the
evaluator's ground truth and scoring, and the PCD reader. The full scans are read from
../shared/data when present (CI has it beside the checkout)."""

import math
from pathlib import Path

import numpy as np
import pytest

from ar601m_grasp.perception import HandleDetectorConfig, detect_handles
from ar601m_grasp.perception.files import load_pcd_fields
from bench import real_scans

FIXTURE = Path(__file__).parent / 'fixtures' / 'learn33_mugs.npz'
CONFIG = HandleDetectorConfig()
# Per object (two objects: a median is not telling): the radius maximum (5 mm); its
# axis goal is a median of 3 deg, and the tuning scans' worst object is 4.7 deg.
RADIUS_TOL = 0.005  # [m]
AXIS_TOL_DEG = 5.0
CENTRE_TOL = 0.005  # [m] off the truth's axis
SCAN_LEARN33 = real_scans.DATA_DIR / real_scans.MOSD_DIR / 'learn33.pcd'
MUGS = (5, 6)  # learn33's mugs; the window has an edge of the pot (3) too


def _fixture_scan() -> real_scans.Scan:
    with np.load(FIXTURE) as data:
        fields = {name: data[name] for name in data.files}
    return real_scans.labelled_scan('learn33_mugs', fields, CONFIG)


def test_the_fixture_mugs_are_cylinder_like_by_the_evaluator():
    scan = _fixture_scan()
    kinds = {o.object_id: o.kind for o in scan.objects}
    assert kinds == {3: 'wide', 5: 'cylinder', 6: 'cylinder'}
    for truth in scan.objects[1:]:
        # mugs of about 73-78 mm across (their width across the line of sight)
        assert 0.034 <= truth.radius <= 0.039
        assert real_scans.angle_deg(truth.axis, np.array([0.0, 0.0, 1.0])) <= 3.0


def test_both_mugs_of_the_real_fixture_are_found_as_cylinders_within_tolerances():
    scan = _fixture_scan()
    scores, timing, handles = real_scans.evaluate(scan, CONFIG, runs=1)
    assert timing['n_clusters'] >= 2
    assert [s.object_id for s in scores] == [3, *MUGS]
    assert scores[0].verdict == 'ok'  # no cylinder on the edge of the pot
    for score in scores[1:]:
        assert score.verdict == 'cylinder', score
        assert score.radius_error_mm <= 1e3 * RADIUS_TOL
        assert score.axis_error_deg <= AXIS_TOL_DEG
        assert score.centre_error_mm <= 1e3 * CENTRE_TOL


def test_without_the_viewpoint_the_fixture_is_still_found():
    # The config's default camera (the robot's head) is not this scan's: the silhouette
    # check then looks from the wrong side, and the fit must stay sane.
    scan = _fixture_scan()
    handles = detect_handles(scan.cloud_base, CONFIG)
    cylinders = [h for h in handles if h.kind == 'cylinder']
    for truth in scan.objects[1:]:
        near = [h for h in cylinders
                if real_scans.off_axis(h.center, truth.point, truth.axis) <= 0.01]
        assert near, f'object {truth.object_id} found'


@pytest.mark.skipif(not SCAN_LEARN33.exists(),
                    reason=f'the real scans are not at {SCAN_LEARN33.parent} (CI has them)')
@pytest.mark.parametrize(('name', 'object_id'), [('learn40', 3)])
def test_mugs_that_a_box_described_are_found_as_cylinders(name, object_id):
    # The table at their foot blocked every upright shell, so they got a box (4-9 mm too
    # narrow); objects with a box retry with the table ignored, and the cylinder that fits
    # the box's footprint replaces it.
    scan = real_scans.load(name, real_scans.DATA_DIR, CONFIG)
    scores, _, _ = real_scans.evaluate(scan, CONFIG, runs=1)
    score = next(s for s in scores if s.object_id == object_id)
    assert score.verdict == 'cylinder', score
    assert not any(h.startswith('box') for h in score.handles), score.handles
    assert score.radius_error_mm <= 1e3 * RADIUS_TOL
    assert score.axis_error_deg <= AXIS_TOL_DEG
    assert score.centre_error_mm <= 1e3 * CENTRE_TOL


def test_levelling_puts_the_table_at_the_base_link_height_and_up():
    scan = _fixture_scan()
    with np.load(FIXTURE) as data:
        label = data['label'].astype(int)
    table = scan.cloud_base[(label >= 1) & (label <= 9)]
    table = table[np.isfinite(table).all(axis=1)]
    assert abs(float(np.median(table[:, 2])) - real_scans.TABLE_TOP_Z_M) <= 0.001
    assert float(np.percentile(np.abs(table[:, 2] - real_scans.TABLE_TOP_Z_M), 90)) <= 0.006
    assert scan.camera_base[2] > real_scans.TABLE_TOP_Z_M + 0.3  # the camera looks down


def test_the_robust_cylinder_fit_recovers_a_cylinder_with_a_lid():
    rng = np.random.default_rng(3)
    angle = rng.uniform(-1.2, 1.2, 2000)  # the half facing the camera
    height = rng.uniform(0.0, 0.1, 2000)
    side = np.column_stack([0.5 + 0.03 * np.cos(angle + math.pi), 0.03 * np.sin(angle),
                            height])
    r = 0.03 * np.sqrt(rng.uniform(0, 1, 600))
    t = rng.uniform(0, 2 * math.pi, 600)
    lid = np.column_stack([0.5 + r * np.cos(t), r * np.sin(t), np.full(600, 0.1)])
    points = np.concatenate([side, lid]) + rng.normal(0, 0.001, (2600, 3))
    truth = real_scans.object_truth(1, points, 0.8, CONFIG)
    assert truth.kind == 'cylinder'
    assert abs(truth.radius - 0.03) <= 0.001
    assert real_scans.off_axis(truth.point, np.array([0.5, 0.0, 0.0]),
                               np.array([0.0, 0.0, 1.0])) <= 0.001
    assert truth.inlier_fraction >= 0.95  # the lid fits its cap


def test_a_box_is_not_cylinder_like():
    rng = np.random.default_rng(4)
    u, h = rng.uniform(-0.04, 0.04, 3000), rng.uniform(0, 0.1, 3000)
    faces = np.concatenate([np.column_stack([np.full(1500, 0.46), u[:1500], h[:1500]]),
                            np.column_stack([0.46 + 0.04 + u[1500:], np.full(1500, -0.04),
                                             h[1500:]])])
    truth = real_scans.object_truth(1, faces + rng.normal(0, 0.001, faces.shape), 0.8, CONFIG)
    assert truth.kind != 'cylinder'


def test_scoring_tells_found_other_missed_and_false_cylinders():
    cylinder = real_scans.ObjectCylinder(
        1, 100, np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.03, 0.9, (0.0, 0.1), 'cylinder', 0.8)
    bowl = real_scans.ObjectCylinder(
        2, 100, np.ones(3), np.array([0.0, 0.0, 1.0]), 0.04, 0.5, (0.0, 0.1), 'other', 0.8)

    class _Handle:
        def __init__(self, kind, center, radius):
            self.kind, self.center, self.radius, self.score = kind, np.asarray(center), radius, 1
            self.axis, self.extent = np.array([0.0, 0.0, 1.0]), 0.05

    on_axis = _Handle('cylinder', [0.002, 0.0, 0.05], 0.031)
    score = real_scans.score_object('s', cylinder, [on_axis])
    assert score.verdict == 'cylinder'
    assert score.radius_error_mm == pytest.approx(1.0)
    assert score.centre_error_mm == pytest.approx(2.0)
    off = _Handle('cylinder', [0.03, 0.0, 0.05], 0.03)  # off the axis by a radius
    assert real_scans.score_object('s', cylinder, [off]).verdict == 'other'
    assert real_scans.score_object('s', cylinder, [_Handle('box', [0, 0, 0], 0.02)]
                                   ).verdict == 'other'
    assert real_scans.score_object('s', cylinder, []).verdict == 'missed'
    assert real_scans.score_object('s', bowl, [on_axis]).verdict == 'false cylinder'
    assert real_scans.score_object('s', bowl, []).verdict == 'ok'


@pytest.mark.skipif(not SCAN_LEARN33.exists(),
                    reason=f'the real scans are not at {SCAN_LEARN33.parent} (CI has them)')
def test_a_full_compressed_scan_reads_as_640_by_480_with_its_labels():
    fields = load_pcd_fields(SCAN_LEARN33, ('label',))
    assert fields['x'].shape == (480, 640)
    labels = set(np.unique(fields['label']).tolist())
    assert {1, 20, 30, 40, 50, 60} <= labels
    finite = np.isfinite(fields['z'])
    assert 0.5 <= float(np.median(fields['z'][finite])) <= 1.5  # a table top 0.5-1.5 m away
