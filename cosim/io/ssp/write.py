"""Writing a system and its FMUs as an SSP 1.0 archive (:func:`write_ssp`)."""
from __future__ import annotations

import datetime
import json
import os
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from cosim.core.errors import ConfigurationError
from cosim.core.text import robocosim_version
from cosim.core.units import UnitError, parse_unit
from cosim.engine.system import SystemDescription
from cosim.io.ssp.common import (
    BASE_UNITS,
    DEFAULT_PARAMETER_SET,
    FMU_TYPE,
    NSMAP,
    OSP_ANNOTATION,
    ROBOCOSIM_ANNOTATION,
    SSD_FILE,
    SSP_TYPES,
    SSV_NS,
    parser,
    q,
    validate_ssd,
    value_text,
    xml_double,
)

# -- writing ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Variable:
    name: str
    kind: str  # SSP type: Real | Integer | Boolean | String | Enumeration | Binary
    causality: str
    unit: str
    enumeration: str | None = None  # an Enumeration's type name (its items: _fmu_interface's third value)


def _interfaces_of(path: Path) -> tuple[str, ...]:
    from cosim.engine.fmu_info import interfaces_of

    return interfaces_of(path)


def _fmu_interface(path: Path) -> tuple[dict[str, _Variable], dict[str, dict[str, float]],
                                        dict[str, tuple[tuple[str, int], ...]]]:
    """Variables, unit definitions (base-unit attributes) and enumeration types (name ->
    ``(item, value)`` pairs) of the FMU at ``path``, any FMI version. SSP 1.0 has Real,
    Integer, Boolean, String, Enumeration and Binary only: Float32 and Float64 go out as
    Real, Int8 .. UInt64 as Integer (:data:`cosim.io.ssp.common.SSP_TYPES`)."""
    from fmpy import read_model_description

    try:
        description = read_model_description(str(path))
    except Exception as error:
        raise ConfigurationError(f"cannot read FMU {path}: {error}") from None
    variables = {}
    for v in description.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
        kind = SSP_TYPES.get(v.type, v.type)
        enumeration = v.declaredType.name if kind == "Enumeration" and v.declaredType is not None else None
        variables[v.name] = _Variable(v.name, kind, v.causality, unit, enumeration)
    enumerations = {t.name: tuple((item.name, int(item.value)) for item in t.items)
                    for t in description.typeDefinitions or [] if t.type == "Enumeration"}
    units = {}
    for definition in description.unitDefinitions or []:
        base = definition.baseUnit
        if base is None:
            continue
        attrs = {k: getattr(base, k, 0) for k in BASE_UNITS if getattr(base, k, 0)}
        for k, neutral in (("factor", 1.0), ("offset", 0.0)):
            if float(getattr(base, k, neutral)) != neutral:
                attrs[k] = float(getattr(base, k))
        units[definition.name] = attrs
    return variables, units, enumerations


def _base_unit_attributes(unit: str, known: Mapping[str, dict[str, float]]) -> dict[str, str] | None:
    if unit in known:
        return {k: (xml_double(v) if k in ("factor", "offset") else str(int(v))) for k, v in known[unit].items()}
    try:
        return parse_unit(unit).base_unit_attributes()
    except UnitError:
        return None


def _parameter_set(values: list[tuple[str, str, Any]], name: str) -> Any:
    from lxml import etree

    parameter_set = etree.Element(q("ssv", "ParameterSet"), nsmap={"ssv": SSV_NS},
                                  attrib={"version": "1.0", "name": name})
    parameters = etree.SubElement(parameter_set, q("ssv", "Parameters"))
    for variable, kind, value in values:
        parameter = etree.SubElement(parameters, q("ssv", "Parameter"), name=variable)
        etree.SubElement(parameter, q("ssv", kind), value=value_text(value, kind))
    return parameter_set


def _resource_names(fmu_paths: Mapping[str, Path]) -> dict[Path, str]:
    """A distinct ``resources/`` file name for every distinct FMU file."""
    names: dict[Path, str] = {}
    used: set[str] = set()
    for path in fmu_paths.values():
        resolved = Path(path).resolve()
        if resolved in names:
            continue
        stem, suffix, n = resolved.stem, resolved.suffix or ".fmu", 1
        candidate = f"{stem}{suffix}"
        while candidate in used:
            n += 1
            candidate = f"{stem}_{n}{suffix}"
        used.add(candidate)
        names[resolved] = candidate
    return names


def write_ssp(system: SystemDescription, fmu_paths: Mapping[str, Path], path: str | os.PathLike, *,
              extra_annotation: Mapping[str, Any] | None = None, parameter_files: bool = False,
              parameter_set: str = DEFAULT_PARAMETER_SET, name: str | None = None) -> Path:
    """Write ``system`` and its FMUs as an SSP 1.0 archive.

    Parameters
    ----------
    system : SystemDescription
        A validated system (:func:`cosim.io.system_file.system_from_dict`).
    fmu_paths : mapping of str to path
        Component name -> its FMU file (catalogue FMUs: :func:`cosim.fmu.build.ensure_fmus`). A
        component missing here uses its ``ComponentSpec.fmu``. Any FMI version: the connectors
        are read from each FMU's own modelDescription.xml.
    path : path
        The ``.ssp`` file to write (replaced atomically if it exists).
    extra_annotation : mapping, optional
        JSON-serialisable data kept in robocosim's own annotation (e.g. scenario and case).
    parameter_files : bool
        Parameter bindings as ``parameters/<component>.ssv`` files instead of inline.
    parameter_set : str
        Name of the one parameter set that holds every binding (ecos: ``--parameterSet``).
    name : str, optional
        Name of the system structure (default: the file's stem).

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> from cosim.fmu.build import ensure_fmus
    >>> from cosim.study.scenario import load_scenario
    >>> from cosim.engine.system import system_from_dict
    >>> system = load_scenario("seed004_scara").cases["sim1"].system  # doctest: +SKIP
    >>> models = {n: s.model for n, s in system.components.items()}                     # doctest: +SKIP
    >>> paths = ensure_fmus(models.values())                                            # doctest: +SKIP
    >>> write_ssp(system, {n: paths[m] for n, m in models.items()}, "sim1.ssp")         # doctest: +SKIP
    PosixPath('sim1.ssp')
    """
    from lxml import etree

    target = Path(path)
    name = name or target.stem
    where = f"export of {system.source} to {target}"
    fmus: dict[str, Path] = {}
    for component, spec in system.components.items():
        fmu = fmu_paths.get(component) or spec.fmu
        if fmu is None or not Path(fmu).is_file():
            raise ConfigurationError(f"{where}: no FMU file for component {component} ({spec.label})")
        if "." in component:
            raise ConfigurationError(f"{where}: component name {component!r} contains a dot")
        fmus[component] = Path(fmu)
    resources = _resource_names(fmus)
    connected_inputs: dict[str, set[str]] = {c: set() for c in system.components}
    connected_outputs: dict[str, set[str]] = {c: set() for c in system.components}
    for connection in system.connections:
        connected_inputs[connection.target[0]].add(connection.target[1])
        connected_outputs[connection.source[0]].add(connection.source[1])

    root = etree.Element(q("ssd", "SystemStructureDescription"), nsmap=NSMAP, attrib={
        "version": "1.0", "name": name, "generationTool": f"robocosim {robocosim_version()}",
        "generationDateAndTime": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    })
    ssd_system = etree.SubElement(root, q("ssd", "System"), name=name)
    elements = etree.SubElement(ssd_system, q("ssd", "Elements"))
    unit_definitions: dict[str, dict[str, str] | None] = {}
    ssv_files: dict[str, bytes] = {}
    connector_units: dict[tuple[str, str], str] = {}
    enumerations: dict[str, tuple[tuple[str, int], ...]] = {}  # ssd:Enumerations, by name
    for component, spec in system.components.items():
        variables, known_units, known_enumerations = _fmu_interface(fmus[component])
        connector_units.update({(component, v.name): v.unit or "" for v in variables.values()})
        element = etree.SubElement(elements, q("ssd", "Component"), name=component,
                                   source=f"resources/{resources[fmus[component].resolve()]}",
                                   type=FMU_TYPE)
        if spec.interface == "me" and "me" in _interfaces_of(fmus[component]):
            element.set("implementation", "ModelExchange")  # else the FMU runs as what it offers
        connectors = [v for v in variables.values()
                      # every Real, Integer and Boolean output (for other tools to observe); an
                      # Enumeration one where it is connected (libcosim cannot parse ssc:Enumeration)
                      if (v.causality == "output" and (v.kind in ("Real", "Integer", "Boolean")
                                                       or v.name in connected_outputs[component]))
                      or (v.causality == "input" and v.name in connected_inputs[component])]
        missing = connected_inputs[component] - set(variables)
        if missing:
            raise ConfigurationError(f"{where}: {component}'s FMU has no input {sorted(missing)[0]!r}")
        if connectors:
            ssd_connectors = etree.SubElement(element, q("ssd", "Connectors"))
            for v in connectors:
                connector = etree.SubElement(ssd_connectors, q("ssd", "Connector"), name=v.name, kind=v.causality)
                type_element = etree.SubElement(connector, q("ssc", v.kind))
                if v.kind == "Enumeration":
                    if v.enumeration not in known_enumerations:
                        raise ConfigurationError(f"{where}: {component}.{v.name} is an Enumeration without "
                                                 "a type definition in its FMU")
                    items = known_enumerations[v.enumeration]
                    type_name = v.enumeration
                    if enumerations.get(type_name, items) != items:  # another FMU's type of that name
                        type_name = f"{component}.{v.enumeration}"
                    enumerations[type_name] = items
                    type_element.set("name", type_name)
                if v.kind == "Real" and v.unit:
                    type_element.set("unit", v.unit)
                    if v.unit not in unit_definitions or unit_definitions[v.unit] is None:
                        unit_definitions[v.unit] = _base_unit_attributes(v.unit, known_units)
        if spec.parameters:
            values = []
            for parameter, value in spec.parameters.items():
                variable = variables.get(parameter)
                if variable is None or variable.causality != "parameter":
                    raise ConfigurationError(f"{where}: {component}'s FMU has no parameter {parameter!r}")
                if variable.kind not in ("Real", "Integer", "Boolean", "String"):
                    raise ConfigurationError(
                        f"{where}: {component}.{parameter} is of type {variable.kind}, which SSP 1.0 "
                        "parameter values cannot carry")
                values.append((parameter, variable.kind, value))
            bindings = etree.SubElement(element, q("ssd", "ParameterBindings"))
            parameters = _parameter_set(values, parameter_set)
            if parameter_files:
                source = f"parameters/{component}.ssv"
                etree.SubElement(bindings, q("ssd", "ParameterBinding"), source=source)
                ssv_files[source] = etree.tostring(parameters, xml_declaration=True, encoding="UTF-8",
                                                   pretty_print=True)
            else:
                binding = etree.SubElement(bindings, q("ssd", "ParameterBinding"))
                etree.SubElement(binding, q("ssd", "ParameterValues")).append(parameters)
    if system.connections:
        connections = etree.SubElement(ssd_system, q("ssd", "Connections"))
        for c in system.connections:
            element = etree.SubElement(connections, q("ssd", "Connection"), startElement=c.source[0],
                                       startConnector=c.source[1], endElement=c.target[0],
                                       endConnector=c.target[1])
            if c.transformed or connector_units.get(c.source) != connector_units.get(c.target):
                # our master converts no units by itself: the numbers must stay the same elsewhere
                element.set("suppressUnitConversion", "true")
            if c.transformed:
                etree.SubElement(element, q("ssc", "LinearTransformation"), factor=xml_double(c.factor),
                                 offset=xml_double(c.offset))
    if enumerations:
        ssd_enumerations = etree.SubElement(root, q("ssd", "Enumerations"))
        for type_name, items in enumerations.items():
            enumeration = etree.SubElement(ssd_enumerations, q("ssc", "Enumeration"), name=type_name)
            for item, value in items:
                etree.SubElement(enumeration, q("ssc", "Item"), name=item, value=str(value))
    defined = {unit: attrs for unit, attrs in unit_definitions.items() if attrs is not None}
    if defined:
        units = etree.SubElement(root, q("ssd", "Units"))
        for unit, attrs in sorted(defined.items()):
            etree.SubElement(etree.SubElement(units, q("ssc", "Unit"), name=unit), q("ssc", "BaseUnit"), attrib=attrs)
    experiment = etree.SubElement(root, q("ssd", "DefaultExperiment"),
                                  startTime=xml_double(system.start_time), stopTime=xml_double(system.stop_time))
    osp = etree.SubElement(etree.SubElement(experiment, q("ssd", "Annotations")), q("ssc", "Annotation"),
                           type=OSP_ANNOTATION)
    etree.SubElement(etree.SubElement(osp, q("osp", "Algorithm")), q("osp", "FixedStepAlgorithm"),
                     baseStepSize=xml_double(system.step))
    ours = etree.SubElement(etree.SubElement(root, q("ssd", "Annotations")), q("ssc", "Annotation"),
                            type=ROBOCOSIM_ANNOTATION)
    info = etree.SubElement(ours, q("rc", "Experiment"), stepSize=xml_double(system.step),
                            algorithm=system.algorithm, version=robocosim_version())
    if extra_annotation:
        try:
            etree.SubElement(info, q("rc", "Data")).text = json.dumps(dict(extra_annotation), sort_keys=True)
        except TypeError as error:
            raise ConfigurationError(f"{where}: extra annotation is not JSON-serialisable: {error}") from None
    validate_ssd(root, f"{where}: the written {SSD_FILE}")
    for source, text in ssv_files.items():
        validate_ssd(etree.fromstring(text, parser()), f"{where}: {source}", "SystemStructureParameterValues.xsd")

    target.parent.mkdir(parents=True, exist_ok=True)
    staging = target.with_name(f".{target.name}.{uuid.uuid4().hex}.tmp")
    try:
        with zipfile.ZipFile(staging, "w") as archive:
            archive.writestr(SSD_FILE, etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True),
                             compress_type=zipfile.ZIP_DEFLATED)
            for source, text in ssv_files.items():
                archive.writestr(source, text, compress_type=zipfile.ZIP_DEFLATED)
            for fmu, resource in resources.items():
                archive.write(fmu, f"resources/{resource}", compress_type=zipfile.ZIP_STORED)
        os.replace(staging, target)
    finally:
        staging.unlink(missing_ok=True)
    return target
