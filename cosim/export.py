"""Build FMI 2.0 and FMI 3.0 FMUs of catalogue models with pythonfmu and pythonfmu3.

There is no per-model FMI code: each FMU is a short generated script (a subclass of the
generic adapter naming the model class) plus copies of ``plant_models``,
``controller_models`` and the adapter, packaged by pythonfmu's (FMI 2.0) or pythonfmu3's
(FMI 3.0) ``FmuBuilder``. The modelDescription.xml is then replaced by one written here
from the model's declarations, because the packagers' own have no units, no
ModelStructure dependencies and no InitialUnknowns (fmpy's ``validate_fmu`` rejects them).

FMI 2.0 (the default): ``robocosim_<model>.fmu``, co-simulation, adapter
:mod:`cosim.fmu_slave`. FMI 3.0 (``fmi_version=3``): ``robocosim_<model>_fmi3.fmu`` (also
its model identifier), co-simulation for every model and model exchange for plants,
adapter :mod:`cosim.fmi3_slave`, same variable names and value references as the FMI 2.0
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

import controller_models
import plant_models
import pythonfmu
from pythonfmu import FmuBuilder

import cosim
from cosim import fmu_slave
from cosim.catalog import get_model, models
from cosim.errors import BuildError, ConfigurationError
from cosim.fmu_slave import VariableSpec, variable_layout
from cosim.units import UnitError, parse_unit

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


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("robocosim")
    except PackageNotFoundError:
        return "0+unknown"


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


def _source_files() -> list[tuple[str, Path]]:
    files: list[tuple[str, Path]] = []
    for package in (plant_models, controller_models):
        root = Path(package.__file__).parent
        for path in sorted(root.rglob("*.py")):
            files.append((f"{package.__name__}/{path.relative_to(root).as_posix()}", path))
    files.append(("cosim/fmu_slave.py", Path(fmu_slave.__file__)))
    return files


@cache
def source_digest() -> str:
    """SHA-256 over the model sources, the adapter and the pythonfmu version."""
    digest = hashlib.sha256(f"pythonfmu {pythonfmu.__version__}\n".encode())
    for name, path in _source_files():
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _fmi3_source_files() -> list[tuple[str, Path]]:
    from cosim import fmi3_slave

    return _source_files() + [("cosim/fmi3_slave.py", Path(fmi3_slave.__file__))]


@cache
def fmi3_source_digest() -> str:
    """SHA-256 over what an FMI 3.0 FMU is built from: the model sources, both adapters
    (the FMI 3.0 one reuses the FMI 2.0 variable layout) and the packagers' versions."""
    import pythonfmu3

    digest = hashlib.sha256(f"pythonfmu3 {pythonfmu3.__version__}\npythonfmu {pythonfmu.__version__}\n".encode())
    for name, path in _fmi3_source_files():
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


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
        "version": _version(),
        "generationTool": f"robocosim {_version()} (pythonfmu {pythonfmu.__version__})",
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
    for name, text in fmu_slave.ModelSlave.log_categories.items():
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
    from cosim import fmi3_slave
    from cosim.fmi3_slave import FMI3_TYPES, fmi3_layout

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
        "version": _version(),
        "generationTool": f"robocosim {_version()} (pythonfmu3 {pythonfmu3.__version__})",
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
    for name, text in fmi3_slave.ModelSlave.log_categories.items():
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

SCRIPT = '''"""FMU of robocosim model {name!r}: {description}"""
import ctypes

from cosim.fmu_slave import ModelSlave
from {module} import {cls}

# pythonfmu 0.7's loader runs this file again at every instantiation and then releases a
# reference to this module's namespace that it never took (NTNU-IHB/PythonFMU#228): the
# second instance in a process crashes. Taking one reference here each time balances it.
ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))


class {identifier}(ModelSlave):
    model_class = {cls}
'''


def _stage_packages(root: Path) -> list[Path]:
    """Copy the sources an FMU needs into ``root``; return the folders to package."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    folders = []
    for package in (plant_models, controller_models):
        target = root / package.__name__
        shutil.copytree(Path(package.__file__).parent, target, ignore=ignore)
        folders.append(target)
    adapter = root / "cosim"
    adapter.mkdir()
    (adapter / "__init__.py").write_text('"""The part of robocosim that an FMU needs: its FMI adapter."""\n')
    shutil.copy2(fmu_slave.__file__, adapter / "fmu_slave.py")
    folders.append(adapter)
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


def build_fmu(name: str, directory: Path | None = None, fmi_version: int = 2) -> Path:
    """Build the FMU (FMI ``fmi_version``, 2 or 3) of catalogue model ``name`` into
    ``directory``; return its path."""
    _check_version(fmi_version)
    model_class = get_model(name)
    directory = Path(directory or default_fmu_dir())
    directory.mkdir(parents=True, exist_ok=True)
    if fmi_version == 3:
        return _build_fmu3(model_class, directory)
    identifier = model_identifier(model_class)
    target = directory / f"{identifier}.fmu"
    saved_path = list(sys.path)
    with tempfile.TemporaryDirectory(prefix="robocosim_build_") as tmp:
        tmp_path = Path(tmp)
        script = tmp_path / "script" / f"{identifier}.py"
        script.parent.mkdir()
        script.write_text(SCRIPT.format(name=model_class.name, description=model_class.description,
                                        module=model_class.__module__, cls=model_class.__name__,
                                        identifier=identifier))
        folders = _stage_packages(tmp_path / "packages")
        try:
            built = FmuBuilder.build_FMU(script, dest=tmp_path / "out", project_files=folders,
                                         needsExecutionTool="false")
        except Exception as error:
            raise BuildError(f"building {identifier}.fmu failed: {error}") from error
        finally:
            sys.path[:] = saved_path
            sys.modules.pop(identifier, None)  # the FMU must import its own script later
        staging = directory / f".{identifier}.{uuid.uuid4().hex}.tmp"
        guid = "{" + str(uuid.uuid4()) + "}"
        info = {"model": model_class.name, "class": f"{model_class.__module__}.{model_class.__name__}",
                "source_digest": source_digest(), "robocosim": _version(),
                "pythonfmu": pythonfmu.__version__}
        _package(built, staging, model_description(model_class, guid), info)
        os.replace(staging, target)
    return target


# -- FMI 3.0 -----------------------------------------------------------------------------------

SCRIPT3 = '''"""FMI 3.0 FMU of robocosim model {name!r}: {description}"""
import importlib.util
import os
import sys

# Python FMUs share one module namespace per process. Without robocosim installed, the
# packages of another robocosim FMU imported earlier (an FMI 2.0 one has no FMI 3.0
# adapter; its folder may be deleted since) are what "cosim" and "plant_models" mean here:
# let this FMU's copies be found too where those lack a module this FMU needs.
_here = os.path.dirname(os.path.abspath(__file__))
for _name in ("cosim.fmi3_slave", "{module}"):
    if importlib.util.find_spec(_name) is None:
        _package = _name.split(".")[0]
        sys.modules[_package].__path__.append(os.path.join(_here, _package))

from pythonfmu3 import Fmi3SlaveBase  # noqa: E402

from cosim.fmi3_slave import {adapter}  # noqa: E402
from {module} import {cls}  # noqa: E402


# pythonfmu3 finds the slave class by a regular expression that needs Fmi3SlaveBase here
class {identifier}({adapter}, Fmi3SlaveBase):
    model_class = {cls}
'''


def _stage_packages3(root: Path) -> list[Path]:
    """The FMI 2.0 staging plus the FMI 3.0 adapter, and pythonfmu's Python files (the
    adapter takes the variable layout from cosim.fmu_slave, which imports pythonfmu)."""
    from cosim import fmi3_slave

    folders = _stage_packages(root)
    shutil.copy2(fmi3_slave.__file__, root / "cosim" / "fmi3_slave.py")
    target = root / "pythonfmu"
    target.mkdir()
    for source in Path(pythonfmu.__file__).parent.glob("*.py"):
        shutil.copy2(source, target / source.name)
    return folders + [target]


def _build_fmu3(model_class: type, directory: Path) -> Path:
    import pythonfmu3
    from pythonfmu3 import FmuBuilder as Fmu3Builder

    from cosim.fmi3_slave import fmi3_layout
    from plant_models.base import Plant

    identifier = model_identifier(model_class, 3)
    target = directory / f"{identifier}.fmu"
    adapter = "PlantSlave" if issubclass(model_class, Plant) else "ModelSlave"
    if adapter == "PlantSlave":
        _check_states_are_outputs(model_class)
        try:
            fmi3_layout(model_class)
        except ValueError as error:
            raise BuildError(str(error)) from None
    saved_path = list(sys.path)
    with tempfile.TemporaryDirectory(prefix="robocosim_build3_") as tmp:
        tmp_path = Path(tmp)
        script = tmp_path / "script" / f"{identifier}.py"
        script.parent.mkdir()
        script.write_text(SCRIPT3.format(name=model_class.name, description=model_class.description,
                                         module=model_class.__module__, cls=model_class.__name__,
                                         identifier=identifier, adapter=adapter))
        folders = _stage_packages3(tmp_path / "packages")
        try:
            built = Fmu3Builder.build_FMU(script, dest=tmp_path / "out", project_files=folders,
                                          needsExecutionTool="false")
        except Exception as error:
            raise BuildError(f"building {identifier}.fmu failed: {error}") from error
        finally:
            sys.path[:] = saved_path
            sys.modules.pop(identifier, None)
        staging = directory / f".{identifier}.{uuid.uuid4().hex}.tmp"
        token = "{" + str(uuid.uuid4()) + "}"
        info = {"model": model_class.name, "class": f"{model_class.__module__}.{model_class.__name__}",
                "fmi_version": "3.0", "interfaces": ["cs", "me"] if adapter == "PlantSlave" else ["cs"],
                "source_digest": fmi3_source_digest(), "robocosim": _version(),
                "pythonfmu3": pythonfmu3.__version__, "pythonfmu": pythonfmu.__version__}
        _package(built, staging, model_description3(model_class, token), info, compress_all=True)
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
