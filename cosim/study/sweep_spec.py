"""The specification of a sweep or Monte Carlo study, and what each swept value sets.

A sweep is *specified* here (:class:`SweepSpec`: cases, grid axes, random axes, samples,
seed -- from the command line, from :func:`cosim.study.sweep.sweep`, or from a scenario's
``[sweeps.NAME]`` table, which :mod:`cosim.study.scenario` checks with :func:`check_spec`
when it loads) and planned, run and tabulated by :mod:`cosim.study.sweep`.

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

import dataclasses
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from cosim.core.catalog import get_model
from cosim.core.errors import ConfigurationError
from cosim.core.text import option_value
from cosim.engine.system import SystemDescription

__all__ = ["GridAxis", "RandomAxis", "PlotSpec", "SweepSpec", "parse_grid", "parse_random", "spec_from_table",
           "check_spec", "DISTRIBUTIONS"]

#: distributions of random axes and their two arguments
DISTRIBUTIONS = {"uniform": ("a", "b"), "normal": ("mu", "sigma"), "integers": ("a", "b")}
GRAVITY_UNIT = "m/s2"
_CALL = re.compile(r"^\s*([A-Za-z_]+)\s*\((.*)\)\s*$", re.S)



# -- specification ---------------------------------------------------------------------------

def plain(value: Any) -> Any:
    """Python scalars and lists instead of numpy ones (for JSON, keys and messages)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple, np.ndarray)):
        return [plain(v) for v in value]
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


def grid_values(raw: Any, where: str) -> tuple[Any, ...]:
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
    texts = [json.dumps(plain(v)) for v in values]
    repeated = sorted({t for t in texts if texts.count(t) > 1})
    if repeated:
        raise ConfigurationError(f"{where}: the grid repeats {', '.join(repeated)}")
    return tuple(plain(v) for v in values)


def check_target_syntax(text: str, where: str) -> None:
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


def _axis_option(text: str, option: str, separator: str, expected: str) -> tuple[str, str, str]:
    """``(target, raw, where)`` of an axis option's ``TARGET<separator>RAW`` (``--grid``,
    ``--random``); a one-line error naming the option unless the target is INSTANCE.PARAMETER."""
    target, found, raw = text.partition(separator)
    where = f"{option} {text!r}"
    if not found:
        raise ConfigurationError(f"{where}: expected {expected}")
    target = target.strip()
    check_target_syntax(target, where)
    return target, raw.strip(), where


def parse_grid(text: str) -> GridAxis:
    """``"plant.fv=0,0.2,0.4"`` (TOML values, or ``linspace(...)`` / ``range(...)``) as a GridAxis."""
    target, raw, where = _axis_option(text, "--grid", "=", "INSTANCE.PARAMETER=V1,V2,..., e.g. plant.fv=0,0.2,0.4")
    if not raw:
        raise ConfigurationError(f"{where}: the grid is empty")
    if _CALL.match(raw) and not raw.startswith("["):
        return GridAxis(target, grid_values(raw, where))
    try:
        values = tomllib.loads(f"v = [{raw}]")["v"]
    except tomllib.TOMLDecodeError:  # bare words: strings, as --set takes them
        values = [option_value(part.strip()) for part in raw.split(",")]
        if any(v == "" for v in values):
            raise ConfigurationError(f"{where}: an empty value in the grid")
    return GridAxis(target, grid_values(values, where))


def parse_random(text: str) -> RandomAxis:
    """``"plant.m2~uniform(5, 20)"`` as a RandomAxis."""
    target, raw, where = _axis_option(text, "--random", "~", "INSTANCE.PARAMETER~DISTRIBUTION, e.g. plant.m2~uniform(5, 20)")
    return _random_axis(target, raw, where)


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
    """A SweepSpec from a scenario's ``[sweeps.NAME]`` table (:class:`cosim.io.schema.SweepTable`)."""
    problems: list[str] = []
    grid = []
    for target, raw in table.grid.items():
        try:
            check_target_syntax(target, f"{where}.grid")
            grid.append(GridAxis(target, grid_values(raw, f"{where}.grid.{target}")))
        except ConfigurationError as error:
            problems.extend(error.problems)
    random = []
    for target, text in table.random.items():
        try:
            check_target_syntax(target, f"{where}.random")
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


def resolve_target(target: str, system: "SystemDescription", label: str) -> _Resolved:
    """What ``target`` sets in ``system``; a one-line ConfigurationError if it sets nothing."""
    import difflib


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
    """Problems of ``spec`` against a scenario's loaded cases (name -> :class:`cosim.study.scenario.Case`):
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
                resolved = resolve_target(target, cases[name].system, label)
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


