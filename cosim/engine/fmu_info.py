"""What the engine reads from an FMU file: version, interfaces, variables, dependencies.

The one place that reads a modelDescription.xml for the engine (through fmpy): the
variables in the FMI 2.0 type vocabulary the master uses, the interfaces offered, and
whether an output depends directly on an input (:class:`FmuInfo`), which the ordering takes
(:func:`cosim.engine.ordering.feedthrough_of`). A catalogue model's interfaces come from its
class (:func:`model_interfaces`), without an FMU.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from cosim.adapter.layout import VariableSpec
from cosim.core.errors import ConfigurationError
from cosim.engine.settings import INTERFACES

__all__ = ["FmuInfo", "check_clocks", "check_interface", "check_model_exchange", "interfaces_of", "model_interfaces", "read_fmu"]

# FMI 3.0 variable types in the FMI 2.0 vocabulary the master and cosim.engine.system use
_TYPE_FAMILY = {
    "Float64": "Real", "Float32": "Float32",
    "Int8": "Integer", "UInt8": "Integer", "Int16": "Integer", "UInt16": "Integer",
    "Int32": "Integer", "UInt32": "Integer", "Int64": "Integer", "UInt64": "Integer",
    "Enumeration": "Enumeration", "Boolean": "Boolean", "String": "String",
    "Binary": "Binary", "Clock": "Clock",
    "Real": "Real", "Integer": "Integer",
}



@dataclass(frozen=True)
class FmuInfo:
    """What the master needs to know about an FMU file (ours or external).

    Attributes
    ----------
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    interfaces : tuple of str
        ``"cs"`` and/or ``"me"``.
    variables : dict of str to VariableSpec
        Inputs, outputs and parameters, in the FMI 2.0 type vocabulary
        (``Real``, ``Integer``, ``Boolean``, ``String``), as ``cosim.engine.system`` uses them.
    feedthrough : bool
        Whether an output depends directly on an input (so the master sets the inputs
        before reading the outputs): from the ModelStructure (no ``dependencies``
        attribute counts as "depends on everything"), except that an output which is a
        continuous state never depends on an input.
    feedthrough_assumed : bool
        ``feedthrough`` is only assumed: no output declares a dependency on an input, but
        some output declares no dependencies at all.
    continuous_states, event_indicators : int
    clocks : tuple of str
        Names of clock variables.
    offered : tuple of str
        Every interface the FMU declares, by the standard's name (``"CoSimulation"``,
        ``"ModelExchange"``, ``"ScheduledExecution"``), for messages.
    """

    path: Path
    fmi_version: str
    interfaces: tuple[str, ...]
    variables: dict[str, VariableSpec]
    feedthrough: bool
    feedthrough_assumed: bool
    continuous_states: int
    event_indicators: int
    clocks: tuple[str, ...]
    offered: tuple[str, ...] = ()


def read_fmu(path: Path) -> FmuInfo:
    """Read an FMI 2.0 or 3.0 FMU's modelDescription.xml into :class:`FmuInfo`.

    Raises
    ------
    ConfigurationError
        One line: unreadable file, an FMI version other than 2.0/3.0, or array variables
        among the inputs, outputs and parameters (robocosim connects scalars).
    """
    from fmpy import read_model_description

    path = Path(path)
    try:
        description = read_model_description(str(path))
    except Exception as error:
        raise ConfigurationError(f"cannot read FMU {path}: {error}") from None
    version = description.fmiVersion
    if not (version == "2.0" or version.startswith("3.")):
        raise ConfigurationError(f"{path}: FMI {version} is not supported (FMI 2.0 and 3.0 are)")
    interfaces = tuple(i for i, present in (("cs", description.coSimulation is not None),
                                            ("me", description.modelExchange is not None)) if present)
    variables: dict[str, VariableSpec] = {}
    by_reference = {v.valueReference: v for v in description.modelVariables}
    for v in description.modelVariables:
        if v.causality not in ("input", "output", "parameter", "structuralParameter"):
            continue
        family = _TYPE_FAMILY.get(v.type, v.type)
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else "") or ""
        if getattr(v, "dimensions", None):  # an FMI 3.0 array: one variable per element
            shape = array_shape(v, by_reference, path)
            starts = str(v.start).split() if v.start is not None else []
            count = int(np.prod(shape))
            if starts and len(starts) not in (1, count):
                raise ConfigurationError(f"{path}: array {v.name} has {count} elements but {len(starts)} start values")
            for index, element in enumerate(element_names(v.name, shape)):
                text = (starts[index] if len(starts) == count else starts[0]) if starts else None
                variables[element] = VariableSpec(
                    name=element, value_reference=v.valueReference, type=family, causality=v.causality,
                    variability=v.variability or "continuous", start=_start_value(text, family), unit=unit,
                    description=v.description or "", role=v.causality, owner=v.name, index=index)
            continue
        variables[v.name] = VariableSpec(
            name=v.name, value_reference=v.valueReference, type=family, causality=v.causality,
            variability=v.variability or "continuous", start=_start_value(v.start, family), unit=unit,
            description=v.description or "", role=v.causality, owner=v.name, index=0)
    inputs = {v for v in description.modelVariables if v.causality == "input"}
    # an output that is a continuous state is set by the integrator, never by an input
    states = {v.derivative for v in description.modelVariables if v.derivative is not None}
    declared = undeclared = False
    if inputs:
        for unknown in description.outputs:
            if unknown.variable in states:
                continue
            if unknown.dependencies is None:
                undeclared = True
            elif any(d in inputs for d in unknown.dependencies):
                declared = True
                break
    feedthrough = declared or undeclared
    clocks = tuple(v.name for v in description.modelVariables if v.type == "Clock")
    return FmuInfo(path=path, fmi_version=version, interfaces=interfaces, variables=variables,
                   feedthrough=feedthrough, feedthrough_assumed=feedthrough and not declared,
                   continuous_states=description.numberOfContinuousStates,
                   event_indicators=description.numberOfEventIndicators, clocks=clocks,
                   offered=tuple(name for name, element in (("CoSimulation", description.coSimulation),
                                                            ("ModelExchange", description.modelExchange),
                                                            ("ScheduledExecution",
                                                             getattr(description, "scheduledExecution", None)))
                                 if element is not None))


def _start_value(start: Any, family: str) -> Any:
    if start is None:
        return None
    if family in ("Real", "Float32"):
        return float(start)
    if family in ("Integer", "Enumeration"):
        return int(start)
    if family == "Boolean":
        return start in (True, "true", "1", 1)
    return start


def array_shape(variable: Any, by_reference: Mapping[int, Any], path: Path | str = "") -> tuple[int, ...]:
    """The dimensions of an FMI 3.0 array variable: each ``<Dimension start>``, or the start
    value of the structural parameter its ``valueReference`` names (read, never set: the
    master does not enter Configuration Mode)."""
    shape = []
    for dimension in variable.dimensions:
        if dimension.start is not None:
            shape.append(int(dimension.start))
            continue
        parameter = by_reference.get(dimension.valueReference)
        if parameter is None or parameter.start is None:
            raise ConfigurationError(f"{path}: the size of array {variable.name} is given by value reference "
                                     f"{dimension.valueReference}, which has no start value")
        shape.append(int(parameter.start))
    return tuple(shape)


def element_names(name: str, shape: Sequence[int]) -> list[str]:
    """Element names of an array in the standard's row-major order, indices from 1:
    ``y[1]``, ``y[2]``; ``A[1,1]``, ``A[1,2]``, ``A[2,1]``, ..."""
    return [f"{name}[{','.join(str(i + 1) for i in index)}]" for index in np.ndindex(*shape)]


def check_model_exchange(info: FmuInfo, label: str) -> None:
    """One-line ConfigurationError unless the master can integrate the FMU ``info`` describes:
    it must offer ModelExchange and have no clocks (event indicators are fine)."""
    if "me" not in info.interfaces:
        raise ConfigurationError(f"{label} has no ModelExchange interface")
    check_clocks(info, label)


def check_clocks(info: FmuInfo, label: str) -> None:
    """One-line ConfigurationError if the FMU ``info`` describes needs clocks or scheduled
    execution, which the master does not run; the message names what the FMU offers."""
    offers = ", ".join(info.offered) or "no interface"
    if not info.interfaces:
        raise ConfigurationError(f"{label} offers {offers} only: robocosim runs CoSimulation and ModelExchange "
                                 "(clocks and scheduled execution are not supported)")
    if info.clocks:
        raise ConfigurationError(f"{label} declares clocks ({', '.join(info.clocks)}): clocks and scheduled "
                                 f"execution are not supported (it offers {offers})")


def interfaces_of(path: Path) -> tuple[str, ...]:
    """``("cs",)``, ``("me",)`` or ``("cs", "me")``: the interfaces the FMU at ``path`` offers."""
    return read_fmu(path).interfaces



def check_interface(interface: str, interfaces: tuple[str, ...], label: str) -> None:
    """One-line error if ``interface`` is not one of ``INTERFACES`` or not offered.

    ``interfaces`` is what the FMU or model offers (:func:`interfaces_of`,
    :func:`model_interfaces`); ``label`` names it in the message (``"plant (scara)"``).
    """
    if interface not in INTERFACES:
        raise ConfigurationError(f"{label}: unknown interface {interface!r}; valid: {', '.join(INTERFACES)}")
    if interface not in interfaces:
        names = {"cs": "CoSimulation", "me": "ModelExchange"}
        offered = ", ".join(names[i] for i in interfaces) or "none"
        raise ConfigurationError(f"{label} has no {names[interface]} interface (it offers: {offered})")


def model_interfaces(model_class: type) -> dict[str, tuple[str, ...]]:
    """Interfaces of a catalogue model's FMUs: ``{"FMI 2.0": ("cs",), "FMI 3.0": ("cs", "me")}``."""
    from plant_models.base import Plant

    fmi3 = ("cs", "me") if issubclass(model_class, Plant) else ("cs",)
    return {"FMI 2.0": ("cs",), "FMI 3.0": fmi3}
