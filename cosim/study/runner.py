"""Running a loaded scenario: its cases in order, each result saved as it finishes.

:func:`run_scenario` takes a validated :class:`cosim.study.scenario.Scenario` (or loads one) and

1. checks the result target and takes its lock (:mod:`cosim.io.storage`), and builds or
   checks every FMU any case needs, before the first case runs;
2. runs the cases in order (a case that carries from another runs after it), each one's
   result written into the staging folder as soon as it ends;
3. stops at the first case that fails or is interrupted (SIGINT/SIGTERM, see
   :mod:`cosim.engine.interrupts`), and in every case swaps what it has -- marked completed,
   failed or interrupted -- into place as one result set.
"""
from __future__ import annotations

import contextlib
import datetime
import platform
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from cosim.analysis.metrics import metrics_frame
from cosim.core.errors import ConfigurationError, RunInterrupted, SimulationError
from cosim.core.files import writable_directory_problem
from cosim.engine import interrupts
from cosim.engine.master import BACKENDS as ENGINE_BACKENDS
from cosim.engine.master import Observer, Recording, fmi_versions
from cosim.engine.master import simulate as engine_simulate
from cosim.engine.system import SystemDescription
from cosim.fmu.build import default_fmu_dir, ensure_fmus
from cosim.io.results import Result, ResultSet
from cosim.io.storage import ResultWriter, check_target
from cosim.study.scenario import Case, Scenario, load_scenario, tracked_signals

__all__ = ["run_scenario", "run_case", "simulate", "fmus_of", "prepare_fmus", "versions", "set_metadata", "BACKENDS",
           "fmu_kind"]

#: what runs the catalogue models: their Python FMUs ("fmu"), the model classes in Python
#: ("native"), or their standalone C FMUs ("standalone", :mod:`cosim.fmu.standalone`) -- which
#: the engine runs as FMUs like any other
BACKENDS = (*ENGINE_BACKENDS, "standalone")


def fmu_kind(backend: str) -> str | None:
    """The kind of FMU a backend runs the catalogue models as: ``"python"``, ``"standalone"``
    or None (native), as recorded in every result's metadata."""
    return {"fmu": "python", "standalone": "standalone"}.get(backend)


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
                 fmi_version: int = 2, backend: str = "fmu") -> None:
    """Build (or check) the FMUs of every catalogue model the systems use, before running:
    the Python FMUs (``backend="fmu"``), the standalone ones (``"standalone"``) or none
    (``"native"``).

    SIGINT/SIGTERM stop it at once (RunInterrupted): building runs no FMU code.
    """
    if backend == "native":
        return

    directory = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    check_fmu_dir(directory)
    with interrupts.immediate("while building FMUs"):
        for system in systems:
            fmus_of(system, directory, fmi_version, progress, standalone=backend == "standalone")


def fmus_of(system: SystemDescription, fmu_dir: Path | None = None, fmi_version: int = 2,
            progress: bool = False, standalone: bool = False, every_platform: bool = False) -> dict[str, Path]:
    """The FMU of every catalogue component of ``system`` (instance name -> path), built into
    ``fmu_dir`` where missing or stale, of the FMI version the engine runs it as
    (:func:`cosim.engine.master.fmi_versions`); with ``standalone``, its standalone C FMU
    (:func:`cosim.fmu.standalone.ensure_standalone_fmus`, FMI 2.0 co-simulation), with this
    machine's binary or, ``every_platform``, every FMI 2.0 platform's (to ship them)."""

    versions = fmi_versions(system, fmi_version)
    if standalone:
        from cosim.fmu.standalone import ensure_standalone_fmus

        if any(v != 2 for v in versions.values()):
            name = next(n for n, v in versions.items() if v != 2)
            raise ConfigurationError(f"{name}: standalone FMUs are FMI 2.0 co-simulation FMUs only so far "
                                     "(no FMI 3.0, no model exchange)")
        built = ensure_standalone_fmus([system.components[n].model for n in versions], fmu_dir,
                                       every_platform=every_platform)
        return {n: built[system.components[n].model] for n in versions}
    paths: dict[str, Path] = {}
    for version in (2, 3):
        names = [n for n, v in versions.items() if v == version]
        if names:
            built = ensure_fmus(sorted({system.components[n].model for n in names}), fmu_dir, progress=progress,
                                fmi_version=version)
            paths.update({n: built[system.components[n].model] for n in names})
    return paths


def simulate(system: SystemDescription, backend: str = "fmu", fmu_dir: Path | None = None,
             progress: bool = False, observers: Sequence[Observer] = (), fmi_version: int = 2,
             cache: Any = None) -> Recording:
    """Run ``system`` as :func:`cosim.engine.master.simulate` does, its catalogue models'
    FMUs built first into ``fmu_dir`` (default :func:`cosim.fmu.build.default_fmu_dir`)
    where missing or stale; ``backend="standalone"`` runs their standalone C FMUs."""
    if backend not in BACKENDS:
        raise ConfigurationError(f"unknown backend {backend!r}; valid: {', '.join(BACKENDS)}")
    fmus = fmus_of(system, fmu_dir, fmi_version, progress, standalone=backend == "standalone") \
        if backend != "native" else {}
    return engine_simulate(system, backend="native" if backend == "native" else "fmu", fmus=fmus,
                           progress=progress, observers=observers,
                           fmi_version=fmi_version, cache=cache)


def check_fmu_dir(directory: Path) -> None:
    """A one-line ConfigurationError unless FMUs can be kept (and built) in ``directory``."""
    problem = writable_directory_problem(directory)
    if problem:
        raise ConfigurationError(f"FMU directory {directory} {problem}")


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
        "events": recording.events,
        "types": recording.types,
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

    ``cache``: a :class:`cosim.engine.components.FmuCache` to reuse extracted FMUs across runs.
    """
    case = scenario.cases[name]
    system = system or case.system
    recording = simulate(system, backend=backend, fmu_dir=fmu_dir, progress=progress, fmi_version=fmi_version,
                         cache=cache)
    result = _result(scenario, case, system, recording, backend, package_versions or versions())
    result.metadata["fmi_version"] = fmi_version if backend == "fmu" else 2 if backend == "standalone" else None
    result.metadata["fmu_kind"] = fmu_kind(backend)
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
        Overrides for every case (see :func:`cosim.study.scenario.load_scenario`); only when
        ``scenario`` is not loaded yet.
    backend : {"fmu", "native", "standalone"}
        The Python FMUs, the models natively, or their standalone C FMUs (recorded in each
        result's metadata).
    fmi_version : {2, 3}
        Run catalogue models as their FMI 2.0 (default) or FMI 3.0 FMUs; plants with
        ``interface = "me"`` always run as FMI 3.0 model exchange.
    fmu_dir : path, optional
        FMU directory (see :func:`cosim.fmu.build.default_fmu_dir`).
    out : path, optional
        Save the results there, atomically (:mod:`cosim.io.storage`); also when a case fails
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
        prepare_fmus((scenario.cases[n].system for n in order), fmu_dir, progress, fmi_version, backend)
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
