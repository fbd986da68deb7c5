"""Sweeps and Monte Carlo studies: variants of a scenario's cases run on Dask, one table row per run.

A sweep is *specified* (:class:`SweepSpec`: cases, grid axes, random axes, samples, seed --
from the command line, from :func:`sweep`, or from a scenario's ``[sweeps.NAME]`` table),
*planned* (:func:`plan_sweep`: every run expanded, its parameters computed and its system
validated, every problem reported at once before anything runs), *executed*
(:func:`cosim.parallel.run_tasks`, on Dask worker processes) and *tabulated*
(:func:`sweep_frame`: one row per run). :func:`run_sweep` ties them together and keeps the
table on disk as rows arrive (:class:`SweepStore`).

What can be swept (``INSTANCE.NAME``)::

    plant.fv            a parameter: a scalar, or every element of a vector (as --set does)
    plant.fv[2]         one element of a vector parameter (1-based, as the FMU names it)
    dist.power_scale    <parameter>_scale: the parameter's value in the case (each element
                        of a vector) times the swept factor
    ctl.model_scale     a controller that keeps a nominal copy of the plant (computed torque,
                        the adaptive fuzzy compensator, the backstepping family): every
                        nominal physical parameter (Parameter.group == "physical") at the
                        factor times its declared value -- the plant's table value -- except
                        gravitational acceleration (unit m/s2, a constant of nature, not a
                        property of the robot). At 0.9 it is seed 004's "90 % model".

Scaled values are rounded to 15 significant digits (0.9 x 0.4 is 0.36, as a file writes it).

Grid values are a list (``--grid plant.fv=0,0.2,0.4``, TOML values), ``linspace(a, b, n)``
or ``range(a, b[, step])``; grids combine as a product. Random values are drawn from
``uniform(a, b)``, ``normal(mu, sigma)`` or ``integers(a, b)`` (both ends included) by one
:func:`numpy.random.default_rng` seeded once per sweep: each random axis in the order given
draws ``samples`` values, and sample ``i`` is the same for every case and grid point (a
paired design: the cases are compared on the same draws). Two axes may not set the same
parameter element.

Each run has a stable key, a hash of its case, its swept values and its sample number, so
``--resume`` recognises the runs already done and a sweep is reproducible from its seed.
"""
from __future__ import annotations

import contextlib
import dataclasses
import datetime
import hashlib
import itertools
import json
import math
import os
import re
import shutil
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from cosim.errors import ConfigurationError, ResultError, RunInterrupted
from cosim.metrics import METRIC_COLUMNS

if TYPE_CHECKING:  # cosim.scenario imports this module
    from cosim.parallel import RunOutcome, RunTask
    from cosim.scenario import Scenario
    from cosim.system import SystemDescription

__all__ = [
    "GridAxis", "RandomAxis", "PlotSpec", "SweepSpec", "PlannedRun", "SweepPlan", "SweepStore",
    "parse_grid", "parse_random", "spec_from_table", "check_spec", "plan_sweep", "sweep_row", "sweep_frame",
    "run_sweep", "plot_sweep", "load_sweep", "signal_values", "sweep", "file_sweeps", "DISTRIBUTIONS", "STATUSES",
]

#: distributions of random axes and their two arguments
DISTRIBUTIONS = {"uniform": ("a", "b"), "normal": ("mu", "sigma"), "integers": ("a", "b")}
#: a run's status in the table (interrupted: stopped, or never started, by SIGINT/SIGTERM)
STATUSES = ("completed", "failed", "interrupted")
SWEEP_FILE = "sweep.json"
GRAVITY_UNIT = "m/s2"
_CALL = re.compile(r"^\s*([A-Za-z_]+)\s*\((.*)\)\s*$", re.S)
_MAX_PROBLEMS = 12


# -- specification ---------------------------------------------------------------------------

def _plain(value: Any) -> Any:
    """Python scalars and lists instead of numpy ones (for JSON, keys and messages)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    return value


def _arguments(text: str, where: str) -> tuple[str, list[Any]] | None:
    """``("linspace", [0.7, 1.0, 7])`` of ``"linspace(0.7, 1.0, 7)"``; None if not a call."""
    match = _CALL.match(text)
    if not match:
        return None
    name, inner = match.group(1), match.group(2)
    try:
        values = tomllib.loads(f"v = [{inner}]")["v"]
    except tomllib.TOMLDecodeError:
        raise ConfigurationError(f"{where}: {text!r}: the arguments of {name}() must be numbers") from None
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in values):
        raise ConfigurationError(f"{where}: {text!r}: the arguments of {name}() must be numbers")
    return name, values


def _grid_values(raw: Any, where: str) -> tuple[Any, ...]:
    """The values of a grid axis: a list, ``linspace(a, b, n)`` or ``range(a, b[, step])``."""
    if isinstance(raw, str):
        call = _arguments(raw, where)
        if call is None:
            raise ConfigurationError(f"{where}: {raw!r} is not a list of values, linspace(a, b, n) or range(a, b[, step])")
        name, args = call
        if name == "linspace":
            if len(args) != 3 or not float(args[2]).is_integer() or args[2] < 1:
                raise ConfigurationError(f"{where}: {raw!r}: linspace takes (start, stop, count), count a positive integer")
            values = [float(f"{v:.12g}") for v in np.linspace(float(args[0]), float(args[1]), int(args[2]))]
        elif name == "range":
            if len(args) not in (2, 3) or not all(isinstance(a, int) for a in args) or (len(args) == 3 and args[2] == 0):
                raise ConfigurationError(f"{where}: {raw!r}: range takes integers (start, stop[, step]), step not 0")
            values = list(range(*args))
        else:
            raise ConfigurationError(f"{where}: {raw!r}: unknown {name}(); grid values are a list, "
                                     "linspace(a, b, n) or range(a, b[, step])")
    elif isinstance(raw, (list, tuple)):
        values = list(raw)
    else:
        values = [raw]
    if not values:
        raise ConfigurationError(f"{where}: the grid is empty")
    texts = [json.dumps(_plain(v)) for v in values]
    repeated = sorted({t for t in texts if texts.count(t) > 1})
    if repeated:
        raise ConfigurationError(f"{where}: the grid repeats {', '.join(repeated)}")
    return tuple(_plain(v) for v in values)


def _check_target_syntax(text: str, where: str) -> None:
    instance, dot, name = text.partition(".")
    if not dot or not instance.strip() or not name.strip() or text != text.strip():
        raise ConfigurationError(f"{where}: {text!r} must be INSTANCE.PARAMETER (plant.fv, plant.fv[2], "
                                 "dist.power_scale, ctl.model_scale)")


@dataclass(frozen=True)
class GridAxis:
    """A swept value and the values it takes (a product with the other grid axes)."""

    target: str
    values: tuple[Any, ...]

    def as_dict(self) -> dict[str, Any]:
        return {"target": self.target, "values": list(self.values)}


@dataclass(frozen=True)
class RandomAxis:
    """A swept value drawn ``samples`` times from ``distribution(*arguments)``."""

    target: str
    distribution: str
    arguments: tuple[float, float]

    @property
    def text(self) -> str:
        return f"{self.distribution}({', '.join(repr(a) for a in self.arguments)})"

    def draw(self, generator: np.random.Generator, n: int) -> list[Any]:
        a, b = self.arguments
        if self.distribution == "uniform":
            return [float(v) for v in generator.uniform(a, b, n)]
        if self.distribution == "normal":
            return [float(v) for v in generator.normal(a, b, n)]
        return [int(v) for v in generator.integers(int(a), int(b), n, endpoint=True)]

    def as_dict(self) -> dict[str, Any]:
        return {"target": self.target, "distribution": self.text}


def _random_axis(target: str, text: str, where: str) -> RandomAxis:
    call = _arguments(text, where) if isinstance(text, str) else None
    if call is None or call[0] not in DISTRIBUTIONS:
        known = ", ".join(f"{n}({', '.join(a)})" for n, a in DISTRIBUTIONS.items())
        raise ConfigurationError(f"{where}: {target}: {text!r} is not a distribution; valid: {known}")
    name, args = call
    if len(args) != 2:
        raise ConfigurationError(f"{where}: {target}: {name} takes two numbers ({', '.join(DISTRIBUTIONS[name])}), "
                                 f"got {len(args)}")
    a, b = (float(x) for x in args)
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ConfigurationError(f"{where}: {target}: {text!r}: the arguments must be finite")
    if name == "uniform" and not a < b:
        raise ConfigurationError(f"{where}: {target}: uniform(a, b) needs a < b, got {text!r}")
    if name == "normal" and not b > 0:
        raise ConfigurationError(f"{where}: {target}: normal(mu, sigma) needs sigma > 0, got {text!r}")
    if name == "integers" and (not (a.is_integer() and b.is_integer()) or a > b):
        raise ConfigurationError(f"{where}: {target}: integers(a, b) needs integers a <= b, got {text!r}")
    return RandomAxis(target=target, distribution=name, arguments=(a, b) if name != "integers" else (int(a), int(b)))


def parse_grid(text: str) -> GridAxis:
    """``"plant.fv=0,0.2,0.4"`` (TOML values, or ``linspace(...)`` / ``range(...)``) as a GridAxis."""
    target, eq, raw = text.partition("=")
    where = f"--grid {text!r}"
    if not eq:
        raise ConfigurationError(f"{where}: expected INSTANCE.PARAMETER=V1,V2,..., e.g. plant.fv=0,0.2,0.4")
    target = target.strip()
    _check_target_syntax(target, where)
    raw = raw.strip()
    if not raw:
        raise ConfigurationError(f"{where}: the grid is empty")
    if _CALL.match(raw) and not raw.startswith("["):
        return GridAxis(target, _grid_values(raw, where))
    try:
        values = tomllib.loads(f"v = [{raw}]")["v"]
    except tomllib.TOMLDecodeError:  # bare words: strings, as --set takes them
        values = []
        for part in raw.split(","):
            part = part.strip()
            try:
                values.append(tomllib.loads(f"v = {part}")["v"])
            except tomllib.TOMLDecodeError:
                values.append(part)
        if any(v == "" for v in values):
            raise ConfigurationError(f"{where}: an empty value in the grid")
    return GridAxis(target, _grid_values(values, where))


def parse_random(text: str) -> RandomAxis:
    """``"plant.m2~uniform(5, 20)"`` as a RandomAxis."""
    target, tilde, raw = text.partition("~")
    where = f"--random {text!r}"
    if not tilde:
        raise ConfigurationError(f"{where}: expected INSTANCE.PARAMETER~DISTRIBUTION, e.g. plant.m2~uniform(5, 20)")
    target = target.strip()
    _check_target_syntax(target, where)
    return _random_axis(target, raw.strip(), where)


@dataclass(frozen=True)
class PlotSpec:
    """What ``--plot`` draws: ``metric`` of ``signal`` (a label, ``"max"``/``"mean"`` over the
    tracked signals, or ``"all"``: a panel each), optionally as the ratio of two cases."""

    metric: str | None = None
    signal: str | None = None
    ratio: tuple[str, str] | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"metric": self.metric, "signal": self.signal, "ratio": list(self.ratio) if self.ratio else None}


@dataclass(frozen=True)
class SweepSpec:
    """A sweep: which cases, which values, how many random samples, which seed.

    ``seed`` None means "draw one" (:func:`plan_sweep` records the one drawn).
    """

    cases: tuple[str, ...] = ()
    grid: tuple[GridAxis, ...] = ()
    random: tuple[RandomAxis, ...] = ()
    samples: int | None = None
    seed: int | None = None
    name: str = "sweep"
    title: str = ""
    description: str = ""
    plot: PlotSpec = field(default_factory=PlotSpec)

    @property
    def targets(self) -> list[str]:
        """The swept values, in order: grid axes, then random axes."""
        return [a.target for a in self.grid] + [a.target for a in self.random]

    @property
    def runs_per_case(self) -> int:
        count = math.prod(len(a.values) for a in self.grid)
        return count * (self.samples or 1) if self.random else count

    def combined(self, cases: Sequence[str] | None = None, grid: Sequence[GridAxis] = (),
                 random: Sequence[RandomAxis] = (), samples: int | None = None,
                 seed: int | None = None) -> "SweepSpec":
        """This spec with other cases, more (or replaced: same target) axes, samples or seed."""
        def merge(old: tuple, new: Sequence, removed: set[str]) -> tuple:
            by_target = {a.target: a for a in new}
            kept = [by_target.pop(a.target, a) for a in old if a.target not in removed]
            return tuple(kept + list(by_target.values()))

        new_grid = merge(self.grid, grid, {a.target for a in random})
        new_random = merge(self.random, random, {a.target for a in grid})
        new_cases = tuple(cases) if cases else self.cases
        plot = self.plot
        if plot.ratio and not set(plot.ratio) <= set(new_cases):  # the ratio's cases are not run
            plot = dataclasses.replace(plot, ratio=None, signal=None if plot.signal == "all" else plot.signal)
        return dataclasses.replace(self, cases=new_cases, grid=new_grid, random=new_random, plot=plot,
                                   samples=samples if samples is not None else self.samples,
                                   seed=seed if seed is not None else self.seed)

    def problems(self, where: str) -> list[str]:
        """What is wrong with the spec on its own (before any case is looked at)."""
        problems = []
        if not self.grid and not self.random:
            problems.append(f"{where}: nothing to sweep: give --grid or --random (or a [sweeps.NAME] table)")
        seen: dict[str, None] = {}
        for target in self.targets:
            if target in seen:
                problems.append(f"{where}: {target} is swept twice")
            seen[target] = None
        if self.random and self.samples is None:
            problems.append(f"{where}: random values need a number of samples (--samples N)")
        if self.samples is not None and (isinstance(self.samples, bool) or not isinstance(self.samples, int)
                                         or self.samples <= 0):
            problems.append(f"{where}: the number of samples must be a positive integer, got {self.samples!r}")
        if self.samples is not None and not self.random and isinstance(self.samples, int) and self.samples > 0:
            problems.append(f"{where}: --samples {self.samples} without a random value (--random ...)")
        if self.seed is not None and (isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0):
            problems.append(f"{where}: the seed must be a non-negative integer, got {self.seed!r}")
        if len(set(self.cases)) != len(self.cases):
            problems.append(f"{where}: a case is named twice in {list(self.cases)}")
        if self.plot.ratio is not None:
            if len(self.plot.ratio) != 2:
                problems.append(f"{where}: plot.ratio names two cases, got {list(self.plot.ratio)}")
            elif self.cases and any(c not in self.cases for c in self.plot.ratio):
                problems.append(f"{where}: plot.ratio {list(self.plot.ratio)} must name cases of the sweep "
                                f"({', '.join(self.cases)})")
        return problems

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "title": self.title, "cases": list(self.cases),
                "grid": [a.as_dict() for a in self.grid], "random": [a.as_dict() for a in self.random],
                "samples": self.samples, "seed": self.seed, "plot": self.plot.as_dict()}


def spec_from_table(name: str, table: Any, where: str) -> SweepSpec:
    """A SweepSpec from a scenario's ``[sweeps.NAME]`` table (:class:`cosim.schema.SweepTable`)."""
    problems: list[str] = []
    grid = []
    for target, raw in table.grid.items():
        try:
            _check_target_syntax(target, f"{where}.grid")
            grid.append(GridAxis(target, _grid_values(raw, f"{where}.grid.{target}")))
        except ConfigurationError as error:
            problems.extend(error.problems)
    random = []
    for target, text in table.random.items():
        try:
            _check_target_syntax(target, f"{where}.random")
            random.append(_random_axis(target, text, f"{where}.random"))
        except ConfigurationError as error:
            problems.extend(error.problems)
    plot = PlotSpec(metric=table.plot.metric, signal=table.plot.signal,
                    ratio=tuple(table.plot.ratio) if table.plot.ratio is not None else None)
    spec = SweepSpec(cases=tuple(table.cases), grid=tuple(grid), random=tuple(random), samples=table.samples,
                     seed=table.seed, name=name, title=table.title or name, description=table.description,
                     plot=plot)
    if not table.cases:
        problems.append(f"{where}: cases is empty: name the cases the sweep runs")
    problems.extend(spec.problems(where))
    if problems:
        raise ConfigurationError.from_problems(problems)
    return spec


# -- what a swept value sets ------------------------------------------------------------------

@dataclass(frozen=True)
class _Resolved:
    """A swept value resolved against a case's system: which scalar parameters it sets."""

    target: str
    instance: str
    kind: str  # "value" | "scale" | "model"
    name: str  # the parameter (or element) as given; for "model" the literal "model_scale"
    elements: tuple[str, ...]  # scalar FMI names it sets
    bases: tuple[float, ...] = ()  # for scales: the values the factor multiplies
    types: tuple[str, ...] = ()

    def parameters(self, value: Any) -> dict[str, Any]:
        if self.kind == "value":
            return {self.name: value}
        # to 15 significant digits, so that 0.9 x 0.4 is 0.36 as a scenario file writes it
        return {element: float(f"{float(value) * base:.15g}") for element, base in zip(self.elements, self.bases)}


def _parameter_elements(variables: Mapping[str, Any]) -> dict[str, list[str]]:
    from plant_models.base import ParameterError, split_scalar_name

    elements: dict[str, list[str]] = {}
    for name, spec in variables.items():
        if spec.causality != "parameter":
            continue
        try:
            base, _ = split_scalar_name(name)
        except ParameterError:
            base = name
        elements.setdefault(base, []).append(name)
    return elements


def _resolve(target: str, system: "SystemDescription", label: str) -> _Resolved:
    """What ``target`` sets in ``system``; a one-line ConfigurationError if it sets nothing."""
    import difflib

    from cosim.catalog import get_model

    instance, _, name = target.partition(".")
    if instance not in system.components:
        raise ConfigurationError(f"{label}: {target}: no component {instance!r}; components: "
                                 f"{', '.join(system.components)}")
    spec = system.components[instance]
    variables = system.variables(instance)
    elements = _parameter_elements(variables)
    scalars = {n for n, v in variables.items() if v.causality == "parameter"}

    def current(element: str) -> Any:
        return spec.parameters.get(element, variables[element].start)

    if name in elements or name in scalars:
        names = tuple(elements.get(name, [name]))
        return _Resolved(target, instance, "value", name, names, types=tuple(variables[n].type for n in names))
    if name == "model_scale":
        model = get_model(spec.model) if spec.model else None
        physical = [p for p in (model.parameters if model else ()) if p.group == "physical"
                    and (p.unit if isinstance(p.unit, str) else p.unit[0]) != GRAVITY_UNIT]
        if model is None or model.kind != "controller" or not physical:
            what = f"{spec.model}, a {model.kind}" if model else "an external FMU"
            raise ConfigurationError(
                f"{label}: {target}: model_scale scales the nominal plant model that a controller keeps "
                f"(computed torque, adaptive fuzzy, backstepping); {instance} ({what}) keeps none")
        names = tuple(e for p in physical for e in elements[p.name])
        return _Resolved(target, instance, "model", name, names,
                         bases=tuple(float(variables[e].start) for e in names),
                         types=tuple(variables[e].type for e in names))
    if name.endswith("_scale") and (name[:-6] in elements or name[:-6] in scalars):
        base = name[:-6]
        names = tuple(elements.get(base, [base]))
        types = tuple(variables[n].type for n in names)
        if any(t != "Real" for t in types):
            raise ConfigurationError(f"{label}: {target}: {instance}.{base} is a {types[0]} parameter; "
                                     "a scale applies to Real parameters")
        return _Resolved(target, instance, "scale", base, names, bases=tuple(float(current(n)) for n in names),
                         types=types)
    valid = list(elements)
    near = difflib.get_close_matches(name, valid + ["model_scale"] + [f"{v}_scale" for v in valid], n=1, cutoff=0.5)
    hint = f" (did you mean {instance}.{near[0]}?)" if near else ""
    raise ConfigurationError(f"{label}: {target}: {instance} ({spec.label}) has no parameter {name!r}{hint}; "
                             f"valid: {', '.join(valid) or 'none'}, their <name>_scale"
                             + (", model_scale" if spec.model and get_model(spec.model).kind == "controller" else ""))


def _value_problems(resolved: _Resolved, values: Iterable[Any], label: str) -> list[str]:
    """Values that cannot go into the parameter's type (checked before any system is built)."""
    problems = []
    kinds = set(resolved.types)
    for value in values:
        if resolved.kind != "value":
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                problems.append(f"{label}: {resolved.target}: a scale must be a finite number, got {value!r}")
            continue
        scalar_values = value if isinstance(value, list) else [value]
        for item in scalar_values:
            if kinds == {"Integer"} and (isinstance(item, bool) or not isinstance(item, int)):
                problems.append(f"{label}: {resolved.target} is an Integer parameter; got {item!r} "
                                "(use integers(a, b) or whole numbers)")
            elif kinds == {"Real"} and (isinstance(item, bool) or not isinstance(item, (int, float))):
                problems.append(f"{label}: {resolved.target} is a Real parameter; got {item!r}")
    return list(dict.fromkeys(problems))


def check_spec(spec: SweepSpec, cases: Mapping[str, Any], where: str) -> list[str]:
    """Problems of ``spec`` against a scenario's loaded cases (name -> :class:`cosim.scenario.Case`):
    unknown cases, values that set nothing, values of the wrong type, overlapping axes."""
    problems = []
    for name in spec.cases:
        if name not in cases:
            problems.append(f"{where}: no case {name!r}; cases: {', '.join(cases)}")
    per_case: dict[str, list[str]] = {}
    for name in spec.cases:
        if name not in cases:
            continue
        label = "\0"  # where, with the case named unless every case has the problem
        found: list[str] = []
        setting: dict[tuple[str, str], str] = {}
        axes = [(a.target, a.values) for a in spec.grid] + [(a.target, ()) for a in spec.random]
        for target, values in axes:
            try:
                resolved = _resolve(target, cases[name].system, label)
            except ConfigurationError as error:
                found.extend(error.problems)
                continue
            found.extend(_value_problems(resolved, values, label))
            axis = next((a for a in spec.random if a.target == target), None)
            if axis is not None and axis.distribution != "integers" and resolved.kind == "value" \
                    and set(resolved.types) == {"Integer"}:
                found.append(f"{label}: {target} is an Integer parameter; draw it with integers(a, b), "
                             f"not {axis.distribution}()")
            for element in resolved.elements:
                other = setting.setdefault((resolved.instance, element), target)
                if other != target:
                    found.append(f"{label}: {other} and {target} both set {resolved.instance}.{element}")
        per_case[name] = found
    everywhere = set.intersection(*(set(p) for p in per_case.values())) if len(per_case) > 1 else set()
    for name, found in per_case.items():
        for problem in found:
            if problem in everywhere:
                problems.append(problem.replace("\0", where))
            else:
                problems.append(problem.replace("\0", f"{where} (case {name})"))
    return list(dict.fromkeys(problems))


# -- planning --------------------------------------------------------------------------------

def run_key(case: str, values: Sequence[tuple[str, Any]], sample: int | None) -> str:
    """The stable key of a run: a hash of its case, swept values and sample number."""
    text = json.dumps([case, [[t, _plain(v)] for t, v in values], sample], sort_keys=True)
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
        """Keyword arguments of :func:`cosim.scenario.load_scenario` that give a worker the
        scenario this plan was made from, with only ``case`` (and what it carries from)."""
        overrides = self.scenario.overrides
        options: dict[str, Any] = {"assignments": [list(a) for a in overrides.assignments], "cases": [case]}
        for key in ("stop_time", "step", "algorithm", "interface", "solver", "rtol", "atol", "max_step"):
            if getattr(overrides, key) is not None:
                options[key] = getattr(overrides, key)
        return options

    def tasks(self) -> list["RunTask"]:
        """One :class:`cosim.parallel.RunTask` per run."""
        from cosim.parallel import RunTask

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
                "samples": self.spec.samples, "seed": self.spec.seed, "overrides": _plain_json(options),
                "backend": self.backend}


def _plain_json(value: Any) -> Any:
    return json.loads(json.dumps(value, default=str))


def plan_sweep(scenario: "Scenario", spec: SweepSpec, backend: str = "fmu", fmu_dir: str | Path | None = None,
               keep_timeseries: bool = False) -> SweepPlan:
    """Expand ``spec`` over ``scenario`` into validated runs.

    Every run's system is built (:meth:`cosim.system.SystemDescription.with_parameters`)
    before anything runs; every problem -- an unknown case or parameter, an empty grid, a
    value out of a parameter's bounds in some sample -- is one line of one
    ConfigurationError.
    """
    from cosim.master import BACKENDS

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
    resolved = {case: [_resolve(t, scenario.cases[case].system, where) for t in spec.targets] for case in spec.cases}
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


# -- the table -------------------------------------------------------------------------------

def _cell(value: Any) -> Any:
    """A swept value as a table cell: vectors as their JSON text (one type per column)."""
    value = _plain(value)
    return json.dumps(value) if isinstance(value, list) else value


def metric_columns(labels: Sequence[str]) -> list[str]:
    """``"<signal>.<metric>"`` for every tracked signal and figure."""
    return [f"{label}.{metric}" for label in labels for metric in METRIC_COLUMNS]


def columns_of(plan: SweepPlan) -> list[str]:
    """The table's columns, in order."""
    sample = ["sample"] if plan.spec.random else []
    return ["key", "case", *plan.spec.targets, *sample, "status", "error", "wall_time_s",
            *metric_columns(plan.labels)]


def sweep_row(run: PlannedRun, outcome: "RunOutcome | None", labels: Sequence[str]) -> dict[str, Any]:
    """One row: the run's case and swept values, how it ended, and its metrics (NaN unless
    it completed). ``outcome`` None: not run (the sweep was interrupted first)."""
    row: dict[str, Any] = {"key": run.key, "case": run.case}
    row.update((target, _cell(value)) for target, value in run.values)
    if run.sample is not None:
        row["sample"] = run.sample
    if outcome is None:
        row.update(status="interrupted", error="not run: the sweep was interrupted", wall_time_s=math.nan)
    else:
        row.update(status=outcome.status, error=outcome.error, wall_time_s=float(outcome.wall_time))
    result = outcome.result if outcome is not None else None
    if outcome is not None and outcome.status == "completed" and result is not None:
        # one conversion of the whole metrics table (per-cell pandas look-ups cost milliseconds a row)
        metrics = result.metrics
        values = metrics[list(METRIC_COLUMNS)].to_numpy(dtype=float)
        if list(metrics.index) != list(labels):
            values = metrics.reindex(index=list(labels), columns=list(METRIC_COLUMNS)).to_numpy(dtype=float)
    else:
        values = np.full((len(labels), len(METRIC_COLUMNS)), np.nan)
    row.update(zip(metric_columns(labels), values.ravel().tolist()))
    return row


def sweep_frame(plan: SweepPlan, rows: Mapping[str, Mapping[str, Any]]) -> pd.DataFrame:
    """The sweep's table: one row per planned run, in plan order; runs without a row are
    ``interrupted`` ("not run")."""
    records = []
    for run in plan.runs:
        row = rows.get(run.key)
        records.append(dict(row) if row is not None else sweep_row(run, None, plan.labels))
    frame = pd.DataFrame.from_records(records, columns=columns_of(plan))
    for column in metric_columns(plan.labels) + ["wall_time_s"]:
        frame[column] = frame[column].astype(float)
    for column in ("key", "case", "status", "error"):  # the same dtypes whatever the rows hold
        frame[column] = frame[column].astype("str")
    return frame


def signal_values(frame: pd.DataFrame, metric: str, signal: str, labels: Sequence[str]) -> pd.Series:
    """``metric`` per row for ``signal``: a tracked signal's label, or ``"max"``/``"mean"``
    over all of them (as the scenario's claims aggregate)."""
    if signal in ("max", "mean"):
        block = frame[[f"{label}.{metric}" for label in labels]]
        return block.max(axis=1) if signal == "max" else block.mean(axis=1)
    if signal not in labels:
        raise ConfigurationError(f"no tracked signal {signal!r}; signals: {', '.join(labels)}, max, mean")
    return frame[f"{signal}.{metric}"]


def load_sweep(path: str | Path) -> pd.DataFrame:
    """Read a saved sweep's table back (checked: sweep.json, sweep.parquet and sweep.csv agree);
    its ``attrs["sweep"]`` is sweep.json."""
    from cosim.storage import reading

    directory = Path(path)
    with reading(directory):
        try:
            metadata = json.loads((directory / SWEEP_FILE).read_text())
        except FileNotFoundError:
            raise ResultError(f"{directory} is not a robocosim sweep ({SWEEP_FILE} missing)") from None
        except (OSError, ValueError) as error:
            raise ResultError(f"{directory / SWEEP_FILE} cannot be read: {error}") from None
        try:
            frame = pd.read_parquet(directory / "sweep.parquet")
        except Exception as error:  # pyarrow has its own error types
            raise ResultError(f"{directory / 'sweep.parquet'} cannot be read: {str(error).splitlines()[0]}") from None
        try:
            csv_rows = len(pd.read_csv(directory / "sweep.csv", usecols=["key"]))
        except (OSError, ValueError) as error:
            raise ResultError(f"{directory / 'sweep.csv'} cannot be read: {str(error).splitlines()[0]}") from None
    counts = {len(frame), csv_rows, metadata.get("runs")}
    if len(counts) != 1:
        raise ResultError(f"{directory} is inconsistent: sweep.parquet has {len(frame)} rows, sweep.csv "
                          f"{csv_rows}, sweep.json says {metadata.get('runs')}")
    frame.attrs["sweep"] = metadata
    return frame


# -- rows on disk ----------------------------------------------------------------------------

class SweepStore:
    """A sweep's files: rows kept on disk as they arrive, the result replaced whole at the end.

    The target directory (``sweep.parquet``, ``sweep.csv``, ``sweep.json``, ``runs/KEY/``
    with ``--keep-timeseries``, ``sweep.png``) is written through
    :class:`cosim.storage.ResultWriter`: staged beside it and swapped into place, under the
    writer's lock for the whole sweep. Until then every finished row is a file of its own in
    a journal beside the target (``.NAME.rows/rows/KEY.json``, written aside and renamed, and
    ``runs/KEY/`` for its time series), so neither Ctrl-C nor a crash of this process loses a
    finished run; the journal is removed once the target holds its rows. ``resume`` reads
    the rows of the target and of the journal back (:attr:`previous`) and refuses a target
    that holds another sweep.
    """

    def __init__(self, target: str | Path, settings: Mapping[str, Any], resume: bool = False) -> None:
        self.target = Path(target).absolute()
        self.settings = _plain_json(dict(settings))
        self.resume = resume
        self.journal = self.target.parent / f".{self.target.name}.rows"
        self.previous: dict[str, dict[str, Any]] = {}
        self._writer: Any = None

    def __enter__(self) -> "SweepStore":
        from cosim.storage import ResultWriter

        self._writer = ResultWriter(self.target)
        self._writer.__enter__()
        try:
            if self.resume:
                self.previous = self._read_previous()
            else:
                shutil.rmtree(self.journal, ignore_errors=True)
            (self.journal / "rows").mkdir(parents=True, exist_ok=True)
            (self.journal / "runs").mkdir(exist_ok=True)
            _write_atomic(self.journal / SWEEP_FILE, json.dumps({"settings": self.settings}, indent=1))
        except BaseException:
            self._writer.__exit__(None, None, None)
            raise
        return self

    def _read_previous(self) -> dict[str, dict[str, Any]]:
        rows: dict[str, dict[str, Any]] = {}
        found = False
        if (self.target / SWEEP_FILE).is_file():
            found = True
            saved = load_sweep(self.target)
            self._check_settings(saved.attrs["sweep"].get("settings"), self.target)
            for record in saved.to_dict("records"):
                rows[record["key"]] = record
        if (self.journal / SWEEP_FILE).is_file():
            found = True
            self._check_settings(json.loads((self.journal / SWEEP_FILE).read_text()).get("settings"), self.journal)
            for path in sorted((self.journal / "rows").glob("*.json")):
                try:
                    row = json.loads(path.read_text())
                except ValueError:  # cannot happen (written aside, renamed), but a damaged row is a missing one
                    continue
                rows[row["key"]] = row
        if not found:
            raise ConfigurationError(f"--resume: {self.target} holds no sweep to resume")
        return rows

    def _check_settings(self, saved: Any, where: Path) -> None:
        if saved == self.settings:
            return
        saved = saved or {}
        differing = [k for k in self.settings if saved.get(k) != self.settings[k]]
        detail = "; ".join(f"{k}: {saved.get(k)!r} there, {self.settings[k]!r} now" for k in differing[:2])
        raise ConfigurationError(f"--resume: {where} holds another sweep ({detail}); "
                                 "run it with the same settings, or choose another --out")

    def add(self, row: Mapping[str, Any], result: Any = None) -> None:
        """Keep a finished row (and its Result, for ``--keep-timeseries``) on disk now."""
        key = row["key"]
        if result is not None:
            folder = self.journal / "runs" / key
            staging = self.journal / "runs" / f".{key}.tmp"
            shutil.rmtree(staging, ignore_errors=True)
            result.save(staging)
            shutil.rmtree(folder, ignore_errors=True)
            os.replace(staging, folder)
        _write_atomic(self.journal / "rows" / f"{key}.json", json.dumps(_json_row(row)))

    def finish(self, frame: pd.DataFrame, metadata: Mapping[str, Any],
               extra: Callable[[Path], Any] | None = None) -> Path:
        """Write the table and swap it into place; then drop the journal."""
        staging = self._writer.staging
        frame.to_parquet(staging / "sweep.parquet")
        frame.to_csv(staging / "sweep.csv", index=False)
        keys = set(frame["key"])
        runs = staging / "runs"
        for source in (self.journal / "runs", self.target / "runs"):  # this sweep's runs, then those kept
            if not source.is_dir():
                continue
            for folder in source.iterdir():
                if folder.name in keys and not (runs / folder.name).exists():
                    runs.mkdir(exist_ok=True)
                    if source.parent == self.journal:
                        os.replace(folder, runs / folder.name)
                    else:  # the current result stays whole until the swap: link, do not move
                        shutil.copytree(folder, runs / folder.name, copy_function=os.link)
        if extra is not None:
            extra(staging)
        meta = dict(metadata, settings=self.settings)
        (staging / SWEEP_FILE).write_text(json.dumps(_plain_json(meta), indent=2) + "\n")
        self._writer.commit()
        shutil.rmtree(self.journal, ignore_errors=True)
        return self.target

    def __exit__(self, *exc: object) -> None:
        self._writer.__exit__(*exc)


def _json_row(row: Mapping[str, Any]) -> dict[str, Any]:
    return {k: _plain(v) for k, v in row.items()}


def _write_atomic(path: Path, text: str) -> None:
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_text(text)
    os.replace(temporary, path)


# -- running ---------------------------------------------------------------------------------

def _counts(frame: pd.DataFrame) -> dict[str, int]:
    return {status: int((frame["status"] == status).sum()) for status in STATUSES}


def run_sweep(plan: SweepPlan, out: str | Path | None = None, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, progress: bool = False,
              plot: bool = False, command: str = "") -> pd.DataFrame:
    """Run a planned sweep and return its table (:func:`sweep_frame`).

    Parameters
    ----------
    plan : SweepPlan
        From :func:`plan_sweep`.
    out : path, optional
        Keep the table there (:class:`SweepStore`): every finished row at once, the whole
        result when the sweep ends, also when it is interrupted.
    workers, scheduler
        As for :func:`cosim.parallel.run_tasks` (default: a local cluster of one worker
        process per core; ``workers=0`` runs in this process).
    resume : bool
        Run only the runs that ``out`` does not hold as completed.
    progress : bool
        A progress bar over runs, with failures counted.
    plot : bool
        Also draw ``sweep.png`` in ``out`` (:func:`plot_sweep`).
    command : str
        How the sweep was started, for sweep.json.

    Raises
    ------
    RunInterrupted
        SIGINT/SIGTERM: what finished is kept in ``out``; ``error.result`` is the table.
    """
    from cosim.parallel import run_tasks
    from cosim.runner import prepare_fmus, versions

    if plot and out is None:
        raise ConfigurationError("--plot needs a place for the plot (--out DIR)")
    if resume and out is None:
        raise ConfigurationError("resume needs the directory of the sweep to resume (--out DIR)")
    if plan.keep_timeseries and out is None:
        raise ConfigurationError("keep_timeseries needs a directory to keep the time series in (out)")
    if plot:
        _check_plottable(plan)
    labels = plan.labels
    rows: dict[str, dict[str, Any]] = {}
    store = SweepStore(out, plan.settings(), resume) if out is not None else None
    started = datetime.datetime.now(datetime.timezone.utc)
    interrupted: RunInterrupted | None = None
    with store if store is not None else contextlib.nullcontext():
        if store is not None:
            planned = {r.key for r in plan.runs}
            rows.update({k: r for k, r in store.previous.items() if k in planned and r.get("status") == "completed"})
        tasks = [t for t in plan.tasks() if t.key not in rows]
        if store is not None:  # rows carried over are journal rows too, until the swap
            for row in rows.values():
                store.add(row)

        def arrived(outcome: "RunOutcome") -> None:
            row = sweep_row(plan.run(outcome.key), outcome, labels)
            rows[outcome.key] = row
            if store is not None:
                store.add(row, outcome.result if plan.keep_timeseries and outcome.result is not None else None)

        try:
            if tasks and plan.backend == "fmu":
                prepare_fmus({t.case: plan.scenario.cases[t.case].system for t in tasks}.values(),
                             Path(plan.fmu_dir) if plan.fmu_dir else None, progress)
            if tasks:
                run_tasks(tasks, workers=workers, scheduler=scheduler, on_outcome=arrived, progress=progress,
                          description=f"{plan.scenario.name} {plan.spec.name}")
        except RunInterrupted as error:
            interrupted = error
        frame = sweep_frame(plan, rows)
        counts = _counts(frame)
        frame.attrs["sweep"] = _summary(plan, out)
        if store is not None:
            metadata = {
                "kind": "robocosim sweep", "scenario": plan.scenario.name, "scenario_path": str(plan.scenario.path),
                "name": plan.spec.name, "title": plan.spec.title, "command": command, "spec": plan.spec.as_dict(),
                "seed": plan.spec.seed, "backend": plan.backend, "runs": len(frame), "counts": counts,
                "status": "interrupted" if interrupted is not None else "completed",
                "labels": labels, "units": _units(plan), "columns": columns_of(plan),
                "versions": versions(), "started": started.isoformat(timespec="seconds"),
                "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            }
            figure = (lambda staging: plot_sweep(frame, plan, staging / "sweep.png")) if plot else None
            store.finish(frame, metadata, figure)
    if interrupted is not None:
        saved = f"; rows saved in {out} (add --resume to run the rest)" if out is not None else ""
        raise RunInterrupted(f"sweep interrupted after {counts['completed'] + counts['failed']} of {len(frame)} runs"
                             f"{saved}", result=frame, signal=interrupted.signal)
    return frame


def _summary(plan: SweepPlan, out: str | Path | None) -> dict[str, Any]:
    """What a reader of the table needs to know about it (``frame.attrs["sweep"]``)."""
    spec = plan.spec
    return {"scenario": plan.scenario.name, "name": spec.name, "title": spec.title, "cases": list(spec.cases),
            "targets": spec.targets, "seed": spec.seed, "samples": spec.samples if spec.random else None,
            "labels": plan.labels, "units": _units(plan), "metric": spec.plot.metric or "max_abs_error",
            "signal": spec.plot.signal if spec.plot.signal not in (None, "all") else "max",
            "out": str(out) if out is not None else None}


def _units(plan: SweepPlan) -> dict[str, str]:
    if not plan.scenario.tracking:
        return {}
    case = next(iter(plan.scenario.cases.values()))
    columns = case.system.recorded_columns()
    return {row[0]: row[1] for t in plan.scenario.tracking for row in t.rows(columns, str(plan.scenario.path))}


# -- plots -----------------------------------------------------------------------------------

def _check_plottable(plan: SweepPlan) -> None:
    spec = plan.spec
    if len(spec.grid) > 2 or (spec.random and len(spec.grid) > 1):
        raise ConfigurationError(
            f"--plot draws a sweep over one or two grid values, or random samples (over at most one grid "
            f"value); sweep {spec.name} has {len(spec.grid)} grid and {len(spec.random)} random values")
    if not plan.labels:
        raise ConfigurationError(f"--plot: scenario {plan.scenario.name} tracks no signal")
    plot = spec.plot
    signal = plot.signal or ("all" if plot.ratio else "max")
    if signal not in ("max", "mean", "all") and signal not in plan.labels:
        raise ConfigurationError(f"--plot: no tracked signal {signal!r}; signals: {', '.join(plan.labels)}, "
                                 "max, mean, all")


def _series_by_panel(frame: pd.DataFrame, metric: str, signal: str, labels: Sequence[str]) -> dict[str, pd.Series]:
    if signal == "all":
        return {label: frame[f"{label}.{metric}"] for label in labels}
    name = signal if signal in labels else f"{signal} over signals"
    return {name: signal_values(frame, metric, signal, labels)}


def _paper_value(plan: SweepPlan, case: str, metric: str, panel: str) -> float | None:
    figures = plan.scenario.cases[case].paper
    entry = figures.get(panel, figures.get("*", {})).get(metric) if figures else None
    if entry is None and panel.endswith("over signals"):
        entry = figures.get("*", {}).get(metric)
    if isinstance(entry, (int, float)) and not isinstance(entry, bool):
        return float(entry)
    return None


def plot_sweep(frame: pd.DataFrame, plan: SweepPlan, path: str | Path) -> Path:
    """Draw what fits the sweep into ``path`` (PNG), from its completed rows:

    * random samples: box plots per case (and per value of a grid axis, if there is one),
      the paper's figure for the case dashed where it gives one;
    * one grid axis: a line per case over it;
    * two grid axes: a heat map per case.

    ``plan.spec.plot`` chooses the metric (default ``max_abs_error``), the signal (a label,
    ``max``/``mean`` over signals, or ``all``: a panel per signal) and, with ``ratio = [a, b]``,
    draws case a's value over case b's at the same swept values (and sample).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _check_plottable(plan)
    spec, labels = plan.spec, plan.labels
    metric = spec.plot.metric or "max_abs_error"
    signal = spec.plot.signal or ("all" if spec.plot.ratio else "max")
    done = frame[frame["status"] == "completed"]
    grid = [a.target for a in spec.grid]
    pairing = grid + (["sample"] if spec.random else [])
    unit = _units(plan)
    if spec.plot.ratio:
        a, b = spec.plot.ratio
        left = done[done["case"] == a].set_index(pairing) if pairing else done[done["case"] == a]
        right = done[done["case"] == b].set_index(pairing) if pairing else done[done["case"] == b]
        panels_left = _series_by_panel(left, metric, signal, labels)
        panels_right = _series_by_panel(right, metric, signal, labels)
        series_by_case = {f"{a} / {b}": {p: (panels_left[p] / panels_right[p]).dropna() for p in panels_left}}
        quantity = f"{metric} ratio {a} / {b}"
    else:
        series_by_case = {}
        for case in spec.cases:
            rows = done[done["case"] == case]
            rows = rows.set_index(pairing) if pairing else rows
            series_by_case[case] = _series_by_panel(rows, metric, signal, labels)
        quantity = metric
    panels = list(next(iter(series_by_case.values())).keys()) if series_by_case else []

    def panel_unit(panel: str) -> str:
        if spec.plot.ratio or metric.endswith(("_pct", "_s")):
            return ""
        units = {unit.get(p) for p in (labels if panel.endswith("over signals") else [panel])}
        return f" [{units.pop()}]" if len(units) == 1 and None not in units else ""

    title = f"{plan.scenario.name}: {spec.title}" if spec.title else f"{plan.scenario.name}: {', '.join(spec.targets)}"
    if spec.random:
        figure, axes = plt.subplots(1, len(panels), figsize=(max(5.0, 1.4 * len(series_by_case) * max(1, len(grid) and
                                    len(spec.grid[0].values))) * len(panels) ** 0.5 + 2, 4.2), squeeze=False)
        for ax, panel in zip(axes[0], panels):
            data, names, papers = [], [], []
            for case, by_panel in series_by_case.items():
                values = by_panel[panel]
                groups = [(None, values)] if not grid else [
                    (v, values[values.index.get_level_values(grid[0]) == v]) for v in spec.grid[0].values]
                for value, group in groups:
                    data.append(group.dropna().to_numpy())
                    short = grid[0].partition(".")[2] if grid else ""
                    names.append(case if value is None else f"{case}\n{short}={value:g}"
                                 if isinstance(value, (int, float)) else f"{case}\n{short}={value}")
                    papers.append(None if spec.plot.ratio else _paper_value(plan, case, metric, panel))
            ax.boxplot(data, tick_labels=names, showmeans=True)
            finite = np.concatenate([d[np.isfinite(d)] for d in data]) if data else np.array([])
            if len(finite) and finite.min() > 0 and finite.max() / finite.min() > 30:
                ax.set_yscale("log")  # cases of very different size (two noise levels, say)
            for position, paper in enumerate(papers, start=1):
                if paper is not None:
                    ax.hlines(paper, position - 0.4, position + 0.4, colors="tab:red", linestyles="--",
                              label="paper" if position == next(i for i, p in enumerate(papers, 1) if p is not None)
                              else None)
            if any(p is not None for p in papers):
                ax.legend(loc="best", fontsize=8)
            ax.set_title(f"{panel} (n = {spec.samples} samples)", fontsize=10)
            ax.set_ylabel(quantity + panel_unit(panel))
            ax.tick_params(axis="x", labelsize=8)
            ax.grid(True, axis="y", alpha=0.3)
    elif len(grid) == 1:
        figure, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.0), squeeze=False)
        for ax, panel in zip(axes[0], panels):
            for case, by_panel in series_by_case.items():
                values = by_panel[panel].sort_index()
                ax.plot(values.index.to_numpy(), values.to_numpy(), marker="o", label=case)
            if spec.plot.ratio:
                ax.axhline(1.0, color="grey", linewidth=0.8, linestyle=":")
            ax.set_xlabel(grid[0])
            ax.set_ylabel(quantity + panel_unit(panel))
            ax.set_title(panel, fontsize=10)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
    else:
        cells = [(case, panel) for case in series_by_case for panel in panels]
        columns = min(3, len(cells))
        rows_n = math.ceil(len(cells) / columns)
        figure, axes = plt.subplots(rows_n, columns, figsize=(4.8 * columns, 4.0 * rows_n), squeeze=False)
        xs, ys = spec.grid[1].values, spec.grid[0].values
        for ax, (case, panel) in zip(axes.flat, cells):
            by = series_by_case[case][panel]
            table = np.full((len(ys), len(xs)), np.nan)
            for (y, x), value in by.items():
                table[ys.index(y), xs.index(x)] = value
            image = ax.imshow(table, origin="lower", aspect="auto", cmap="viridis")
            middle = np.nanmean([np.nanmin(table), np.nanmax(table)]) if np.isfinite(table).any() else 0.0
            for i in range(len(ys)):
                for j in range(len(xs)):
                    if np.isfinite(table[i, j]):
                        ax.text(j, i, f"{table[i, j]:.3g}", ha="center", va="center", fontsize=7,
                                color="black" if table[i, j] > middle else "white")
            ax.set_xticks(range(len(xs)), [f"{x:g}" if isinstance(x, (int, float)) else str(x) for x in xs])
            ax.set_yticks(range(len(ys)), [f"{y:g}" if isinstance(y, (int, float)) else str(y) for y in ys])
            ax.set_xlabel(grid[1])
            ax.set_ylabel(grid[0])
            ax.set_title(f"{case}: {panel}" if len(series_by_case) > 1 else panel, fontsize=10)
            figure.colorbar(image, ax=ax, label=quantity + panel_unit(panel))
        for ax in list(axes.flat)[len(cells):]:
            ax.set_visible(False)
    import textwrap

    figure.suptitle(textwrap.fill(title, width=max(40, int(figure.get_figwidth() * 12))), fontsize=11)
    figure.tight_layout()
    path = Path(path)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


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
                _check_target_syntax(target, where)
                axes.append(GridAxis(target, _grid_values(raw, where)))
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
        As for :func:`cosim.runner.run_scenario`, for every run.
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
    from cosim.scenario import load_scenario, scenario_path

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
    from cosim import schema
    from cosim.scenario import _is_ssp
    from cosim.system import load_toml

    path = Path(path)
    if _is_ssp(path):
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
