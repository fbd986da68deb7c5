"""Build FMI 2.0 and FMI 3.0 FMUs of catalogue models with pythonfmu and pythonfmu3.

There is no per-model FMI code: each FMU is a short generated script (a subclass of the
generic adapter naming the model class) plus copies of ``plant_models``,
``controller_models`` and the adapter, packaged by pythonfmu's (FMI 2.0) or pythonfmu3's
(FMI 3.0) ``FmuBuilder``. The modelDescription.xml is then replaced by one written here
from the model's declarations, because the packagers' own have no units, no
ModelStructure dependencies and no InitialUnknowns (fmpy's ``validate_fmu`` rejects them).

FMI 2.0 (the default): ``robocosim_<model>.fmu``, co-simulation, adapter
:mod:`cosim.adapter.fmi2`. FMI 3.0 (``fmi_version=3``): ``robocosim_<model>_fmi3.fmu`` (also
its model identifier), co-simulation for every model and model exchange for plants,
adapter :mod:`cosim.adapter.fmi3`, same variable names and value references as the FMI 2.0
FMU. The FMI 3.0 identifier differs from the FMI 2.0 one because pythonfmu3 imports the
FMU's script as a module of that name: in one process the two FMUs of a model must not
share a module name.

Every FMU records a digest of the sources it was built from and a digest of its own
packaged contents (``resources/robocosim_build.json``); :func:`ensure_fmus` rebuilds an FMU
whose source digest differs from the installed sources, so a run never uses a stale FMU,
and :func:`verify_fmu` checks that an FMU's contents are still what was built.
"""
from __future__ import annotations

import datetime
import hashlib
import json
import os
import shutil
import sys
import tempfile
import uuid
import zipfile
from functools import cache
from pathlib import Path
from typing import Any, Iterable
from xml.dom import minidom
from xml.etree.ElementTree import Element, SubElement, tostring

import pythonfmu
from pythonfmu import FmuBuilder

import controller_models
import cosim
import plant_models
from cosim.adapter.fmi2 import Fmi2ModelSlave
from cosim.adapter.fmi3 import Fmi3ModelSlave
from cosim.adapter.layout import FMI3_TYPES, VariableSpec, fmi3_layout, variable_layout
from cosim.core.catalog import get_model, models
from cosim.core.errors import BuildError, ConfigurationError
from cosim.core.text import robocosim_version
from cosim.core.units import UnitError, parse_unit

__all__ = [
    "FMU_PREFIX", "FMI3_SUFFIX", "FMI_VERSIONS", "model_identifier", "default_fmu_dir", "fmu_path",
    "build_fmu", "build_fmus", "ensure_fmus", "fmu_is_current", "model_description",
    "model_description3", "source_digest", "fmi3_source_digest", "fmu_contents_digest",
    "build_info", "verify_fmu", "fmu_state",
]

FMU_PREFIX = "robocosim_"
FMI3_SUFFIX = "_fmi3"
FMI_VERSIONS = (2, 3)
BUILD_INFO = "resources/robocosim_build.json"
FMU_DIR_VARIABLE = "ROBOCOSIM_FMU_DIR"


def model_identifier(model_class: type, fmi_version: int = 2) -> str:
    """FMI model identifier (and FMU and script file name) of a catalogue model."""
    _check_version(fmi_version)
    return FMU_PREFIX + model_class.name + (FMI3_SUFFIX if fmi_version == 3 else "")


def _check_version(fmi_version: int) -> None:
    if fmi_version not in FMI_VERSIONS:
        raise ConfigurationError(
            f"unknown FMI version {fmi_version!r}; valid: {', '.join(map(str, FMI_VERSIONS))}")


def default_fmu_dir() -> Path:
    """Where FMUs go unless told otherwise.

    ``$ROBOCOSIM_FMU_DIR`` if set; else ``fmus/`` of the source checkout when robocosim
    runs from one (the directory exists next to the packages); else a per-user cache
    (``$XDG_CACHE_HOME/robocosim/fmus``, by default ``~/.cache/robocosim/fmus``), so
    ``robocosim run`` works from any directory after a non-editable install.
    """
    if os.environ.get(FMU_DIR_VARIABLE):
        return Path(os.environ[FMU_DIR_VARIABLE])
    checkout = Path(cosim.__file__).resolve().parents[1] / "fmus"
    if checkout.is_dir() and os.access(checkout, os.W_OK):
        return checkout
    cache_home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache_home / "robocosim" / "fmus"


def fmu_path(name: str, directory: Path | None = None, fmi_version: int = 2) -> Path:
    """Path of the FMU (FMI ``fmi_version``) of catalogue model ``name`` in ``directory``."""
    return Path(directory or default_fmu_dir()) / f"{model_identifier(get_model(name), fmi_version)}.fmu"


#: The adapter's modules an FMU carries, per FMI version (``cosim/adapter/``): the FMI 3.0
#: slave needs neither the FMI 2.0 slave nor pythonfmu.
ADAPTER_MODULES = {
    2: ("__init__.py", "layout.py", "lazy.py", "hosting.py", "fallbacks.py", "fmi2.py"),
    3: ("__init__.py", "layout.py", "lazy.py", "hosting.py", "fallbacks.py", "fmi3.py"),
}
ADAPTER_DIR = Path(cosim.__file__).parent / "adapter"


def _source_files(fmi_version: int = 2) -> list[tuple[str, Path]]:
    """What an FMU of ``fmi_version`` is built from, as (name in the FMU, path): the model
    packages and the adapter's modules."""
    files: list[tuple[str, Path]] = []
    for package in (plant_models, controller_models):
        root = Path(package.__file__).parent
        for path in sorted(root.rglob("*.py")):
            files.append((f"{package.__name__}/{path.relative_to(root).as_posix()}", path))
    files.append(("cosim/__init__.py", Path(cosim.__file__)))
    files += [(f"cosim/adapter/{name}", ADAPTER_DIR / name) for name in ADAPTER_MODULES[fmi_version]]
    return files


@cache
def source_digest(fmi_version: int = 2) -> str:
    """SHA-256 over what an FMU of ``fmi_version`` is built from: the model sources, the
    adapter's modules it carries (:data:`ADAPTER_MODULES`) and its packager's version."""
    if fmi_version == 3:
        import pythonfmu3

        packager = f"pythonfmu3 {pythonfmu3.__version__}\n"
    else:
        packager = f"pythonfmu {pythonfmu.__version__}\n"
    digest = hashlib.sha256(packager.encode())
    for name, path in _source_files(fmi_version):
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def fmi3_source_digest() -> str:
    """:func:`source_digest` of FMI 3.0 FMUs."""
    return source_digest(3)


def fmu_contents_digest(path: Path) -> str:
    """SHA-256 over every file of the FMU at ``path`` except its build record.

    Members are taken in name order, each as ``name NUL bytes NUL``, so the digest does
    not depend on the order or compression of the archive. :func:`build_fmu` records it;
    :func:`verify_fmu` checks it.
    """
    digest = hashlib.sha256()
    with zipfile.ZipFile(path) as archive:
        for name in sorted(n for n in archive.namelist() if n != BUILD_INFO):
            digest.update(name.encode() + b"\0" + archive.read(name) + b"\0")
    return digest.hexdigest()


def build_info(path: Path) -> dict:
    """The build record of a robocosim FMU (``{}`` if it has none or cannot be read)."""
    try:
        with zipfile.ZipFile(path) as archive:
            return json.loads(archive.read(BUILD_INFO))
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError):
        return {}


def verify_fmu(path: Path) -> None:
    """Check that the FMU at ``path`` still has the contents it was built with.

    Raises
    ------
    ConfigurationError
        One line: the FMU has no build record, records no contents digest (built before
        digests were recorded), or its contents differ from the recorded digest.
    """
    path = Path(path)
    info = build_info(path)
    if not info:
        raise ConfigurationError(f"{path}: not a robocosim FMU (no readable {BUILD_INFO})")
    recorded = info.get("contents_digest")
    if not recorded:
        raise ConfigurationError(f"{path}: its build record has no contents digest; rebuild it")
    actual = fmu_contents_digest(path)
    if actual != recorded:
        raise ConfigurationError(
            f"{path}: contents differ from what was built (SHA-256 {actual[:12]}..., "
            f"recorded {recorded[:12]}...); rebuild it")


# -- modelDescription.xml ------------------------------------------------------------------

def _number(value: float) -> str:
    return f"{float(value):.17g}"


def _start_text(spec: VariableSpec) -> str:
    if spec.type == "Boolean":
        return "true" if spec.start else "false"
    if spec.type == "Real":
        return _number(spec.start)
    return str(spec.start)


def model_description(model_class: type, guid: str) -> bytes:
    """modelDescription.xml of the FMU of ``model_class`` (FMI 2.0 co-simulation)."""
    specs = variable_layout(model_class)
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": model_identifier(model_class),
        "guid": guid,
        "description": model_class.description,
        "author": "robocosim",
        "version": robocosim_version(),
        "generationTool": f"robocosim {robocosim_version()} (pythonfmu {pythonfmu.__version__})",
        "generationDateAndTime": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    })
    SubElement(root, "CoSimulation", {
        "modelIdentifier": model_identifier(model_class),
        "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
    })
    units = sorted({s.unit for s in specs if s.unit})
    if units:
        definitions = SubElement(root, "UnitDefinitions")
        for unit in units:
            element = SubElement(definitions, "Unit", {"name": unit})
            try:
                SubElement(element, "BaseUnit", parse_unit(unit).base_unit_attributes())
            except UnitError as error:
                raise BuildError(f"{model_class.name}: {error}") from None
    categories = SubElement(root, "LogCategories")
    for name, text in Fmi2ModelSlave.log_categories.items():
        SubElement(categories, "Category", {"name": name, "description": text})
    SubElement(root, "DefaultExperiment", {"startTime": "0", "stopTime": "1", "stepSize": "0.001"})
    variables = SubElement(root, "ModelVariables")
    for spec in specs:
        attrs = {"name": spec.name, "valueReference": str(spec.value_reference),
                 "causality": spec.causality, "variability": spec.variability}
        if spec.description:
            attrs["description"] = spec.description
        if spec.causality == "output":
            attrs["initial"] = "calculated"
        elif spec.causality == "parameter":
            attrs["initial"] = "exact"
        variable = SubElement(variables, "ScalarVariable", attrs)
        type_attrs: dict[str, str] = {}
        if spec.start is not None:
            type_attrs["start"] = _start_text(spec)
        if spec.unit:
            type_attrs["unit"] = spec.unit
        if spec.type in ("Real", "Integer"):
            if spec.minimum is not None:
                type_attrs["min"] = _number(spec.minimum) if spec.type == "Real" else str(int(spec.minimum))
            if spec.maximum is not None:
                type_attrs["max"] = _number(spec.maximum) if spec.type == "Real" else str(int(spec.maximum))
        SubElement(variable, spec.type, type_attrs)
    structure = SubElement(root, "ModelStructure")
    input_indices = " ".join(str(s.value_reference + 1) for s in specs if s.causality == "input")
    outputs = [s for s in specs if s.causality == "output"]
    if outputs:
        element = SubElement(structure, "Outputs")
        for spec in outputs:
            feeds = model_class.feedthrough and spec.role == "output"
            attrs = {"index": str(spec.value_reference + 1), "dependencies": input_indices if feeds else ""}
            if feeds and input_indices:
                attrs["dependenciesKind"] = " ".join("dependent" for _ in input_indices.split())
            SubElement(element, "Unknown", attrs)
        initial = SubElement(structure, "InitialUnknowns")
        for spec in outputs:
            SubElement(initial, "Unknown", {"index": str(spec.value_reference + 1)})
    return minidom.parseString(tostring(root, "utf-8")).toprettyxml(indent="  ", encoding="UTF-8")


def _unit_definitions(root: Element, units: Iterable[str], model_class: type) -> None:
    units = sorted(set(u for u in units if u))
    if not units:
        return
    definitions = SubElement(root, "UnitDefinitions")
    for unit in units:
        element = SubElement(definitions, "Unit", {"name": unit})
        try:
            SubElement(element, "BaseUnit", parse_unit(unit).base_unit_attributes())
        except UnitError as error:
            raise BuildError(f"{model_class.name}: {error}") from None


def model_description3(model_class: type, token: str) -> bytes:
    """modelDescription.xml of the FMI 3.0 FMU of ``model_class``.

    CoSimulation for every model, ModelExchange too for plants. Variables: the FMI 2.0
    FMU's (same names and value references; Real -> Float64, Integer -> Int32), the
    independent variable ``time``, and for plants the continuous states (the outputs of
    the same name, or local variables) with their ``der(...)`` variables, units and
    nominal values. Plant outputs depend on the states only, controller outputs on every
    input, source outputs on nothing.
    """

    import pythonfmu3

    layout = fmi3_layout(model_class)
    specs = layout.variables
    identifier = model_identifier(model_class, 3)
    is_plant = bool(layout.states)
    root = Element("fmiModelDescription", {
        "fmiVersion": "3.0",
        "modelName": model_identifier(model_class),
        "instantiationToken": token,
        "description": model_class.description,
        "author": "robocosim",
        "version": robocosim_version(),
        "generationTool": f"robocosim {robocosim_version()} (pythonfmu3 {pythonfmu3.__version__})",
        "generationDateAndTime": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "variableNamingConvention": "structured",
    })
    common = {
        "modelIdentifier": identifier,
        "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
    }
    if is_plant:
        SubElement(root, "ModelExchange", {**common, "needsCompletedIntegratorStep": "false"})
    SubElement(root, "CoSimulation", {**common, "canHandleVariableCommunicationStepSize": "true"})
    _unit_definitions(root, [s.unit for s in specs] + ["s"] + [s.unit for s in layout.states]
                      + [s.derivative_unit for s in layout.states], model_class)
    categories = SubElement(root, "LogCategories")
    for name, text in Fmi3ModelSlave.log_categories.items():
        SubElement(categories, "Category", {"name": name, "description": text})
    SubElement(root, "DefaultExperiment", {"startTime": "0", "stopTime": "1", "stepSize": "0.001"})
    variables = SubElement(root, "ModelVariables")
    states_by_reference = {s.value_reference: s for s in layout.states}
    for spec in specs:
        attrs = {"name": spec.name, "valueReference": str(spec.value_reference)}
        if spec.description:
            attrs["description"] = spec.description
        attrs.update(causality=spec.causality, variability=spec.variability)
        if spec.causality == "output":
            attrs["initial"] = "calculated"
        elif spec.causality == "parameter":
            attrs["initial"] = "exact"
        if spec.unit:
            attrs["unit"] = spec.unit
        if spec.type in ("Real", "Integer"):
            if spec.minimum is not None:
                attrs["min"] = _number(spec.minimum) if spec.type == "Real" else str(int(spec.minimum))
            if spec.maximum is not None:
                attrs["max"] = _number(spec.maximum) if spec.type == "Real" else str(int(spec.maximum))
        state = states_by_reference.get(spec.value_reference)
        if state is not None:
            attrs["nominal"] = _number(state.nominal)
        if spec.start is not None and spec.type != "String":
            attrs["start"] = _start_text(spec)
        element = SubElement(variables, FMI3_TYPES[spec.type], attrs)
        if spec.start is not None and spec.type == "String":
            SubElement(element, "Start", {"value": str(spec.start)})
    SubElement(variables, "Float64", {"name": "time", "valueReference": str(layout.time_reference),
                                      "description": "simulation time", "causality": "independent",
                                      "variability": "continuous", "unit": "s"})
    for state in layout.states:
        if not state.is_output:
            attrs = {"name": state.name, "valueReference": str(state.value_reference),
                     "description": state.description, "causality": "local", "variability": "continuous",
                     "initial": "calculated", "nominal": _number(state.nominal)}
            if state.unit:
                attrs["unit"] = state.unit
            SubElement(variables, "Float64", attrs)
    for state in layout.states:
        SubElement(variables, "Float64", {
            "name": state.derivative_name, "valueReference": str(state.derivative_reference),
            "description": f"time derivative of {state.name}", "causality": "local",
            "variability": "continuous", "initial": "calculated", "unit": state.derivative_unit,
            "derivative": str(state.value_reference)})
    structure = SubElement(root, "ModelStructure")
    inputs = " ".join(str(s.value_reference) for s in specs if s.causality == "input")
    all_states = " ".join(str(s.value_reference) for s in layout.states)
    outputs = [s for s in specs if s.causality == "output"]
    for spec in outputs:
        if is_plant:
            state = states_by_reference.get(spec.value_reference)
            dependencies = str(state.value_reference) if state is not None else all_states
        elif model_class.feedthrough and spec.role == "output":
            dependencies = inputs
        else:
            dependencies = ""
        SubElement(structure, "Output", {"valueReference": str(spec.value_reference),
                                         "dependencies": dependencies})
    for state in layout.states:
        SubElement(structure, "ContinuousStateDerivative", {"valueReference": str(state.derivative_reference)})
    initial = [s.value_reference for s in outputs]
    initial += [s.value_reference for s in layout.states if not s.is_output]
    initial += [s.derivative_reference for s in layout.states]
    for reference in initial:
        SubElement(structure, "InitialUnknown", {"valueReference": str(reference)})
    return minidom.parseString(tostring(root, "utf-8")).toprettyxml(indent="  ", encoding="UTF-8")


# -- building --------------------------------------------------------------------------------

#: The first lines of every FMU script. Python FMUs share one module namespace per process.
#: Without robocosim installed, the packages of another robocosim FMU imported earlier (an
#: FMI 3.0 one has no FMI 2.0 slave and the other way round; its folder may be deleted since)
#: are what "cosim" and "plant_models" mean here: let this FMU's copies be found too where
#: those lack a module this FMU needs, at every level of the dotted name.
SCRIPT_PRELUDE = '''import importlib.util
import os
import sys

_here = os.path.dirname(os.path.abspath(__file__))
for _name in ("{adapter_module}", "{module}"):
    _parts = _name.split(".")
    for _depth in range(1, len(_parts)):
        try:
            _found = importlib.util.find_spec(".".join(_parts[:_depth + 1]))
        except ModuleNotFoundError:
            _found = None
        if _found is None:
            sys.modules[".".join(_parts[:_depth])].__path__.append(os.path.join(_here, *_parts[:_depth]))
'''

SCRIPT = '''"""FMU of robocosim model {name!r}: {description}"""
import ctypes
{prelude}
from cosim.adapter.fmi2 import Fmi2ModelSlave  # noqa: E402
from {module} import {cls}  # noqa: E402

# pythonfmu 0.7's loader runs this file again at every instantiation and then releases a
# reference to this module's namespace that it never took (NTNU-IHB/PythonFMU#228): the
# second instance in a process crashes. Taking one reference here each time balances it.
ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))


class {identifier}(Fmi2ModelSlave):
    model_class = {cls}
'''


def _script(template: str, model_class: type, identifier: str, adapter_module: str, **extra: str) -> str:
    prelude = SCRIPT_PRELUDE.format(adapter_module=adapter_module, module=model_class.__module__)
    return template.format(name=model_class.name, description=model_class.description, prelude=prelude,
                           module=model_class.__module__, cls=model_class.__name__, identifier=identifier, **extra)


def _stage_packages(root: Path, fmi_version: int = 2) -> list[Path]:
    """Copy the sources an FMU of ``fmi_version`` needs into ``root``: the model packages and
    the adapter (:data:`ADAPTER_MODULES`); return the folders to package."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    folders = []
    for package in (plant_models, controller_models):
        target = root / package.__name__
        shutil.copytree(Path(package.__file__).parent, target, ignore=ignore)
        folders.append(target)
    adapter = root / "cosim" / "adapter"
    adapter.mkdir(parents=True)
    shutil.copy2(cosim.__file__, root / "cosim" / "__init__.py")
    for name in ADAPTER_MODULES[fmi_version]:
        shutil.copy2(ADAPTER_DIR / name, adapter / name)
    folders.append(root / "cosim")
    return folders


def _package(built: Path, staging: Path, description: bytes, info: dict, compress_all: bool = False) -> None:
    """Write the FMU ``staging``: ``built`` with ``description`` as its modelDescription.xml
    and the build record ``info`` plus the digest of everything else."""
    with zipfile.ZipFile(built) as source, zipfile.ZipFile(staging, "w", zipfile.ZIP_DEFLATED) as out:
        for item in source.infolist():
            if item.filename not in ("modelDescription.xml", BUILD_INFO):
                out.writestr(item.filename if compress_all else item, source.read(item.filename))
        out.writestr("modelDescription.xml", description)
    info = {**info, "contents_digest": fmu_contents_digest(staging)}
    with zipfile.ZipFile(staging, "a", zipfile.ZIP_DEFLATED) as out:
        out.writestr(BUILD_INFO, json.dumps(info, indent=2))


SCRIPT3 = '''"""FMI 3.0 FMU of robocosim model {name!r}: {description}"""
{prelude}
from pythonfmu3 import Fmi3SlaveBase  # noqa: E402

from cosim.adapter.fmi3 import {adapter}  # noqa: E402
from {module} import {cls}  # noqa: E402


# pythonfmu3 finds the slave class by a regular expression that needs Fmi3SlaveBase here
class {identifier}({adapter}, Fmi3SlaveBase):
    model_class = {cls}
'''


def build_fmu(name: str, directory: Path | None = None, fmi_version: int = 2) -> Path:
    """Build the FMU (FMI ``fmi_version``, 2 or 3) of catalogue model ``name`` into
    ``directory``; return its path.

    One sequence for both versions: a script naming the model class and its slave, the model
    packages and the adapter staged beside it, the packager (pythonfmu or pythonfmu3), our
    modelDescription.xml and build record, and an atomic move into place.
    """
    _check_version(fmi_version)
    model_class = get_model(name)
    directory = Path(directory or default_fmu_dir())
    directory.mkdir(parents=True, exist_ok=True)
    identifier = model_identifier(model_class, fmi_version)
    token = "{" + str(uuid.uuid4()) + "}"
    info: dict[str, Any] = {"model": model_class.name, "class": f"{model_class.__module__}.{model_class.__name__}"}
    if fmi_version == 3:
        import pythonfmu3
        from pythonfmu3 import FmuBuilder as builder

        from plant_models.base import Plant

        adapter = "Fmi3PlantSlave" if issubclass(model_class, Plant) else "Fmi3ModelSlave"
        if adapter == "Fmi3PlantSlave":
            _check_states_are_outputs(model_class)
            try:
                fmi3_layout(model_class)
            except ValueError as error:
                raise BuildError(str(error)) from None
        script_text = _script(SCRIPT3, model_class, identifier, "cosim.adapter.fmi3", adapter=adapter)
        info.update({"fmi_version": "3.0", "interfaces": ["cs", "me"] if adapter == "Fmi3PlantSlave" else ["cs"],
                     "source_digest": fmi3_source_digest(), "robocosim": robocosim_version(),
                     "pythonfmu3": pythonfmu3.__version__})
        description, compress_all = model_description3(model_class, token), True
    else:
        builder = FmuBuilder
        script_text = _script(SCRIPT, model_class, identifier, "cosim.adapter.fmi2")
        info.update({"source_digest": source_digest(), "robocosim": robocosim_version(), "pythonfmu": pythonfmu.__version__})
        description, compress_all = model_description(model_class, token), False
    target = directory / f"{identifier}.fmu"
    saved_path = list(sys.path)
    with tempfile.TemporaryDirectory(prefix="robocosim_build_") as tmp:
        tmp_path = Path(tmp)
        script = tmp_path / "script" / f"{identifier}.py"
        script.parent.mkdir()
        script.write_text(script_text)
        folders = _stage_packages(tmp_path / "packages", fmi_version)
        try:
            built = builder.build_FMU(script, dest=tmp_path / "out", project_files=folders,
                                      needsExecutionTool="false")
        except Exception as error:
            raise BuildError(f"building {identifier}.fmu failed: {error}") from error
        finally:
            sys.path[:] = saved_path
            sys.modules.pop(identifier, None)  # the FMU must import its own script later
        staging = directory / f".{identifier}.{uuid.uuid4().hex}.tmp"
        _package(built, staging, description, info, compress_all=compress_all)
        os.replace(staging, target)
    return target


def _check_states_are_outputs(model_class: type) -> None:
    """An output named like a state is declared as that state: check that it equals it."""
    import numpy as np

    model = model_class()
    model.x = np.linspace(0.1, 0.9, len(model.x))
    model.evaluate(0.0)
    for port in model_class.states:
        if port.name in model.output:
            segment = model.state_slices[port.name]
            if not np.array_equal(model.output[port.name], model.x[segment]):
                raise BuildError(f"{model_class.name}: output {port.name} is not its state {port.name}; "
                                 "an FMI 3.0 state must have its own name")


def fmu_is_current(path: Path) -> bool:
    """Whether the FMU at ``path`` exists and was built from the current sources."""
    info = build_info(path)
    if not info:
        return False
    expected = fmi3_source_digest() if info.get("fmi_version") == "3.0" else source_digest()
    return info.get("source_digest") == expected


#: FMU files found current and unmodified in this process, by path, inode, mtime, size and
#: the source digests: a run checks its FMUs, a worker of a sweep runs thousands, and each
#: check reads and hashes the whole archive; a changed file (or source) is checked again
_BUILT: set[tuple[Any, ...]] = set()


def fmu_state(path: Path) -> str:
    """``"built"`` (current and unmodified), ``"stale"`` (built from other sources, or before
    contents were recorded), ``"modified"`` (its contents differ from what was built) or
    ``"missing"``."""
    path = Path(path)
    if not path.is_file():
        return "missing"
    stat = path.stat()
    key = (str(path.resolve()), stat.st_ino, stat.st_mtime_ns, stat.st_size, source_digest(), fmi3_source_digest())
    if key in _BUILT:
        return "built"
    state = _fmu_state(path)
    if state == "built":
        _BUILT.add(key)
    return state


def _fmu_state(path: Path) -> str:
    info = build_info(path)
    if not fmu_is_current(path) or not info.get("contents_digest"):
        return "stale"
    try:
        verify_fmu(path)
    except ConfigurationError:
        return "modified"
    return "built"


def build_fmus(names: Iterable[str] | None = None, directory: Path | None = None,
               force: bool = True, progress: bool = False, fmi_version: int = 2) -> list[Path]:
    """Build FMUs (FMI ``fmi_version``) of ``names`` (default: the whole catalogue).

    With ``force=False`` only missing or stale FMUs are rebuilt; one whose contents were
    changed after it was built is refused (:func:`verify_fmu`), not silently replaced.
    """
    _check_version(fmi_version)
    names = list(names) if names is not None else list(models())
    paths = []
    iterator = names
    if progress:
        from tqdm import tqdm

        iterator = tqdm(names, desc="building FMUs", unit="fmu", delay=1.0, leave=False)
    for name in iterator:
        path = fmu_path(name, directory, fmi_version)
        state = "stale" if force else fmu_state(path)
        if state == "modified":  # an FMU is code: never run one that changed after its build
            verify_fmu(path)
        if state != "built":
            path = build_fmu(name, directory, fmi_version)
        paths.append(path)
    return paths


def ensure_fmus(names: Iterable[str], directory: Path | None = None,
                progress: bool = False, fmi_version: int = 2) -> dict[str, Path]:
    """Paths of the FMUs (FMI ``fmi_version``) of ``names``, building those that are
    missing or stale."""
    names = list(dict.fromkeys(names))
    paths = build_fmus(names, directory, force=False, progress=progress, fmi_version=fmi_version)
    return dict(zip(names, paths))
