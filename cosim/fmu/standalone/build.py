"""Build standalone (C) FMUs of catalogue models: trace, generate C, compile with Zig, package.

``robocosim_<model>_c.fmu`` (FMI 2.0 co-simulation) holds

* ``modelDescription.xml``: the Python FMU's, written by :func:`cosim.fmu.build.model_description`
  (same variables, value references, units, start values, ModelStructure), with this FMU's
  model identifier, generation tool and ``<SourceFiles>``;
* ``binaries/<platform>/robocosim_<model>_c.{so,dll,dylib}`` for each platform asked for,
  compiled on this machine by Zig from PyPI (``python -m ziglang cc -target ...``);
* ``sources/``: the one translation unit to compile, the CasADi code it includes and the
  generic runtime, so that a tool on another platform builds it (fmpy's source build does);
* ``resources/robocosim_build.json``: the build record with the digests of the sources it was
  generated from and of its own contents (:func:`cosim.fmu.build.verify_fmu` checks the latter).

The binaries need nothing but the C runtime and libm: no Python, no numpy.
"""
from __future__ import annotations

import concurrent.futures
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from xml.dom import minidom
from xml.etree import ElementTree

from cosim.core.catalog import get_model, models
from cosim.core.errors import BuildError, ConfigurationError
from cosim.core.text import robocosim_version
from cosim.fmu import build as export
from cosim.fmu.standalone import codegen

__all__ = [
    "DEFAULT_PLATFORMS",
    "PLATFORMS",
    "STANDALONE_MODELS",
    "STANDALONE_SUFFIX",
    "Platform",
    "build_standalone_fmu",
    "build_standalone_fmus",
    "compile_binary",
    "ensure_standalone_fmus",
    "host_platform",
    "standalone_fmu_path",
    "standalone_fmu_state",
    "standalone_identifier",
    "standalone_model_description",
    "standalone_source_digest",
    "standalone_state",
    "zig_version",
]

STANDALONE_SUFFIX = "_c"

#: the catalogue models whose code traces and whose kind the runtime runs (so far); the
#: others fail to build with one line naming the model and what does not trace
STANDALONE_MODELS = ("scara", "joint_reference_3", "scara_computed_torque", "joint_reference_3r",
                     "joint_reference_6", "mass_spring_damper_1", "mass_spring_damper_3", "scara_pid",
                     "square_pulse_3", "square_pulse_3r", "square_pulse_6", "revolute", "revolute_dc")


@dataclass(frozen=True)
class Platform:
    """One FMI platform: its folder name in ``binaries/``, Zig's target and the file suffix."""

    fmi2_name: str
    fmi3_name: str
    zig_target: str
    suffix: str


PLATFORMS: dict[str, Platform] = {p.fmi2_name if p.fmi2_name else p.fmi3_name: p for p in (
    Platform("linux64", "x86_64-linux", "x86_64-linux-gnu.2.17", ".so"),
    Platform("win64", "x86_64-windows", "x86_64-windows-gnu", ".dll"),
    Platform("darwin64", "x86_64-darwin", "x86_64-macos", ".dylib"),
    Platform("", "aarch64-linux", "aarch64-linux-gnu.2.17", ".so"),
    Platform("", "aarch64-darwin", "aarch64-macos", ".dylib"),
)}
"""By FMI 2.0 platform name (FMI 3.0 tuple where FMI 2.0 names none)."""

#: what an FMI 2.0 FMU carries unless told otherwise: every platform FMI 2.0 names
DEFAULT_PLATFORMS = ("linux64", "win64", "darwin64")

#: the C compiler's flags: no fused multiply-add, so the arithmetic is the Python code's
#: operation by operation; only the FMI functions visible
COMPILE_FLAGS = ("-shared", "-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math", "-fvisibility=hidden")


def standalone_identifier(model_class: type, fmi_version: int = 2) -> str:
    """FMI model identifier of the standalone FMU of ``model_class`` (``robocosim_scara_c``)."""
    if fmi_version != 2:
        raise ConfigurationError("standalone FMUs are FMI 2.0 only so far (FMI 3.0: not yet)")
    return export.model_identifier(model_class) + STANDALONE_SUFFIX


def standalone_fmu_path(name: str, directory: Path | None = None, fmi_version: int = 2) -> Path:
    """Path of the standalone FMU of catalogue model ``name`` in ``directory``."""
    directory = Path(directory or export.default_fmu_dir())
    return directory / f"{standalone_identifier(get_model(name), fmi_version)}.fmu"


@cache
def zig_version() -> str:
    """The version of the Zig compiler from PyPI (``ziglang``)."""
    try:
        done = subprocess.run([sys.executable, "-m", "ziglang", "version"], capture_output=True, text=True,
                              check=True)
    except (OSError, subprocess.CalledProcessError) as error:
        raise BuildError("the Zig compiler is missing: pip install 'robocosim[standalone]' "
                         f"(ziglang from PyPI) ({error})") from None
    return done.stdout.strip()


def _casadi_version() -> str:
    try:
        import casadi
    except ImportError:
        raise BuildError("CasADi is missing: pip install 'robocosim[standalone]'") from None
    return casadi.__version__


def _generator_files() -> list[tuple[str, Path]]:
    here = Path(__file__).parent
    files = [(f"cosim/fmu/standalone/{p.name}", p) for p in sorted(here.glob("*.py"))]
    files += [(f"cosim/fmu/standalone/runtime/{name}", codegen.RUNTIME_DIR / name) for name in codegen.RUNTIME_FILES]
    files.append(("cosim/fmu/build.py", Path(export.__file__)))  # the model description's writer
    return files


@cache
def standalone_source_digest() -> str:
    """SHA-256 over what a standalone FMU is generated from: the model sources, the variable
    layout, the generator and its C runtime, and the CasADi and Zig versions."""
    digest = hashlib.sha256(f"casadi {_casadi_version()}\nzig {zig_version()}\n".encode())
    for name, path in export._source_files(2) + _generator_files():
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def standalone_model_description(model_class: type, guid: str, source_files: list[str]) -> bytes:
    """modelDescription.xml of the standalone FMU: the Python FMU's
    (:func:`cosim.fmu.build.model_description`) with this FMU's identifier, generation tool and
    ``<SourceFiles>``."""
    root = ElementTree.fromstring(export.model_description(model_class, guid))
    root.set("generationTool", f"robocosim {robocosim_version()} (standalone C: CasADi {_casadi_version()}, "
                               f"Zig {zig_version()})")
    co_simulation = root.find("CoSimulation")
    co_simulation.set("modelIdentifier", standalone_identifier(model_class))
    files = ElementTree.SubElement(co_simulation, "SourceFiles")
    for name in source_files:
        ElementTree.SubElement(files, "File", {"name": name})
    text = ElementTree.tostring(root, "utf-8")
    pretty = minidom.parseString(text).toprettyxml(indent="  ", encoding="UTF-8")
    return b"\n".join(line for line in pretty.splitlines() if line.strip()) + b"\n"


def compile_binary(sources: Path, main_file: str, platform: str, output: Path) -> Path:
    """Compile ``sources/main_file`` into the shared library ``output`` for ``platform``
    (a key of :data:`PLATFORMS`) with Zig; return ``output``.

    The first build for a target fills Zig's cache (about 2 min); later ones take a second.
    """
    try:
        target = PLATFORMS[platform]
    except KeyError:
        raise ConfigurationError(f"unknown platform {platform!r}; valid: {', '.join(PLATFORMS)}") from None
    output.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="robocosim_zig_") as tmp:
        built = Path(tmp) / output.name  # Zig writes .lib/.pdb beside a DLL: keep only the library
        command = [sys.executable, "-m", "ziglang", "cc", "-target", target.zig_target, *COMPILE_FLAGS,
                   "-I", str(sources), "-o", str(built), str(sources / main_file)]
        if target.suffix == ".so":
            command[6:6] = ["-fPIC"]
            command.append("-lm")
        elif target.suffix == ".dylib":  # not the temporary path as the library's own name
            command.append(f"-Wl,-install_name,@rpath/{output.name}")
        done = subprocess.run(command, check=False, capture_output=True, text=True)
        if done.returncode != 0:
            raise BuildError(f"compiling {main_file} for {platform} ({target.zig_target}) failed:\n"
                             f"{done.stderr.strip()[-4000:]}")
        shutil.copy2(built, output)
    return output


def build_standalone_fmu(name: str, directory: Path | None = None, fmi_version: int = 2,
                         platforms: Iterable[str] = DEFAULT_PLATFORMS) -> Path:
    """Build the standalone FMU of catalogue model ``name`` into ``directory``; return its path.

    Parameters
    ----------
    name : str
        Catalogue model name (``"scara"``).
    directory : Path, optional
        Where FMUs go (default: :func:`cosim.fmu.build.default_fmu_dir`).
    fmi_version : int
        2 (FMI 3.0 standalone FMUs are not built yet).
    platforms : iterable of str
        Keys of :data:`PLATFORMS` to compile binaries for (default: every FMI 2.0 platform).

    Raises
    ------
    BuildError
        The model's code does not trace, or a compilation failed.
    """
    model_class = get_model(name)
    identifier = standalone_identifier(model_class, fmi_version)
    platforms = list(dict.fromkeys(platforms))
    for platform in platforms:
        if platform not in PLATFORMS or not PLATFORMS[platform].fmi2_name:
            raise ConfigurationError(f"{platform!r} is not an FMI 2.0 platform; valid: "
                                     + ", ".join(p for p in PLATFORMS if PLATFORMS[p].fmi2_name))
    directory = Path(directory or export.default_fmu_dir())
    directory.mkdir(parents=True, exist_ok=True)
    target = directory / f"{identifier}.fmu"
    guid = "{" + str(uuid.uuid4()) + "}"
    traced = codegen.trace_model(model_class)
    with tempfile.TemporaryDirectory(prefix="robocosim_standalone_") as tmp:
        root = Path(tmp) / "fmu"
        sources = root / "sources"
        main_files = codegen.write_sources(traced, identifier, guid, sources)
        with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
            jobs = [pool.submit(compile_binary, sources, main_files[0], platform,
                                root / "binaries" / platform / f"{identifier}{PLATFORMS[platform].suffix}")
                    for platform in platforms]
            for job in jobs:
                job.result()
        built = Path(tmp) / "built.fmu"
        with zipfile.ZipFile(built, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    archive.write(path, path.relative_to(root).as_posix())
        info = {"model": model_class.name, "class": f"{model_class.__module__}.{model_class.__name__}",
                "kind": "standalone", "fmi_version": "2.0", "interfaces": ["cs"],
                "platforms": platforms, "source_digest": standalone_source_digest(),
                "robocosim": robocosim_version(), "casadi": _casadi_version(), "zig": zig_version()}
        staging = directory / f".{identifier}.{uuid.uuid4().hex}.tmp"
        export._package(built, staging, standalone_model_description(model_class, guid, main_files), info)
        os.replace(staging, target)
    return target


def standalone_fmu_state(path: Path) -> str:
    """``"built"``, ``"stale"`` (generated from other sources), ``"modified"`` (its contents
    differ from what was built) or ``"missing"``, as :func:`cosim.fmu.build.fmu_state` for Python FMUs."""
    path = Path(path)
    if not path.is_file():
        return "missing"
    info = export.build_info(path)
    if info.get("kind") != "standalone" or info.get("source_digest") != standalone_source_digest():
        return "stale"
    try:
        export.verify_fmu(path)
    except ConfigurationError:
        return "modified"
    return "built"


def standalone_state(name: str, directory: Path | None = None) -> str:
    """What ``robocosim list`` says of the standalone FMU of catalogue model ``name``: its
    :func:`standalone_fmu_state`, ``"n/a"`` for a model that does not generate yet, or
    ``"unavailable"`` where robocosim[standalone] (CasADi, Zig) is not installed."""
    if name not in STANDALONE_MODELS:
        return "n/a"
    try:
        return standalone_fmu_state(standalone_fmu_path(name, directory))
    except BuildError:
        return "unavailable"


def build_standalone_fmus(names: Iterable[str] | None = None, directory: Path | None = None,
                          fmi_version: int = 2, platforms: Iterable[str] = DEFAULT_PLATFORMS,
                          force: bool = True) -> list[Path]:
    """Build the standalone FMUs of ``names`` (default: every catalogue model that generates).

    With ``force=False`` only missing or stale FMUs are rebuilt; one whose contents changed
    after its build is refused (:func:`cosim.fmu.build.verify_fmu`).
    """
    names = list(names) if names is not None else list(models())
    platforms = list(platforms)
    paths = []
    for name in names:
        path = standalone_fmu_path(name, directory, fmi_version)
        state = "stale" if force else standalone_fmu_state(path)
        if state == "modified":
            export.verify_fmu(path)
        if state != "built":
            path = build_standalone_fmu(name, directory, fmi_version, platforms)
        paths.append(path)
    return paths


def host_platform() -> str:
    """The FMI 2.0 platform of this machine (``linux64``, ``win64`` or ``darwin64``)."""
    import platform as _platform

    machine = _platform.machine().lower()
    system = sys.platform
    if machine in ("x86_64", "amd64"):
        if system.startswith("linux"):
            return "linux64"
        if system.startswith("win"):
            return "win64"
        if system == "darwin":
            return "darwin64"
    raise ConfigurationError(f"standalone FMUs cannot run on this machine ({system}, {machine}) yet: "
                             f"the FMI 2.0 platforms are {', '.join(DEFAULT_PLATFORMS)}")


def ensure_standalone_fmus(names: Iterable[str], directory: Path | None = None,
                           every_platform: bool = False) -> dict[str, Path]:
    """The standalone FMU of each catalogue model in ``names`` (name -> path) in ``directory``,
    built where missing, stale or without this machine's binary (``every_platform``: without
    the binary of every FMI 2.0 platform, :data:`DEFAULT_PLATFORMS`); one whose contents
    changed after its build is refused (:func:`cosim.fmu.build.verify_fmu`)."""
    directory = Path(directory or export.default_fmu_dir())
    wanted = list(DEFAULT_PLATFORMS) if every_platform else [host_platform()]
    paths = {}
    for name in sorted(set(names)):
        path = standalone_fmu_path(name, directory)
        state = standalone_fmu_state(path)
        if state == "modified":
            export.verify_fmu(path)
        if state != "built" or not set(wanted) <= set(export.build_info(path).get("platforms", [])):
            build_standalone_fmu(name, directory, platforms=wanted)
        paths[name] = path
    return paths
