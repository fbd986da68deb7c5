"""What a calibration is: its unknowns and their ranges, the cases it fits and those it holds out.

A :class:`CalibrationSpec` comes from the command line (``--param "ctl.GE~[0.5, 2]"``,
``--fit r02``, ``--validate seed003_table5_2:basic_10kg``), from :func:`cosim.study.calibration.calibrate`
or from a scenario's ``[calibrations.NAME]`` table; :func:`plan_calibration` checks it against
the loaded scenarios -- every problem one line, before anything runs -- and gives a
:class:`CalibrationPlan`: for a point of the unknowns, the runs to make and the loss terms to
compare them with.

A parameter is named as a sweep names it (:mod:`cosim.study.sweep`): ``plant.k`` (a scalar, or
every element of a vector), ``plant.k[2]`` (one element), ``dist.power_scale`` (a factor on
the case's value), ``ctl.model_scale`` (a controller's nominal plant model). ``~[lo, hi]`` is
searched on a linear scale, ``~log[lo, hi]`` on a logarithmic one (``lo > 0``).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.core.errors import ConfigurationError
from cosim.study.calibration.loss import LossTerm, case_terms, table_scales

if TYPE_CHECKING:
    from cosim.study.parallel import RunTask
    from cosim.study.scenario import Case, Scenario

__all__ = [
    "DEFAULT_BUDGET",
    "DEFAULT_POPSIZE",
    "METHODS",
    "CalibrationPlan",
    "CalibrationSpec",
    "CaseRef",
    "ParameterRange",
    "PlannedCase",
    "parse_case_ref",
    "parse_parameter",
    "plan_calibration",
    "spec_from_table",
]

#: search methods: differential evolution (global, each generation's population evaluated in
#: parallel, then a least-squares polish with the budget left), least squares (local
#: trust-region Gauss-Newton from the scenario's values), Nelder-Mead (local, derivative-free)
METHODS = ("differential-evolution", "least-squares", "nelder-mead")
#: evaluations by default (a point = every fitted case run once)
DEFAULT_BUDGET = 120
#: population members per unknown of differential evolution
DEFAULT_POPSIZE = 8
#: significant digits of a point's values (what is run is what the key names)
DIGITS = 12
_RANGE = re.compile(r"^\s*(?P<target>[^~]+?)\s*~\s*(?P<log>log)?\s*\[(?P<inner>[^\]]*)\]\s*$")


@dataclass(frozen=True)
class ParameterRange:
    """An unknown: what it sets (``INSTANCE.NAME``, or several joined by ``+`` that take the
    same value: ``plant.k1_scale+ctl.k1_scale``) and the range searched.

    ``log`` searches ``[low, high]`` uniformly in ``ln(value)``.
    """

    target: str
    low: float
    high: float
    log: bool = False

    @property
    def targets(self) -> tuple[str, ...]:
        """What the unknown sets: one target, or each of several joined by ``+``."""
        return tuple(t.strip() for t in self.target.split("+"))

    def value(self, unit: float) -> float:
        """The value at ``unit`` in [0, 1] (0 is ``low``, 1 is ``high``), to DIGITS digits."""
        unit = min(max(float(unit), 0.0), 1.0)
        if self.log:
            raw = math.exp(math.log(self.low) + unit * (math.log(self.high) - math.log(self.low)))
        else:
            raw = self.low + unit * (self.high - self.low)
        return float(f"{raw:.{DIGITS}g}")

    def unit(self, value: float) -> float:
        """The inverse of :meth:`value` (outside [0, 1] for a value outside the range)."""
        if self.log:
            return (math.log(value) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))
        return (value - self.low) / (self.high - self.low)

    @property
    def text(self) -> str:
        return f"{self.target}~{'log' if self.log else ''}[{self.low:g}, {self.high:g}]"

    def as_dict(self) -> dict[str, Any]:
        return {"target": self.target, "low": self.low, "high": self.high, "scale": "log" if self.log else "linear"}


def parse_parameter(text: str) -> ParameterRange:
    """``"inst.param~[lo, hi]"`` or ``"inst.param~log[lo, hi]"`` as a :class:`ParameterRange`.

    Raises
    ------
    ConfigurationError
        Not of that form, an empty or inverted range, a non-positive bound of a log range.
    """
    match = _RANGE.match(str(text))
    if not match:
        raise ConfigurationError(f"--param {text!r}: expected INSTANCE.NAME~[low, high] or INSTANCE.NAME~log[low, high]")
    target = match.group("target").strip()
    for part in target.split("+"):
        instance, dot, name = part.strip().partition(".")
        if not dot or not instance or not name or " " in part.strip():
            raise ConfigurationError(f"--param {text!r}: {part.strip()!r} is not INSTANCE.NAME")
    target = "+".join(part.strip() for part in target.split("+"))
    try:
        bounds = tomllib.loads(f"v = [{match.group('inner')}]")["v"]
    except tomllib.TOMLDecodeError:
        bounds = None
    if (not isinstance(bounds, list) or len(bounds) != 2
            or any(isinstance(b, bool) or not isinstance(b, (int, float)) or not math.isfinite(b) for b in bounds)):
        raise ConfigurationError(f"--param {text!r}: the range must be two finite numbers [low, high]")
    low, high = float(bounds[0]), float(bounds[1])
    if low == high:
        raise ConfigurationError(f"--param {text!r}: the range is empty (low = high = {low:g})")
    if low > high:
        raise ConfigurationError(f"--param {text!r}: the range is inverted (low {low:g} > high {high:g})")
    log = match.group("log") is not None
    if log and low <= 0:
        raise ConfigurationError(f"--param {text!r}: a log range needs low > 0, got {low:g}")
    return ParameterRange(target=target, low=low, high=high, log=log)


@dataclass(frozen=True)
class CaseRef:
    """A case of a scenario; ``scenario`` None is the calibrated scenario itself."""

    case: str
    scenario: str | None = None

    @property
    def text(self) -> str:
        return f"{self.scenario}:{self.case}" if self.scenario else self.case


def parse_case_ref(text: str) -> CaseRef:
    """``"CASE"`` or ``"SCENARIO:CASE"`` (a shipped scenario's name or a file)."""
    scenario, colon, case = str(text).rpartition(":")
    if not case.strip() or (colon and not scenario.strip()):
        raise ConfigurationError(f"--validate {text!r}: expected CASE or SCENARIO:CASE")
    return CaseRef(case=case.strip(), scenario=scenario.strip() or None)


@dataclass(frozen=True)
class CalibrationSpec:
    """A calibration: unknowns, fitted cases, held-out cases, method, budget, seed and the
    loss's options (``star``: ``{metric: aggregate}`` of ``*`` figures; ``case_weights``,
    ``metric_weights``)."""

    parameters: tuple[ParameterRange, ...]
    fit: tuple[str, ...]
    validate: tuple[CaseRef, ...] = ()
    name: str = "calibration"
    title: str = ""
    description: str = ""
    method: str = "differential-evolution"
    budget: int = DEFAULT_BUDGET
    seed: int = 0
    popsize: int = DEFAULT_POPSIZE
    star: Mapping[str, str] = field(default_factory=dict)
    case_weights: Mapping[str, float] = field(default_factory=dict)
    metric_weights: Mapping[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "title": self.title, "parameters": [p.as_dict() for p in self.parameters],
                "fit": list(self.fit), "validate": [v.text for v in self.validate], "method": self.method,
                "budget": self.budget, "seed": self.seed, "popsize": self.popsize, "star": dict(self.star),
                "case_weights": dict(self.case_weights), "metric_weights": dict(self.metric_weights)}

    def problems(self) -> list[str]:
        """What is wrong with the spec on its own (before any scenario is read)."""
        found = []
        if not self.parameters:
            found.append("a calibration needs at least one --param INSTANCE.NAME~[low, high]")
        targets = [p.target for p in self.parameters]
        for target in sorted({t for t in targets if targets.count(t) > 1}):
            found.append(f"--param {target} is given twice")
        if not self.fit:
            found.append("a calibration needs at least one case to fit (--fit CASE)")
        for case in sorted({c for c in self.fit if self.fit.count(c) > 1}):
            found.append(f"--fit {case} is given twice")
        if self.method not in METHODS:
            found.append(f"--method {self.method!r} is not one of {', '.join(METHODS)}")
        for key, value, least in (("budget", self.budget, 1), ("popsize", self.popsize, 2)):
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                found.append(f"--{key} must be an integer >= {least}, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            found.append(f"--seed must be an integer >= 0, got {self.seed!r}")
        return found


def spec_from_table(name: str, table: Any) -> CalibrationSpec:
    """A ``[calibrations.NAME]`` table (:class:`cosim.io.schema.CalibrationTable`) as a spec."""
    parameters = []
    for target, text in table.parameters.items():
        parameters.append(parse_parameter(f"{target}~{text}"))
    return CalibrationSpec(
        parameters=tuple(parameters), fit=tuple(table.fit), validate=tuple(parse_case_ref(v) for v in table.held_out),
        name=name, title=table.title or name, description=table.description, method=table.method,
        budget=table.budget, seed=table.seed, popsize=table.popsize, star=dict(table.star),
        case_weights=dict(table.case_weights), metric_weights=dict(table.metric_weights))


# -- the plan ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class PlannedCase:
    """A case the calibration runs: where it is, how it is compared, what each unknown sets."""

    role: str  # "fit" | "validate"
    scenario: Scenario
    case: str
    terms: tuple[LossTerm, ...]
    resolved: tuple[tuple[Any, ...], ...]  # per unknown, a cosim.study.sweep_spec._Resolved per target it sets

    @property
    def label(self) -> str:
        return self.case if self.role == "fit" else f"{self.scenario.name}:{self.case}"

    def parameters(self, values: Sequence[float]) -> dict[str, dict[str, Any]]:
        """``{instance: {parameter: value}}`` that ``values`` (one per unknown) set in this case."""
        parameters: dict[str, dict[str, Any]] = {}
        for group, value in zip(self.resolved, values):
            for resolved in group:
                parameters.setdefault(resolved.instance, {}).update(resolved.parameters(value))
        return parameters

    def load_options(self) -> dict[str, Any]:
        overrides = self.scenario.overrides
        options: dict[str, Any] = {"assignments": [tuple(a) for a in overrides.assignments], "cases": [self.case]}
        for key in ("stop_time", "step", "algorithm", "interface", "solver", "rtol", "atol", "max_step"):
            if getattr(overrides, key) is not None:
                options[key] = getattr(overrides, key)
        return options


def point_key(values: Sequence[float] | None) -> str:
    """The stable key of a point (``None``: the scenario's own values, no parameter set)."""
    text = json.dumps(None if values is None else [float(v) for v in values])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class CalibrationPlan:
    """A checked calibration: the spec, the fitted and the held-out cases."""

    spec: CalibrationSpec
    scenario: Scenario
    fitted: tuple[PlannedCase, ...]
    held_out: tuple[PlannedCase, ...]
    start: tuple[float, ...] | None  # the scenario's values of the unknowns, if the fitted cases agree
    backend: str = "fmu"
    fmu_dir: str | None = None

    @property
    def terms(self) -> list[LossTerm]:
        return [t for c in self.fitted for t in c.terms]

    def tasks(self, values: Sequence[float] | None, cases: Sequence[PlannedCase] | None = None,
              prefix: str = "") -> list[RunTask]:
        """The runs of a point (``values`` None: the scenario as it is), one per case."""
        from cosim.study.parallel import RunTask

        key = point_key(values)
        tasks = []
        for planned in (self.fitted if cases is None else cases):
            parameters = planned.parameters(values) if values is not None else {}
            tasks.append(RunTask(key=f"{prefix}{key}:{planned.label}", scenario=str(planned.scenario.path),
                                 case=planned.case, overrides=planned.load_options(), parameters=parameters,
                                 backend=self.backend, fmu_dir=self.fmu_dir, keep_timeseries=False))
        return tasks

    def settings(self) -> dict[str, Any]:
        """What a resumed calibration must share with the one it continues."""
        spec = self.spec.as_dict()
        spec.pop("title")
        return {"scenario": str(Path(self.scenario.path).resolve()), "spec": spec, "backend": self.backend,
                "held_out": [str(Path(c.scenario.path).resolve()) + ":" + c.case for c in self.held_out],
                "assignments": [list(map(str, a)) for a in self.scenario.overrides.assignments]}


def _current_value(resolved: Any, case: Case) -> float | None:
    """The case's value of an unknown (a scale's is 1); None if its elements differ."""
    if resolved.kind != "value":
        return 1.0
    spec = case.system.components[resolved.instance]
    variables = case.system.variables(resolved.instance)
    values = {float(spec.parameters.get(e, variables[e].start)) for e in resolved.elements}
    return values.pop() if len(values) == 1 else None


def _same_system(one: Any, other: Any) -> bool:
    return dataclasses.replace(one, source="") == dataclasses.replace(other, source="")


def plan_calibration(scenario: Scenario, spec: CalibrationSpec, backend: str = "fmu",
                     fmu_dir: str | Path | None = None, load: Any = None) -> CalibrationPlan:
    """Check ``spec`` against ``scenario`` (and the scenarios of its held-out cases).

    Every problem is one line of one :class:`ConfigurationError`, raised before anything
    runs: an unknown parameter, an empty or inverted range, a value of the range the
    parameter cannot take, a case that does not exist or has no paper figure, a held-out
    case that is a fitted one or the same system with the same parameters as one.

    Parameters
    ----------
    scenario : Scenario
        Loaded whole (every case: the table's magnitudes of the loss read all its figures).
    spec : CalibrationSpec
    backend, fmu_dir : as for :func:`cosim.study.runner.run_scenario`
    load : callable, optional
        ``load(name_or_path) -> Scenario`` for held-out cases of other scenarios
        (default :func:`cosim.study.scenario.load_scenario`).
    """
    from cosim.study.runner import BACKENDS  # fmu, native and standalone
    from cosim.study.scenario import load_scenario
    from cosim.study.sweep_spec import resolve_target

    load = load or load_scenario
    where = f"calibration {spec.name} of {scenario.name}"
    problems = [f"{where}: {p}" for p in spec.problems()]
    if backend not in BACKENDS:
        problems.append(f"{where}: unknown backend {backend!r}; valid: {', '.join(BACKENDS)}")
    if problems:
        raise ConfigurationError.from_problems(problems)
    labels = scenario.labels if scenario.tracking else []
    scales = table_scales(c.paper for c in scenario.cases.values())

    def planned(role: str, owner: Scenario, name: str, owner_labels: list[str], owner_scales: Mapping[str, float],
                label: str) -> PlannedCase | None:
        if name not in owner.cases:
            problems.append(f"{label}: no case {name!r}; cases: {', '.join(owner.cases)}")
            return None
        case = owner.cases[name]
        if not any(case.paper.values()):
            problems.append(f"{label}: case {name} has no paper figure to "
                            f"{'fit' if role == 'fit' else 'test'}")
            return None
        try:
            terms = case_terms(name, case.paper, owner_labels, owner_scales, spec.star,
                               float(spec.case_weights.get(name, 1.0)), spec.metric_weights)
        except ConfigurationError as error:
            problems.extend(f"{label}: {p}" for p in error.problems)
            return None
        resolved = []
        setting: dict[tuple[str, str], str] = {}
        for parameter in spec.parameters:
            group = []
            for target in parameter.targets:
                try:
                    group.append(resolve_target(target, case.system, f"{label} (case {name})"))
                except ConfigurationError as error:
                    problems.extend(error.problems)
                    continue
                clashes = []
                for element in group[-1].elements:
                    other = setting.setdefault((group[-1].instance, element), target)
                    if other != target:
                        clashes.append((other, element))
                if clashes:
                    shown = ", ".join(f"{group[-1].instance}.{element}" for _, element in clashes)
                    problems.append(f"{label}: {clashes[0][0]} and {target} both set {shown}")
            resolved.append(tuple(group))
        if any(len(g) != len(p.targets) for g, p in zip(resolved, spec.parameters)):
            return None
        result = PlannedCase(role=role, scenario=owner, case=name, terms=tuple(terms), resolved=tuple(resolved))
        for end in (0.0, 1.0):
            values = [p.value(end) for p in spec.parameters]
            try:
                case.system.with_parameters(result.parameters(values))
            except ConfigurationError as error:
                shown = ", ".join(f"{p.target} = {v:g}" for p, v in zip(spec.parameters, values))
                problems.extend(f"{label}: case {name} at {shown}: {p}" for p in error.problems)
                return None
        return result

    fitted = [planned("fit", scenario, name, labels, scales, where) for name in spec.fit]
    held_out = []
    others: dict[str, Scenario] = {}
    for ref in spec.validate:
        label = f"{where}: --validate {ref.text}"
        if ref.scenario is None:
            owner = scenario
        else:
            if ref.scenario not in others:
                try:
                    others[ref.scenario] = load(ref.scenario)
                except ConfigurationError as error:
                    problems.extend(f"{label}: {p}" for p in error.problems)
                    continue
            owner = others[ref.scenario]
        same_file = Path(owner.path).resolve() == Path(scenario.path).resolve()
        if same_file and ref.case in spec.fit:
            problems.append(f"{label}: case {ref.case} is fitted; a held-out case must be another")
            continue
        owner_labels = owner.labels if owner.tracking else []
        case = planned("validate", owner, ref.case, owner_labels, table_scales(c.paper for c in owner.cases.values()),
                       label)
        if case is None:
            continue
        twin = next((f for f in fitted if f is not None and _same_system(
            owner.cases[ref.case].system, scenario.cases[f.case].system)), None)
        if twin is not None:
            problems.append(f"{label}: case {ref.case} is the same system with the same parameters as the fitted "
                            f"case {twin.case}; a held-out case must differ from every fitted one")
            continue
        held_out.append(case)
    if problems:
        raise ConfigurationError.from_problems(list(dict.fromkeys(problems)))
    fitted_cases = [f for f in fitted if f is not None]
    starts = []
    for index, _parameter in enumerate(spec.parameters):
        values = {_current_value(g, scenario.cases[f.case]) for f in fitted_cases for g in f.resolved[index]}
        starts.append(values.pop() if len(values) == 1 else None)
    start = tuple(starts) if all(s is not None for s in starts) else None
    return CalibrationPlan(spec=spec, scenario=scenario, fitted=tuple(fitted_cases), held_out=tuple(held_out),
                           start=start, backend=backend, fmu_dir=str(fmu_dir) if fmu_dir is not None else None)


def unit_start(plan: CalibrationPlan) -> np.ndarray | None:
    """The scenario's values in the unit cube, if they lie inside every range."""
    if plan.start is None:
        return None
    units = np.array([p.unit(v) if (not p.log or v > 0) else -1.0 for p, v in zip(plan.spec.parameters, plan.start)])
    return units if np.all((units >= 0) & (units <= 1)) else None
