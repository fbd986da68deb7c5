"""Many runs at once: cases of scenarios, and variants of them, on Dask worker processes.

A :class:`RunTask` names a scenario file, the case to run (with the cases it carries from,
which run first in the same task), overrides for every case, and parameter values for
this run only. :func:`run_tasks` runs tasks on a Dask cluster -- by default a local one of
worker *processes* with one thread each (Python FMUs run under the GIL: processes run in
parallel, threads would not), or any Dask scheduler by address -- and returns one
:class:`RunOutcome` per task, in task order, also for tasks that failed.

What runs where:

* the client validates everything and builds the FMUs before anything is dispatched (no
  two workers build the same FMU, and a bad input fails before a worker starts);
* a worker loads each scenario once (:func:`_worker_scenario`), keeps its extracted FMUs
  between runs (:class:`cosim.engine.components.FmuCache`), ignores SIGINT (the terminal sends
  Ctrl-C to the whole process group: the client decides), and returns each run's Result;
* runs travel in *batches*: one Dask task runs several runs one after another, sized from
  the runs' measured wall time to about :data:`BATCH_SECONDS` (a Dask task costs the
  client's process, where a local cluster's scheduler runs, about 10 ms of CPU, which on a
  machine whose cores all run workers is taken from the runs; at the end batches shrink so
  that the workers finish together). The client keeps one batch per worker thread in flight and submits
  the next as soon as one comes back, so the batch size follows what it measures;
* a worker process that dies (an FMU that aborts) costs the runs it held: Dask retries
  them on another worker (``allowed-failures``); a batch that keeps killing its worker is
  split into single runs, each with Dask's retries again, and a run that still kills its
  worker is ``failed`` with "worker died"; the others complete;
* SIGINT/SIGTERM in the client: no new batch starts, the workers are told to stop after
  the run they are in (:func:`_stop`), what they finished within :data:`STOP_GRACE` comes
  back, the rest is cancelled; :class:`cosim.core.errors.RunInterrupted` carries the finished
  outcomes as its ``result``.
"""
from __future__ import annotations

import collections
import contextlib
import functools
import logging
import math
import os
import queue
import statistics
import time
import uuid
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

from cosim.core.errors import ConfigurationError, RunInterrupted
from cosim.engine import interrupts
from cosim.engine.components import FmuCache
from cosim.io.results import Result
from cosim.study.runner import run_case, versions
from cosim.study.scenario import load_scenario

__all__ = ["RunTask", "RunOutcome", "run_tasks", "execute", "execute_batch", "default_workers", "ALLOWED_FAILURES",
           "BATCH_SECONDS"]

#: how often Dask re-runs a task whose worker died before it is given up
ALLOWED_FAILURES = 2
#: wall time a batch of runs (one Dask task) aims at, s
BATCH_SECONDS = 1.0
#: the most runs in one batch
MAX_BATCH = 64
#: how long, after SIGINT/SIGTERM, the client waits for the runs in progress to come back, s
STOP_GRACE = 5.0
#: a local cluster with no worker for this long has lost them for good (a nanny restarts a dead
#: worker within seconds): its runs are failed instead of waited for. Not for --scheduler,
#: where an adaptive deployment may legitimately have no worker until it scales up.
WORKERLESS_GRACE = 60.0
#: an external scheduler (--scheduler) with no worker for this long: a warning that the runs
#: wait for one (they are not failed: an adaptive deployment may be scaling up)
WORKERLESS_NOTICE = 10.0

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunTask:
    """One run: a case of a scenario (after the cases it carries from) with its variant.

    Attributes
    ----------
    key : str
        Unique and stable across invocations (it names the run in results and for
        ``--resume``).
    scenario : str
        Path of the scenario (or SSP) file.
    case : str
        The case whose result is the run's.
    overrides : mapping
        Keyword arguments of :func:`cosim.study.scenario.load_scenario` for every case
        (``assignments``, ``stop_time``, ``step``, ``algorithm``, ``interface``, ...).
    parameters : mapping
        ``{instance: {parameter: value}}`` for ``case`` only (base names, vectors or
        elements as in a scenario file).
    backend, fmi_version, fmu_dir : as for :func:`cosim.study.runner.run_scenario`
    keep_timeseries : bool
        Return the time series too (else only metrics and metadata travel back).
    """

    key: str
    scenario: str
    case: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    parameters: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    backend: str = "fmu"
    fmi_version: int = 2
    fmu_dir: str | None = None
    keep_timeseries: bool = True


@dataclass
class RunOutcome:
    """What a task gave: its case's Result (None if none was produced), and how it ended.

    ``status`` is ``completed``, ``failed`` or ``interrupted``; ``results`` holds the
    Results of every case the task ran (the carried-from ones first); ``worker`` names
    the process that ran it.
    """

    key: str
    status: str
    error: str | None = None
    wall_time: float = 0.0
    results: dict[str, Result] = field(default_factory=dict)
    case: str = ""
    worker: str = ""

    @property
    def result(self) -> Result | None:
        return self.results.get(self.case)


def default_workers() -> int:
    """Worker processes of a local cluster by default: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


# -- in a worker -----------------------------------------------------------------------------

_SCENARIOS: dict[tuple, Any] = {}
_CACHE: list[Any] = []


def _worker_scenario(task: RunTask) -> Any:

    overrides = dict(task.overrides)
    key = (task.scenario, repr(sorted(overrides.items())))
    if key not in _SCENARIOS:
        _SCENARIOS[key] = load_scenario(task.scenario, **overrides)
    return _SCENARIOS[key]


def _fmu_cache() -> Any:
    """The FMUs extracted in this process, kept across runs (removed when it exits)."""
    if not _CACHE:
        import atexit


        _CACHE.append(FmuCache())
        atexit.register(_CACHE[0].cleanup)
    return _CACHE[0]


@functools.cache
def _versions() -> dict[str, str]:
    """:func:`cosim.study.runner.versions`, looked up once per process (it reads package metadata:
    milliseconds, a noticeable part of a short run)."""

    return versions()


def execute(task: RunTask) -> RunOutcome:
    """Run ``task`` here (a worker calls this); any failure is the outcome's, not raised."""

    started = time.perf_counter()
    outcome = RunOutcome(key=task.key, status="failed", case=task.case, worker=f"pid {os.getpid()}")
    try:
        scenario = _worker_scenario(task)
        package_versions = dict(_versions())
        fmu_dir = Path(task.fmu_dir) if task.fmu_dir else None
        for name in scenario.case_order([task.case]):
            case = scenario.cases[name]
            system = case.system
            if case.carry:
                carried: dict[str, dict[str, Any]] = {}
                for target, output in case.carry.items():
                    instance, _, parameter = target.partition(".")
                    carried.setdefault(instance, {})[parameter] = outcome.results[case.carry_from].text_outputs[output]
                system = system.with_parameters(carried)
            if name == task.case and task.parameters:
                system = system.with_parameters(task.parameters)
            result = run_case(scenario, name, system, task.backend, fmu_dir, False, package_versions,
                              task.fmi_version, cache=_fmu_cache())
            if not task.keep_timeseries:
                result = Result(timeseries=result.timeseries.iloc[0:0], metrics=result.metrics,
                                metadata=result.metadata)
            outcome.results[name] = result
            if not result.completed:
                outcome.status, outcome.error = result.status, f"case {name}: {result.metadata.get('error')}"
                break
        else:
            outcome.status = "completed"
    except Exception as error:  # noqa: BLE001 -- a failed run is a row, not a crash of the sweep
        outcome.error = str(error).splitlines()[0] if str(error) else type(error).__name__
    outcome.wall_time = time.perf_counter() - started
    return outcome


_STOPPED: set[str] = set()


def _stop(batch_id: str) -> None:
    """Tell this worker process to start no further run of sweep ``batch_id`` (the client
    calls it on every worker with ``Client.run``, which runs beside the task thread)."""
    _STOPPED.add(batch_id)


def execute_batch(tasks: Sequence[RunTask], batch_id: str = "") -> list[RunOutcome]:
    """Run ``tasks`` here one after another (a worker calls this); stops early, returning
    what it finished, once the client has called :func:`_stop` for ``batch_id``."""
    outcomes = []
    for task in tasks:
        if batch_id in _STOPPED:
            break
        outcomes.append(execute(task))
    return outcomes


def _ignore_sigint_plugin() -> Any:
    """A Dask worker plugin: a worker process leaves Ctrl-C to the client (it would otherwise
    stop in the middle of an FMU call; the client cancels what it wants cancelled)."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreSigint(WorkerPlugin):
        name = "robocosim-ignore-sigint"

        def setup(self, worker: Any) -> None:
            import signal

            try:
                signal.signal(signal.SIGINT, signal.SIG_IGN)
            except ValueError:  # not the main thread: nothing to protect
                pass

    return IgnoreSigint()


# -- in the client -----------------------------------------------------------------------------

def configure_dask() -> None:
    """Dask settings for runs of FMUs (set before a cluster starts: its workers take them)."""
    import dask

    dask.config.set({
        "distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
        "distributed.worker.daemon": False,
        # a worker holds only the task it runs (the default 1.1 gives it the next one too):
        # Dask counts a worker's death against every task the worker holds
        "distributed.scheduler.worker-saturation": 1.0,
        # a worker's own upkeep runs beside the runs, under the same GIL: its statistical
        # profiler (a stack sample every 10 ms), its system and memory monitors and event-loop
        # health ticks cost a few percent of a short run; these runs need none of them
        "distributed.worker.profile.enabled": False,
        "distributed.admin.system-monitor.interval": "2s",
        "distributed.worker.memory.monitor-interval": "1s",
        "distributed.admin.tick.interval": "500ms",
    })


def _client(workers: int | None, scheduler: str | None) -> tuple[Any, Any]:
    from dask.distributed import Client, LocalCluster

    configure_dask()
    if scheduler:
        try:
            return Client(scheduler, timeout="10s"), None
        except (OSError, TimeoutError, ValueError) as error:
            reason = str(error).splitlines()[0] if str(error) else type(error).__name__
            raise ConfigurationError(f"cannot use the Dask scheduler at {scheduler}: {reason}") from None
    with warnings.catch_warnings():  # the scheduler's HTTP server moves off a taken port 8787: fine
        warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
        cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
    return Client(cluster), cluster


def run_tasks(tasks: Sequence[RunTask], workers: int | None = None, scheduler: str | None = None,
              on_outcome: Callable[[RunOutcome], None] | None = None,
              progress: bool = False, description: str = "runs") -> list[RunOutcome]:
    """Run ``tasks`` on Dask; one outcome per task, in task order.

    Parameters
    ----------
    tasks : sequence of RunTask
        Validated runs (see :func:`cosim.study.sweep.plan_sweep` for sweeps); keys must be unique.
    workers : int, optional
        Worker processes of the local cluster (default: :func:`default_workers`); 0 runs
        the tasks in this process, one after another (no isolation: for debugging).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``) to use instead.
    on_outcome : callable, optional
        Called in this process with each outcome as it arrives (to save it at once).
    progress : bool
        A progress bar over runs, with failures counted.

    Raises
    ------
    RunInterrupted
        On SIGINT/SIGTERM; ``error.result`` is the list of outcomes finished so far.
    """
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise ValueError("run keys must be unique")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ConfigurationError(f"the number of workers must be 0 (no Dask) or more, got {workers!r}")
    outcomes: dict[str, RunOutcome] = {}
    bar = _bar(len(tasks), progress, description)
    failed = [0]

    def arrived(outcome: RunOutcome) -> None:
        outcomes[outcome.key] = outcome
        if on_outcome is not None:
            on_outcome(outcome)
        if bar is not None:
            failed[0] += outcome.status != "completed"
            bar.set_postfix_str(f"{failed[0]} failed" if failed[0] else "", refresh=False)
            bar.update(1)

    try:
        with interrupts.deferred():
            if workers == 0 and not scheduler:
                for task in tasks:
                    if interrupts.pending():
                        break
                    arrived(execute(task))
            elif tasks:
                _run_on_dask(tasks, workers, scheduler, arrived)
            received = interrupts.pending()
    finally:
        if bar is not None:
            bar.close()
    if received is not None:
        done = [outcomes[k] for k in keys if k in outcomes]
        raise RunInterrupted(f"interrupted after {len(done)} of {len(tasks)} {description}", result=done,
                             signal=received)
    return [outcomes[k] for k in keys]


def _batch_size(walls: Sequence[float], remaining: int, threads: int) -> int:
    """Runs per batch: about BATCH_SECONDS of work at the median wall time measured so far
    (1 before anything is measured), fewer near the end so the last batches spread over
    every worker thread."""
    if not walls:
        return 1
    typical = max(statistics.median(walls), 1e-4)
    balance = math.ceil(remaining / (2 * max(threads, 1)))
    return max(1, min(int(BATCH_SECONDS / typical), balance, MAX_BATCH))


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """Dask's own log lines about a dying worker, a lost result being recomputed, a run given
    up: each run's row says what became of it, so they are kept off the terminal."""
    import distributed  # noqa: F401 -- its loggers exist once it is imported

    names = ["distributed"] + [n for n in logging.root.manager.loggerDict if n.startswith("distributed.")]
    loggers = [logging.getLogger(n) for n in names]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


def _run_on_dask(tasks: Sequence[RunTask], workers: int | None, scheduler: str | None,
                 arrived: Callable[[RunOutcome], None]) -> None:
    with _quiet_distributed():
        _dispatch(tasks, workers, scheduler, arrived)


def _dispatch(tasks: Sequence[RunTask], workers: int | None, scheduler: str | None,
              arrived: Callable[[RunOutcome], None]) -> None:
    from distributed import KilledWorker

    client, cluster = _client(workers, scheduler)
    batch_id = uuid.uuid4().hex
    try:
        client.register_plugin(_ignore_sigint_plugin())
        waiting = collections.deque(tasks)
        alone: collections.deque[RunTask] = collections.deque()  # from batches that killed their worker
        in_flight: dict[Any, list[RunTask]] = {}
        walls: collections.deque[float] = collections.deque(maxlen=64)
        done: queue.SimpleQueue[Any] = queue.SimpleQueue()  # futures, put by Dask's thread as they finish
        threads = {"count": 0, "checked": -math.inf, "none_since": None, "noticed": False}

        def thread_count() -> int:
            if time.monotonic() - threads["checked"] > 1.0:
                present = sum(client.nthreads().values())
                threads["count"] = max(1, present)
                threads["checked"] = time.monotonic()
                threads["none_since"] = (threads["none_since"] or threads["checked"]) if not present else None
            return threads["count"]

        def workerless_for() -> float:
            """Seconds since the scheduler last had a worker (0 while it has one)."""
            thread_count()
            since = threads["none_since"]
            return 0.0 if since is None else time.monotonic() - since

        def fill() -> None:
            # one batch per worker thread, no more: Dask counts a worker's death against every
            # task the worker holds, and a run waiting behind one that kills its worker must
            # not be taken for a killer; the next batch is submitted as soon as one finishes
            count = thread_count()
            while (alone or waiting) and len(in_flight) < count:
                if alone:
                    batch = [alone.popleft()]
                else:
                    size = _batch_size(walls, len(waiting), count)
                    batch = [waiting.popleft() for _ in range(min(size, len(waiting)))]
                future = client.submit(execute_batch, batch, batch_id, pure=False,
                                       key=f"robocosim-{batch[0].key}-{len(batch)}-{uuid.uuid4().hex[:8]}")
                in_flight[future] = batch
                future.add_done_callback(done.put)

        def collect(ready: dict[Any, list[RunTask]]) -> None:
            finished = [f for f in ready if f.status == "finished"]
            values = dict(zip(finished, client.gather(finished))) if finished else {}
            for future, batch in ready.items():
                if future in values:
                    for outcome in values[future]:
                        walls.append(outcome.wall_time)
                        arrived(outcome)
                    future.release()
                    continue
                try:
                    error: BaseException | None = future.exception(timeout=10)
                except Exception as gone:  # cancelled, lost connection, ...
                    error = gone
                if isinstance(error, KilledWorker) and len(batch) > 1:
                    alone.extend(batch)  # find the run that kills its worker: one at a time
                else:
                    if isinstance(error, KilledWorker):
                        text = f"worker died (the run was tried {ALLOWED_FAILURES + 1} times)"
                    else:
                        text = f"{type(error).__name__}: {error}".splitlines()[0]
                    for task in batch:
                        arrived(RunOutcome(key=task.key, status="failed", case=task.case, error=text))
                future.release()

        def ready(timeout: float) -> dict[Any, list[RunTask]]:
            """The batches finished (done, failed or lost), taken out of ``in_flight``."""
            try:
                futures = [done.get(timeout=timeout)]
            except queue.Empty:
                return {}
            while not done.empty():
                futures.append(done.get())
            return {f: in_flight.pop(f) for f in futures if f in in_flight}

        fill()
        while in_flight and not interrupts.pending():
            finished = ready(0.1)
            if finished:
                fill()  # the workers' next batches first, then these results
                collect(finished)
            elif cluster is None:  # an external scheduler: wait for workers, and say so once
                if not threads["noticed"] and workerless_for() > WORKERLESS_NOTICE:
                    threads["noticed"] = True
                    log.warning("no Dask worker at %s for %g s: the runs wait for one (Ctrl-C stops them; "
                                "finished runs are kept)", scheduler, WORKERLESS_NOTICE)
            elif workerless_for() > WORKERLESS_GRACE:
                text = f"no Dask worker left (the local cluster had none for {WORKERLESS_GRACE:g} s)"
                for batch in list(in_flight.values()) + [list(waiting), list(alone)]:
                    for task in batch:
                        arrived(RunOutcome(key=task.key, status="failed", case=task.case, error=text))
                client.cancel(list(in_flight))
                in_flight.clear()
                waiting.clear()
                alone.clear()
        if in_flight:  # interrupted: keep what the workers finish before they stop
            try:
                client.run(_stop, batch_id)
            except Exception:  # a worker gone meanwhile: its runs are lost anyway
                pass
            deadline = time.monotonic() + STOP_GRACE
            while in_flight and time.monotonic() < deadline:
                collect(ready(0.1))
            client.cancel(list(in_flight))
    finally:
        client.close(timeout=10)
        if cluster is not None:
            cluster.close(timeout=10)


def _bar(total: int, enabled: bool, description: str) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="run", desc=description, dynamic_ncols=True, leave=False, delay=0.5)
