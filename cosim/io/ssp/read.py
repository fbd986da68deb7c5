"""Reading an SSP 1.0 archive (ours or another tool's) back as a system, the archive checked entry by entry before extraction."""
from __future__ import annotations

import contextlib
import copy
import json
import math
import os
import shutil
import stat
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, Iterator, Mapping
from urllib.parse import unquote, urlparse

from cosim.core.errors import ConfigurationError
from cosim.core.text import article
from cosim.core.units import UnitError, parse_unit
from cosim.engine.system import ComponentSpec, SystemDescription, component_variables
from cosim.engine.typed import connection_kind
from cosim.io.ssp.common import (
    BASE_UNITS,
    FMU_TYPE,
    MAX_UNPACKED_BYTES,
    NSMAP,
    OSP_ANNOTATION,
    PARAMETER_SET_TYPE,
    ROBOCOSIM_ANNOTATION,
    SSD_FILE,
    SSP_TYPES,
    parse_value,
    parser,
    q,
    validate_ssd,
)
from cosim.io.system_file import system_from_dict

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
    """A system read from an SSP, in the form :func:`cosim.io.system_file.system_from_dict` takes.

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
    """Unit conversions from the SSD's ``Units`` (base-unit exponents), else :mod:`cosim.core.units`."""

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
                parameter_set = etree.parse(str(file), parser()).getroot()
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
        document = etree.parse(str(ssd_path), parser()).getroot()
    except etree.XMLSyntaxError as error:
        raise ConfigurationError(f"{where}: {SSD_FILE} is not well-formed XML: {error}") from None
    if document.tag != q("ssd", "SystemStructureDescription"):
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
        kinds = [connection_kind(interfaces[e][c].type) for e, c in ((start_e, start_c), (end_e, end_c))]
        # an Integer or Enumeration connector drawn to a Real one: the file asks for the value as a Real
        convert = kinds[0] in ("Integer", "Enumeration") and kinds[1] == "Real"
        entry: Any = {"to": target, "factor": factor, "offset": offset} if reason else target
        if convert:
            entry = {**entry, "convert": True} if isinstance(entry, dict) else {"to": target, "convert": True}
        connections.setdefault(f"{start_e}.{start_c}", []).append(entry)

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
                                 f"{article(variable.causality)} {variable.causality}; only parameters can be set")
    fmu_type = SSP_TYPES.get(variable.type, variable.type)
    if kind != fmu_type:
        raise ConfigurationError(f"{where}: parameter binding {name!r} is {kind} but the FMU's variable is {fmu_type}")
    value = parse_value(text, kind, f"{where}: parameter {name!r}")
    if kind == "Real" and unit and variable.unit and unit != variable.unit:
        conversion = units.conversion(unit, variable.unit)
        if conversion is None:
            raise ConfigurationError(f"{where}: parameter {name!r} is given in {unit}, which cannot be converted "
                                     f"to the FMU's {variable.unit}")
        value = conversion[0] * value + conversion[1]
    return value


def _osp_step(document: Any, where: str) -> float | None:
    for annotation in document.iterfind("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation", NSMAP):
        if annotation.get("type") != OSP_ANNOTATION:
            continue
        for algorithm in annotation.iterfind("osp:Algorithm/*", NSMAP):
            if algorithm.tag != q("osp", "FixedStepAlgorithm"):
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
    >>> from cosim.engine.master import simulate
    >>> with opened_ssp("sim1.ssp") as ssp:                  # doctest: +SKIP
    ...     recording = simulate(ssp.description(algorithm="jacobi"))
    """
    with tempfile.TemporaryDirectory(prefix="robocosim_ssp_") as tmp:
        yield read_ssp(path, Path(tmp) / "ssp", accept_transformations=accept_transformations)
