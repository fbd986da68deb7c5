"""Scenarios: the papers' experiments as data, loaded into frozen, validated objects.

A scenario file is a system description (see :mod:`cosim.engine.system`) plus::

    title = "Seed 004, simulations 1-2"
    source = "004_e38b5815ff37080e.txt, section 5"
    description = "..."

    [[tracking]]                       # what the metrics are about (one row per element)
    signal = "plant.q"
    reference = "ref.q_ref"
    control = "ctl.tau"                # optional: control_effort, _peak, _variation
    saturation = "plant.saturated"     # optional: saturation_pct of a 0/1 flag
    steady_state_window = 0.05         # optional: fraction of the run for the final value
    labels = ["joint 1", "joint 2", "joint 3"]
    units = ["deg", "deg", "mm"]       # display units (converted from rad, m)

    [report]
    metrics = ["max_abs_error", "rms_error"]   # printed besides those the paper reports

    [cases.sim2]                       # cases: deep-merged over the base description
    title = "Simulation 2: 90 % model, friction 0.2"
    components.ctl.parameters = { m1 = 9.0 }
    [cases.sim2.paper]                 # the paper's figures: signal label (or "*") -> metric
    "joint 2" = { max_abs_error = "> 0.03" }

    [cases.run2]
    carry_from = "run1"                # run after run1 and take from it ...
    carry = { "ctl.rule_base" = "ctl.rule_base_out" }   # ... parameter <- its final text output
    report = false                     # run it, but leave it out of the printed table

    [sweeps.friction]                  # a study: variants of cases (cosim.study.sweep, robocosim sweep)
    cases = ["sim2"]
    grid = { "plant.fv" = [0.0, 0.2, 0.4], "ctl.model_scale" = "linspace(0.7, 1.0, 7)" }

    [[claims]]                         # orderings the paper states, checked on our numbers
    text = "the compensator beats plain FL"
    lhs = { case = "sim3", signal = "max", metric = "max_abs_error" }
    op = "<"
    rhs = { case = "sim3_fl", signal = "max", metric = "max_abs_error" }   # or a number
    factor = 1.0                       # optional: lhs op factor * rhs

A claim's ``signal`` is a label, ``"max"``/``"mean"`` over the signals, or ``"all"``
(every signal must satisfy it, compared label by label). Without ``[cases]`` a scenario
has the single case ``run``, with its figures in a top-level ``[paper]`` table.

Load, then run (libcosim's parser / execution split): :func:`load_scenario` reads the file,
applies the command line's overrides (``--set``, ``--stop-time`` ...) and checks *everything*
-- the form of every table (:mod:`cosim.io.schema`), every case's system, tracked signals and
their units, the paper's figures, claims, carries, case names -- reporting every problem at
once, before anything runs. :mod:`cosim.study.runner` takes the frozen :class:`Scenario`.
"""
from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping

import pandas as pd

from cosim.analysis.claims import AGGREGATES, Claim, ClaimSide, evaluate_claims
from cosim.analysis.metrics import STEADY_STATE_WINDOW, TrackedSignal
from cosim.core.catalog import models
from cosim.core.errors import ConfigurationError, ScenarioError
from cosim.core.text import option_value
from cosim.core.units import UnitError, conversion_factor
from cosim.engine.system import SYSTEM_KEYS, SystemDescription
from cosim.io import schema
from cosim.io.results import PaperFigure, valid_case_name
from cosim.io.ssp import read_ssp
from cosim.io.system_file import load_toml, system_from_dict
from cosim.study.sweep_spec import SweepSpec, check_spec, spec_from_table

__all__ = [
    "Scenario", "Case", "Tracking", "Overrides", "scenario_names", "load_scenario", "scenario_from_dict",
    "parse_assignment",
    "tracked_signals", "evaluate_claims", "DEFAULT_REPORT", "is_ssp",
]

DEFAULT_REPORT = ("rms_error", "max_abs_error")


def _builtin_dir() -> Path:
    return Path(str(resources.files("cosim.scenarios")))


def scenario_names() -> list[str]:
    """Names of the scenarios shipped with robocosim."""
    return sorted(p.stem for p in _builtin_dir().glob("*.toml"))


def _deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    merged = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _deep_merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


# -- tracking ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Tracking:
    """A tracked signal and its reference: one metrics row per element.

    ``units`` are display units (converted from the recorded SI units); ``labels`` name the
    rows (default: the signal's column names).
    """

    signal: str
    reference: str
    control: str | None = None
    saturation: str | None = None
    steady_state_window: float = STEADY_STATE_WINDOW
    labels: tuple[str, ...] | None = None
    units: tuple[str, ...] | None = None

    @classmethod
    def from_table(cls, table: schema.TrackingTable | Mapping[str, Any]) -> "Tracking":
        data = table.model_dump() if isinstance(table, schema.TrackingTable) else dict(table)
        return cls(signal=data["signal"], reference=data["reference"], control=data.get("control"),
                   saturation=data.get("saturation"),
                   steady_state_window=data.get("steady_state_window") or STEADY_STATE_WINDOW,
                   labels=tuple(data["labels"]) if data.get("labels") else None,
                   units=tuple(data["units"]) if data.get("units") else None)

    def as_dict(self) -> dict[str, Any]:
        return {"signal": self.signal, "reference": self.reference, "control": self.control,
                "saturation": self.saturation, "steady_state_window": self.steady_state_window,
                "labels": list(self.labels) if self.labels else None,
                "units": list(self.units) if self.units else None}

    def rows(self, columns: Mapping[str, str], where: str) -> list[tuple[str, str, str, str, str | None, str | None, float]]:
        """``(label, display unit, signal column, reference column, control column,
        saturation column, scale)`` per element, checked against the recorded ``columns``
        (column -> unit); a ConfigurationError lists every problem."""
        problems: list[str] = []

        def expand(name: str | None, role: str) -> list[str | None] | None:
            if name is None:
                return None
            if name in columns:
                return [name]
            found = [c for c in columns if c.startswith(name + "[")]
            if not found:
                problems.append(f"{where}: tracking {self.signal}: {role} {name!r} is not a recorded output")
                return None
            return found

        ys = expand(self.signal, "signal")
        rs = expand(self.reference, "reference")
        us = expand(self.control, "control")
        ss = expand(self.saturation, "saturation")
        if problems or ys is None or rs is None:
            raise ConfigurationError.from_problems(problems)
        n = len(ys)
        us = us or [None] * n
        ss = ss or [None] * n
        if not len(rs) == len(us) == len(ss) == n:
            raise ConfigurationError(
                f"{where}: tracking {self.signal}: signal ({n}), reference ({len(rs)}), control ({len(us)}) "
                f"and saturation ({len(ss)}) sizes differ")
        labels = list(self.labels) if self.labels else list(ys)
        units = list(self.units) if self.units else [columns[y] for y in ys]
        if len(labels) != n:
            problems.append(f"{where}: tracking {self.signal}: {n} signals need {n} labels, got {len(labels)}")
        elif len(set(labels)) != n:
            problems.append(f"{where}: tracking {self.signal}: labels must differ, got {labels}")
        if len(units) != n:
            problems.append(f"{where}: tracking {self.signal}: {n} signals need {n} units, got {len(units)}")
        if problems:
            raise ConfigurationError.from_problems(problems)
        rows = []
        for y, r, u, sat, label, unit in zip(ys, rs, us, ss, labels, units):
            try:
                scale = conversion_factor(columns[y], unit)
                conversion_factor(columns[r], unit)
            except UnitError as error:
                problems.append(f"{where}: tracking {y}: {error}")
                continue
            rows.append((label, unit, y, r, u, sat, scale))
        if problems:
            raise ConfigurationError.from_problems(problems)
        return rows


def tracked_signals(tracking: Iterable[Tracking | Mapping[str, Any]], frame: pd.DataFrame,
                    units: Mapping[str, str], where: str) -> list[TrackedSignal]:
    """The rows of the metrics table of a recorded ``frame``, in the display units."""
    signals = []
    time = frame.index.to_numpy()
    columns = {c: units.get(c, "") for c in frame.columns}
    for item in tracking:
        spec = item if isinstance(item, Tracking) else Tracking.from_table(item)
        for label, unit, y, r, u, sat, scale in spec.rows(columns, where):
            signals.append(TrackedSignal(label=label, unit=unit, time=time,
                                         signal=frame[y].to_numpy() * scale,
                                         reference=frame[r].to_numpy() * scale,
                                         control=frame[u].to_numpy() if u else None,
                                         saturation=frame[sat].to_numpy() if sat else None,
                                         steady_state_window=float(spec.steady_state_window)))
    return signals


# -- cases and scenarios ---------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One run of a scenario: its validated system, the paper's figures, its carries.

    ``data`` is the case's system as plain data (the base deep-merged with the case's
    overrides and the command line's); ``system`` the validated description of it.
    ``carry`` maps ``"instance.parameter"`` to a text output ``"instance.output"`` of the
    case ``carry_from``, which runs first.
    """

    name: str
    title: str
    description: str
    system: SystemDescription
    data: Mapping[str, Any]
    paper: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    where: str | None = None
    carry_from: str | None = None
    carry: Mapping[str, str] = field(default_factory=dict)
    report: bool = True


@dataclass(frozen=True)
class Overrides:
    """What the command line (or an API call) changes in every case."""

    assignments: tuple[tuple[str, str, Any], ...] = ()
    stop_time: float | None = None
    step: float | None = None
    algorithm: str | None = None
    interface: str | None = None
    solver: str | None = None
    rtol: float | None = None
    atol: float | None = None
    max_step: float | None = None

    @classmethod
    def make(cls, assignments: Iterable[str | tuple[str, str, Any]] | None = None, **values: Any) -> "Overrides":
        parsed = tuple(a if isinstance(a, tuple) else parse_assignment(a) for a in assignments or ())
        return cls(assignments=parsed, **values)

    def unmatched(self, datas: Iterable[Mapping[str, Any]]) -> list[str]:
        """One line per assignment whose component is in none of the cases."""
        instances: dict[str, None] = {}
        for data in datas:
            if isinstance(data.get("components"), dict):
                instances.update(dict.fromkeys(data["components"]))
        return [f"--set {instance}.{parameter}: no component {instance!r}; "
                f"components: {', '.join(instances)}"
                for instance, parameter, _ in self.assignments if instance not in instances]

    def apply(self, data: dict[str, Any], where: str, problems: list[str]) -> dict[str, Any]:
        """``data`` (a case's system) with the overrides; an assignment applies to the case
        only if the case has that component."""
        data = copy.deepcopy(data)
        components = data.get("components")
        if not isinstance(components, dict):
            return data  # the schema reports it
        for instance, parameter, value in self.assignments:
            if instance not in components:
                continue  # cases without it are left alone; no case at all: see unmatched()
            if isinstance(components[instance], dict):
                components[instance].setdefault("parameters", {})[parameter] = value
        experiment = data.setdefault("experiment", {})
        if isinstance(experiment, dict):
            for key in ("stop_time", "step", "algorithm", "solver", "rtol", "atol", "max_step"):
                if getattr(self, key) is not None:
                    experiment[key] = getattr(self, key)
        if self.interface is not None:
            for table in components.values():
                kind = getattr(models().get(table.get("model")), "kind", None) if isinstance(table, dict) else None
                if kind == "plant" or (isinstance(table, dict) and _external_plant(table, where, self.interface)):
                    table["interface"] = self.interface
        return data


def _external_plant(table: Mapping[str, Any], where: str, interface: str) -> bool:
    """Whether ``table`` is an external FMU with continuous states (what ``--interface``
    calls a plant) that offers ``interface``; an unreadable one is left for the checks."""
    from cosim.engine.fmu_info import read_fmu
    from cosim.io.system_file import resolve_fmu

    if not isinstance(table.get("fmu"), str):
        return False
    try:
        info = read_fmu(resolve_fmu(table["fmu"], where))
    except ConfigurationError:
        return False
    return info.continuous_states > 0 and interface in info.interfaces


@dataclass(frozen=True)
class Scenario:
    """A loaded, validated scenario: its cases, what to track, the paper's figures and claims."""

    name: str
    path: Path
    title: str
    source: str
    description: str
    tracking: tuple[Tracking, ...]
    report_metrics: tuple[str, ...]
    cases: Mapping[str, Case]
    claims: tuple[Claim, ...]
    overrides: Overrides = field(default_factory=Overrides)
    sweeps: Mapping[str, SweepSpec] = field(default_factory=dict)

    @property
    def labels(self) -> list[str]:
        """Labels of the tracked signals (the rows of every case's metrics)."""
        case = next(iter(self.cases.values()))
        columns = case.system.recorded_columns()
        return [row[0] for t in self.tracking for row in t.rows(columns, str(self.path))]

    def case_order(self, selected: Iterable[str] | None = None) -> list[str]:
        """Cases to run, in file order, with the cases they carry from added before them."""
        wanted = list(selected) if selected else list(self.cases)
        for name in wanted:
            if name not in self.cases:
                raise ScenarioError(
                    f"scenario {self.name} has no case {name!r}; cases: {', '.join(self.cases)}")
        needed: set[str] = set()
        for name in wanted:
            while name is not None and name not in needed:
                needed.add(name)
                name = self.cases[name].carry_from
        return [name for name in self.cases if name in needed]


_NUMERIC = ("Real", "Float32", "Integer", "Enumeration")


def _non_numeric(item: Tracking, types: Mapping[str, str], where: str) -> list[str]:
    """A problem for each signal, reference or control of ``item`` that is a Boolean, String
    or Binary output (metrics and claims take numbers; a saturation flag may be Boolean)."""
    problems = []
    for role, name in (("signal", item.signal), ("reference", item.reference), ("control", item.control)):
        kinds = {t for c, t in types.items() if name is not None and (c == name or c.startswith(name + "["))}
        wrong = sorted(kinds - set(_NUMERIC))
        if wrong:
            problems.append(f"{where}: tracking {item.signal}: {role} {name!r} is a {wrong[0]} output; metrics "
                            f"apply to numeric signals ({', '.join(_NUMERIC)})")
    return problems


def is_ssp(path: Path) -> bool:
    return path.suffix.lower() == ".ssp" or (path.is_dir() and (path / "SystemStructure.ssd").is_file())


_SSP_CACHE: dict[tuple[str, int, int], Any] = {}


def read_ssp_system(path: Path) -> Any:
    """An SSP read once per process (:func:`cosim.io.ssp.read_ssp`), extracted into a temporary
    folder that lives until the process exits (its FMUs are loaded from there)."""
    import atexit
    import shutil
    import tempfile


    path = Path(path).resolve()
    if not path.exists():
        raise ConfigurationError(f"SSP {path} does not exist")
    stat = path.stat()
    key = (str(path), stat.st_mtime_ns, stat.st_size)
    if key not in _SSP_CACHE:
        if path.is_dir():
            _SSP_CACHE[key] = read_ssp(path)
        else:
            folder = Path(tempfile.mkdtemp(prefix="robocosim_ssp_"))
            atexit.register(shutil.rmtree, folder, True)
            try:
                _SSP_CACHE[key] = read_ssp(path, folder / "ssp")
            except BaseException:
                shutil.rmtree(folder, ignore_errors=True)
                raise
    return _SSP_CACHE[key]


def scenario_path(name_or_path: str | Path) -> Path:
    """The file of a shipped scenario name, or the given scenario (or SSP) file."""
    text = str(name_or_path)
    path = Path(text)
    if path.exists() and is_ssp(path):
        return path
    if not (text.endswith(".toml") or text.endswith(".ssp") or path.exists()):
        path = _builtin_dir() / f"{text}.toml"
        if not path.is_file():
            raise ScenarioError(f"unknown scenario {text!r}; known scenarios: {', '.join(scenario_names())}")
    elif not path.exists():
        raise ScenarioError(f"scenario file {path} does not exist")
    elif path.is_dir():
        raise ScenarioError(f"{path} is a directory, not a scenario file")
    return path


def load_scenario(name_or_path: str | Path, assignments: Iterable[str | tuple[str, str, Any]] | None = None,
                  stop_time: float | None = None, step: float | None = None, algorithm: str | None = None,
                  interface: str | None = None, solver: str | None = None,
                  cases: Iterable[str] | None = None, **tolerances: float | None) -> Scenario:
    """Load and validate a scenario, with overrides applied to every case.

    Parameters
    ----------
    name_or_path : str or path
        A shipped scenario name (``robocosim list``) or a scenario file.
    assignments : list of str, optional
        ``"inst.param=value"`` (value in TOML syntax) for every case.
    stop_time, step, algorithm, interface, solver : optional
        Experiment overrides; ``interface="me"`` runs every plant as model exchange.
    cases : list of str, optional
        Load only these cases (and those they carry from); default all.
    rtol, atol, max_step : float, optional
        Model-exchange solver settings for every case.

    Raises
    ------
    ConfigurationError
        Every problem of the file and the overrides, one line each.
    """
    path = scenario_path(name_or_path)
    if is_ssp(path):  # an SSP on its own: its system, nothing tracked
        data: dict[str, Any] = {"title": f"SSP {path.name}", "source": str(path), "system": str(path)}
    else:
        data = load_toml(path)
    return scenario_from_dict(data, path, assignments=assignments, stop_time=stop_time, step=step,
                              algorithm=algorithm, interface=interface, solver=solver, cases=cases, **tolerances)


def scenario_from_dict(data: Mapping[str, Any], path: str | Path = "<scenario>", **options: Any) -> Scenario:
    """A validated Scenario from parsed TOML (``path`` names it in messages and resolves
    relative FMU paths); ``options`` as for :func:`load_scenario`."""
    path = Path(path)
    selected = options.pop("cases", None)
    overrides = Overrides.make(options.pop("assignments", None), **options)
    data = dict(data)
    table = schema.parse(schema.ScenarioFile, data, str(path))
    return _build(path, data, table, overrides, list(selected) if selected else None)


def _selection(tables: Mapping[str, schema.CaseTable], selected: list[str] | None, where: str) -> list[str]:
    if not selected:
        return list(tables)
    unknown = [name for name in selected if name not in tables]
    if unknown:
        raise ScenarioError(f"scenario {Path(where).stem} has no case {unknown[0]!r}; cases: {', '.join(tables)}")
    needed: set[str] = set()
    for name in selected:
        while name is not None and name in tables and name not in needed:
            needed.add(name)
            name = tables[name].carry_from
    return [name for name in tables if name in needed]


def _build(path: Path, data: dict[str, Any], table: schema.ScenarioFile, overrides: Overrides,
           selected: list[str] | None) -> Scenario:
    where = str(path)
    problems: list[str] = []
    tracking = tuple(Tracking.from_table(t) for t in table.tracking)
    report_metrics = tuple(table.report.metrics) if table.report.metrics is not None else DEFAULT_REPORT
    base = {k: data[k] for k in SYSTEM_KEYS if k in data}
    if table.system is not None:  # system = "file.ssp": the SSP's system, the file's tables on top
        ssp_path = Path(table.system).expanduser()
        if not ssp_path.is_absolute():
            ssp_path = path.parent / ssp_path
        if not is_ssp(ssp_path):
            raise ConfigurationError(f"{where}: system = {table.system!r} is not an SSP (.ssp file or a folder "
                                     "with SystemStructure.ssd)")
        base = _deep_merge(copy.deepcopy(read_ssp_system(ssp_path).system), base)
    all_tables = table.cases or {"run": schema.CaseTable(paper=table.paper)}
    for name in all_tables:
        if not valid_case_name(name):
            problems.append(f"{where}: case name {name!r} cannot name a directory: use letters, digits "
                            "and _.+- only, not starting with '.' and without '..'")
    if problems:
        raise ConfigurationError.from_problems(problems)
    kept = _selection(all_tables, selected, where)
    case_tables = {name: all_tables[name] for name in kept}
    raw_cases = {name: (data.get("cases") or {"run": {}})[name] for name in kept}

    # every case's system, with the overrides; a problem shared by all cases is told once
    unmatched = overrides.unmatched(
        [_deep_merge(base, {k: t[k] for k in SYSTEM_KEYS if k in t}) for t in raw_cases.values()])
    if unmatched:
        raise ConfigurationError.from_problems(unmatched)
    per_case: dict[str, list[str]] = {}
    merged: dict[str, dict[str, Any]] = {}
    systems: dict[str, SystemDescription] = {}
    for name, case_table in raw_cases.items():
        label = f"{where} (case {name})"
        case_problems: list[str] = []
        overridden = {k: case_table[k] for k in SYSTEM_KEYS if k in case_table}
        merged[name] = overrides.apply(_deep_merge(base, overridden), label, case_problems)
        try:
            systems[name] = system_from_dict(merged[name], label)
        except ConfigurationError as error:
            case_problems.extend(error.problems)
        per_case[name] = [p.replace(label, "\0") for p in case_problems]
    _collect(problems, per_case, where)
    if problems:
        raise ConfigurationError.from_problems(problems)

    # what each case records must cover what is tracked
    labels: list[str] = []
    per_case = {}
    for name, system in systems.items():
        label = f"{where} (case {name})"
        columns = system.recorded_columns()
        found: list[str] = []
        case_problems = []
        types = system.output_types()
        for item in tracking:
            told = _non_numeric(item, types, label)
            if told:
                case_problems.extend(told)
                continue
            try:
                found.extend(row[0] for row in item.rows(columns, label))
            except ConfigurationError as error:
                case_problems.extend(error.problems)
        labels = labels or found
        per_case[name] = [p.replace(label, "\0") for p in case_problems]
    _collect(problems, per_case, where)

    cases: dict[str, Case] = {}
    for name, case_table in case_tables.items():
        label = f"{where}: cases.{name}" if table.cases else where
        for signal, figures in case_table.paper.items():
            if signal != "*" and signal not in labels:
                problems.append(f"{label}.paper: no tracked signal {signal!r}; signals: {', '.join(labels) or 'none'}")
            for metric, raw in figures.items():
                try:
                    PaperFigure.parse(raw.model_dump(exclude_none=True) if isinstance(raw, schema.FigureTable) else raw)
                except ValueError as error:
                    problems.append(f"{label}.paper.{signal}.{metric}: {error}")
        cases[name] = Case(name=name, title=case_table.title or name, description=case_table.description or "",
                           system=systems[name], data=merged[name],
                           paper={s: {m: v.model_dump(exclude_none=True) if isinstance(v, schema.FigureTable) else v
                                      for m, v in f.items()} for s, f in case_table.paper.items()},
                           where=case_table.where,
                           carry_from=case_table.carry_from, carry=dict(case_table.carry),
                           report=case_table.report)
    problems.extend(_carry_problems(cases, where, all_tables))

    claims = []
    for i, claim_table in enumerate(table.claims):
        sides = []
        for side_name in ("lhs", "rhs"):
            side = getattr(claim_table, side_name)
            if isinstance(side, schema.ClaimSideTable):
                if side.case not in all_tables:
                    problems.append(f"{where}: claims[{i}].{side_name}: no case {side.case!r}; "
                                    f"cases: {', '.join(all_tables)}")
                if side.signal not in AGGREGATES and side.signal not in labels:
                    problems.append(f"{where}: claims[{i}].{side_name}: signal {side.signal!r} is not "
                                    f"{', '.join(AGGREGATES)} or a tracked signal ({', '.join(labels) or 'none'})")
                sides.append(ClaimSide(case=side.case, metric=side.metric, signal=side.signal))
            else:
                sides.append(float(side))
        if not any(isinstance(s, ClaimSide) for s in sides):
            problems.append(f"{where}: claims[{i}]: compares two numbers; one side must be a case's metric")
        claims.append(Claim(text=claim_table.text, lhs=sides[0], op=claim_table.op, rhs=sides[1],
                            factor=claim_table.factor, where=claim_table.where, reason=claim_table.reason,
                            fidelity=claim_table.fidelity))
    sweeps = _sweeps(table, cases, all_tables, where, problems)
    if problems:
        raise ConfigurationError.from_problems(list(dict.fromkeys(problems)))
    return Scenario(name=path.stem, path=path, title=table.title or path.stem, source=table.source,
                    description=table.description, tracking=tracking, report_metrics=report_metrics,
                    cases=cases, claims=tuple(claims), overrides=overrides, sweeps=sweeps)


def _sweeps(table: schema.ScenarioFile, cases: Mapping[str, Case], all_tables: Mapping[str, Any], where: str,
            problems: list[str]) -> dict[str, Any]:
    """The ``[sweeps.NAME]`` tables as :class:`cosim.study.sweep.SweepSpec`, checked against the
    loaded cases (those of a sweep's cases that were not loaded are checked when it runs)."""
    sweeps = {}
    for name, sweep_table in table.sweeps.items():
        label = f"{where}: sweeps.{name}"
        try:
            spec = spec_from_table(name, sweep_table, label)
        except ConfigurationError as error:
            problems.extend(error.problems)
            continue
        unknown = [c for c in spec.cases if c not in all_tables]
        if unknown:
            problems.append(f"{label}: no case {unknown[0]!r}; cases: {', '.join(all_tables)}")
            continue
        loaded = {c: cases[c] for c in spec.cases if c in cases}
        if loaded:
            problems.extend(check_spec(dataclasses.replace(spec, cases=tuple(loaded)), loaded, label))
        sweeps[name] = spec
    return sweeps


def _collect(problems: list[str], per_case: dict[str, list[str]], where: str) -> None:
    """Add each case's problems; one that every case has is told once, for the file."""
    everywhere = set.intersection(*(set(p) for p in per_case.values())) if len(per_case) > 1 else set()
    for message in dict.fromkeys(m for ms in per_case.values() for m in ms if m in everywhere):
        problems.append(message.replace("\0", where))
    for name, messages in per_case.items():
        label = f"{where} (case {name})" if len(per_case) > 1 else where
        problems.extend(m.replace("\0", label) for m in messages if m not in everywhere)


def _carry_problems(cases: Mapping[str, Case], where: str, tables: Mapping[str, Any]) -> list[str]:
    problems = []
    for name, case in cases.items():
        label = f"{where}: cases.{name}"
        if case.carry and case.carry_from is None:
            problems.append(f"{label}: 'carry' needs 'carry_from' (the case whose outputs it takes)")
        if case.carry_from is None:
            continue
        if case.carry_from not in cases:
            problems.append(f"{label}: carries from unknown case {case.carry_from!r}; cases: {', '.join(tables)}")
            continue
        chain, current = [name], case.carry_from
        while current is not None and current in cases:
            if current in chain:
                problems.append(f"{where}: cases carry from each other in a loop: {' -> '.join(chain + [current])}")
                break
            chain.append(current)
            current = cases[current].carry_from
        source = cases[case.carry_from].system
        for target, output in case.carry.items():
            instance, _, parameter = target.partition(".")
            if instance not in case.system.components:
                problems.append(f"{label}.carry: no component {instance!r} to take {target!r}")
            else:
                variables = case.system.variables(instance)
                spec = next((v for n, v in variables.items() if n == parameter and v.causality == "parameter"), None)
                if spec is None:
                    problems.append(f"{label}.carry: {instance} has no parameter {parameter!r}")
                elif spec.type != "String":
                    problems.append(f"{label}.carry: {target} is a {spec.type} parameter; a text output "
                                    "can only be carried into a String parameter")
            out_instance, _, out_name = output.partition(".")
            texts = []
            if out_instance in source.components:
                texts = [n for n, v in source.variables(out_instance).items()
                         if v.causality == "output" and v.type == "String"]
            if out_name not in texts:
                problems.append(f"{label}.carry: case {case.carry_from} has no text output {output!r}"
                                + (f"; {out_instance} has: {', '.join(texts)}" if texts else ""))
    return problems


# -- overrides ---------------------------------------------------------------------------------

def parse_assignment(text: str) -> tuple[str, str, Any]:
    """Parse ``inst.param=value`` (value in TOML syntax, or a bare word as a string)."""
    target, eq, raw = text.partition("=")
    instance, dot, parameter = target.strip().partition(".")
    if not eq or not dot or not instance or not parameter.strip():
        raise ConfigurationError(f"--set {text!r}: expected INSTANCE.PARAMETER=VALUE, e.g. ctl.Kp=100")
    return instance.strip(), parameter.strip(), option_value(raw.strip())
