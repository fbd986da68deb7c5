"""SSP 1.0 archives: write a system (and its FMUs) as an ``.ssp``, read an ``.ssp`` back as a system.

An SSP (System Structure and Parameterization, Modelica Association, version 1.0) is a zip
archive holding ``SystemStructure.ssd`` (components, connectors, connections, parameter
bindings, default experiment) and the FMUs under ``resources/``. It is how a robocosim
experiment travels to other co-simulation engines (libcosim, ecos, fmpy's ``simulate_ssp``)
and how their systems come to ours.

What is written (:func:`write_ssp`)

* one ``ssd:Component`` per component, ``source="resources/<fmu file>"``, with connectors
  for every Real/Integer/Boolean output and every *connected* input (kind, type, unit);
  unconnected inputs are left out because fmpy's ``simulate_ssp`` sets every input
  connector it finds and cannot resolve one without a connection;
* every connection; the units of the connectors in ``ssd:Units`` (SI base-unit exponents
  from the FMU's own ``UnitDefinitions``, else from :mod:`cosim.units`);
* the parameter values the system sets (``ComponentSpec.parameters``; defaults are the
  FMU's), as parameter bindings, inline or as ``parameters/<component>.ssv`` files, all in
  one parameter set named ``parameter_set`` (ecos applies a parameter set only by name);
* ``ssd:DefaultExperiment`` with start and stop time and the communication step as the
  Open Simulation Platform's annotation (``osp:FixedStepAlgorithm baseStepSize``, which
  libcosim reads; SSP 1.0 has no step element, and ecos takes the step as an argument);
* robocosim's own annotation (type ``robocosim``, namespace :data:`ROBOCOSIM_NS`): step,
  algorithm and an optional JSON document (``extra_annotation``) -- where a scenario and
  case came from; tracking, paper figures and claims are not part of a system and stay out.

What is read (:func:`read_ssp`): the same subset, from robocosim or any other tool, checked
against the SSP 1.0 XML schema and against each FMU's modelDescription; everything outside
it is refused with a one-line :class:`~cosim.errors.ConfigurationError` (docs/ssp.md lists
what and why). Archives are extracted only after every entry name was checked: no absolute
paths, no ``..``, no symbolic links, nothing outside the extraction folder.
"""
from __future__ import annotations

import contextlib
import copy
import datetime
import functools
import json
import math
import os
import shutil
import stat
import tempfile
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, Iterator, Mapping
from urllib.parse import unquote, urlparse

from cosim.errors import ConfigurationError
from cosim.system import ComponentSpec, SystemDescription, component_variables, system_from_dict
from cosim.units import UnitError, parse_unit

__all__ = [
    "SSD_NS", "SSC_NS", "SSV_NS", "OSP_NS", "ROBOCOSIM_NS", "SSD_FILE", "DEFAULT_PARAMETER_SET",
    "LinearTransformation", "SspSystem", "write_ssp", "export_scenario_ssp", "read_ssp", "opened_ssp",
    "validate_ssd",
]

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSM_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
ROBOCOSIM_NS = "urn:robocosim:ssp:1"
OSP_ANNOTATION = "com.opensimulationplatform"
ROBOCOSIM_ANNOTATION = "robocosim"
SSD_FILE = "SystemStructure.ssd"
DEFAULT_PARAMETER_SET = "robocosim"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
# libcosim and ecos look elements up by these literal prefixes (boost::property_tree and
# pugixml are not namespace-aware), so the writer must use exactly them.
NSMAP = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS, "osp": OSP_NS, "rc": ROBOCOSIM_NS}
MAX_UNPACKED_BYTES = 4 << 30
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
SSP_TYPES = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer",
             "Int32": "Integer", "Int64": "Integer", "Int16": "Integer", "Int8": "Integer",
             "UInt32": "Integer", "UInt64": "Integer", "UInt16": "Integer", "UInt8": "Integer",
             "Boolean": "Boolean", "String": "String", "Enumeration": "Enumeration", "Binary": "Binary"}


def _q(prefix: str, name: str) -> str:
    return f"{{{NSMAP[prefix]}}}{name}"


# -- schema ------------------------------------------------------------------------------------

@functools.cache
def _schema(name: str) -> Any:
    """The SSP 1.0 XML schema ``name`` (fmpy ships the Modelica Association's .xsd files)."""
    from lxml import etree

    import fmpy.ssp

    return etree.XMLSchema(etree.parse(str(Path(fmpy.ssp.__file__).parent / "schema" / name)))


def _parser() -> Any:
    from lxml import etree

    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False,
                           remove_comments=True)


def validate_ssd(root: Any, where: str, schema: str = "SystemStructureDescription.xsd") -> None:
    """Raise a one-line ConfigurationError unless the XML element ``root`` is valid SSP 1.0."""
    validator = _schema(schema)
    if not validator.validate(root):
        first = validator.error_log[0]
        more = len(validator.error_log) - 1
        raise ConfigurationError(
            f"{where} does not validate against the SSP 1.0 schema: line {first.line}: {first.message}"
            + (f" (and {more} more problem{'s' * (more > 1)})" if more > 0 else ""))


# -- values -------------------------------------------------------------------------------------

def _xml_double(value: float) -> str:
    value = float(value)
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "INF" if value > 0 else "-INF"
    return repr(value)


def _value_text(value: Any, kind: str) -> str:
    if kind == "Real":
        return _xml_double(value)
    if kind == "Integer":
        return str(int(value))
    if kind == "Boolean":
        return "true" if bool(value) else "false"
    return str(value)


def _parse_value(text: str | None, kind: str, where: str) -> Any:
    if text is None:
        raise ConfigurationError(f"{where}: value is missing")
    try:
        if kind == "Real":
            return float({"INF": "inf", "-INF": "-inf", "NaN": "nan"}.get(text.strip(), text))
        if kind == "Integer":
            return int(text)
        if kind == "Boolean":
            if text.strip() not in ("true", "false", "1", "0"):
                raise ValueError(text)
            return text.strip() in ("true", "1")
    except ValueError:
        raise ConfigurationError(f"{where}: {text!r} is not a valid {kind} value") from None
    return text


# -- writing ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Variable:
    name: str
    kind: str  # SSP type: Real | Integer | Boolean | String | Enumeration | Binary
    causality: str
    unit: str


def _interfaces_of(path: Path) -> tuple[str, ...]:
    from cosim.fmi3_components import interfaces_of

    return interfaces_of(path)


def _fmu_interface(path: Path) -> tuple[dict[str, _Variable], dict[str, dict[str, float]]]:
    """Variables and unit definitions (base-unit attributes) of the FMU at ``path``, any FMI version."""
    from fmpy import read_model_description

    try:
        description = read_model_description(str(path))
    except Exception as error:
        raise ConfigurationError(f"cannot read FMU {path}: {error}") from None
    variables = {}
    for v in description.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
        variables[v.name] = _Variable(v.name, SSP_TYPES.get(v.type, v.type), v.causality, unit)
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
    return variables, units


def _base_unit_attributes(unit: str, known: Mapping[str, dict[str, float]]) -> dict[str, str] | None:
    if unit in known:
        return {k: (_xml_double(v) if k in ("factor", "offset") else str(int(v))) for k, v in known[unit].items()}
    try:
        return parse_unit(unit).base_unit_attributes()
    except UnitError:
        return None


def _parameter_set(values: list[tuple[str, str, Any]], name: str) -> Any:
    from lxml import etree

    parameter_set = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": SSV_NS},
                                  attrib={"version": "1.0", "name": name})
    parameters = etree.SubElement(parameter_set, _q("ssv", "Parameters"))
    for variable, kind, value in values:
        parameter = etree.SubElement(parameters, _q("ssv", "Parameter"), name=variable)
        etree.SubElement(parameter, _q("ssv", kind), value=_value_text(value, kind))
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


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("robocosim")
    except PackageNotFoundError:
        return "0+unknown"


def write_ssp(system: SystemDescription, fmu_paths: Mapping[str, Path], path: str | os.PathLike, *,
              extra_annotation: Mapping[str, Any] | None = None, parameter_files: bool = False,
              parameter_set: str = DEFAULT_PARAMETER_SET, name: str | None = None) -> Path:
    """Write ``system`` and its FMUs as an SSP 1.0 archive.

    Parameters
    ----------
    system : SystemDescription
        A validated system (:func:`cosim.system.system_from_dict`).
    fmu_paths : mapping of str to path
        Component name -> its FMU file (catalogue FMUs: :func:`cosim.export.ensure_fmus`). A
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
    >>> from cosim.export import ensure_fmus
    >>> from cosim.scenario import load_scenario
    >>> from cosim.system import system_from_dict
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
    for connection in system.connections:
        connected_inputs[connection.target[0]].add(connection.target[1])

    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap=NSMAP, attrib={
        "version": "1.0", "name": name, "generationTool": f"robocosim {_version()}",
        "generationDateAndTime": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    })
    ssd_system = etree.SubElement(root, _q("ssd", "System"), name=name)
    elements = etree.SubElement(ssd_system, _q("ssd", "Elements"))
    unit_definitions: dict[str, dict[str, str] | None] = {}
    ssv_files: dict[str, bytes] = {}
    connector_units: dict[tuple[str, str], str] = {}
    for component, spec in system.components.items():
        variables, known_units = _fmu_interface(fmus[component])
        connector_units.update({(component, v.name): v.unit or "" for v in variables.values()})
        element = etree.SubElement(elements, _q("ssd", "Component"), name=component,
                                   source=f"resources/{resources[fmus[component].resolve()]}",
                                   type=FMU_TYPE)
        if spec.interface == "me" and "me" in _interfaces_of(fmus[component]):
            element.set("implementation", "ModelExchange")  # else the FMU runs as what it offers
        connectors = [v for v in variables.values()
                      if (v.causality == "output" and v.kind in ("Real", "Integer", "Boolean"))
                      or (v.causality == "input" and v.name in connected_inputs[component])]
        missing = connected_inputs[component] - set(variables)
        if missing:
            raise ConfigurationError(f"{where}: {component}'s FMU has no input {sorted(missing)[0]!r}")
        if connectors:
            ssd_connectors = etree.SubElement(element, _q("ssd", "Connectors"))
            for v in connectors:
                connector = etree.SubElement(ssd_connectors, _q("ssd", "Connector"), name=v.name, kind=v.causality)
                type_element = etree.SubElement(connector, _q("ssc", v.kind))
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
            bindings = etree.SubElement(element, _q("ssd", "ParameterBindings"))
            parameters = _parameter_set(values, parameter_set)
            if parameter_files:
                source = f"parameters/{component}.ssv"
                etree.SubElement(bindings, _q("ssd", "ParameterBinding"), source=source)
                ssv_files[source] = etree.tostring(parameters, xml_declaration=True, encoding="UTF-8",
                                                   pretty_print=True)
            else:
                binding = etree.SubElement(bindings, _q("ssd", "ParameterBinding"))
                etree.SubElement(binding, _q("ssd", "ParameterValues")).append(parameters)
    if system.connections:
        connections = etree.SubElement(ssd_system, _q("ssd", "Connections"))
        for c in system.connections:
            element = etree.SubElement(connections, _q("ssd", "Connection"), startElement=c.source[0],
                                       startConnector=c.source[1], endElement=c.target[0],
                                       endConnector=c.target[1])
            if c.transformed or connector_units.get(c.source) != connector_units.get(c.target):
                # our master converts no units by itself: the numbers must stay the same elsewhere
                element.set("suppressUnitConversion", "true")
            if c.transformed:
                etree.SubElement(element, _q("ssc", "LinearTransformation"), factor=_xml_double(c.factor),
                                 offset=_xml_double(c.offset))
    defined = {unit: attrs for unit, attrs in unit_definitions.items() if attrs is not None}
    if defined:
        units = etree.SubElement(root, _q("ssd", "Units"))
        for unit, attrs in sorted(defined.items()):
            etree.SubElement(etree.SubElement(units, _q("ssc", "Unit"), name=unit), _q("ssc", "BaseUnit"), attrib=attrs)
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"),
                                  startTime=_xml_double(system.start_time), stopTime=_xml_double(system.stop_time))
    osp = etree.SubElement(etree.SubElement(experiment, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                           type=OSP_ANNOTATION)
    etree.SubElement(etree.SubElement(osp, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"),
                     baseStepSize=_xml_double(system.step))
    ours = etree.SubElement(etree.SubElement(root, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                            type=ROBOCOSIM_ANNOTATION)
    info = etree.SubElement(ours, _q("rc", "Experiment"), stepSize=_xml_double(system.step),
                            algorithm=system.algorithm, version=_version())
    if extra_annotation:
        try:
            etree.SubElement(info, _q("rc", "Data")).text = json.dumps(dict(extra_annotation), sort_keys=True)
        except TypeError as error:
            raise ConfigurationError(f"{where}: extra annotation is not JSON-serialisable: {error}") from None
    validate_ssd(root, f"{where}: the written {SSD_FILE}")
    for source, text in ssv_files.items():
        validate_ssd(etree.fromstring(text, _parser()), f"{where}: {source}", "SystemStructureParameterValues.xsd")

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


def export_scenario_ssp(scenario: str | os.PathLike, case: str | None = None, assignments: list[str] | None = None,
                        out: str | os.PathLike | None = None, fmi_version: int = 2, *, fmu_dir: Path | None = None,
                        stop_time: float | None = None, step: float | None = None,
                        parameter_files: bool = False) -> Path:
    """Export one case of a scenario as an SSP 1.0 archive (``robocosim export-ssp``).

    Parameters
    ----------
    scenario : str or path
        A shipped scenario name or a scenario file.
    case : str, optional
        The case to export; may be omitted when the scenario has one case.
    assignments : list of str, optional
        ``"inst.param=value"`` overrides, as for ``robocosim run --set``.
    out : path
        The ``.ssp`` file to write.
    fmi_version : {2}
        FMI version of the FMUs to ship (FMI 3.0 FMUs are not built yet).
    fmu_dir : path, optional
        Where catalogue FMUs are (built when missing or stale).
    stop_time, step : float, optional
        Override the experiment's stop time and communication step.
    parameter_files : bool
        Parameter bindings as ``.ssv`` files instead of inline.

    Returns
    -------
    Path
        ``out``.
    """
    from cosim.export import ensure_fmus
    from cosim.scenario import load_scenario

    if out is None:
        raise ConfigurationError("export-ssp needs the .ssp file to write (-o FILE.ssp)")
    loaded = load_scenario(scenario, assignments=assignments, stop_time=stop_time, step=step,
                           cases=[case] if case else None)
    if case is None:
        if len(loaded.cases) != 1:
            raise ConfigurationError(
                f"scenario {loaded.name} has {len(loaded.cases)} cases; choose one with --case: {', '.join(loaded.cases)}")
        case = next(iter(loaded.cases))
    if loaded.cases[case].carry_from is not None:
        raise ConfigurationError(
            f"scenario {loaded.name}, case {case} takes parameters from the run of case "
            f"{loaded.cases[case].carry_from}; such a chain of runs cannot be one SSP")
    if fmi_version != 2:
        raise ConfigurationError(f"--fmi {fmi_version}: only FMI 2.0 FMUs can be exported so far")
    system = loaded.cases[case].system
    models = {n: s.model for n, s in system.components.items() if s.model}
    built = ensure_fmus(sorted(set(models.values())), fmu_dir) if models else {}
    fmu_paths = {n: built[m] for n, m in models.items()}
    origin = {"scenario": loaded.name, "case": case, "title": loaded.cases[case].title,
              "assignments": list(assignments or [])}
    return write_ssp(system, fmu_paths, out, extra_annotation=origin, parameter_files=parameter_files,
                     name=f"{loaded.name}_{case}")


# -- reading ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LinearTransformation:
    """``target = factor * source + offset`` on one connection (explicit, or a unit conversion)."""

    source: str  # "inst.variable"
    target: str
    factor: float
    offset: float
    reason: str  # "LinearTransformation" or "unit rad -> deg"


@dataclass(frozen=True)
class SspSystem:
    """A system read from an SSP, in the form :func:`cosim.system.system_from_dict` takes.

    Attributes
    ----------
    system : dict
        ``{"experiment": {...}, "components": {name: {"fmu": path, "parameters": {...}}},
        "connections": {"inst.var": "inst.var" or [...]}}``; the FMU paths point into the
        extraction folder, which must outlive every run of the system.
    name : str
        The system structure's name.
    source : Path
        The ``.ssp`` file (or directory) read.
    units : dict
        ``"inst.connector"`` -> unit of every connector the SSD declares.
    annotation : dict
        robocosim's own annotation if a robocosim wrote the SSP (``algorithm``, ``stepSize``,
        ``data``), else empty.
    transformations : tuple of LinearTransformation
        Connections that need ``factor``/``offset`` (only when read with
        ``accept_transformations=True``; otherwise such an SSP is refused).
    """

    system: dict[str, Any]
    name: str
    source: Path
    units: dict[str, str] = field(default_factory=dict)
    annotation: dict[str, Any] = field(default_factory=dict)
    transformations: tuple[LinearTransformation, ...] = ()

    def description(self, **experiment: Any) -> SystemDescription:
        """The validated :class:`SystemDescription`; keyword arguments override experiment keys
        (``step``, ``stop_time``, ``start_time``, ``algorithm``)."""
        data = copy.deepcopy(self.system)
        data["experiment"].update({k: v for k, v in experiment.items() if v is not None})
        return system_from_dict(data, str(self.source))


def _check_entry(info: zipfile.ZipInfo, root: Path, where: str) -> Path | None:
    """Where entry ``info`` goes under ``root`` (None for a directory); refuse anything unsafe."""
    name = info.filename
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        raise ConfigurationError(f"{where}: archive entry {name!r} is a symbolic link")
    if name.startswith(("/", "\\")) or "\\" in name or (len(name) > 1 and name[1] == ":") or "\0" in name:
        raise ConfigurationError(f"{where}: archive entry {name!r} is not a relative path inside the archive")
    parts = PurePosixPath(name).parts
    if ".." in parts:
        raise ConfigurationError(f"{where}: archive entry {name!r} leaves the archive ('..')")
    target = (root / name).resolve()
    if target != root and root not in target.parents:
        raise ConfigurationError(f"{where}: archive entry {name!r} leaves the extraction folder")
    return None if info.is_dir() else target


def _extract(path: Path, extract_dir: Path) -> Path:
    where = str(path)
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as error:
        detail = error.strerror if isinstance(error, OSError) and error.strerror else "not a zip archive"
        raise ConfigurationError(f"{where} is not an SSP archive ({detail})") from None
    with archive:
        extract_dir.mkdir(parents=True, exist_ok=True)
        root = extract_dir.resolve()
        infos = archive.infolist()
        targets = [(_check_entry(info, root, where), info) for info in infos]
        if sum(info.file_size for info in infos) > MAX_UNPACKED_BYTES:
            raise ConfigurationError(f"{where}: archive unpacks to more than {MAX_UNPACKED_BYTES >> 30} GiB")
        if SSD_FILE not in {info.filename for info in infos}:
            raise ConfigurationError(f"{where}: no {SSD_FILE} at the top of the archive")
        for target, info in targets:
            if target is None:
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                with archive.open(info) as source, open(target, "xb") as sink:
                    shutil.copyfileobj(source, sink)
            except FileExistsError:
                raise ConfigurationError(f"{where}: archive entry {info.filename!r} appears twice") from None
            except (zipfile.BadZipFile, OSError, RuntimeError) as error:
                raise ConfigurationError(f"{where}: cannot extract {info.filename!r}: {error}") from None
    return root


def _inside(root: Path, reference: str, where: str, what: str) -> Path:
    """The file a relative URI reference names under ``root``; refuse anything else."""
    parsed = urlparse(reference)
    if parsed.scheme or parsed.netloc or reference.startswith("/"):
        raise ConfigurationError(f"{where}: {what} {reference!r} is not a path inside the SSP")
    relative = unquote(parsed.path)
    if ".." in PurePosixPath(relative).parts:
        raise ConfigurationError(f"{where}: {what} {reference!r} leaves the SSP ('..')")
    target = (root / relative).resolve()
    if root not in target.parents:
        raise ConfigurationError(f"{where}: {what} {reference!r} leaves the SSP")
    if not target.is_file():
        raise ConfigurationError(f"{where}: {what} {reference!r} is not in the SSP")
    return target


class _Units:
    """Unit conversions from the SSD's ``Units`` (base-unit exponents), else :mod:`cosim.units`."""

    def __init__(self, root: Any) -> None:
        self.defined: dict[str, tuple[tuple[int, ...], float, float]] = {}
        for unit in root.iterfind("ssd:Units/ssc:Unit", NSMAP):
            base = unit.find("ssc:BaseUnit", NSMAP)
            attrs = base.attrib if base is not None else {}
            self.defined[unit.get("name")] = (tuple(int(attrs.get(k, 0)) for k in BASE_UNITS),
                                              float(attrs.get("factor", 1.0)), float(attrs.get("offset", 0.0)))

    def _base(self, unit: str) -> tuple[tuple[int, ...], float, float] | None:
        if unit in self.defined:
            return self.defined[unit]
        try:
            parsed = parse_unit(unit)
        except UnitError:
            return None
        return parsed.exponents, parsed.factor, 0.0

    def conversion(self, source: str, target: str) -> tuple[float, float] | None:
        """``(factor, offset)`` taking a value in ``source`` to ``target``; None if not convertible."""
        if source == target or not source or not target:
            return 1.0, 0.0
        a, b = self._base(source), self._base(target)
        if a is None or b is None or a[0] != b[0]:
            return None
        # value_SI = factor * value + offset (SSP / FMI BaseUnit convention)
        factor = a[1] / b[1]
        return factor, (a[2] - b[2]) / b[1]


def _type_of(element: Any) -> tuple[str | None, Any]:
    for kind in ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary"):
        child = element.find(f"ssc:{kind}", NSMAP)
        if child is not None:
            return kind, child
    return None, None


def _parameter_values(parameter_set: Any, where: str) -> list[tuple[str, str, str | None, str | None]]:
    """``(name, type, value, unit)`` of every parameter of an ``ssv:ParameterSet`` element."""
    values = []
    for parameter in parameter_set.iterfind("ssv:Parameters/ssv:Parameter", NSMAP):
        name = parameter.get("name")
        for kind in ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary"):
            typed = parameter.find(f"ssv:{kind}", NSMAP)
            if typed is not None:
                if kind in ("Enumeration", "Binary"):
                    raise ConfigurationError(f"{where}: parameter {name!r} is of type {kind}, which is not supported")
                values.append((name, kind, typed.get("value"), typed.get("unit")))
                break
    return values


def _bindings(element: Any, root: Path, where: str) -> list[tuple[str, str, str | None, str | None]]:
    """Every parameter of the ``ssd:ParameterBindings`` of ``element``, later bindings last."""
    from lxml import etree

    values: list[tuple[str, str, str | None, str | None]] = []
    for binding in element.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NSMAP):
        kind = binding.get("type", PARAMETER_SET_TYPE)
        if kind != PARAMETER_SET_TYPE:
            raise ConfigurationError(f"{where}: parameter binding of type {kind!r} is not supported")
        if binding.find("ssd:ParameterMapping", NSMAP) is not None:
            raise ConfigurationError(f"{where}: parameter mappings (.ssm) are not supported")
        prefix = binding.get("prefix", "")
        source = binding.get("source")
        if source:
            file = _inside(root, source, where, "parameter file")  # relative to the SSD, which is at the root
            try:
                parameter_set = etree.parse(str(file), _parser()).getroot()
            except etree.XMLSyntaxError as error:
                raise ConfigurationError(f"{where}: {source} is not well-formed XML: {error}") from None
            validate_ssd(parameter_set, f"{where}: {source}", "SystemStructureParameterValues.xsd")
            sets = [parameter_set]
        else:
            sets = binding.findall("ssd:ParameterValues/ssv:ParameterSet", NSMAP)
            for parameter_set in sets:
                validate_ssd(copy.deepcopy(parameter_set), f"{where}: inline parameter set",
                             "SystemStructureParameterValues.xsd")
        for parameter_set in sets:
            values.extend((prefix + n, k, v, u) for n, k, v, u in _parameter_values(parameter_set, where))
    return values


def read_ssp(path: str | os.PathLike, extract_dir: str | os.PathLike | None = None, *,
             accept_transformations: bool = True) -> SspSystem:
    """Read an SSP 1.0 archive (or an unpacked SSP directory) as a robocosim system.

    Parameters
    ----------
    path : path
        A ``.ssp`` file, or a directory with ``SystemStructure.ssd`` (read in place).
    extract_dir : path
        Where to unpack an archive (created if missing; nothing is written anywhere else).
        Required for an archive; it must outlive every run of the returned system.
    accept_transformations : bool
        Carry connections that need a linear transformation or a unit conversion into the
        system (``{"to": ..., "factor": ..., "offset": ...}``, applied by the master) and list
        them in :attr:`SspSystem.transformations`; False refuses such an SSP instead.

    Returns
    -------
    SspSystem

    Raises
    ------
    ConfigurationError
        One line naming the file and the problem: not a zip archive, an unsafe entry, an
        .ssd that fails the SSP 1.0 schema, a component whose FMU is missing, a connection
        to an unknown connector, a feature outside the supported subset.
    """
    from lxml import etree

    source = Path(path)
    where = str(source)
    if source.is_dir():
        root = source.resolve()
        if not (root / SSD_FILE).is_file():
            raise ConfigurationError(f"{where}: no {SSD_FILE} in this directory")
    elif not source.exists():
        raise ConfigurationError(f"{where}: no such file")
    else:
        if extract_dir is None:
            raise ConfigurationError(f"{where}: reading an SSP archive needs an extraction folder")
        root = _extract(source, Path(extract_dir))
    ssd_path = root / SSD_FILE
    try:
        document = etree.parse(str(ssd_path), _parser()).getroot()
    except etree.XMLSyntaxError as error:
        raise ConfigurationError(f"{where}: {SSD_FILE} is not well-formed XML: {error}") from None
    if document.tag != _q("ssd", "SystemStructureDescription"):
        raise ConfigurationError(f"{where}: {SSD_FILE} is not an SSP 1.0 system structure description")
    if document.get("version") != "1.0":
        raise ConfigurationError(f"{where}: SSP version {document.get('version')!r} is not supported (1.0 is)")
    validate_ssd(document, f"{where}: {SSD_FILE}")
    units = _Units(document)
    system = document.find("ssd:System", NSMAP)
    for tag in ("System", "SignalDictionaryReference"):
        if system.find(f"ssd:Elements/ssd:{tag}", NSMAP) is not None:
            raise ConfigurationError(f"{where}: nested ssd:{tag} elements are not supported (one flat system is)")
    if system.find("ssd:SignalDictionaries", NSMAP) is not None:
        raise ConfigurationError(f"{where}: signal dictionaries are not supported")

    components: dict[str, dict[str, Any]] = {}
    declared: dict[str, dict[str, tuple[str, str]]] = {}  # component -> connector -> (kind, unit)
    interfaces: dict[str, dict[str, Any]] = {}
    connector_units: dict[str, str] = {}
    base_step = _osp_step(document, where)
    for element in system.iterfind("ssd:Elements/ssd:Component", NSMAP):
        name = element.get("name")
        here = f"{where}: component {name}"
        if name in components:
            raise ConfigurationError(f"{where}: two components are named {name!r}")
        if "." in name:
            raise ConfigurationError(f"{here}: a component name with a dot cannot be addressed as 'instance.variable'")
        kind = element.get("type", FMU_TYPE)
        if kind != FMU_TYPE:
            raise ConfigurationError(f"{here}: component type {kind!r} is not supported (FMUs are)")
        implementation = element.get("implementation", "any")
        if implementation not in ("any", "CoSimulation", "ModelExchange"):
            raise ConfigurationError(f"{here}: implementation {implementation!r} is not supported "
                                     "(CoSimulation, ModelExchange and any are)")
        hint = _osp_step_hint(element)
        if hint is not None and base_step is not None and not math.isclose(hint, base_step, rel_tol=1e-9):
            raise ConfigurationError(f"{here}: step size hint {hint:g} s differs from the system step "
                                     f"{base_step:g} s; multi-rate systems are not supported")
        fmu = _inside(root, element.get("source"), here, "FMU")
        variables = component_variables(ComponentSpec(name=name, fmu=fmu))
        interfaces[name] = variables
        declared[name] = {}
        for connector in element.iterfind("ssd:Connectors/ssd:Connector", NSMAP):
            cname, ckind = connector.get("name"), connector.get("kind")
            if cname not in variables:
                raise ConfigurationError(f"{here}: connector {cname!r} is not a variable of its FMU")
            variable = variables[cname]
            if ckind != variable.causality:
                raise ConfigurationError(f"{here}: connector {cname!r} is declared {ckind} but the FMU's variable "
                                         f"is {variable.causality}")
            ctype, typed = _type_of(connector)
            fmu_type = SSP_TYPES.get(variable.type, variable.type)
            if ctype is not None and ctype != fmu_type:
                raise ConfigurationError(f"{here}: connector {cname!r} is declared {ctype} but the FMU's variable "
                                         f"is {fmu_type}")
            unit = (typed.get("unit") if typed is not None else None) or variable.unit
            if unit != variable.unit and units.conversion(unit, variable.unit) != (1.0, 0.0):
                raise ConfigurationError(f"{here}: connector {cname!r} is in {unit} but its FMU variable in "
                                         f"{variable.unit or '1'}; converting between them is not supported")
            declared[name][cname] = (ckind, unit)
            connector_units[f"{name}.{cname}"] = unit
        parameters: dict[str, Any] = {}
        for pname, pkind, text, unit in _bindings(element, root, here):
            parameters[pname] = _parameter(variables, pname, pkind, text, unit, units, here)
        components[name] = {"fmu": str(fmu), "parameters": parameters}
        if implementation == "ModelExchange":
            components[name]["interface"] = "me"

    for pname, pkind, text, unit in _bindings(system, root, f"{where}: system"):
        owner = next((c for c in sorted(components, key=len, reverse=True) if pname.startswith(c + ".")), None)
        if owner is None:
            raise ConfigurationError(f"{where}: system parameter binding {pname!r} names no component")
        variable = pname[len(owner) + 1:]
        components[owner]["parameters"][variable] = _parameter(
            interfaces[owner], variable, pkind, text, unit, units, f"{where}: component {owner}")

    connections: dict[str, list[str]] = {}
    transformations: list[LinearTransformation] = []
    for connection in system.iterfind("ssd:Connections/ssd:Connection", NSMAP):
        start_e, start_c = connection.get("startElement"), connection.get("startConnector")
        end_e, end_c = connection.get("endElement"), connection.get("endConnector")
        text = f"{start_e or '<system>'}.{start_c} -> {end_e or '<system>'}.{end_c}"
        if start_e is None or end_e is None:
            raise ConfigurationError(f"{where}: connection {text}: connections to the system's own connectors "
                                     "are not supported")
        ends = []
        for element_name, connector_name in ((start_e, start_c), (end_e, end_c)):
            if element_name not in declared:
                raise ConfigurationError(f"{where}: connection {text}: no component {element_name!r}")
            if connector_name not in declared[element_name]:
                raise ConfigurationError(f"{where}: connection {text}: {element_name} has no connector "
                                         f"{connector_name!r}")
            ends.append(declared[element_name][connector_name])
        (start_kind, start_unit), (end_kind, end_unit) = ends
        if (start_kind, end_kind) != ("output", "input"):
            raise ConfigurationError(f"{where}: connection {text}: only output -> input connections are "
                                     f"supported (this one is {start_kind} -> {end_kind})")
        factor, offset, reason = 1.0, 0.0, ""
        if connection.get("suppressUnitConversion", "false") not in ("true", "1"):
            conversion = units.conversion(start_unit, end_unit)
            if conversion is None:
                raise ConfigurationError(f"{where}: connection {text}: unit {start_unit} cannot be converted "
                                         f"to {end_unit}")
            if conversion != (1.0, 0.0):
                factor, offset, reason = *conversion, f"unit {start_unit} -> {end_unit}"
        for tag in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                    "EnumerationMappingTransformation"):
            if connection.find(f"ssc:{tag}", NSMAP) is not None:
                raise ConfigurationError(f"{where}: connection {text}: ssc:{tag} is not supported")
        linear = connection.find("ssc:LinearTransformation", NSMAP)
        if linear is not None:
            f, o = float(linear.get("factor", 1.0)), float(linear.get("offset", 0.0))
            if (f, o) != (1.0, 0.0):
                if reason:
                    raise ConfigurationError(f"{where}: connection {text}: a linear transformation on top of a "
                                             "unit conversion is not supported")
                factor, offset, reason = f, o, "LinearTransformation"
        if reason:
            transformation = LinearTransformation(f"{start_e}.{start_c}", f"{end_e}.{end_c}", factor, offset, reason)
            if not accept_transformations:
                raise ConfigurationError(
                    f"{where}: connection {text} needs target = {factor:.6g} * source + {offset:.6g} ({reason}); "
                    "(read with accept_transformations=True to apply it)")
            transformations.append(transformation)
        target = f"{end_e}.{end_c}"
        connections.setdefault(f"{start_e}.{start_c}", []).append(
            {"to": target, "factor": factor, "offset": offset} if reason else target)

    annotation = _robocosim_annotation(document)
    experiment: dict[str, Any] = {"algorithm": annotation.get("algorithm", "jacobi")}
    default = document.find("ssd:DefaultExperiment", NSMAP)
    if default is not None:
        experiment["start_time"] = float(default.get("startTime", 0.0))
        if default.get("stopTime") is not None:
            experiment["stop_time"] = float(default.get("stopTime"))
    step = base_step if base_step is not None else annotation.get("stepSize")
    if step is not None:
        experiment["step"] = float(step)
    return SspSystem(
        system={"experiment": experiment, "components": components,
                "connections": {k: v[0] if len(v) == 1 else v for k, v in connections.items()}},
        name=document.get("name"), source=source, units=connector_units, annotation=annotation,
        transformations=tuple(transformations))


def _parameter(variables: Mapping[str, Any], name: str, kind: str, text: str | None, unit: str | None,
               units: _Units, where: str) -> Any:
    """The value of parameter binding ``name`` for the FMU variable it names, in the FMU's unit."""
    if name not in variables:
        raise ConfigurationError(f"{where}: parameter binding {name!r} names no variable of the FMU")
    variable = variables[name]
    if variable.causality != "parameter":
        raise ConfigurationError(f"{where}: parameter binding {name!r} sets the start value of "
                                 f"{_article(variable.causality)} {variable.causality}; only parameters can be set")
    fmu_type = SSP_TYPES.get(variable.type, variable.type)
    if kind != fmu_type:
        raise ConfigurationError(f"{where}: parameter binding {name!r} is {kind} but the FMU's variable is {fmu_type}")
    value = _parse_value(text, kind, f"{where}: parameter {name!r}")
    if kind == "Real" and unit and variable.unit and unit != variable.unit:
        conversion = units.conversion(unit, variable.unit)
        if conversion is None:
            raise ConfigurationError(f"{where}: parameter {name!r} is given in {unit}, which cannot be converted "
                                     f"to the FMU's {variable.unit}")
        value = conversion[0] * value + conversion[1]
    return value


def _article(word: str) -> str:
    return "an" if word[0] in "aeiou" else "a"


def _osp_step(document: Any, where: str) -> float | None:
    for annotation in document.iterfind("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation", NSMAP):
        if annotation.get("type") != OSP_ANNOTATION:
            continue
        for algorithm in annotation.iterfind("osp:Algorithm/*", NSMAP):
            if algorithm.tag != _q("osp", "FixedStepAlgorithm"):
                raise ConfigurationError(f"{where}: OSP algorithm {_localname(algorithm)} is not supported "
                                         "(FixedStepAlgorithm is)")
            try:
                return float(algorithm.get("baseStepSize"))
            except (TypeError, ValueError):
                raise ConfigurationError(f"{where}: osp:FixedStepAlgorithm has no valid baseStepSize") from None
    return None


def _localname(element: Any) -> str:
    return str(element.tag).rpartition("}")[2]


def _osp_step_hint(element: Any) -> float | None:
    for annotation in element.iterfind("ssd:Annotations/ssc:Annotation", NSMAP):
        if annotation.get("type") == OSP_ANNOTATION:
            hint = annotation.find("osp:StepSizeHint", NSMAP)
            if hint is not None and hint.get("value") is not None:
                return float(hint.get("value"))
    return None


def _robocosim_annotation(document: Any) -> dict[str, Any]:
    for annotation in document.iterfind("ssd:Annotations/ssc:Annotation", NSMAP):
        if annotation.get("type") != ROBOCOSIM_ANNOTATION:
            continue
        info = annotation.find("rc:Experiment", NSMAP)
        if info is None:
            return {}
        result: dict[str, Any] = {k: info.get(k) for k in ("algorithm", "version") if info.get(k)}
        if info.get("stepSize"):
            result["stepSize"] = float(info.get("stepSize"))
        data = info.find("rc:Data", NSMAP)
        if data is not None and data.text:
            try:
                result["data"] = json.loads(data.text)
            except json.JSONDecodeError:
                pass  # our own annotation only; a damaged one loses nothing the run needs
        return result
    return {}


@contextlib.contextmanager
def opened_ssp(path: str | os.PathLike, *, accept_transformations: bool = True) -> Iterator[SspSystem]:
    """Read an SSP into a temporary extraction folder that is removed on leaving the block.

    Examples
    --------
    >>> from cosim.master import simulate
    >>> with opened_ssp("sim1.ssp") as ssp:                  # doctest: +SKIP
    ...     recording = simulate(ssp.description(algorithm="jacobi"))
    """
    with tempfile.TemporaryDirectory(prefix="robocosim_ssp_") as tmp:
        yield read_ssp(path, Path(tmp) / "ssp", accept_transformations=accept_transformations)

