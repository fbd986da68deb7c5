"""System description: components, their parameters, connections and the experiment.

Plain data, validated once (DESIGN.md: "the system description as plain data"). It is
written in TOML::

    [experiment]
    step = 0.001            # communication step h (s)
    stop_time = 10.0        # s
    algorithm = "gauss-seidel"   # or "jacobi"

    [components.plant]
    model = "scara"                       # a catalogue model ...
    parameters = { fv = 0.2, "q0[3]" = 0.01 }
    [components.other]
    fmu = "path/to/Any.fmu"               # ... or any FMI 2.0 co-simulation FMU
    feedthrough = false                   # optional: its outputs do not depend on its inputs

    [connections]
    "plant.q" = "ctl.q"                   # vector shorthand: every element
    "ctl.tau[1]" = "plant.tau[1]"         # scalar
    "ref.q_ref" = ["ctl.q_ref", "obs.q_ref"]   # one output to several inputs

Parameter values may be scalars, vectors (lists) or matrices (lists of lists); a scalar
given for a vector parameter sets every element. Everything is checked against the
models' declarations (or the FMU's modelDescription.xml) before anything runs, and every
problem is reported at once, one line each. The objects made here are frozen: a variant
of a system (another parameter value) is a new, validated system
(:meth:`SystemDescription.with_parameters`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from cosim.adapter.layout import VariableSpec, variable_layout
from cosim.core.catalog import get_model
from cosim.core.errors import ConfigurationError
from cosim.core.text import article
from cosim.engine.fmu_info import check_clocks, check_interface, check_model_exchange, read_fmu
from cosim.engine.ordering import feedthrough_of, schedule
from cosim.engine.settings import ALGORITHMS, INTERFACES, SOLVERS, SolverSettings
from plant_models.base import ParameterError, split_scalar_name

__all__ = [
    "ComponentSpec", "Connection", "SystemDescription", "component_variables",
    "flatten_parameters", "SYSTEM_KEYS", "MAX_STEPS", "MAX_RECORDED_VALUES",
]

SYSTEM_KEYS = ("experiment", "components", "connections")
#: a run's communication steps, and the values it records, are bounded so that a typo in a
#: step size cannot exhaust the memory or run for days (2e8 float values are 1.6 GB)
MAX_STEPS = 100_000_000
MAX_RECORDED_VALUES = 200_000_000


@dataclass(frozen=True)
class ComponentSpec:
    """One component instance: a catalogue model or an external FMU, with parameters.

    ``parameters`` maps FMI scalar names (``"Kp[1]"``) to values. ``interface`` is
    ``"cs"`` (co-simulation) or ``"me"`` (model exchange, integrated by the master);
    ``feedthrough`` overrides what the FMU's modelDescription says about whether its
    outputs depend directly on its inputs (None: as declared).
    """

    name: str
    model: str | None = None
    fmu: Path | None = None
    parameters: Mapping[str, Any] = field(default_factory=dict)
    interface: str = "cs"
    feedthrough: bool | None = None

    @property
    def label(self) -> str:
        return self.model if self.model else str(self.fmu)


@dataclass(frozen=True)
class Connection:
    """Output ``source`` (instance, scalar variable) drives input ``target``:
    ``target = factor * source + offset`` (an SSP's LinearTransformation or unit conversion;
    written ``"src" = { to = "dst", factor = 2.0 }`` in a system file). ``convert``: an
    Integer or Enumeration output drives a Real (or Float32) input with its value, which the
    user asked for (``{ to = "dst", convert = true }``); never done without it."""

    source: tuple[str, str]
    target: tuple[str, str]
    factor: float = 1.0
    offset: float = 0.0
    convert: bool = False

    @property
    def transformed(self) -> bool:
        return self.factor != 1.0 or self.offset != 0.0

    def __str__(self) -> str:
        text = f"{'.'.join(self.source)} -> {'.'.join(self.target)}"
        if self.transformed:
            text += f" (x {self.factor:g} + {self.offset:g})"
        return text


@dataclass(frozen=True)
class SystemDescription:
    """Components, connections and the fixed-step experiment (times in s).

    Build it with :func:`system_from_dict`, which validates it; ``solver``, ``substeps``
    (RK4 steps per communication step; default each plant's own ``substeps``), ``rtol``,
    ``atol`` and ``max_step`` (CVODE) apply to model-exchange components.
    """

    components: Mapping[str, ComponentSpec]
    connections: tuple[Connection, ...]
    step: float
    stop_time: float
    start_time: float = 0.0
    algorithm: str = "gauss-seidel"
    solver: str = "rk4"
    substeps: int | None = None
    rtol: float | None = None
    atol: float | None = None
    max_step: float | None = None
    source: str = "<system>"

    def solver_settings(self) -> Any:
        """The model-exchange integration settings (:class:`cosim.engine.settings.SolverSettings`)."""

        values = {k: getattr(self, k) for k in ("substeps", "rtol", "atol", "max_step") if getattr(self, k) is not None}
        return SolverSettings(solver=self.solver, **values)

    @property
    def steps(self) -> int:
        """Number of communication steps from start to stop time."""
        return int(round((self.stop_time - self.start_time) / self.step))

    def variables(self, instance: str) -> dict[str, VariableSpec]:
        """The FMI variables of component ``instance`` by name."""
        return component_variables(self.components[instance])

    def recorded_columns(self) -> dict[str, str]:
        """``"<instance>.<variable>"`` of every output a run records (Real, and the other
        types the row carries: :mod:`cosim.engine.typed`) -> its unit."""
        from cosim.engine.typed import ROW_TYPES

        columns = {}
        for name, component in self.components.items():
            for variable, spec in self.variables(name).items():
                if spec.causality == "output" and spec.type in ROW_TYPES \
                        and (spec.type != "String" or component.fmu is not None):  # an external FMU's strings
                    columns[f"{name}.{variable}"] = spec.unit
        return columns

    def output_types(self) -> dict[str, str]:
        """``"<instance>.<variable>"`` of every output, recorded or not -> its type
        (``"Real"``, ``"Integer"``, ``"Boolean"``, ``"String"``, ...)."""
        return {f"{name}.{variable}": spec.type for name in self.components
                for variable, spec in self.variables(name).items() if spec.causality == "output"}

    def schedule(self) -> Any:
        """The master's evaluation order (:func:`cosim.engine.ordering.schedule`); raises on an
        algebraic loop."""

        kinds = {n: get_model(s.model).kind for n, s in self.components.items() if s.model}
        feedthrough = {n: feedthrough_of(s) for n, s in self.components.items()}
        return schedule(list(self.components), kinds, feedthrough,
                        [(c.source, c.target) for c in self.connections], self.algorithm)

    def validate(self) -> "SystemDescription":
        """Check the experiment, every parameter and every connection; return self.

        Every problem is collected and reported in one :class:`ConfigurationError`.
        """
        problems: list[str] = []
        _check_experiment(self, problems)
        for spec in self.components.values():
            _check_component(spec, self.source, problems)
        _check_connections(self, problems)
        if not problems:
            _check_size(self, problems)
        if not problems:
            try:
                self.schedule()
            except ConfigurationError as error:
                problems.append(f"{self.source}: {error}")
        if problems:
            raise ConfigurationError.from_problems(list(dict.fromkeys(problems)))
        return self

    def with_parameters(self, values: Mapping[str, Mapping[str, Any]]) -> "SystemDescription":
        """A validated copy with ``{instance: {parameter: value}}`` applied (base names,
        vectors and elements as in a system file)."""
        components = dict(self.components)
        problems: list[str] = []
        for instance, parameters in values.items():
            if instance not in components:
                problems.append(f"{self.source}: no component {instance!r}; components: {', '.join(components)}")
                continue
            spec = components[instance]
            flat = flatten_parameters(instance, dict(parameters), component_variables(spec), self.source, problems)
            components[instance] = dataclasses.replace(spec, parameters={**spec.parameters, **flat})
        if problems:
            raise ConfigurationError.from_problems(problems)
        return dataclasses.replace(self, components=components).validate()

    def with_experiment(self, **values: Any) -> "SystemDescription":
        """A validated copy with experiment settings replaced (``stop_time=2.0`` ...)."""
        return dataclasses.replace(self, **{k: v for k, v in values.items() if v is not None}).validate()


def component_variables(spec: ComponentSpec) -> dict[str, VariableSpec]:
    """FMI variables of a component, from the catalogue or the FMU's modelDescription."""
    if spec.model is not None:
        return _catalogue_variables(spec.model)
    return _fmu_variables(spec.fmu)


_VARIABLES: dict[str, dict[str, VariableSpec]] = {}


def _catalogue_variables(model: str) -> dict[str, VariableSpec]:
    if model not in _VARIABLES:
        _VARIABLES[model] = {v.name: v for v in variable_layout(get_model(model))}
    return _VARIABLES[model]


def _fmu_variables(path: Path | None) -> dict[str, VariableSpec]:
    """Variables of an external FMI 2.0 or 3.0 FMU (:func:`cosim.engine.fmu_info.read_fmu`)."""

    if path is None or not Path(path).exists():
        raise ConfigurationError(f"FMU {path} does not exist")
    return read_fmu(Path(path)).variables


# -- checks (each appends one line per problem) ----------------------------------------------

def _check_experiment(system: SystemDescription, problems: list[str]) -> None:
    where = system.source
    bad = False
    for key in ("step", "stop_time", "start_time"):
        value = getattr(system, key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            problems.append(f"{where}: experiment.{key} must be a finite number, got {value!r}")
            bad = True
    if bad:
        return
    if system.step <= 0:
        problems.append(f"{where}: experiment.step must be positive, got {system.step:g}")
        return
    span = system.stop_time - system.start_time
    if span <= 0:
        problems.append(
            f"{where}: stop time {system.stop_time:g} s must be after start time {system.start_time:g} s")
        return
    ratio = span / system.step
    if ratio > MAX_STEPS:
        problems.append(
            f"{where}: {span:g} s at a step of {system.step:g} s is {ratio:.3g} steps; "
            f"at most {MAX_STEPS:.0e} are allowed (use a larger step or a shorter run)")
    elif abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
        problems.append(
            f"{where}: step {system.step:g} s does not fit the stop time: {span:g} s / {system.step:g} s "
            f"= {ratio:.6g} steps, not a whole number")
    if system.algorithm not in ALGORITHMS:
        problems.append(f"{where}: unknown algorithm {system.algorithm!r}; valid: {', '.join(ALGORITHMS)}")
    if system.solver not in SOLVERS:
        problems.append(f"{where}: unknown solver {system.solver!r}; valid: {', '.join(SOLVERS)}")
    for key in ("rtol", "atol", "max_step"):
        value = getattr(system, key)
        if value is not None and not (math.isfinite(value) and value > 0):
            problems.append(f"{where}: experiment.{key} must be a positive number, got {value!r}")
    if system.substeps is not None and not 1 <= system.substeps <= 100_000:
        problems.append(f"{where}: experiment.substeps must be between 1 and 100000, got {system.substeps!r}")
    if not system.components:
        problems.append(f"{where}: no components")


def _check_component(spec: ComponentSpec, where: str, problems: list[str]) -> None:
    try:
        variables = component_variables(spec)
    except ConfigurationError as error:
        problems.append(f"{where}: {spec.name}: {error}")
        return
    parameters = {n: v for n, v in variables.items() if v.causality == "parameter"}
    for name in spec.parameters:
        if name in variables and variables[name].causality == "input":
            if spec.model is not None:
                problems.append(f"{where}: {spec.name}.{name} is an input of {spec.model}: its value comes from a "
                                "connection (start values of inputs are set for external FMUs)")
                return
            continue  # an external FMU's input: its start value, set before initialisation
        if name not in parameters:
            valid = sorted({v.owner for v in parameters.values()})
            problems.append(
                f"{where}: {spec.name} ({spec.label}) has no parameter {name!r}; "
                f"valid: {', '.join(valid) or 'none'}")
            return
    if spec.model is not None:
        model_class = get_model(spec.model)
        try:
            model_class.from_scalars(dict(spec.parameters))
        except ParameterError as error:
            problems.append(f"{where}: {spec.name}: {error}")
        if spec.interface == "me" and model_class.kind != "plant":
            problems.append(
                f"{where}: {spec.name}: interface = \"me\" needs a plant; {spec.model} is a {model_class.kind} "
                "(controllers, references and sources run as co-simulation)")
    elif spec.interface in INTERFACES:
        info = read_fmu(Path(spec.fmu))
        try:
            check_clocks(info, f"{spec.name} ({Path(spec.fmu).name})")
            check_interface(spec.interface, info.interfaces, f"{spec.name} ({Path(spec.fmu).name})")
            if spec.interface == "me":
                check_model_exchange(info, f"{spec.name} ({Path(spec.fmu).name})")
        except ConfigurationError as error:
            problems.append(f"{where}: {error}")
    if spec.interface not in INTERFACES:
        problems.append(f"{where}: {spec.name}: unknown interface {spec.interface!r}; valid: cs, me")


def _check_connections(system: SystemDescription, problems: list[str]) -> None:
    from cosim.engine.typed import ROW_TYPES, connection_kind

    where = system.source
    driven: dict[tuple[str, str], Connection] = {}
    told: set[tuple[str, str, str]] = set()  # (instance, port, problem): a vector's elements once
    for connection in system.connections:
        ok = True
        kinds: list[str] = []
        for end, role in ((connection.source, "output"), (connection.target, "input")):
            instance, variable = end
            if instance not in system.components:
                problems.append(
                    f"{where}: connection {connection}: no component {instance!r}; "
                    f"components: {', '.join(system.components)}")
                ok = False
                continue
            try:
                variables = system.variables(instance)
            except ConfigurationError:
                ok = False  # reported with the component
                continue
            if variable not in variables:
                problems.append(f"{where}: connection {connection}: {instance} has no variable {variable!r}")
                ok = False
                continue
            spec = variables[variable]
            key = (instance, spec.owner, role)
            kinds.append(spec.type)
            if spec.causality != role or spec.type not in ROW_TYPES:
                ok = False
                if key in told:
                    continue
                told.add(key)
            if spec.causality != role:
                problems.append(
                    f"{where}: connection {connection}: {instance}.{variable} is {article(spec.causality)} "
                    f"{spec.causality}, not {article(role)} {role}")
                ok = False
            elif spec.type not in ROW_TYPES:
                problems.append(
                    f"{where}: connection {connection}: {spec.type} variables cannot be connected "
                    f"({instance}.{variable} is {spec.type}; Real, Float32, Integer, Enumeration, Boolean and "
                    "String can)")
                ok = False
                break  # one line per connection
            elif spec.type == "String" and system.components[instance].fmu is None:
                problems.append(
                    f"{where}: connection {connection}: {instance}.{variable} is a String of a catalogue model; "
                    "the master carries the Strings of external FMUs only")
                ok = False
                break
        converting = ok and len(kinds) == 2 and connection_kind(kinds[0]) in ("Integer", "Enumeration") \
            and connection_kind(kinds[1]) == "Real"
        if ok and connection.convert and not converting:
            problems.append(
                f"{where}: connection {connection}: convert = true takes an Integer or Enumeration output to a "
                f"Real input ({'.'.join(connection.source)} is {kinds[0]}, {'.'.join(connection.target)} is "
                f"{kinds[1]})")
            ok = False
        elif ok and len(kinds) == 2 and connection_kind(kinds[0]) != connection_kind(kinds[1]) \
                and not connection.convert:
            hint = " (convert = true passes its value as a Real)" if converting else ""
            problems.append(
                f"{where}: connection {connection}: type mismatch: {'.'.join(connection.source)} is {kinds[0]}, "
                f"{'.'.join(connection.target)} is {kinds[1]} (a connection joins variables of one kind){hint}")
            ok = False
        elif ok and (connection.factor, connection.offset) != (1.0, 0.0) and connection_kind(kinds[1]) != "Real":
            problems.append(
                f"{where}: connection {connection}: a factor or offset applies to Real variables only "
                f"({'.'.join(connection.target)} is {kinds[1]})")
            ok = False
        instance, variable = connection.target
        if ok and instance in system.components and variable in system.components[instance].parameters:
            problems.append(
                f"{where}: input {'.'.join(connection.target)} is connected from {'.'.join(connection.source)} "
                "and given a start value in parameters; the connection sets it (drop one)")
            ok = False
        if ok and connection.target in driven:
            problems.append(
                f"{where}: input {'.'.join(connection.target)} is connected twice: "
                f"from {'.'.join(driven[connection.target].source)} and {'.'.join(connection.source)}")
        driven.setdefault(connection.target, connection)


def _check_size(system: SystemDescription, problems: list[str]) -> None:
    rows = system.steps + 1
    try:
        columns = len(system.recorded_columns())
    except ConfigurationError:
        return
    if rows * columns > MAX_RECORDED_VALUES:
        gigabytes = rows * columns * 8 / 1e9
        problems.append(
            f"{system.source}: {rows:.3g} communication points x {columns} outputs would record "
            f"{gigabytes:.3g} GB; at most {MAX_RECORDED_VALUES * 8 / 1e9:g} GB are allowed "
            "(use a larger step or a shorter run)")


def _shape_of(names: list[str]) -> tuple[int, ...] | None:
    """The shape of an array from its element names (``A[1,1]`` .. ``A[2,3]``: (2, 3)); None
    if they are not all ``base[i,j,...]``."""
    try:
        indices = [tuple(int(i) for i in n[n.index("[") + 1: n.rindex("]")].split(",")) for n in names]
    except ValueError:
        return None
    return tuple(max(column) for column in zip(*indices)) if indices else None


def flatten_parameters(instance: str, values: dict[str, Any], variables: dict[str, VariableSpec],
                        where: str, problems: list[str]) -> dict[str, Any]:
    """Expand base-name, vector and matrix values to FMI scalar names."""
    parameters = [n for n, v in variables.items() if v.causality in ("parameter", "input")]  # inputs: start values
    elements: dict[str, list[str]] = {}
    for name in parameters:
        try:
            base, _ = split_scalar_name(name)
        except ParameterError:  # an external FMU's name outside the Modelica array style
            base = name
        elements.setdefault(base, []).append(name)
    flat: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict):
            problems.append(f"{where}: {instance}.{key}: a parameter value cannot be a table, got {value!r}")
        elif key in variables and variables[key].causality == "structuralParameter":
            problems.append(f"{where}: {instance}.{key} is a structural parameter (it sizes arrays): robocosim "
                            f"reads it at its start value {variables[key].start!r} and cannot set it "
                            "(that needs Configuration Mode)")
        elif key in variables and variables[key].causality in ("parameter", "input") and not isinstance(value, list):
            flat[key] = value
        elif key in elements:
            names = elements[key]
            if isinstance(value, list):
                try:
                    array = np.array(value, dtype=object)
                except ValueError:  # ragged nesting
                    problems.append(f"{where}: {instance}.{key}: rows of different lengths: {value!r}")
                    continue
                if array.size != len(names) or any(isinstance(v, list) for v in array.ravel()):
                    problems.append(
                        f"{where}: {instance}.{key} has {len(names)} elements, got {array.size} values")
                    continue
                dimensions = names[0].count(",") + 1 if "[" in names[0] else 1
                if array.ndim != dimensions:
                    kind = {1: "a vector", 2: "a matrix"}.get(dimensions, f"a {dimensions}-d array")
                    problems.append(f"{where}: {instance}.{key} is {kind}, got a {array.ndim}-d array {value!r}")
                    continue
                shape = _shape_of(names)
                if shape is not None and array.shape != shape:
                    problems.append(f"{where}: {instance}.{key} is {' x '.join(map(str, shape))}, got "
                                    f"{' x '.join(map(str, array.shape))} values {value!r}")
                    continue
                flat.update(zip(names, (v.item() if isinstance(v, np.generic) else v for v in array.ravel())))
            else:
                flat.update((name, value) for name in names)
        else:
            import difflib

            valid = [b for b, names in elements.items() if any(variables[n].causality == "parameter" for n in names)]
            near = difflib.get_close_matches(key, valid, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            problems.append(
                f"{where}: {instance} has no parameter {key!r}{hint}; valid: {', '.join(valid) or 'none'}")
    return flat
