"""Sweeps and Monte Carlo studies: variants of a scenario's cases run on Dask, one table row per run.

A sweep is *specified* (:class:`SweepSpec`: cases, grid axes, random axes, samples, seed --
from the command line, from :func:`sweep`, or from a scenario's ``[sweeps.NAME]`` table),
*planned* (:func:`plan_sweep`: every run expanded, its parameters computed and its system
validated, every problem reported at once before anything runs), *executed*
(:func:`cosim.study.parallel.run_tasks`, on Dask worker processes) and *tabulated*
(:func:`sweep_frame`: one row per run). :func:`run_sweep` ties them together and keeps the
table on disk as rows arrive (:class:`SweepStore`).

The specification (what can be swept, grids, distributions, keys) is :mod:`cosim.study.sweep_spec`.
The parts: :mod:`.plan`, :mod:`.table`, :mod:`.store`, :mod:`.run`, :mod:`.plot`; this module is the API.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import pandas as pd

from cosim.core.errors import ConfigurationError
from cosim.io import schema
from cosim.io.results import STATUSES
from cosim.io.system_file import load_toml
from cosim.study.scenario import is_ssp, load_scenario, scenario_path
from cosim.study.sweep.plan import PlannedRun, SweepPlan, plan_sweep
from cosim.study.sweep.plot import plot_sweep
from cosim.study.sweep.run import run_sweep
from cosim.study.sweep.store import SweepStore
from cosim.study.sweep.table import SWEEP_FILE, load_sweep, signal_values, sweep_frame, sweep_row
from cosim.study.sweep_spec import (
    DISTRIBUTIONS,
    GridAxis,
    PlotSpec,
    RandomAxis,
    SweepSpec,
    check_spec,
    check_target_syntax,
    grid_values,
    parse_grid,
    parse_random,
    spec_from_table,
)

__all__ = [
    "GridAxis", "RandomAxis", "PlotSpec", "SweepSpec", "PlannedRun", "SweepPlan", "SweepStore",
    "parse_grid", "parse_random", "spec_from_table", "check_spec", "plan_sweep", "sweep_row", "sweep_frame",
    "run_sweep", "plot_sweep", "load_sweep", "signal_values", "sweep", "file_sweeps", "DISTRIBUTIONS", "STATUSES",
    "SWEEP_FILE",
]


# -- the API ---------------------------------------------------------------------------------

def _axes(values: Any, parse: Callable[[str], Any], kind: str) -> list[Any]:
    if values is None:
        return []
    if isinstance(values, str):
        values = [values]
    if isinstance(values, Mapping):
        separator = "=" if kind == "grid" else "~"
        axes = []
        for target, raw in values.items():
            if kind == "grid":
                where = f"grid {target!r}"
                check_target_syntax(target, where)
                axes.append(GridAxis(target, grid_values(raw, where)))
            else:
                axes.append(parse(f"{target}{separator}{raw}"))
        return axes
    return [a if isinstance(a, (GridAxis, RandomAxis)) else parse(a) for a in values]


def sweep(scenario: str | Path, name: str | None = None, *, cases: Sequence[str] | None = None,
          grid: Mapping[str, Any] | Sequence[str] | None = None,
          random: Mapping[str, str] | Sequence[str] | None = None, samples: int | None = None,
          seed: int | None = None, assignments: Sequence[str] | None = None, stop_time: float | None = None,
          step: float | None = None, backend: str = "fmu", fmu_dir: str | Path | None = None,
          workers: int | None = None, scheduler: str | None = None, out: str | Path | None = None,
          keep_timeseries: bool = False, resume: bool = False, plot: bool = False, progress: bool = False,
          command: str | None = None) -> pd.DataFrame:
    """Run a sweep or Monte Carlo study of a scenario; one DataFrame row per run.

    Parameters
    ----------
    scenario : str or path
        A shipped scenario name or a scenario file.
    name : str, optional
        A ``[sweeps.NAME]`` table of the scenario to run (the other arguments add to it).
    cases : list of str, optional
        The cases to run (default: the named sweep's, else every case).
    grid : mapping or list of str, optional
        ``{"plant.fv": [0, 0.2, 0.4], "ctl.model_scale": "linspace(0.7, 1, 7)"}`` or
        ``["plant.fv=0,0.2,0.4"]``; a product over the axes.
    random : mapping or list of str, optional
        ``{"dist.seed": "integers(0, 100000)"}`` or ``["plant.m2~uniform(5, 20)"]``.
    samples, seed : int, optional
        Random samples per grid point and case; the seed of the sweep's generator (drawn and
        recorded in sweep.json if not given).
    assignments, stop_time, step, backend, fmu_dir
        As for :func:`cosim.study.runner.run_scenario`, for every run.
    workers, scheduler
        Local worker processes (default: one per core; 0: in this process), or the address
        of a running Dask scheduler.
    out : path, optional
        Save sweep.parquet, sweep.csv and sweep.json there (rows as they arrive).
    keep_timeseries, resume, plot
        Keep each run's Result under ``out/runs/KEY``; run only what ``out`` lacks; draw
        ``out/sweep.png``.

    Returns
    -------
    pandas.DataFrame
        Columns ``key``, ``case``, one per swept value, ``sample`` (random sweeps),
        ``status``, ``error``, ``wall_time_s``, and ``"<signal>.<metric>"`` for every
        tracked signal and figure (NaN unless the run completed).

    Raises
    ------
    ConfigurationError
        A bad specification, before anything runs.
    RunInterrupted
        SIGINT/SIGTERM; ``error.result`` is the table so far (the rest ``interrupted``).

    Examples
    --------
    >>> import robocosim
    >>> table = robocosim.sweep("seed004_scara", cases=["sim1"], grid={"plant.fv": [0.0, 0.2]},
    ...                         stop_time=0.5, workers=0)                      # doctest: +SKIP
    >>> table.pivot_table(index="plant.fv", values="joint 2.max_abs_error")   # doctest: +SKIP
    """

    grid_axes = _axes(grid, parse_grid, "grid")
    random_axes = _axes(random, parse_random, "random")
    path = scenario_path(scenario)
    if name is None and not (grid_axes or random_axes):
        studies = ", ".join(file_sweeps(path)) or "none"
        raise ConfigurationError(f"nothing to sweep: give --grid or --random, or a study of {path.stem} "
                                 f"(its [sweeps.NAME] tables: {studies})")
    if name is not None:
        studies = file_sweeps(path)
        if name not in studies:
            raise ConfigurationError(f"scenario {path.stem} has no sweep {name!r}; sweeps: "
                                     f"{', '.join(studies) or 'none'}")
        base = studies[name]
    else:
        base = SweepSpec()
    spec = base.combined(cases=cases, grid=grid_axes, random=random_axes, samples=samples, seed=seed)
    problems = spec.problems(f"sweep {spec.name}")
    if problems:
        raise ConfigurationError.from_problems(problems)
    if resume and out is not None and spec.random and seed is None and base.seed is None:
        spec = dataclasses.replace(spec, seed=_saved_seed(Path(out)))
    loaded = load_scenario(scenario, assignments=assignments, stop_time=stop_time, step=step,
                           cases=list(spec.cases) or None)
    plan = plan_sweep(loaded, spec, backend=backend, fmu_dir=fmu_dir, keep_timeseries=keep_timeseries)
    if command is None:
        given = {"name": name, "cases": cases, "grid": grid, "random": random, "samples": samples, "seed": seed,
                 "assignments": assignments, "stop_time": stop_time, "step": step, "backend": backend,
                 "out": str(out) if out is not None else None, "keep_timeseries": keep_timeseries}
        shown = ", ".join(f"{k}={v!r}" for k, v in given.items() if v not in (None, False) and k != "backend"
                          or (k == "backend" and v != "fmu"))
        command = f"robocosim.sweep({str(scenario)!r}{', ' if shown else ''}{shown})"
    return run_sweep(plan, out=out, workers=workers, scheduler=scheduler, resume=resume, progress=progress,
                     plot=plot, command=command)


def file_sweeps(path: str | Path) -> dict[str, SweepSpec]:
    """The ``[sweeps.NAME]`` tables of a scenario file, parsed (their cases are checked when
    the scenario loads, and each run when a sweep is planned)."""

    path = Path(path)
    if is_ssp(path):
        return {}
    table = schema.parse(schema.ScenarioFile, load_toml(path), str(path))
    return {name: spec_from_table(name, sweep_table, f"{path}: sweeps.{name}")
            for name, sweep_table in table.sweeps.items()}


def _saved_seed(out: Path) -> int | None:
    """The seed a sweep in ``out`` (or its journal) was drawn with, for ``--resume``."""
    for path in (out / SWEEP_FILE, out.parent / f".{out.name}.rows" / SWEEP_FILE):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            data = json.loads(path.read_text())
            seed = data.get("settings", {}).get("seed")
            if seed is not None:
                return int(seed)
    return None
