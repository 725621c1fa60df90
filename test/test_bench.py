"""The grasp bench: aggregation and tables on fabricated records, a crashed worker recorded and
survived, the `bench` command's exit codes, and one small real run."""

import json
import math
import os
import time

import numpy as np
import pytest

from ar601m_grasp.cli import main
from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.experiments import bench as bench_module
from ar601m_grasp.experiments.bench import (
    ERROR_STAGE,
    BenchRecord,
    BenchReport,
    progress_line,
    run_bench,
)
from ar601m_grasp.pipeline import PLAN_STAGES, STAGES

CRASH_SEED = 1  # of the stand-in trial below
STAND_IN_SECONDS = 0.3  # long enough to be in flight when the other worker dies


def _times(perceive: float, plan: float, *, upto: str = 'hold') -> dict[str, float]:
    """Stage times [s]: perceive and plan as given, 0.01 s for every other stage up to
    ``upto``."""
    stages = ('capture', *STAGES[:STAGES.index(upto) + 1])
    return {s: perceive if s == 'perceive' else plan if s == 'plan' else 0.01 for s in stages}


def _record(name: str, seed: int, stage: str = '', times: dict | None = None,
            rejected: int = 0, attempts: int = 1) -> BenchRecord:
    return BenchRecord(name, seed, success=not stage, failed_stage=stage,
                       message=f'{stage}: fabricated' if stage else 'lifted and held',
                       stage_times=times if times is not None else _times(0.05, 0.1),
                       seconds=1.0, rejected_draws=rejected, attempts=attempts)


@pytest.fixture
def report() -> BenchReport:
    records = (
        _record('bottle', 0, times=_times(0.10, 0.20)),  # latency 0.10 + 3 * 0.01 + 0.20
        _record('bottle', 1, times=_times(0.20, 0.30), rejected=2),
        _record('bottle', 2, times=_times(0.30, 0.40), attempts=2),  # one regrasp
        _record('bottle', 3, 'plan', _times(0.40, 1.00, upto='plan')),
        _record('cup', 0, 'hold', _times(0.05, 0.10), rejected=1),
        _record('cup', 1, ERROR_STAGE, {}),
        _record('cup', 2, 'target', _times(0.06, 0.0, upto='target')),
    )
    return BenchReport(records=records, objects=('bottle', 'cup'), jobs=2, wall_seconds=9.0)


def test_rows_count_trials_successes_and_failures_by_stage(report):
    bottle, cup, everything = report.rows()
    assert (bottle.object, cup.object, everything.object) == ('bottle', 'cup', 'all')
    assert (bottle.trials, bottle.successes, bottle.planned, bottle.lifted) == (4, 3, 3, 3)
    assert (cup.trials, cup.successes, cup.planned, cup.lifted) == (3, 0, 1, 1)
    assert bottle.success_rate == pytest.approx(0.75) and cup.success_rate == 0.0
    assert bottle.failures_text() == 'plan 1'
    assert cup.failures_text() == 'target 1, hold 1, error 1'  # pipeline order, then error
    assert everything.failures_text() == 'target 1, plan 1, hold 1, error 1'
    for row in report.rows():
        assert row.successes + sum(row.failures.values()) == row.trials
    assert everything.trials == bottle.trials + cup.trials == len(report.records)
    assert report.row('cup') == cup
    with pytest.raises(InvalidInputError, match='bottle, cup, all'):
        report.row('ladle')


def test_medians_and_the_latency_are_over_the_trials_that_ran_them(report):
    bottle, cup, everything = report.rows()
    # perceive ran in every bottle trial (0.1, 0.2, 0.3, 0.4); plan too (0.2, 0.3, 0.4, 1.0).
    assert bottle.stage_medians['perceive'] == pytest.approx(0.25)
    assert bottle.stage_medians['plan'] == pytest.approx(0.35)
    # The failed plan stage is timed, the stages after it are not.
    assert 'approach' in bottle.stage_medians and 'plan' in cup.stage_medians
    # Only the three planned bottle trials count: 0.33, 0.53, 0.73 s.
    assert bottle.latency_median == pytest.approx(0.53)
    assert bottle.latency_p95 == pytest.approx(0.53 + 0.9 * 0.20)
    assert cup.latency_median == pytest.approx(0.05 + 0.03 + 0.10)  # the 'hold' failure
    assert everything.latency_median == pytest.approx((0.33 + 0.53) / 2)
    record = report.records[0]
    assert record.latency == pytest.approx(sum(record.stage_times[s] for s in PLAN_STAGES))
    assert math.isnan(report.records[3].latency)  # failed at plan: no trajectory
    empty = BenchReport(records=(_record('ladle', 0, ERROR_STAGE, {}),), objects=('ladle',))
    assert math.isnan(empty.rows()[0].latency_median) and empty.rows()[0].stage_medians == {}


def test_markdown_has_a_row_per_object_and_lists_every_failure(report):
    text = report.markdown()
    lines = text.splitlines()
    for name, failures, rejected in (('bottle', 'plan 1', 2),
                                     ('cup', 'target 1, hold 1, error 1', 1)):
        assert any(line.startswith(f'| {name} |')
                   and f'| {failures} | {rejected} | 0 |' in line for line in lines)
    assert sum(line.startswith('| all |') for line in lines) == 2  # outcomes and times
    # Attempts per success: (1 + 1 + 2) / 3; grasp time: the median of 0.37, 0.57, 0.77 s.
    assert '| bottle | 4 | 3 | 3 | 75 % | plan 1 | 2 | 0 | 1.33 | 0.6 |' in lines
    assert '| cup | 3 | 1 | 1 | 0 % | target 1, hold 1, error 1 | 1 | 0 | - | - |' in lines
    assert '| all | 7 | 4 | 4 | 43 % | target 1, plan 1, hold 1, error 1 | 3 | 0 | 1.33 | 0.6 |' \
        in lines
    assert sum(line.startswith('- ') for line in lines) == 4
    assert 'median 430 ms' in text and 'NOT met' in text  # (0.33 + 0.53) / 2 > 0.3 s
    assert not any(line.startswith('- ') for line in report.markdown(failures=False).split('\n'))


def test_the_json_report_holds_every_record_and_row(report):
    data = json.loads(json.dumps(report.to_dict(), allow_nan=False))
    assert [row['object'] for row in data['rows']] == ['bottle', 'cup', 'all']
    assert len(data['records']) == 7
    assert data['rows'][1]['failures'] == {'target': 1, 'hold': 1, 'error': 1}
    assert data['records'][5]['failed_stage'] == ERROR_STAGE
    assert data['records'][5]['latency'] is None


def test_a_progress_line_names_the_trial_and_its_verdict(report):
    line = progress_line(report.records[3], 4, 7)
    assert line.startswith('[4/7] bottle seed 3') and 'FAILED at plan' in line
    assert 'ok' in progress_line(report.records[0], 1, 7)


def test_trials_are_interleaved_and_seeded_from_the_first_seed():
    tasks = bench_module._tasks(('bottle', 'cup'), 3, 5)
    assert [t[0] for t in tasks] == list(range(6))
    assert [(t[1], t[2]) for t in tasks[:4]] == [('bottle', 5), ('cup', 5), ('bottle', 6),
                                                ('cup', 6)]


def _stand_in_init() -> None:
    """A worker initializer that builds nothing."""


def _stand_in_trial(task) -> BenchRecord:
    """A trial that kills its worker for CRASH_SEED, else raises after a while (so it is still
    in flight when the other worker dies)."""
    _, name, seed, _ = task
    if seed == CRASH_SEED:
        os._exit(3)
    time.sleep(STAND_IN_SECONDS)
    raise RuntimeError(f'stand-in failure of seed {seed}')


@pytest.mark.slow
def test_a_dead_worker_is_blamed_alone_and_a_raising_trial_keeps_its_own_message():
    tasks = bench_module._tasks(('bottle',), 2, 0)
    finished: list[tuple[int, BenchRecord]] = []
    bench_module._execute(tasks, 2, lambda task, record: finished.append((task[0], record)),
                          function=_stand_in_trial, initializer=_stand_in_init)
    assert sorted(index for index, _ in finished) == [0, 1]  # each exactly once
    by_seed = {record.seed: record for _, record in finished}
    assert all(record.failed_stage == ERROR_STAGE for record in by_seed.values())
    assert 'worker process died' in by_seed[CRASH_SEED].message
    # Seed 0 was in flight when seed 1 killed the pool: rerun alone, it told its own failure.
    assert by_seed[0].message == 'RuntimeError: stand-in failure of seed 0'


def test_a_trial_that_raises_in_the_worker_is_an_error_record(monkeypatch):
    from ar601m_grasp.experiments import trial

    assert 'no solvers' in bench_module._run_task((0, 'cup', 4, True)).message
    monkeypatch.setattr(bench_module, '_worker_solvers', object())

    def broken_trial(*args, **kwargs):
        raise ValueError('a broken simulator')

    monkeypatch.setattr(trial, 'run_trial', broken_trial)
    record = bench_module._run_task((0, 'cup', 4, True))
    assert (record.object, record.seed, record.success) == ('cup', 4, False)
    assert record.failed_stage == ERROR_STAGE
    assert record.message == 'ValueError: a broken simulator'


def test_an_object_with_an_empty_region_fails_at_region_not_as_an_error(monkeypatch):
    from ar601m_grasp.errors import EmptyRegionError
    from ar601m_grasp.experiments import trial

    monkeypatch.setattr(bench_module, '_worker_solvers', object())

    def no_region(*args, **kwargs):
        raise EmptyRegionError('no cell of the table admits a grasp of this object')

    monkeypatch.setattr(trial, 'run_trial', no_region)
    record = bench_module._run_task((0, 'thin_rod', 3, False))
    assert not record.success and record.failed_stage == bench_module.REGION_STAGE
    assert record.message.startswith('no pose to draw: no cell of the table')
    assert not record.planned
    row = bench_module.BenchRow.of('thin_rod', [record])
    assert row.failures == {bench_module.REGION_STAGE: 1}


@pytest.mark.parametrize(('argv', 'words'), [
    (['--trials', '0'], 'trials must be an integer >= 1'),
    (['--jobs', '0'], 'jobs must be an integer >= 1'),
    (['--first-seed', '-1'], 'first seed must be an integer >= 0'),
    (['--objects', 'bottle,teapot'], "unknown object 'teapot'"),
    (['--objects', 'cup,cup'], 'named twice'),
    (['--objects', ','], 'no objects'),
    (['--min-success', '80'], 'fraction in [0, 1]'),
])
def test_bad_arguments_exit_2_with_the_reason(capsys, argv, words):
    status = main(['bench', *argv])
    captured = capsys.readouterr()
    assert status == 2
    assert captured.err.startswith('error:') and words in captured.err
    assert captured.out == ''


def test_min_success_sets_the_exit_status(capsys, monkeypatch, report):
    monkeypatch.setattr(bench_module, 'run_bench', lambda *args, **kwargs: report)
    assert main(['bench', '--min-success', '0.5']) == 1  # cup: 0 %
    captured = capsys.readouterr()
    assert 'cup: success 0% < --min-success 50%' in captured.err
    assert 'bottle:' not in captured.err
    assert '| bottle | 4 | 3 | 3 | 75 % | plan 1 |' in captured.out
    assert main(['bench', '--min-success', '0', '--json']) == 0
    assert json.loads(capsys.readouterr().out)['rows'][2]['trials'] == 7
    assert main(['bench']) == 0  # without --min-success the verdicts do not count


@pytest.mark.slow
def test_a_small_real_bench_times_every_stage_that_ran_at_two_poses():
    seen: list[tuple[str, int, int, int]] = []
    report = run_bench(['bottle'], trials=2, jobs=2, first_seed=0,
                       progress=lambda r, done, total: seen.append((r.object, r.seed, done,
                                                                    total)))
    assert [(r.object, r.seed) for r in report.records] == [('bottle', 0), ('bottle', 1)]
    assert sorted(s[1] for s in seen) == [0, 1] and [s[2:] for s in seen] == [(1, 2), (2, 2)]
    for record in report.records:
        assert record.failed_stage != ERROR_STAGE, record.message
        ran = STAGES if not record.failed_stage else \
            STAGES[:STAGES.index(record.failed_stage) + 1]
        assert {'capture', *ran} <= set(record.stage_times), record.stage_times
        assert all(t >= 0.0 for t in record.stage_times.values())
        assert record.seconds >= sum(record.stage_times.values())
    first, second = (r.pose for r in report.records)
    assert not np.allclose([first.x, first.y, first.yaw], [second.x, second.y, second.yaw])
    row = report.row('bottle')
    assert row.trials == 2 and row.successes + sum(row.failures.values()) == 2
    assert '| bottle | 2 |' in report.markdown()
