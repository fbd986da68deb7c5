"""The shape of scenario and system files: every table, key and type, checked with pydantic.

This is only the *form* of a file (which keys exist, what type each value has); what the
values mean -- does this model exist, is that a recorded signal, can these units convert --
is checked by :mod:`cosim.engine.system` and :mod:`cosim.study.scenario`, which read the frozen objects
made here. :func:`parse` reports every problem of a file at once, one line each, with the
key path (``cases.sim2.components.ctl.parameters``) and, for an unknown key, the nearest
valid one.
"""
from __future__ import annotations

import difflib
import re
import types
import typing
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError
from typing_extensions import TypeAliasType

from cosim.analysis.metrics import METRIC_COLUMNS
from cosim.core.errors import ConfigurationError
from cosim.engine.settings import ALGORITHMS, INTERFACES, SOLVERS  # noqa: F401 (the schema's vocabulary)

__all__ = [
    "ScenarioFile", "SystemTable", "CaseTable", "ComponentTable", "ExperimentTable", "TrackingTable",
    "ClaimTable", "ClaimSideTable", "FigureTable", "ReportTable", "ConnectionTarget", "SweepTable", "SweepPlotTable", "CalibrationTable", "parse", "ALGORITHMS", "CLAIM_OPS", "INTERFACES", "SOLVERS",
]

CLAIM_OPS = ("<", "<=", ">", ">=")

Metric = Literal[METRIC_COLUMNS]  # type: ignore[valid-type]
Algorithm = Literal[ALGORITHMS]  # type: ignore[valid-type]
Interface = Literal[INTERFACES]  # type: ignore[valid-type]
Solver = Literal[SOLVERS]  # type: ignore[valid-type]
ClaimOp = Literal[CLAIM_OPS]  # type: ignore[valid-type]

#: A parameter value as TOML gives it: a scalar, a vector or a matrix (nested lists).
ParameterValue = TypeAliasType("ParameterValue", Union[bool, int, float, str, list["ParameterValue"]])


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class ConnectionTarget(_Strict):
    """A connection's input with a linear transformation: ``input = factor * output + offset``."""

    to: str
    factor: float = 1.0
    offset: float = 0.0
    convert: bool = False  # an Integer or Enumeration output to a Real input (cosim.engine.system.Connection)


Target = Union[str, ConnectionTarget]
Connections = dict[str, Union[Target, list[Target]]]


_Table = _Strict


class ExperimentTable(_Table):
    """``[experiment]``: times in s; every key optional here (a case may override one)."""

    step: float | None = None
    stop_time: float | None = None
    start_time: float | None = None
    algorithm: Algorithm | None = None
    solver: Solver | None = None
    substeps: int | None = None
    rtol: float | None = None
    atol: float | None = None
    max_step: float | None = None


class ComponentTable(_Table):
    """``[components.NAME]``: a catalogue ``model`` or an ``fmu`` path, with parameters."""

    model: str | None = None
    fmu: str | None = None
    parameters: dict[str, ParameterValue] = Field(default_factory=dict)
    interface: Interface | None = None
    feedthrough: bool | None = None


class SystemTable(_Table):
    """A system description file: experiment, components, connections."""

    experiment: ExperimentTable = Field(default_factory=ExperimentTable)
    components: dict[str, ComponentTable] = Field(default_factory=dict)
    connections: Connections = Field(default_factory=dict)


class TrackingTable(_Table):
    """``[[tracking]]``: a signal and its reference, one metrics row per element."""

    signal: str
    reference: str
    control: str | None = None
    saturation: str | None = None
    steady_state_window: Annotated[float, Field(gt=0.0, le=1.0)] | None = None
    labels: list[str] | None = None
    units: list[str] | None = None


class ReportTable(_Table):
    """``[report]``: which metrics the printed table shows besides the paper's."""

    metrics: list[Metric] | None = None


class ClaimSideTable(_Table):
    """One side of a claim: a metric of a case, over one signal or all of them."""

    case: str
    metric: Metric
    signal: str = "max"


def _side_kind(value: Any) -> str:
    return "number" if isinstance(value, (int, float)) and not isinstance(value, bool) else "metric"


ClaimSide = Annotated[
    Union[Annotated[ClaimSideTable, Tag("metric")], Annotated[float, Tag("number")]],
    Discriminator(_side_kind),
]
class FigureTable(_Table):
    """A paper's figure with its source: ``{ value = "< 1e-2", where = "fig. 6", reason = "...",
    fidelity = "#anchor" }`` (``reason``: one line on why ours differs, shown where it fails;
    ``fidelity``: the section of docs/fidelity.md that explains it)."""

    value: Union[float, str]
    where: str | None = None
    reason: str | None = None
    fidelity: str | None = None


def _figure_kind(value: Any) -> str:
    if isinstance(value, (dict, FigureTable)):
        return "figure table"
    return "figure number" if isinstance(value, (int, float)) and not isinstance(value, bool) else "figure text"


#: a paper's figure: a number, a bound such as ``"< 1e-3"`` (parsed by PaperFigure), or either
#: with its source (FigureTable)
Figure = Annotated[
    Union[Annotated[float, Tag("figure number")], Annotated[str, Tag("figure text")],
          Annotated[FigureTable, Tag("figure table")]],
    Discriminator(_figure_kind),
]
PaperTable = dict[str, dict[Metric, Figure]]


class ClaimTable(_Table):
    """``[[claims]]``: ``lhs op factor * rhs``, an ordering a paper states; ``where`` (section,
    table, figure), ``reason`` (one line, shown where it fails) and ``fidelity`` (an anchor of
    docs/fidelity.md) are for the report."""

    text: str = ""
    lhs: ClaimSide
    op: ClaimOp
    rhs: ClaimSide
    factor: float = 1.0
    where: str | None = None
    reason: str | None = None
    fidelity: str | None = None


class CaseTable(_Table):
    """``[cases.NAME]``: overrides deep-merged over the base system, and the paper's figures."""

    title: str | None = None
    description: str | None = None
    where: str | None = None  # where the paper reports this case (section, table, figure)
    paper: PaperTable = Field(default_factory=dict)
    carry_from: str | None = None
    carry: dict[str, str] = Field(default_factory=dict)
    report: bool = True
    experiment: ExperimentTable | None = None
    components: dict[str, ComponentTable] | None = None
    connections: Connections | None = None


class SweepPlotTable(_Table):
    """``[sweeps.NAME.plot]``: what ``--plot`` draws (:func:`cosim.study.sweep.plot_sweep`)."""

    metric: Metric | None = None
    signal: str | None = None
    ratio: list[str] | None = None


class SweepTable(_Table):
    """``[sweeps.NAME]``: a study over cases of the scenario (:mod:`cosim.study.sweep`).

    ``grid`` maps a swept value (``"plant.fv"``, ``"plant.fv[2]"``, ``"dist.power_scale"``,
    ``"ctl.model_scale"``) to its values, a list or ``"linspace(a, b, n)"`` /
    ``"range(a, b[, step])"``; ``random`` maps one to a distribution, ``"uniform(a, b)"``,
    ``"normal(mu, sigma)"`` or ``"integers(a, b)"``, drawn ``samples`` times.
    """

    title: str | None = None
    description: str = ""
    cases: list[str]
    grid: dict[str, Union[list[ParameterValue], str]] = Field(default_factory=dict)
    random: dict[str, str] = Field(default_factory=dict)
    samples: int | None = None
    seed: int | None = None
    plot: SweepPlotTable = Field(default_factory=SweepPlotTable)


class CalibrationTable(_Table):
    """``[calibrations.NAME]``: unknowns fitted to some cases' paper figures and tested on others
    (:mod:`cosim.study.calibration`). ``parameters`` maps ``INSTANCE.NAME`` to its range,
    ``"[low, high]"`` or ``"log[low, high]"``; ``validate`` names ``CASE`` or ``SCENARIO:CASE``;
    ``budget`` is the full run's, ``ci_budget`` its short form's (``robocosim calibrate --ci``)."""

    title: str | None = None
    description: str = ""
    parameters: dict[str, str]
    fit: list[str]
    held_out: list[str] = Field(default_factory=list, alias="validate")
    method: str = "differential-evolution"
    budget: int = 120
    ci_budget: int | None = None
    seed: int = 0
    popsize: int = 8
    star: dict[Metric, str] = Field(default_factory=dict)  # type: ignore[valid-type]
    case_weights: dict[str, float] = Field(default_factory=dict)
    metric_weights: dict[Metric, float] = Field(default_factory=dict)  # type: ignore[valid-type]


class ScenarioFile(_Table):
    """A scenario file: a system plus tracking, cases, the paper's figures and claims."""

    title: str | None = None
    source: str = ""
    description: str = ""
    system: str | None = None
    experiment: ExperimentTable = Field(default_factory=ExperimentTable)
    components: dict[str, ComponentTable] = Field(default_factory=dict)
    connections: Connections = Field(default_factory=dict)
    tracking: list[TrackingTable] = Field(default_factory=list)
    report: ReportTable = Field(default_factory=ReportTable)
    cases: dict[str, CaseTable] | None = None
    paper: PaperTable = Field(default_factory=dict)
    claims: list[ClaimTable] = Field(default_factory=list)
    sweeps: dict[str, SweepTable] = Field(default_factory=dict)
    calibrations: dict[str, CalibrationTable] = Field(default_factory=dict)


# -- error messages ------------------------------------------------------------------------

def _path(loc: tuple[Any, ...]) -> str:
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            part = str(part)
            plain = part.replace("_", "").isalnum()
            text += ("." if text else "") + (part if plain else f'"{part}"')
    return text or "(top level)"


def _strip(annotation: Any) -> Any:
    """The model class (or container) inside Optional / Annotated wrappers."""
    while True:
        origin = typing.get_origin(annotation)
        if origin is Annotated:
            annotation = typing.get_args(annotation)[0]
        elif origin in (Union, types.UnionType):
            members = [a for a in typing.get_args(annotation) if a is not type(None)]
            models = [m for m in (_strip(a) for a in members) if isinstance(m, type) and issubclass(m, BaseModel)]
            if models:
                return models[0]
            containers = [m for m in members if typing.get_origin(m) in (dict, list)]
            annotation = containers[0] if containers else members[0]
        else:
            return annotation


def _table_at(root: type[BaseModel], loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The table model that holds the key at ``loc`` (for suggestions), if the path resolves."""
    current: Any = root
    parts = list(loc)
    while parts:
        current = _strip(current)
        part = parts.pop(0)
        if isinstance(current, type) and issubclass(current, BaseModel):
            field = current.model_fields.get(str(part))
            if field is None:
                return None
            current = field.annotation
        elif typing.get_origin(current) in (dict, list):
            current = typing.get_args(current)[-1]
        else:
            return None
    current = _strip(current)
    return current if isinstance(current, type) and issubclass(current, BaseModel) else None


def _message(root: type[BaseModel], error: dict[str, Any]) -> tuple[str, str]:
    tags = ("metric", "number", "str", "float", "[key]", "figure number", "figure text", "figure table")
    loc = tuple(p for p in error["loc"] if p not in tags)
    kind = error["type"]
    if kind == "extra_forbidden":
        table = _table_at(root, loc[:-1])
        key = str(loc[-1])
        valid = list(table.model_fields) if table is not None else []
        near = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        return _path(loc[:-1]), f"unknown key {key!r}{hint}; valid: {', '.join(valid)}"
    if kind == "missing":
        return _path(loc[:-1]), f"{str(loc[-1])!r} is missing"
    if kind == "literal_error":
        expected = error.get("ctx", {}).get("expected", "")
        given = error.get("input")
        near = difflib.get_close_matches(str(given), [e.strip(" '") for e in expected.replace(" or ", ", ").split(",")], n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        return _path(loc), f"{given!r} is not one of {expected}{hint}"
    given = error.get("input")
    shown = repr(given) if not isinstance(given, (dict, list)) or len(repr(given)) < 40 else type(given).__name__
    text = re.sub(r" or instance of \w+", "", error["msg"][0].lower() + error["msg"][1:])
    text = text.replace("input should be", "must be").replace("a valid dictionary", "a table").replace(
        "a valid list", "an array").replace("a valid number", "a number").replace("a valid string", "a string").replace(
        "a valid boolean", "true or false").replace("a valid integer", "an integer")
    return _path(loc), f"{text}, got {shown}"


def _normalise(data: dict[str, Any]) -> dict[str, Any]:
    """TOML allows one ``[tracking]`` table where an array of tables is meant."""
    if isinstance(data.get("tracking"), dict):
        data = dict(data, tracking=[data["tracking"]])
    return data


def parse(model: type[BaseModel], data: Any, where: str) -> Any:
    """Validate ``data`` (parsed TOML) as ``model``; every problem in one ConfigurationError."""
    try:
        return model.model_validate(_normalise(data) if isinstance(data, dict) else data)
    except ValidationError as error:
        seen: dict[str, None] = {}
        for item in error.errors(include_url=False):
            path, text = _message(model, item)
            seen.setdefault(f"{where}: {path}: {text}", None)
        raise ConfigurationError.from_problems(list(seen)) from None

