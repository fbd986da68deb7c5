"""``robocosim reproduce``: every paper scenario's cases on local worker processes, each
scenario's results saved as ``robocosim run`` saves them, and one report of them all.

What runs where (:mod:`cosim.study.parallel` does the dispatching):

* this process loads and validates every scenario (with the overrides) and builds every FMU
  before anything is dispatched, so a bad input fails at once and no two workers build;
* one task per case that no other case carries from; a case that carries from another runs
  in the same task after it (:func:`cosim.study.parallel.execute` runs the chain), so a chain of
  five learning runs is one task that returns five results; the longest tasks go first;
* as the last task of a scenario arrives, the scenario's ResultSet is saved atomically into
  ``OUT/<scenario>/`` (:meth:`cosim.io.results.ResultSet.save`); ``OUT/reproduce.json``
  records the run (workers, wall time, machine load).

The HTML report of what is on disk is presentation, a layer above:
:func:`cosim.presentation.report.reproduce_with_report` (``robocosim.reproduce`` and the CLI)
runs this, then writes ``OUT/report.html`` (also after an interrupt, for what was saved).
"""
from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from cosim.core.errors import ConfigurationError, ResultError, RunInterrupted
from cosim.io.results import Result, ResultSet
from cosim.io.storage import check_target
from cosim.study.parallel import RunOutcome, RunTask, default_workers, run_tasks
from cosim.study.runner import prepare_fmus, set_metadata
from cosim.study.scenario import Scenario, load_scenario, scenario_names

__all__ = ["reproduce", "Reproduction", "paper_scenarios", "plan_tasks", "PAPER_PREFIX", "REPORT_FILE",
           "RUN_FILE"]

#: shipped scenarios whose name starts so reproduce a seed paper
PAPER_PREFIX = "seed"
REPORT_FILE = "report.html"
RUN_FILE = "reproduce.json"


def paper_scenarios() -> list[str]:
    """The shipped scenarios of the seed papers (``seed*``), by name."""
    return [name for name in scenario_names() if name.startswith(PAPER_PREFIX)]


@dataclass
class Reproduction:
    """What :func:`reproduce` did: the result sets (scenario -> ResultSet, as saved), where."""

    out: Path
    results: dict[str, ResultSet]
    wall_time: float
    workers: int
    outcomes: list[RunOutcome] = field(default_factory=list)
    #: what ``reproduce.json`` records (the report's environment section shows it)
    info: dict[str, Any] = field(default_factory=dict)
    #: the HTML report, where one was written (:func:`cosim.presentation.report.reproduce_with_report`)
    report: Path | None = None

    @property
    def directories(self) -> list[Path]:
        """The saved scenarios' result directories, in the order they were given."""
        return [self.out / name for name in self.info.get("scenarios", self.results) if name in self.results]

    @property
    def completed(self) -> bool:
        """Whether every case of every scenario reached its stop time."""
        return all(o.status == "completed" for o in self.outcomes) and all(r.completed for r in self.results.values())


def _cost(scenario: Scenario, case: str) -> float:
    """Communication steps of the case's task (its chain included): to start the longest first."""
    return sum(scenario.cases[n].system.stop_time / scenario.cases[n].system.step for n in scenario.case_order([case]))


def plan_tasks(scenarios: Iterable[Scenario], overrides: dict[str, Any], backend: str = "fmu",
               fmu_dir: Path | None = None) -> list[RunTask]:
    """One task per case that no other case carries from, longest first (keys ``scenario/case``)."""
    tasks: list[tuple[float, RunTask]] = []
    for scenario in scenarios:
        carried_from = {c.carry_from for c in scenario.cases.values() if c.carry_from}
        for name in scenario.cases:
            if name in carried_from:
                continue
            task = RunTask(key=f"{scenario.name}/{name}", scenario=str(Path(scenario.path).resolve()), case=name,
                           overrides=dict(overrides), backend=backend,
                           fmu_dir=str(fmu_dir) if fmu_dir is not None else None)
            tasks.append((_cost(scenario, name), task))
    tasks.sort(key=lambda item: -item[0])
    return [task for _, task in tasks]


def _result_set(scenario: Scenario, outcomes: list[RunOutcome], backend: str) -> ResultSet:

    results: dict[str, Result] = {}
    for outcome in outcomes:
        for name, result in outcome.results.items():
            results.setdefault(name, result)
    ordered = {name: results[name] for name in scenario.cases if name in results}
    return ResultSet(scenario=scenario.name, results=ordered,
                     metadata=set_metadata(scenario, list(scenario.cases), backend))


def _load_average() -> list[float]:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return []


def _write_json(path: Path, data: dict[str, Any]) -> None:
    staging = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    staging.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(staging, path)


def reproduce(scenarios: Iterable[str] | None = None, out: str | Path = "results", workers: int | None = None,
              stop_time: float | None = None, backend: str = "fmu", fmu_dir: str | Path | None = None,
              progress: bool = False,
              on_scenario: Callable[[ResultSet, Path], None] | None = None) -> Reproduction:
    """Run every case of the paper scenarios in parallel and save each scenario's results.

    Parameters
    ----------
    scenarios : iterable of str, optional
        Scenario names or files (default: every shipped ``seed*`` scenario).
    out : path
        Directory for ``<scenario>/`` result sets, ``report.html`` and ``reproduce.json``
        (default ``results``, where ``robocosim run`` saves too).
    workers : int, optional
        Local worker processes (default: the cores this process may use); 0 runs the cases
        here, one after another.
    stop_time : float, optional
        Stop every case at this time (a short run, e.g. to check the set-up; the report says so).
    backend : {"fmu", "native"}
    fmu_dir : path, optional
        FMU directory (built there when missing or stale).
    progress : bool
        A progress bar over the tasks.
    on_scenario : callable, optional
        Called with ``(result_set, directory)`` when a scenario's results are saved.

    Returns
    -------
    Reproduction

    Raises
    ------
    ConfigurationError, ResultError
        Bad input or an unusable ``out``, before anything runs.
    RunInterrupted
        SIGINT/SIGTERM: the scenarios already complete are saved (``error.result`` is the
        Reproduction of those).
    """

    started = time.perf_counter()
    load_start = _load_average()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ResultError(f"--out {out} exists and is not a directory")
    names = list(scenarios) if scenarios else paper_scenarios()
    if not names:
        raise ConfigurationError("no scenarios to reproduce")
    overrides: dict[str, Any] = {"stop_time": stop_time} if stop_time is not None else {}
    loaded: dict[str, Scenario] = {}
    for name in names:
        scenario = load_scenario(name, **overrides)
        if scenario.name in loaded:
            raise ConfigurationError(f"scenario {scenario.name} is given twice")
        loaded[scenario.name] = scenario
    for name in loaded:
        check_target(out / name)
    if (out / REPORT_FILE).is_dir():
        raise ResultError(f"{out / REPORT_FILE} is a directory; the report cannot be written there")
    fmu_path = Path(fmu_dir) if fmu_dir is not None else None
    prepare_fmus((case.system for s in loaded.values() for case in s.cases.values()), fmu_path, progress,
                 backend=backend)
    tasks = plan_tasks(loaded.values(), overrides, backend, fmu_path)
    pending = {name: {t.key for t in tasks if t.key.split("/", 1)[0] == name} for name in loaded}
    arrived: dict[str, list[RunOutcome]] = {name: [] for name in loaded}
    saved: dict[str, ResultSet] = {}
    workers = default_workers() if workers is None else workers

    def save(outcome: RunOutcome) -> None:
        name = outcome.key.split("/", 1)[0]
        arrived[name].append(outcome)
        pending[name].discard(outcome.key)
        if not pending[name]:
            results = _result_set(loaded[name], arrived[name], backend)
            results.save(out / name)
            saved[name] = results
            if on_scenario is not None:
                on_scenario(results, out / name)

    interrupted: RunInterrupted | None = None
    try:
        outcomes = run_tasks(tasks, workers=workers, on_outcome=save, progress=progress,
                             description="cases")
    except RunInterrupted as error:
        interrupted, outcomes = error, list(error.result or [])
    wall_time = time.perf_counter() - started
    info = {
        "scenarios": list(loaded), "workers": workers, "backend": backend, "stop_time": stop_time,
        "wall_time_s": round(wall_time, 2), "cpus": os.cpu_count(),
        "load_average": {"start": load_start, "end": _load_average()},
        "platform": f"{platform.system()} {platform.release()}, Python {platform.python_version()}",
        "started": time.strftime("%Y-%m-%d %H:%M:%S %Z", time.localtime(time.time() - wall_time)),
        "command": "robocosim reproduce " + " ".join(
            [*(scenarios or []), f"--workers {workers}", f"--out {out}"]
            + ([f"--stop-time {stop_time:g}"] if stop_time is not None else [])
            + ([f"--backend {backend}"] if backend != "fmu" else [])),
        "tasks": [{"key": o.key, "status": o.status, "wall_time_s": round(o.wall_time, 3), "worker": o.worker,
                   "cases": list(o.results), "error": o.error} for o in outcomes],
    }
    out.mkdir(parents=True, exist_ok=True)
    _write_json(out / RUN_FILE, info)
    reproduction = Reproduction(out=out, results=saved, wall_time=wall_time, workers=workers,
                                outcomes=outcomes, info=info)
    if interrupted is not None:
        interrupted.result = reproduction
        raise interrupted
    return reproduction
