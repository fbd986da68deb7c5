"""Running a loaded scenario: its cases in order, each result saved as it finishes.

:func:`run_scenario` takes a validated :class:`cosim.scenario.Scenario` (or loads one) and

1. checks the result target and takes its lock (:mod:`cosim.storage`), and builds or
   checks every FMU any case needs, before the first case runs;
2. runs the cases in order (a case that carries from another runs after it), each one's
   result written into the staging folder as soon as it ends;
3. stops at the first case that fails or is interrupted (SIGINT/SIGTERM, see
   :mod:`cosim.interrupts`), and in every case swaps what it has -- marked completed,
   failed or interrupted -- into place as one result set.
"""
from __future__ import annotations

import contextlib
import datetime
import os
import platform
from pathlib import Path
from typing import Any, Callable, Iterable

from cosim import interrupts
from cosim.errors import ConfigurationError, RunInterrupted, SimulationError
from cosim.master import BACKENDS, Recording, simulate
from cosim.metrics import metrics_frame
from cosim.results import Result, ResultSet
from cosim.scenario import Case, Scenario, load_scenario, tracked_signals
from cosim.storage import ResultWriter, check_target
from cosim.system import SystemDescription

__all__ = ["run_scenario", "run_case", "prepare_fmus", "versions", "set_metadata"]


def versions() -> dict[str, str]:
    """Versions of Python and of the packages a result depends on."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for package in ("robocosim", "numpy", "scipy", "pandas", "fmpy", "pythonfmu", "pythonfmu3"):
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = "not installed"
    return out


def prepare_fmus(systems: Iterable[SystemDescription], fmu_dir: Path | None, progress: bool = False,
                 fmi_version: int = 2) -> None:
    """Build (or check) the FMUs of every catalogue model the systems use, before running.

    SIGINT/SIGTERM stop it at once (RunInterrupted): building runs no FMU code.
    """
    from cosim.export import default_fmu_dir, ensure_fmus

    directory = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    check_fmu_dir(directory)
    fmi2: set[str] = set()
    fmi3: set[str] = set()
    for system in systems:
        for spec in system.components.values():
            if spec.model:
                (fmi3 if fmi_version == 3 or spec.interface == "me" else fmi2).add(spec.model)
    with interrupts.immediate("while building FMUs"):
        ensure_fmus(sorted(fmi2), directory, progress=progress)
        ensure_fmus(sorted(fmi3), directory, progress=progress, fmi_version=3)


def check_fmu_dir(directory: Path) -> None:
    """A one-line ConfigurationError unless FMUs can be kept (and built) in ``directory``."""
    from cosim.errors import ConfigurationError

    if directory.exists() and not directory.is_dir():
        raise ConfigurationError(f"FMU directory {directory} is not a directory")
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ConfigurationError(f"FMU directory {directory} cannot be created: {error.strerror}") from None
    if not os.access(directory, os.W_OK | os.X_OK):
        raise ConfigurationError(f"FMU directory {directory} is not writable")


def _result(scenario: Scenario, case: Case, system: SystemDescription, recording: Recording, backend: str,
            package_versions: dict[str, str]) -> Result:
    frame = recording.frame()
    where = f"{scenario.path} (case {case.name})"
    if len(frame) > 0 and scenario.tracking:
        metrics = metrics_frame(tracked_signals(scenario.tracking, frame, recording.units, where))
    else:
        metrics = metrics_frame([])
    metadata = {
        "scenario": scenario.name, "case": case.name, "title": case.title,
        "backend": backend, "algorithm": system.algorithm, "solver": system.solver, "step": system.step,
        "start_time": system.start_time, "stop_time": system.stop_time,
        "components": {n: {"model": s.model, "fmu": str(s.fmu) if s.fmu else None, "interface": s.interface,
                           "parameters": dict(s.parameters)}
                       for n, s in system.components.items()},
        "connections": [str(c) for c in system.connections],
        "units": recording.units,
        "text_outputs": recording.text_outputs,
        "status": recording.status,
        "error": recording.error,
        "warnings": list(recording.warnings),
        "recorded_until": float(recording.time[-1]) if len(recording.time) else None,
        "wall_time_s": recording.wall_time,
        "versions": package_versions,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    return Result(timeseries=frame, metrics=metrics, metadata=metadata)


def run_case(scenario: Scenario, name: str, system: SystemDescription | None = None, backend: str = "fmu",
             fmu_dir: Path | None = None, progress: bool = False,
             package_versions: dict[str, str] | None = None, fmi_version: int = 2,
             cache: Any = None) -> Result:
    """Run one case (or ``system``, a variant of it) and return its Result (any status).

    ``cache``: a :class:`cosim.components.FmuCache` to reuse extracted FMUs across runs.
    """
    case = scenario.cases[name]
    system = system or case.system
    recording = simulate(system, backend=backend, fmu_dir=fmu_dir, progress=progress, fmi_version=fmi_version,
                         cache=cache)
    result = _result(scenario, case, system, recording, backend, package_versions or versions())
    result.metadata["fmi_version"] = fmi_version if backend == "fmu" else None
    return result


def _saving(out: Path, write: Callable[[], Any], result_set: ResultSet) -> None:
    """Run one write of the result; a failure (a full disk) is one line, the old result kept."""
    try:
        write()
    except OSError as error:
        reason = error.strerror or str(error).splitlines()[0]
        raise SimulationError(f"cannot save the results in {out}: {reason}; "
                              "what was there before is unchanged", result=result_set) from None


def set_metadata(scenario: Scenario, order: list[str], backend: str) -> dict[str, Any]:
    """The metadata of the ResultSet of ``scenario``'s cases ``order`` (what ``resultset.json``
    holds besides the cases): titles, the paper's figures and claims, tracking."""
    return {
        "title": scenario.title, "source": scenario.source, "description": scenario.description,
        "paper": {n: dict(scenario.cases[n].paper) for n in order},
        "case_titles": {n: scenario.cases[n].title for n in order},
        "case_where": {n: scenario.cases[n].where for n in order if scenario.cases[n].where},
        "reported": [n for n in order if scenario.cases[n].report],
        "report_metrics": list(scenario.report_metrics),
        "claims": [c.as_dict() for c in scenario.claims], "backend": backend,
        "tracking": [t.as_dict() for t in scenario.tracking],
    }


def run_scenario(scenario: Scenario | str | Path, cases: list[str] | None = None,
                 assignments: list[str] | None = None, stop_time: float | None = None,
                 step: float | None = None, backend: str = "fmu", fmu_dir: Path | None = None,
                 out: Path | None = None, progress: bool = False,
                 on_case: Callable[[str, Case], None] | None = None, algorithm: str | None = None,
                 interface: str | None = None, solver: str | None = None, fmi_version: int = 2,
                 **tolerances: float | None) -> ResultSet:
    """Run a scenario's cases and return their results.

    Parameters
    ----------
    scenario : Scenario, str or path
        A loaded scenario, a shipped scenario name (``robocosim list``) or a scenario file.
    cases : list of str, optional
        Cases to run (default all; cases they carry from are added).
    assignments, stop_time, step, algorithm, interface, solver, rtol, atol, max_step : optional
        Overrides for every case (see :func:`cosim.scenario.load_scenario`); only when
        ``scenario`` is not loaded yet.
    backend : {"fmu", "native", "standalone"}
        The Python FMUs, the models natively, or their standalone C FMUs (recorded in each
        result's metadata).
    fmi_version : {2, 3}
        Run catalogue models as their FMI 2.0 (default) or FMI 3.0 FMUs; plants with
        ``interface = "me"`` always run as FMI 3.0 model exchange.
    fmu_dir : path, optional
        FMU directory (see :func:`cosim.export.default_fmu_dir`).
    out : path, optional
        Save the results there, atomically (:mod:`cosim.storage`); also when a case fails
        or the run is interrupted (what it recorded is kept, marked so).
    progress : bool
        Progress bars for long runs.
    on_case : callable, optional
        Called with ``(name, case)`` before each case runs.

    Returns
    -------
    ResultSet

    Raises
    ------
    ConfigurationError
        Bad input, before anything runs.
    SimulationError
        A case stopped early; ``error.result`` is the ResultSet up to and including it.
    RunInterrupted
        SIGINT or SIGTERM (also a KeyboardInterrupt); ``error.result`` as above.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario, assignments=assignments, stop_time=stop_time, step=step,
                                 algorithm=algorithm, interface=interface, solver=solver, cases=cases,
                                 **tolerances)
    elif any(v is not None for v in (assignments, stop_time, step, algorithm, interface, solver,
                                     *tolerances.values())):
        raise TypeError("overrides apply when loading: pass them to load_scenario")
    if backend not in BACKENDS:
        raise ConfigurationError(f"unknown backend {backend!r}; valid: {', '.join(BACKENDS)}")
    order = scenario.case_order(cases)
    if backend == "native":
        for name in order:
            me = [n for n, s in scenario.cases[name].system.components.items() if s.interface == "me"]
            if me:
                raise ConfigurationError(f"case {name}: {me[0]} has interface = \"me\", which runs the plant's "
                                         "FMI 3.0 FMU; the native backend runs models in Python only")
    if fmi_version not in (2, 3):
        raise ConfigurationError(f"unknown FMI version {fmi_version!r}; valid: 2, 3")
    package_versions = versions()
    results: dict[str, Result] = {}
    result_set = ResultSet(scenario=scenario.name, results=results,
                           metadata=set_metadata(scenario, order, backend))
    if out is not None:
        check_target(Path(out))
    writer = ResultWriter(out) if out is not None else None
    stopped: SimulationError | None = None
    with interrupts.deferred(), (writer if writer is not None else contextlib.nullcontext()):
        if backend == "fmu":
            prepare_fmus((scenario.cases[n].system for n in order), fmu_dir, progress, fmi_version)
        current = None
        for name in order:
            if interrupts.pending():
                break
            current = name
            case = scenario.cases[name]
            system = case.system
            if case.carry:
                source = results[case.carry_from]
                carried: dict[str, dict[str, Any]] = {}
                for target, output in case.carry.items():
                    instance, _, parameter = target.partition(".")
                    carried.setdefault(instance, {})[parameter] = source.text_outputs[output]
                system = system.with_parameters(carried)
            if on_case is not None:
                on_case(name, case)
            result = run_case(scenario, name, system, backend, fmu_dir, progress, package_versions, fmi_version)
            results[name] = result
            if writer is not None:
                _saving(out, lambda: result.save(writer.staging / name), result_set)
            if not result.completed:
                break
        saved = ""
        if writer is not None:
            _saving(out, lambda: result_set.save_summary(writer.staging), result_set)
            _saving(out, writer.commit, result_set)
            saved = f"; {'results' if results else 'nothing recorded,'} saved in {out}"
        signal = interrupts.pending()
        if signal is not None or (current in results and results[current].status == "interrupted"):
            last = results.get(current)
            if last is not None and last.status == "interrupted":
                where = f"at t = {last.metadata['recorded_until'] or scenario.cases[current].system.start_time:.6g} s in case {current}"
            elif results:
                where = f"after case {list(results)[-1]}"
            else:
                where = "before the first case"
            stopped = RunInterrupted(
                f"interrupted {where} ({interrupts.SIGNAL_NAMES.get(signal, 'signal')})"
                f"{saved}", result=result_set, signal=signal or 2)
        elif current in results and not results[current].completed:
            stopped = SimulationError(
                f"scenario {scenario.name}, case {current}: {results[current].metadata['error']}{saved}",
                result=result_set)
    if stopped is not None:
        raise stopped
    return result_set
