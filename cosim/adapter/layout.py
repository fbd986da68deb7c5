"""The variables of a model's FMU: one layout for the FMU builder, both slaves and the host.

:func:`variable_layout` lays out a model's FMI 2.0 variables (value reference = position;
Real variables first, inputs then outputs then parameters: :func:`check_value_reference_layout`);
:func:`fmi3_layout` adds FMI 3.0's ``time`` and, for a plant, its continuous states and their
``der(...)`` variables. ``cosim.fmu`` writes modelDescription.xml from the same layout, so
value references always agree. Imports nothing but the models and the standard library
(an FMU carries this file).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from plant_models.base import Plant

__all__ = ["FMI_TYPES", "FMI3_TYPES", "VariableSpec", "variable_layout", "check_value_reference_layout",
           "StateSpec", "Fmi3Layout", "fmi3_layout", "derivative_unit"]

FMI_TYPES = {float: "Real", int: "Integer", bool: "Boolean", str: "String"}


@dataclass(frozen=True)
class VariableSpec:
    """One FMI scalar variable of a model: what modelDescription.xml says about it."""

    name: str
    value_reference: int
    type: str  # "Real" | "Integer" | "Boolean" | "String"
    causality: str  # "input" | "output" | "parameter"
    variability: str  # "continuous" | "discrete" | "fixed"
    start: Any  # None for calculated outputs
    unit: str
    description: str
    role: str  # "input" | "output" | "parameter" | "text"
    owner: str  # port / parameter / text-output name
    index: int  # element index within the owner (flat, 0-based)
    minimum: float | None = None
    maximum: float | None = None


def variable_layout(model_class: type) -> list[VariableSpec]:
    """Every FMI variable of ``model_class``, in value-reference order.

    Real inputs, Real outputs and Real parameters come first (value reference = index in
    the slave's float buffer), then Integer, Boolean and String parameters and String
    (text) outputs. The layout is checked by :func:`check_value_reference_layout`.
    """
    specs: list[VariableSpec] = []

    def add(**kw: Any) -> None:
        specs.append(VariableSpec(value_reference=len(specs), **kw))

    output_variability = "discrete" if model_class.kind == "controller" else "continuous"
    for port in model_class.inputs:
        for k, scalar in enumerate(port.scalar_names()):
            add(name=scalar, type="Real", causality="input", variability="continuous",
                start=port.start_of(k), unit=port.unit_of(k), description=port.description,
                role="input", owner=port.name, index=k)
    for port in model_class.outputs:
        for k, scalar in enumerate(port.scalar_names()):
            add(name=scalar, type="Real", causality="output", variability=output_variability,
                start=None, unit=port.unit_of(k), description=port.description,
                role="output", owner=port.name, index=k)
    for fmi_type in ("Real", "Integer", "Boolean", "String"):
        for scalar, param, k in model_class.scalar_parameters():
            if FMI_TYPES[param.type] != fmi_type:
                continue
            add(name=scalar, type=fmi_type, causality="parameter", variability="fixed",
                start=param.scalar_defaults()[k], unit=param.unit_of(k) if fmi_type == "Real" else "",
                description=param.description, role="parameter", owner=param.name, index=k,
                minimum=param.min, maximum=param.max)
    for text in model_class.text_outputs:
        add(name=text.name, type="String", causality="output", variability="discrete", start=None,
            unit="", description=text.description, role="text", owner=text.name, index=0)
    check_value_reference_layout(specs)
    return specs


def check_value_reference_layout(specs: list[VariableSpec]) -> None:
    """Raise ``ValueError`` unless ``specs`` has the layout the adapter's fast paths rely on.

    The invariant: the value reference of the ``i``-th variable is ``i`` (so it is also the
    variable's ModelStructure index minus one); Real variables form a prefix (so a Real's
    value reference indexes one float buffer); within it the inputs come first, then the
    outputs (so input ``vr`` is ``model.u[vr]`` and output ``vr`` is
    ``model.y[vr - n_inputs]``).
    """
    order = {"input": 0, "output": 1, "parameter": 2}
    previous = (-1, -1)
    for position, spec in enumerate(specs):
        if spec.value_reference != position:
            raise ValueError(f"{spec.name}: value reference {spec.value_reference} at position {position}")
        real = spec.type == "Real"
        rank = (0 if real else 1, order.get(spec.role, 3) if real else 0)
        if rank < previous:
            raise ValueError(f"{spec.name}: a {spec.type} {spec.role} after the Real prefix or out of order")
        previous = rank



FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


@dataclass(frozen=True)
class StateSpec:
    """One continuous state of a plant's ModelExchange interface and its derivative."""

    name: str  # scalar name of the state variable ("q[1]")
    value_reference: int
    derivative_name: str  # "der(q[1])"
    derivative_reference: int
    unit: str
    derivative_unit: str
    nominal: float
    description: str
    owner: str  # the state port
    index: int  # element within the port (0-based)
    is_output: bool  # the state variable is the output of the same name


@dataclass(frozen=True)
class Fmi3Layout:
    """Every FMI 3.0 variable of a model.

    Attributes
    ----------
    variables : list of VariableSpec
        The FMI 2.0 variables (:func:`variable_layout`), same value
        references, in FMI 2.0's type vocabulary (``FMI3_TYPES`` maps it).
    time_reference : int
        Value reference of the independent variable ``time``.
    states : list of StateSpec
        Continuous states in the order of ``x`` (empty unless the model is a plant).
    """

    variables: list[VariableSpec]
    time_reference: int
    states: list[StateSpec]

    @property
    def size(self) -> int:
        """Number of value references (they are ``0 .. size - 1``)."""
        return self.time_reference + 1 + sum(1 + (not s.is_output) for s in self.states)


_PER_SECOND = re.compile(r"/s(-?[0-9]+)?$")


def derivative_unit(unit: str) -> str:
    """Unit of the time derivative of a quantity in ``unit`` (``"rad/s"`` -> ``"rad/s2"``)."""
    unit = unit.strip()
    if unit in ("", "1"):
        return "1/s"
    if "/" not in unit:
        return f"{unit}/s"
    match = _PER_SECOND.search(unit)
    if match:
        return f"{unit[:match.start()]}/s{int(match.group(1) or 1) + 1}"
    numerator, _, denominator = unit.partition("/")
    if denominator.startswith("(") and denominator.endswith(")"):
        denominator = denominator[1:-1]
    return f"{numerator}/({denominator}.s)"


def _nominals(port: Any) -> list[float]:
    """Nominal value per element: the port's ``nominal`` if it declares one, else 1."""
    nominal = getattr(port, "nominal", 1.0)
    values = list(nominal) if isinstance(nominal, (tuple, list)) else [nominal] * port.size
    return [float(v) for v in values]


def fmi3_layout(model_class: type) -> Fmi3Layout:
    """The FMI 3.0 variables of ``model_class``: FMI 2.0's, then ``time``, then states.

    Value references after the FMI 2.0 ones: ``time``, then the local variables of states
    that are not outputs, then the ``der(...)`` variables, in state order.
    """
    variables = variable_layout(model_class)
    by_name = {v.name: v for v in variables}
    time_reference = len(variables)
    states: list[StateSpec] = []
    if issubclass(model_class, Plant):
        elements = []
        for port in model_class.states:
            nominals = _nominals(port)
            for k, scalar in enumerate(port.scalar_names()):
                elements.append((port, k, scalar, nominals[k]))
        next_reference = time_reference + 1
        references = {}
        for port, k, scalar, _ in elements:
            existing = by_name.get(scalar)
            if existing is not None and existing.causality == "output" and existing.type == "Real":
                references[scalar] = (existing.value_reference, True)
            elif existing is not None:
                raise ValueError(f"{model_class.name}: state {scalar} has the name of its {existing.role} {scalar}")
            else:
                references[scalar] = (next_reference, False)
                next_reference += 1
        for port, k, scalar, nominal in elements:
            reference, is_output = references[scalar]
            unit = port.unit_of(k)
            states.append(StateSpec(
                name=scalar, value_reference=reference, derivative_name=f"der({scalar})",
                derivative_reference=next_reference, unit=unit, derivative_unit=derivative_unit(unit),
                nominal=nominal, description=port.description, owner=port.name, index=k,
                is_output=is_output))
            next_reference += 1
    return Fmi3Layout(variables=variables, time_reference=time_reference, states=states)
