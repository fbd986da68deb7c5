"""Calibration: fit a reconstruction's unknowns to some of its paper's figures, test them on others.

A researcher names the unknowns (parameters the paper does not print) with plausible ranges,
the cases whose ``[paper]`` figures they are fitted to and the cases held out; the search
(:mod:`.driver`) runs the fitted cases at each point it tries on the sweeps' Dask machinery,
scores them with the loss of :mod:`.loss` (docs/calibration.md), journals every evaluation,
and at the best point runs the held-out cases: a fit that also predicts what it was not fitted
to is evidence for the reconstruction, one that does not is evidence against it.

::

    import robocosim
    found = robocosim.calibrate("seed001_continuum", parameters=["dist.power_scale~log[1e-4, 1]"],
                                fit=["bsc_noise"], validate=["fbsc_noise"], budget=40, out="cal")
    found.values, found.loss, found.figures
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigurationError
from cosim.study.calibration.driver import CalibrationResult, run_calibration
from cosim.study.calibration.spec import (
    DEFAULT_BUDGET,
    METHODS,
    CalibrationPlan,
    CalibrationSpec,
    ParameterRange,
    parse_case_ref,
    parse_parameter,
    plan_calibration,
    spec_from_table,
)

__all__ = [
    "DEFAULT_BUDGET",
    "METHODS",
    "CalibrationPlan",
    "CalibrationResult",
    "CalibrationSpec",
    "ParameterRange",
    "calibrate",
    "file_calibrations",
    "load_calibration",
    "plan",
]


def file_calibrations(path: str | Path) -> dict[str, tuple[CalibrationSpec, Any]]:
    """The ``[calibrations.NAME]`` tables of a scenario file: ``{name: (spec, table)}``."""
    from cosim.io import schema
    from cosim.io.system_file import load_toml
    from cosim.study.scenario import scenario_path

    path = scenario_path(path)
    if path.suffix.lower() != ".toml":
        return {}
    data = load_toml(path)
    tables = schema.parse(schema.ScenarioFile, data, str(path)).calibrations
    found = {}
    for name, table in tables.items():
        try:
            found[name] = (spec_from_table(name, table), table)
        except ConfigurationError as error:
            raise ConfigurationError.from_problems([f"{path}: calibrations.{name}: {p}" for p in error.problems]) from None
    return found


def _parameters(given: Sequence[str] | Mapping[str, Sequence[float]]) -> tuple[ParameterRange, ...]:
    if isinstance(given, Mapping):
        return tuple(parse_parameter(f"{target}~[{low!r}, {high!r}]") for target, (low, high) in given.items())
    return tuple(parse_parameter(text) for text in given)


def plan(scenario: str | Path, name: str | None = None, *, parameters: Sequence[str] | Mapping[str, Sequence[float]] | None = None,
         fit: Sequence[str] | None = None, validate: Sequence[str] | None = None, method: str | None = None,
         budget: int | None = None, seed: int | None = None, popsize: int | None = None, ci: bool = False,
         star: Mapping[str, str] | None = None, backend: str = "fmu", fmu_dir: str | Path | None = None,
         assignments: Sequence[str] | None = None, stop_time: float | None = None,
         step: float | None = None) -> CalibrationPlan:
    """A checked calibration of ``scenario`` (its ``[calibrations.NAME]`` table, with any option
    given here replacing the table's); see :func:`calibrate`. ``ci`` takes the table's
    ``ci_budget`` (its short form) as the budget."""
    from cosim.study.scenario import load_scenario

    if name is not None:
        tables = file_calibrations(scenario)
        if name not in tables:
            known = ", ".join(tables) or "none"
            raise ConfigurationError(f"scenario {scenario} has no calibration {name!r}; calibrations: {known}")
        spec, table = tables[name]
        if ci and table.ci_budget is not None:
            spec = dataclasses.replace(spec, budget=table.ci_budget)
    else:
        spec = CalibrationSpec(parameters=(), fit=())
    changes: dict[str, Any] = {}
    if parameters is not None:
        changes["parameters"] = _parameters(parameters)
    if fit is not None:
        changes["fit"] = tuple(fit)
    if validate is not None:
        changes["validate"] = tuple(parse_case_ref(v) for v in validate)
    for key, value in (("method", method), ("budget", budget), ("seed", seed), ("popsize", popsize), ("star", star)):
        if value is not None:
            changes[key] = value
    spec = dataclasses.replace(spec, **changes)
    problems = spec.problems()
    if problems:  # before a scenario is loaded
        raise ConfigurationError.from_problems(problems)
    overrides = {"assignments": assignments, "stop_time": stop_time, "step": step}
    loaded = load_scenario(scenario, **overrides)
    return plan_calibration(loaded, spec, backend=backend, fmu_dir=fmu_dir,
                            load=lambda other: load_scenario(other, **overrides))


def calibrate(scenario: str | Path, name: str | None = None, *,
              parameters: Sequence[str] | Mapping[str, Sequence[float]] | None = None,
              fit: Sequence[str] | None = None, validate: Sequence[str] | None = None, method: str | None = None,
              budget: int | None = None, seed: int | None = None, popsize: int | None = None,
              star: Mapping[str, str] | None = None, workers: int | None = None, scheduler: str | None = None,
              out: str | Path | None = None, resume: bool = False, plot: bool = False, progress: bool = False,
              backend: str = "fmu", fmu_dir: str | Path | None = None, assignments: Sequence[str] | None = None,
              stop_time: float | None = None, step: float | None = None, ci: bool = False,
              command: str | None = None) -> CalibrationResult:
    """Fit unknowns of ``scenario`` to its paper's figures of some cases; test them on others.

    Parameters
    ----------
    scenario : str or path
        A shipped scenario's name or a scenario file.
    name : str, optional
        A ``[calibrations.NAME]`` table of the scenario; the options below replace its entries.
    parameters : list of str or mapping
        ``"INSTANCE.NAME~[low, high]"`` (``~log[low, high]`` for a log scale), or
        ``{"INSTANCE.NAME": (low, high)}``.
    fit : list of str
        Cases whose paper figures make the loss.
    validate : list of str, optional
        Held-out cases, ``CASE`` or ``SCENARIO:CASE``, run before and after.
    method : str
        ``differential-evolution`` (default) or ``nelder-mead``.
    budget : int
        Evaluations of the search (default :data:`DEFAULT_BUDGET`); one evaluation runs every
        fitted case once.
    seed : int
        Seeds the search (default 0): the same seed gives the same evaluations.
    popsize : int
        Differential evolution's population per unknown.
    star : mapping, optional
        ``{metric: "max" | "mean" | "min" | "each"}``: how a ``*`` figure meets the coordinates.
    workers, scheduler
        Worker processes of a local Dask cluster (default one per core; 0 runs here), or a
        Dask scheduler's address.
    out : path, optional
        The calibration's directory (journal, calibration.json, evaluations.parquet, figures.csv).
    resume : bool
        Go on with the journal in ``out``.
    plot : bool
        Draw loss.png and, for one or two unknowns, landscape.png into ``out``.
    backend, fmu_dir, assignments, stop_time, step
        As for :func:`cosim.study.runner.run_scenario`, for every case run (``assignments``: ``--set``;
        a shorter ``stop_time`` makes a quick check, not the paper's experiment).
    ci : bool
        The table's short form: its ``ci_budget`` as the budget.

    Returns
    -------
    CalibrationResult

    Raises
    ------
    ConfigurationError
        Bad input, one line each, before anything runs.
    RunInterrupted
        SIGINT/SIGTERM; the journal in ``out`` keeps what finished.
    """
    checked = plan(scenario, name, parameters=parameters, fit=fit, validate=validate, method=method, budget=budget,
                   seed=seed, popsize=popsize, star=star, backend=backend, fmu_dir=fmu_dir, assignments=assignments,
                   stop_time=stop_time, step=step, ci=ci)
    return run_calibration(checked, out=out, workers=workers, scheduler=scheduler, resume=resume,
                           progress=progress, plot=plot, command=command)


def load_calibration(path: str | Path) -> dict[str, Any]:
    """A calibration directory's calibration.json (its ``evaluations`` frame under
    ``"evaluations_frame"`` when evaluations.parquet is there)."""
    import json

    import pandas as pd

    from cosim.core.errors import ResultError

    directory = Path(path)
    try:
        summary = json.loads((directory / "calibration.json").read_text())
    except FileNotFoundError:
        raise ResultError(f"{directory} is not a robocosim calibration (calibration.json missing)") from None
    except (OSError, ValueError) as error:
        raise ResultError(f"{directory / 'calibration.json'} cannot be read: {error}") from None
    if (directory / "evaluations.parquet").is_file():
        summary["evaluations_frame"] = pd.read_parquet(directory / "evaluations.parquet")
    return summary
