"""The grasp bench (issue 7, item 6): seeded simulated trials of each object, in parallel.

Trial ``i`` of every object runs with ``seed = noise_seed = first_seed + i`` (a seeded random
reachable pose and Kinect noise). The arm planner seeds OMPL for every plan
(PlannerConfig.seed), so two runs of the same bench give the same trials unless a time
budget (IK, planning) runs out on a busier machine. Trials are spread over worker
processes (the 'spawn' start method: PyBullet and OMPL do not survive a fork after use); each
worker builds ONE LocalSolvers (planners, IK seed table) and reuses it. A trial that raises,
or whose worker dies, is recorded as a failure at stage 'error' with its message: nothing is
lost. ``BenchReport`` aggregates: success rate and failures by stage per object, median time
per stage, and the cloud-to-trajectory latency (perceive + select + target + fingers + plan).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from ar601m_grasp.errors import EmptyRegionError, InvalidInputError
from ar601m_grasp.pipeline.selection import PLAN_STAGES, STAGES
from ar601m_grasp.sim.objects import OBJECT_NAMES

if TYPE_CHECKING:  # the workers import the simulator, the parent need not
    from ar601m_grasp.experiments.trial import TrialResult
    from ar601m_grasp.pipeline.solvers import LocalSolvers
    from ar601m_grasp.sim.placement import TablePose

ERROR_STAGE = 'error'  # a trial that raised or whose worker process died
# The object's reachable region is empty: no pose to draw (a failure, not an error: e.g. the
# thin rod, whose centre no open hand reaches clear of the table).
REGION_STAGE = 'region'
TIMED_STAGES = ('capture', *STAGES)  # run_trial times the Kinect capture too
LATENCY_TARGET_S = 0.300  # issue 7: cloud to planned arm trajectory, median
LATENCY_PERCENTILE = 95.0
# Small matrices on few cores: threaded BLAS/OpenMP in every worker only adds stalls.
SINGLE_THREAD_ENV = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')
START_METHOD = 'spawn'
MESSAGE_CHARS = 160  # a failure's message in the table's list

_worker_solvers: LocalSolvers | None = None  # one per worker process, see _init_worker
_worker_error = ''  # why the worker's pipeline could not be built


@dataclass(frozen=True)
class BenchRecord:
    """One trial of the bench.

    object: the object's name (or URDF); seed: the pose and noise seed; success, failed_stage
    ('' on success, ERROR_STAGE if it raised), message: the verdict; stage_times: wall time per
    stage that ran [s]; lift_height, slip: the lift check's figures [m] (NaN if not reached);
    pose: where the object stood (None if unknown); seconds: the whole trial's wall time [s];
    rejected_draws: random poses turned down before this one (no grasp pose there).
    """

    object: str
    seed: int
    success: bool
    failed_stage: str
    message: str
    stage_times: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    lift_height: float = math.nan
    slip: float = math.nan
    pose: TablePose | None = None
    seconds: float = math.nan
    rejected_draws: int = 0
    robot_verdict: bool | None = None  # the sequence's own verdict (None: the trial raised)
    attempts: int = 0  # grasps tried in motion (1 + regrasps; 0: none reached the approach)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'stage_times', MappingProxyType(dict(self.stage_times)))

    def __reduce__(self) -> tuple:
        # A mappingproxy does not pickle, and records travel back from the workers.
        values = [getattr(self, f.name) for f in fields(self)]
        return type(self), tuple(dict(v) if isinstance(v, Mapping) else v for v in values)

    @classmethod
    def from_trial(cls, result: TrialResult, *, seed: int, seconds: float) -> BenchRecord:
        """The record of a finished trial (``seconds``: its wall time [s])."""
        return cls(object=result.object_source, seed=seed, success=result.success,
                   failed_stage=result.failed_stage, message=result.message,
                   stage_times=result.stage_times,
                   lift_height=result.lift_height, slip=result.slip, pose=result.pose,
                   seconds=seconds, rejected_draws=result.rejected_draws,
                   robot_verdict=result.robot_verdict, attempts=result.attempts)

    @classmethod
    def error(cls, object_name: str, seed: int, message: str,
              seconds: float = math.nan, stage: str = ERROR_STAGE) -> BenchRecord:
        """A trial that raised or whose worker died (``stage`` REGION_STAGE: one that had no
        pose to draw)."""
        return cls(object=object_name, seed=seed, success=False, failed_stage=stage,
                   message=message, seconds=seconds)

    @property
    def planned(self) -> bool:
        """An arm trajectory was planned: every planning stage ran and none failed."""
        return (self.failed_stage not in (*PLAN_STAGES, ERROR_STAGE, REGION_STAGE)
                and all(stage in self.stage_times for stage in PLAN_STAGES))

    @property
    def lifted(self) -> bool:
        """The object came up with the palm (it may have slipped or fallen in the hold)."""
        return self.success or self.failed_stage == 'hold'

    @property
    def verdicts_disagree(self) -> bool:
        """The robot's own verdict differs from the ground truth's."""
        return self.robot_verdict is not None and self.robot_verdict != self.success

    @property
    def grasp_seconds(self) -> float:
        """The grasp's wall time [s]: every stage of the sequence (the capture before it left
        out), over all its attempts."""
        return sum(v for k, v in self.stage_times.items() if k != 'capture') \
            if self.stage_times else math.nan

    @property
    def latency(self) -> float:
        """Cloud to planned arm trajectory [s]: the planning stages' sum (NaN if none planned)."""
        return sum(self.stage_times[s] for s in PLAN_STAGES) if self.planned else math.nan

    def to_dict(self) -> dict:
        """A JSON-ready record (times [s], lengths [m]; NaN as None)."""
        pose = None if self.pose is None else {'x': self.pose.x, 'y': self.pose.y,
                                               'yaw': self.pose.yaw}
        return {'object': self.object, 'seed': self.seed, 'success': self.success,
                'failed_stage': self.failed_stage or None, 'message': self.message,
                'pose': pose, 'lift_height': _number(self.lift_height),
                'slip': _number(self.slip), 'latency': _number(self.latency),
                'seconds': _number(self.seconds), 'rejected_draws': self.rejected_draws,
                'robot_verdict': self.robot_verdict, 'attempts': self.attempts,
                'grasp_seconds': _number(self.grasp_seconds),
                'stage_times': {k: round(v, 5) for k, v in self.stage_times.items()}}


@dataclass(frozen=True)
class BenchRow:
    """One object's (or 'all' objects') figures.

    trials, planned, lifted, successes: counts; failures: failed trials per stage ('region'
    first, the pipeline's order, then 'error'); stage_medians: median wall time [s] of each
    stage over the trials that ran it; latency_median, latency_p95: cloud to trajectory [s]
    over the planned trials (NaN if none); rejected_draws: random poses turned down (no
    grasp pose there).
    """

    object: str
    trials: int
    planned: int
    lifted: int
    successes: int
    failures: Mapping[str, int]
    stage_medians: Mapping[str, float]
    latency_median: float
    latency_p95: float
    rejected_draws: int = 0
    disagreements: int = 0  # trials whose robot verdict differs from the ground truth's
    attempts_per_success: float = math.nan  # grasps tried in motion, mean over the successes
    success_seconds: float = math.nan  # the grasp's wall time [s], median over the successes

    @classmethod
    def of(cls, name: str, records: Sequence[BenchRecord]) -> BenchRow:
        """Aggregate ``records`` under the row name ``name``."""
        counts = Counter(r.failed_stage for r in records if not r.success)
        order = [REGION_STAGE, *STAGES, ERROR_STAGE]
        failures = {s: counts[s] for s in sorted(
            counts, key=lambda s: (order.index(s) if s in order else len(order), s))}
        medians = {s: float(np.median(times)) for s in TIMED_STAGES
                   if (times := [r.stage_times[s] for r in records if s in r.stage_times])}
        latencies = [r.latency for r in records if r.planned]
        successes = [r for r in records if r.success]
        return cls(object=name, trials=len(records), planned=len(latencies),
                   lifted=sum(r.lifted for r in records),
                   successes=sum(r.success for r in records),
                   failures=MappingProxyType(failures), stage_medians=MappingProxyType(medians),
                   latency_median=float(np.median(latencies)) if latencies else math.nan,
                   latency_p95=float(np.percentile(latencies, LATENCY_PERCENTILE))
                   if latencies else math.nan,
                   rejected_draws=sum(r.rejected_draws for r in records),
                   disagreements=sum(r.verdicts_disagree for r in records),
                   attempts_per_success=float(np.mean([r.attempts for r in successes]))
                   if successes else math.nan,
                   success_seconds=float(np.median([r.grasp_seconds for r in successes]))
                   if successes else math.nan)

    @property
    def success_rate(self) -> float:
        """Successes / trials (NaN with no trials)."""
        return self.successes / self.trials if self.trials else math.nan

    def failures_text(self) -> str:
        """Like 'plan 2, hold 1' ('-' when none failed)."""
        return ', '.join(f'{s} {n}' for s, n in self.failures.items()) or '-'

    def to_dict(self) -> dict:
        """JSON-ready (times [s])."""
        return {'object': self.object, 'trials': self.trials, 'planned': self.planned,
                'lifted': self.lifted, 'successes': self.successes,
                'success_rate': _number(self.success_rate), 'failures': dict(self.failures),
                'stage_medians': {k: round(v, 5) for k, v in self.stage_medians.items()},
                'latency_median': _number(self.latency_median),
                'latency_p95': _number(self.latency_p95),
                'rejected_draws': self.rejected_draws, 'disagreements': self.disagreements,
                'attempts_per_success': _number(self.attempts_per_success),
                'success_seconds': _number(self.success_seconds)}


@dataclass(frozen=True)
class BenchReport:
    """Every trial of a bench (in submission order) and its aggregates.

    objects: the objects' row order; jobs: worker processes; wall_seconds: the bench's wall
    time [s]; graspable: the poses were checked for a grasp pose (experiments.poses).
    """

    records: tuple[BenchRecord, ...]
    objects: tuple[str, ...]
    jobs: int = 1
    wall_seconds: float = math.nan
    graspable: bool = True

    def rows(self) -> tuple[BenchRow, ...]:
        """One row per object (in ``objects`` order), then 'all'."""
        rows = [BenchRow.of(name, [r for r in self.records if r.object == name])
                for name in self.objects]
        return (*rows, BenchRow.of('all', self.records))

    def row(self, name: str) -> BenchRow:
        """The row of one object (or 'all')."""
        for row in self.rows():
            if row.object == name:
                return row
        raise InvalidInputError(f'no row {name!r}; valid: {", ".join(self.objects)}, all')

    def markdown(self, *, failures: bool = True) -> str:
        """Two tables (outcomes; median times [ms]) and, with ``failures``, each failure."""
        rows = self.rows()
        seeds = sorted({r.seed for r in self.records})
        span = f'seeds {seeds[0]}..{seeds[-1]}' if seeds else 'no seeds'
        lines = [f'{len(self.records)} trial(s) of {len(self.objects)} object(s), {span}, '
                 f'{self.jobs} worker(s), wall {self.wall_seconds:.1f} s', '',
                 '| object | trials | planned | lifted | success | failures by stage | '
                 'poses rejected | robot verdict wrong | attempts per success | '
                 'grasp time per success [s] |',
                 '|---|---:|---:|---:|---:|---|---:|---:|---:|---:|']
        lines += [f'| {r.object} | {r.trials} | {r.planned} | {r.lifted} | '
                  f'{_percent(r.success_rate)} | {r.failures_text()} | {r.rejected_draws} | '
                  f'{r.disagreements} | {_fixed(r.attempts_per_success, 2)} | '
                  f'{_fixed(r.success_seconds, 1)} |' for r in rows]
        lines += ['', 'poses rejected: random draws from the reachable region at which no '
                      'collision-free grasp pose exists or part of the object is out of '
                      "the camera's view (experiments.poses), drawn again"
                  if self.graspable else "poses: the reachable region's raw draws (the object "
                  "on the table where the palm reaches its centre), drawn again only where "
                  "the object's box is not wholly in the camera's view (poses rejected); a "
                  "draw where no grasp is found counts as a failure",
                  '', 'attempts per success: grasps tried in motion (1 + regrasps), mean over '
                      'the successes; grasp time: the sequence from perceive to hold, all '
                      "attempts, median over the successes (the simulation's stepping "
                      'included)',
                  '', "success: the simulator's ground truth (OBJECTS.md's lift and slip); "
                      "robot verdict wrong: trials where the grasp's own verdict, from the "
                      "robot's senses, said otherwise"]
        lines += ['', 'median time per stage [ms] over the trials that ran it; cloud->traj = '
                  f'{" + ".join(PLAN_STAGES)} over the planned trials', '',
                  '| object | ' + ' | '.join(TIMED_STAGES) + ' | cloud->traj median | '
                  f'cloud->traj p{LATENCY_PERCENTILE:.0f} |',
                  '|---|' + '---:|' * (len(TIMED_STAGES) + 2)]
        lines += [f'| {r.object} | '
                  + ' | '.join(_ms(r.stage_medians.get(s, math.nan)) for s in TIMED_STAGES)
                  + f' | {_ms(r.latency_median)} | {_ms(r.latency_p95)} |' for r in rows]
        latency = rows[-1].latency_median
        verdict = 'no trial planned' if math.isnan(latency) else (
            'met' if latency < LATENCY_TARGET_S else 'NOT met')
        lines += ['', f'cloud to planned arm trajectory, median {_ms(latency)} ms: target < '
                      f'{LATENCY_TARGET_S * 1e3:.0f} ms {verdict}']
        failed = [r for r in self.records if not r.success]
        if failures and failed:
            lines += ['', 'failures:']
            lines += [f'- {r.object} seed {r.seed}: {_clip(r.message)}' for r in failed]
        return '\n'.join(lines)

    def to_dict(self) -> dict:
        """JSON-ready: the rows and every record."""
        return {'objects': list(self.objects), 'jobs': self.jobs,
                'wall_seconds': _number(self.wall_seconds),
                'latency_target': LATENCY_TARGET_S, 'graspable_poses': self.graspable,
                'rows': [r.to_dict() for r in self.rows()],
                'records': [r.to_dict() for r in self.records]}


def progress_line(record: BenchRecord, done: int, total: int) -> str:
    """One short line for a finished trial, e.g. '[3/10] cup seed 1: FAILED at plan 4.2 s'."""
    verdict = 'ok' if record.success else f'FAILED at {record.failed_stage}'
    return f'[{done}/{total}] {record.object} seed {record.seed}: {verdict} {record.seconds:.1f} s'


Progress = Callable[[BenchRecord, int, int], None]
_Task = tuple[int, str, int, bool]  # submission index, object, seed, graspable poses


def run_bench(objects: Iterable[str] = OBJECT_NAMES, trials: int = 20,
              jobs: int | None = None, *, first_seed: int = 0,
              progress: Progress | None = None, graspable: bool = False) -> BenchReport:
    """``trials`` seeded trials of each of ``objects`` on ``jobs`` worker processes.

    Args:
        objects: shipped object names (or object URDF paths), each once.
        trials: trials per object (>= 1); trial i uses seed = noise_seed = first_seed + i.
        jobs: worker processes (>= 1; default os.cpu_count()).
        first_seed: the first seed (>= 0).
        progress: called as ``progress(record, done, total)`` when each trial finishes.
        graspable: draw again where our own grasp search finds no grasp (run_trial's
            ``graspable``; the figure is then conditional on it). Default: the raw draws.
    Raises:
        InvalidInputError: an unknown or repeated object, or a bad count or seed (checked
            before any trial runs).
    """
    from ar601m_grasp.sim.objects import ObjectUrdfError, object_urdf_path

    names = tuple(objects)
    if not names:
        raise InvalidInputError(f'no objects to bench; valid: {", ".join(OBJECT_NAMES)}')
    for name in names:
        try:
            object_urdf_path(name)
        except ObjectUrdfError as exc:
            raise InvalidInputError(str(exc)) from exc
    if len(set(names)) != len(names):
        raise InvalidInputError(f'an object is named twice in {list(names)}')
    jobs = (os.cpu_count() or 1) if jobs is None else jobs
    for what, value, least in (('trials', trials, 1), ('jobs', jobs, 1),
                               ('first seed', first_seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise InvalidInputError(f'{what} must be an integer >= {least}, got {value!r}')
    for variable in SINGLE_THREAD_ENV:  # inherited by the spawned workers
        os.environ.setdefault(variable, '1')
    tasks = _tasks(names, trials, first_seed, graspable)
    results: dict[int, BenchRecord] = {}

    def finish(task: _Task, record: BenchRecord) -> None:
        results[task[0]] = record
        if progress is not None:
            progress(record, len(results), len(tasks))

    started = time.perf_counter()
    _execute(tasks, jobs, finish)
    return BenchReport(records=tuple(results[t[0]] for t in tasks), objects=names, jobs=jobs,
                       wall_seconds=time.perf_counter() - started, graspable=graspable)


def _tasks(names: Sequence[str], trials: int, first_seed: int, graspable: bool = False
           ) -> list[_Task]:
    """Interleaved (seed-major), so a partial run has about as many trials of each object."""
    pairs = [(name, first_seed + i) for i in range(trials) for name in names]
    return [(index, name, seed, graspable) for index, (name, seed) in enumerate(pairs)]


def _execute(tasks: Sequence[_Task], jobs: int, finish: Callable[[_Task, BenchRecord], None],
             *, function: Callable[[_Task], BenchRecord] | None = None,
             initializer: Callable[[], None] | None = None) -> None:
    """Run every task on up to ``jobs`` workers; ``finish`` gets each one's record exactly once.

    ``function`` and ``initializer`` (importable module-level functions; default _run_task and
    _init_worker) let a test stand in for the trial.
    """
    work = (function or _run_task, initializer or _init_worker)
    done: set[int] = set()

    def record(task: _Task, result: BenchRecord) -> None:
        done.add(task[0])
        finish(task, result)

    def alone(task: _Task) -> bool:
        single = deque([task])
        return not _run_pool(single, 1, record, work) and not single

    queue = deque(tasks)
    while queue:
        before = len(done)
        suspects = _run_pool(queue, min(jobs, len(queue)), record, work)
        # A dead worker breaks the whole pool: rerun each trial that was in flight alone, so
        # only one that kills a worker by itself is blamed.
        for task in suspects:
            if len(suspects) == 1 or not alone(task):
                record(task, BenchRecord.error(task[1], task[2], 'a worker process died '
                                               'during this trial (BrokenProcessPool)'))
        if queue and len(done) == before:  # the pool broke before any trial could start
            task = queue.popleft()
            record(task, BenchRecord.error(task[1], task[2], 'the worker pool broke before '
                                           'this trial could start (BrokenProcessPool)'))


def _run_pool(queue: deque[_Task], workers: int, finish: Callable[[_Task, BenchRecord], None],
              work: tuple[Callable[[_Task], BenchRecord], Callable[[], None]]) -> list[_Task]:
    """Run the queue's trials, at most ``workers`` in flight (so in flight means running).

    Returns the trials in flight when the pool broke (a worker died), [] once the queue is
    empty; trials not yet started stay in the queue.
    """
    context = multiprocessing.get_context(START_METHOD)
    suspects: list[_Task] = []

    def settle(future: Future[BenchRecord], task: _Task) -> None:
        exc = future.exception()
        if isinstance(exc, BrokenProcessPool):
            suspects.append(task)
        elif exc is not None:  # e.g. the record could not be sent back
            finish(task, BenchRecord.error(task[1], task[2], f'{type(exc).__name__}: {exc}'))
        else:
            finish(task, future.result())

    with ProcessPoolExecutor(max_workers=workers, mp_context=context,
                             initializer=work[1]) as pool:
        running: dict[Future[BenchRecord], _Task] = {}
        broken = False
        while (queue or running) and not suspects and not broken:
            try:
                while queue and len(running) < workers:
                    running[pool.submit(work[0], queue[0])] = queue[0]
                    queue.popleft()
            except BrokenProcessPool:  # broke since the last wait: the task stays queued
                broken = True
            if running:
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    settle(future, running.pop(future))
        # Once broken, every trial still in flight fails as well (or finished just before).
        for future in wait(running).done:
            settle(future, running.pop(future))
    return suspects


def _init_worker() -> None:
    """Build the worker's one GraspPipeline; a failure is kept and reported per trial."""
    global _worker_solvers, _worker_error
    try:
        from ar601m_grasp.pipeline.solvers import LocalSolvers
        from ar601m_grasp.pipeline.target import prepare_hand_target

        _worker_solvers = LocalSolvers()
        # As the hand_target node does at startup: the first trial is timed like the rest.
        prepare_hand_target(_worker_solvers.hand, _worker_solvers.target_configs)
    except Exception as exc:  # noqa: BLE001 - reported as every trial's 'error' verdict
        _worker_error = f'the worker could not build its pipeline: {type(exc).__name__}: {exc}'


def _run_task(task: _Task) -> BenchRecord:
    """One trial in a worker; whatever it raises becomes an 'error' record."""
    from ar601m_grasp.experiments.trial import run_trial

    _, name, seed, graspable = task
    if _worker_solvers is None:
        return BenchRecord.error(name, seed, _worker_error or 'the worker has no solvers')
    started = time.perf_counter()
    try:
        result = run_trial(name, seed=seed, noise_seed=seed, solvers=_worker_solvers,
                           graspable=graspable)
    except EmptyRegionError as exc:
        return BenchRecord.error(name, seed, f'no pose to draw: {exc}', stage=REGION_STAGE,
                                 seconds=time.perf_counter() - started)
    except Exception as exc:  # noqa: BLE001 - a bench records every failure and goes on
        return BenchRecord.error(name, seed, f'{type(exc).__name__}: {exc}',
                                 seconds=time.perf_counter() - started)
    return BenchRecord.from_trial(result, seed=seed, seconds=time.perf_counter() - started)


def _number(value: float) -> float | None:
    return None if not math.isfinite(value) else round(float(value), 5)


def _ms(seconds: float) -> str:
    if math.isnan(seconds):
        return '-'
    milliseconds = seconds * 1e3
    return f'{milliseconds:.1f}' if milliseconds < 10.0 else f'{milliseconds:.0f}'


def _fixed(value: float, digits: int) -> str:
    return '-' if math.isnan(value) else f'{value:.{digits}f}'


def _percent(rate: float) -> str:
    return '-' if math.isnan(rate) else f'{rate * 100:.0f} %'


def _clip(text: str) -> str:
    text = ' '.join(text.split())
    return text if len(text) <= MESSAGE_CHARS else text[:MESSAGE_CHARS - 3] + '...'
