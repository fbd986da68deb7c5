"""Planning a sweep: every run expanded, its parameters computed and its system validated, every problem reported at once before anything runs."""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from cosim.core.errors import ConfigurationError
from cosim.study.parallel import RunTask
from cosim.study.runner import BACKENDS
from cosim.study.scenario import Scenario
from cosim.study.sweep_spec import SweepSpec, check_spec, plain, resolve_target

__all__ = ['PlannedRun', 'SweepPlan', 'plan_sweep', 'run_key']


_MAX_PROBLEMS = 12


# -- planning --------------------------------------------------------------------------------

def run_key(case: str, values: Sequence[tuple[str, Any]], sample: int | None) -> str:
    """The stable key of a run: a hash of its case, swept values and sample number."""
    text = json.dumps([case, [[t, plain(v)] for t, v in values], sample], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class PlannedRun:
    """One run of a sweep: its key, case, swept values (in axis order), sample number (random
    sweeps) and the parameters it sets (``{instance: {parameter: value}}``)."""

    key: str
    case: str
    values: tuple[tuple[str, Any], ...]
    sample: int | None
    parameters: Mapping[str, Mapping[str, Any]]


@dataclass(frozen=True)
class SweepPlan:
    """A validated sweep, ready to run: the scenario, the spec (its seed filled in), every run."""

    scenario: "Scenario"
    spec: SweepSpec
    runs: tuple[PlannedRun, ...]
    backend: str = "fmu"
    fmu_dir: str | None = None
    keep_timeseries: bool = False

    @property
    def labels(self) -> list[str]:
        return self.scenario.labels if self.scenario.tracking else []

    def run(self, key: str) -> PlannedRun:
        return self._by_key[key]

    @property
    def _by_key(self) -> dict[str, PlannedRun]:
        cached = self.__dict__.get("_keys")
        if cached is None:
            cached = {r.key: r for r in self.runs}
            object.__setattr__(self, "_keys", cached)
        return cached

    def load_options(self, case: str) -> dict[str, Any]:
        """Keyword arguments of :func:`cosim.study.scenario.load_scenario` that give a worker the
        scenario this plan was made from, with only ``case`` (and what it carries from)."""
        overrides = self.scenario.overrides
        options: dict[str, Any] = {"assignments": [list(a) for a in overrides.assignments], "cases": [case]}
        for key in ("stop_time", "step", "algorithm", "interface", "solver", "rtol", "atol", "max_step"):
            if getattr(overrides, key) is not None:
                options[key] = getattr(overrides, key)
        return options

    def tasks(self) -> list["RunTask"]:
        """One :class:`cosim.study.parallel.RunTask` per run."""

        options = {case: self.load_options(case) for case in self.spec.cases}
        for value in options.values():
            value["assignments"] = [tuple(a) for a in value["assignments"]]
        return [RunTask(key=r.key, scenario=str(self.scenario.path), case=r.case, overrides=options[r.case],
                        parameters={i: dict(p) for i, p in r.parameters.items()}, backend=self.backend,
                        fmu_dir=self.fmu_dir, keep_timeseries=self.keep_timeseries) for r in self.runs]

    def settings(self) -> dict[str, Any]:
        """What a resumed sweep must share with the one it continues."""
        options = self.load_options("")
        options.pop("cases")
        return {"scenario": str(Path(self.scenario.path).resolve()), "cases": list(self.spec.cases),
                "grid": [a.as_dict() for a in self.spec.grid], "random": [a.as_dict() for a in self.spec.random],
                "samples": self.spec.samples, "seed": self.spec.seed, "overrides": plain_json(options),
                "backend": self.backend}


def plain_json(value: Any) -> Any:
    return json.loads(json.dumps(value, default=str))


def plan_sweep(scenario: "Scenario", spec: SweepSpec, backend: str = "fmu", fmu_dir: str | Path | None = None,
               keep_timeseries: bool = False) -> SweepPlan:
    """Expand ``spec`` over ``scenario`` into validated runs.

    Every run's system is built (:meth:`cosim.engine.system.SystemDescription.with_parameters`)
    before anything runs; every problem -- an unknown case or parameter, an empty grid, a
    value out of a parameter's bounds in some sample -- is one line of one
    ConfigurationError.
    """

    where = f"sweep {spec.name} of {scenario.name}" if spec.name != "sweep" else f"sweep of {scenario.name}"
    if not spec.cases:
        spec = dataclasses.replace(spec, cases=tuple(scenario.cases))
    problems = spec.problems(where)
    if backend not in BACKENDS:
        problems.append(f"{where}: unknown backend {backend!r}; valid: {', '.join(BACKENDS)}")
    if problems:
        raise ConfigurationError.from_problems(problems)
    problems = check_spec(spec, scenario.cases, where)
    if problems:
        raise ConfigurationError.from_problems(_shortened(problems))
    if spec.random and spec.seed is None:
        spec = dataclasses.replace(spec, seed=int(np.random.SeedSequence().generate_state(1, np.uint32)[0]))
    draws: list[list[Any]] = []
    if spec.random:
        generator = np.random.default_rng(spec.seed)
        draws = [axis.draw(generator, spec.samples) for axis in spec.random]
    samples: list[int | None] = list(range(spec.samples)) if spec.random else [None]
    resolved = {case: [resolve_target(t, scenario.cases[case].system, where) for t in spec.targets] for case in spec.cases}
    runs: list[PlannedRun] = []
    for point in itertools.product(*(a.values for a in spec.grid)):
        for sample in samples:
            values = list(point) + ([d[sample] for d in draws] if sample is not None else [])
            swept = tuple(zip(spec.targets, values))
            for case in spec.cases:
                parameters: dict[str, dict[str, Any]] = {}
                for axis, value in zip(resolved[case], values):
                    parameters.setdefault(axis.instance, {}).update(axis.parameters(value))
                runs.append(PlannedRun(key=run_key(case, swept, sample), case=case, values=swept,
                                       sample=sample, parameters=parameters))
    for run in runs:
        try:
            scenario.cases[run.case].system.with_parameters(run.parameters)
        except ConfigurationError as error:
            shown = ", ".join(f"{t} = {v!r}" for t, v in run.values)
            sample = f", sample {run.sample}" if run.sample is not None else ""
            problems.extend(f"{where}: case {run.case} at {shown}{sample}: {p}" for p in error.problems)
    if problems:
        raise ConfigurationError.from_problems(_shortened(list(dict.fromkeys(problems))))
    return SweepPlan(scenario=scenario, spec=spec, runs=tuple(runs), backend=backend,
                     fmu_dir=str(fmu_dir) if fmu_dir is not None else None, keep_timeseries=keep_timeseries)


def _shortened(problems: list[str]) -> list[str]:
    if len(problems) <= _MAX_PROBLEMS:
        return problems
    return problems[:_MAX_PROBLEMS] + [f"... and {len(problems) - _MAX_PROBLEMS} more problems like these"]


