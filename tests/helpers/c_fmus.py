"""robocosim's C test FMUs: compiled and packaged in the tests, for FMI 2.0 and 3.0 alike.

Each model is one version-neutral C file in ``tests/engine/fmus/`` (``model.h`` says what it
defines); ``fmi2_shell.c`` or ``fmi3_shell.c`` (+ ``fmi3_stubs.c``) turn it into an FMI
model-exchange FMU (FMI 2.0: co-simulation too for the stateless models that ask for it), compiled against the FMI headers fmpy ships (``fmpy/c-code``) with gcc,
or ``python -m ziglang cc`` where there is no gcc. The variables are listed here, once, and
written into either version's modelDescription.xml.

:func:`c_fmu` builds an FMU once per process (cached in a temporary folder removed at exit).
"""
from __future__ import annotations

import atexit
import functools
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

SOURCES = Path(__file__).resolve().parent.parent / "engine" / "fmus"

__all__ = ["MODELS", "Variable", "c_fmu", "compiler"]


@dataclass(frozen=True)
class Variable:
    """One scalar variable of a test FMU (FMI 2.0 type names; ``fmi3_type`` overrides for 3.0)."""

    name: str
    vr: int
    type: str = "Real"
    causality: str = "local"
    variability: str = "continuous"
    start: object = None
    initial: str | None = None
    derivative_of: int | None = None  # value reference of the state this is the derivative of
    fmi3_type: str | None = None
    declared_type: str | None = None  # an Enumeration's type (ModelSpec.enumerations)
    depends_on: int | None = None  # an output's one input (value reference); default none
    dimensions: tuple = ()  # FMI 3.0 arrays: sizes (int) or structural parameters' value references ("vr")
    dependencies: str | None = None  # an output's dependencies as written (overrides depends_on)


def _ball() -> list[Variable]:
    return [
        Variable("h", 1, causality="output", initial="calculated"),
        Variable("der(h)", 2, derivative_of=1),
        Variable("v", 3, causality="output", initial="calculated"),
        Variable("der(v)", 4, derivative_of=3),
        Variable("g", 5, causality="parameter", variability="fixed", start=9.81),
        Variable("e", 6, causality="parameter", variability="tunable", start=0.7),
        Variable("v_min", 7, causality="parameter", variability="fixed", start=0.1),
        Variable("h0", 8, causality="parameter", variability="fixed", start=1.0),
        Variable("t_impact", 9, causality="output", variability="discrete", initial="exact", start=0.0),
        Variable("bounces", 10, "Integer", "output", "discrete", initial="exact", start=0, fmi3_type="Int32"),
        Variable("resting", 11, "Boolean", "output", "discrete", initial="exact", start=False),
        # the shells count fmiXCompletedIntegratorStep calls in slot 127 (model.h: COMPLETED_STEPS)
        Variable("completed_steps", 127, "Integer", "output", "discrete", initial="exact", start=0,
                 fmi3_type="Int32"),
    ]


def _stair() -> list[Variable]:
    return [
        Variable("x", 1, causality="output", initial="exact", start=0.0),
        Variable("der(x)", 2, derivative_of=1),
        Variable("y", 3, causality="output", variability="discrete", initial="exact", start=0.0),
        Variable("period", 4, causality="parameter", variability="fixed", start=0.25),
        Variable("steps", 5, "Integer", "output", "discrete", initial="exact", start=0, fmi3_type="Int32"),
    ]


def _two_indicators() -> list[Variable]:
    return [
        Variable("p", 1, causality="output", initial="exact", start=0.0),
        Variable("der(p)", 2, derivative_of=1),
        Variable("s", 3, causality="output", initial="exact", start=0.0),
        Variable("der(s)", 4, derivative_of=3),
        Variable("q", 5, causality="output", initial="exact", start=0.0),
        Variable("der(q)", 6, derivative_of=5),
        Variable("a", 7, causality="parameter", variability="fixed", start=0.5),
        Variable("b", 8, causality="parameter", variability="fixed", start=1.7),
        Variable("t_rise", 9, causality="output", variability="discrete", initial="exact", start=-1.0),
        Variable("t_fall", 10, causality="output", variability="discrete", initial="exact", start=-1.0),
        Variable("rate", 11, causality="output", variability="discrete", initial="exact", start=0.0),
        Variable("events", 12, "Integer", "output", "discrete", initial="exact", start=0, fmi3_type="Int32"),
        Variable("z1", 13),
        Variable("z2", 14),
    ]


def _feedthrough() -> list[Variable]:
    def pair(vr, name, kind, fmi3_type=None, start=0, declared=None, variability="discrete"):
        return [Variable(f"u_{name}", vr, kind, "input", variability, start=start, fmi3_type=fmi3_type,
                         declared_type=declared),
                Variable(f"y_{name}", vr + 1, kind, "output", variability, fmi3_type=fmi3_type,
                         declared_type=declared, depends_on=vr)]
    return [
        *pair(1, "real", "Real", start=0.0, variability="continuous"),
        *pair(3, "f32", "Real", "Float32", start=0.0, variability="continuous"),
        *pair(5, "int", "Integer", "Int32"),
        *pair(7, "i8", "Integer", "Int8"),
        *pair(9, "u16", "Integer", "UInt16"),
        *pair(11, "i64", "Integer", "Int64"),
        *pair(13, "bool", "Boolean", start=False),
        *pair(15, "mode", "Enumeration", start=1, declared="Mode"),
        *pair(17, "text", "String", start="world"),
        Variable("updates", 19, "Integer", "output", "discrete", fmi3_type="Int32"),
        Variable("offset", 20, "Integer", "parameter", "fixed", start=1, fmi3_type="Int32"),
        Variable("invert", 21, "Boolean", "parameter", "fixed", start=True),
        Variable("label", 22, "String", "parameter", "fixed", start="hello"),
    ]


def _state_space() -> list[Variable]:
    n = ("25",)
    return [
        Variable("x", 1, causality="output", initial="exact", start="0 0", dimensions=n),
        Variable("der(x)", 3, derivative_of=1, dimensions=n),
        Variable("A", 5, causality="parameter", variability="tunable", start="-1 0 0 -1", dimensions=(2, 2)),
        Variable("B", 9, causality="parameter", variability="tunable", start="1 0 0 1", dimensions=(2, 2)),
        Variable("C", 13, causality="parameter", variability="tunable", start="1 0 0 1", dimensions=(2, 2)),
        Variable("D", 17, causality="parameter", variability="tunable", start="0 0 0 0", dimensions=(2, 2)),
        Variable("u", 21, causality="input", start="1 2", dimensions=n),
        Variable("y", 23, causality="output", dimensions=n, dependencies="1 21"),
        Variable("n", 25, "Integer", "structuralParameter", "fixed", start=2, fmi3_type="UInt64"),
    ]


@dataclass(frozen=True)
class ModelSpec:
    """A test model: its C file, variables and event indicators (value references of the
    variables that hold them, FMI 3.0 lists them), and its enumeration types
    (name -> item names, values from 1)."""

    source: str
    variables: tuple[Variable, ...]
    indicators: tuple[int, ...] = ()
    enumerations: tuple[tuple[str, tuple[str, ...]], ...] = ()
    fmi_versions: tuple[int, ...] = (2, 3)
    fmi2_interfaces: tuple[str, ...] = ("me",)  # "cs" too: a stateless model's fmi2DoStep moves the time
    fmi3_interfaces: tuple[str, ...] = ("me",)  # likewise for fmi3DoStep


def _gain() -> list[Variable]:
    return [
        Variable("K", 1, causality="parameter", variability="tunable", start="1 0 0 1", dimensions=(2, 2)),
        Variable("u", 5, causality="input", start="1 -2", dimensions=(2,)),
        Variable("y", 7, causality="output", dimensions=(2,), dependencies="5"),
        Variable("n_in", 9, "Integer", "input", "discrete", start="3 -4", fmi3_type="Int32", dimensions=(2,)),
        Variable("n_out", 11, "Integer", "output", "discrete", fmi3_type="Int32", dimensions=(2,),
                 dependencies="9"),
        Variable("positive", 13, "Boolean", "output", "discrete", dimensions=(2,), dependencies="5"),
    ]


def _ticker() -> list[Variable]:
    return [
        Variable("count", 1, "Integer", "output", "discrete"),
        Variable("odd", 2, "Boolean", "output", "discrete"),
        Variable("level", 3, "Real", "output", "continuous"),
        Variable("mode", 4, "Enumeration", "output", "discrete", declared_type="Mode"),
        Variable("label", 5, "String", "output", "discrete"),
        Variable("period", 6, "Real", "parameter", "fixed", start=0.1),
    ]


MODELS: dict[str, ModelSpec] = {
    "bouncing_ball": ModelSpec("bouncing_ball.c", tuple(_ball()), indicators=(1,)),
    "stair": ModelSpec("stair.c", tuple(_stair())),
    "two_indicators": ModelSpec("two_indicators.c", tuple(_two_indicators()), indicators=(13, 14)),
    "feedthrough": ModelSpec("feedthrough.c", tuple(_feedthrough()),
                             enumerations=(("Mode", ("off", "slow", "fast")),), fmi2_interfaces=("me", "cs")),
    "gain": ModelSpec("gain.c", tuple(_gain()), fmi_versions=(3,), fmi3_interfaces=("cs",)),
    "ticker": ModelSpec("ticker.c", tuple(_ticker()), enumerations=(("Mode", ("off", "slow", "fast")),),
                        fmi_versions=(2,), fmi2_interfaces=("cs",)),
    "state_space": ModelSpec("state_space.c", tuple(_state_space()), fmi_versions=(3,)),
}


def _start_text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def _fmi2_description(name: str, spec: ModelSpec) -> str:
    index = {v.vr: k + 1 for k, v in enumerate(spec.variables)}
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{{robocosim-test-{name}}}" '
        f'generationTool="robocosim tests (C)" numberOfEventIndicators="{len(spec.indicators)}">',
    ]
    if "me" in spec.fmi2_interfaces:
        lines.append(f'  <ModelExchange modelIdentifier="{name}"/>')
    if "cs" in spec.fmi2_interfaces:
        lines.append(f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"/>')
    if spec.enumerations:
        lines.append("  <TypeDefinitions>")
        for type_name, items in spec.enumerations:
            lines.append(f'    <SimpleType name="{type_name}"><Enumeration>')
            lines += [f'      <Item name="{item}" value="{k + 1}"/>' for k, item in enumerate(items)]
            lines.append("    </Enumeration></SimpleType>")
        lines.append("  </TypeDefinitions>")
    lines.append("  <ModelVariables>")
    for v in spec.variables:
        attributes = f'name={quoteattr(v.name)} valueReference="{v.vr}" causality="{v.causality}" variability="{v.variability}"'
        if v.initial:
            attributes += f' initial="{v.initial}"'
        element = f"<{v.type}"
        if v.declared_type:
            element += f' declaredType="{v.declared_type}"'
        if v.start is not None:
            element += f' start="{_start_text(v.start)}"'
        if v.derivative_of is not None:
            element += f' derivative="{index[v.derivative_of]}"'
        lines.append(f"    <ScalarVariable {attributes}>{element}/></ScalarVariable>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    outputs = [v for v in spec.variables if v.causality == "output"]
    if outputs:
        lines.append("    <Outputs>")
        lines += [f'      <Unknown index="{index[v.vr]}" dependencies="{index.get(v.depends_on, "")}"/>'
                  for v in outputs]
        lines.append("    </Outputs>")
    derivatives = [v for v in spec.variables if v.derivative_of is not None]
    if derivatives:
        lines.append("    <Derivatives>")
        lines += [f'      <Unknown index="{index[v.vr]}"/>' for v in derivatives]
        lines.append("    </Derivatives>")
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _fmi3_description(name: str, spec: ModelSpec) -> str:
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="3.0" modelName="{name}" instantiationToken="{{robocosim-test-{name}}}" '
        'generationTool="robocosim tests (C)">',
    ]
    if "me" in spec.fmi3_interfaces:
        lines.append(f'  <ModelExchange modelIdentifier="{name}" needsCompletedIntegratorStep="true"/>')
    if "cs" in spec.fmi3_interfaces:
        lines.append(f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"/>')
    if spec.enumerations:
        lines.append("  <TypeDefinitions>")
        for type_name, items in spec.enumerations:
            lines.append(f'    <EnumerationType name="{type_name}">')
            lines += [f'      <Item name="{item}" value="{k + 1}"/>' for k, item in enumerate(items)]
            lines.append("    </EnumerationType>")
        lines.append("  </TypeDefinitions>")
    lines += [
        "  <ModelVariables>",
        '    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>',
    ]
    for v in spec.variables:
        kind = v.fmi3_type or {"Real": "Float64"}.get(v.type, v.type)
        attributes = f'name={quoteattr(v.name)} valueReference="{v.vr}" causality="{v.causality}" variability="{v.variability}"'
        if v.declared_type:
            attributes += f' declaredType="{v.declared_type}"'
        if v.initial:
            attributes += f' initial="{v.initial}"'
        if v.start is not None and kind != "String":
            attributes += f' start="{_start_text(v.start)}"'
        if v.derivative_of is not None:
            attributes += f' derivative="{v.derivative_of}"'
        if kind == "String" and v.start is not None:  # FMI 3.0: a String's start is an element
            lines.append(f'    <String {attributes}><Start value={quoteattr(str(v.start))}/></String>')
        elif v.dimensions:
            sizes = "".join(f'<Dimension valueReference="{d}"/>' if isinstance(d, str) else f'<Dimension start="{d}"/>'
                            for d in v.dimensions)
            lines.append(f"    <{kind} {attributes}>{sizes}</{kind}>")
        else:
            lines.append(f"    <{kind} {attributes}/>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    lines += [f'    <Output valueReference="{v.vr}" dependencies="{v.dependencies or v.depends_on or ""}"/>'
              for v in spec.variables if v.causality == "output"]
    lines += [f'    <ContinuousStateDerivative valueReference="{v.vr}"/>' for v in spec.variables
              if v.derivative_of is not None]
    lines += [f'    <EventIndicator valueReference="{vr}"/>' for vr in spec.indicators]
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def compiler() -> list[str]:
    """The C compiler command: gcc if present, else Zig's ``cc`` from PyPI."""
    gcc = shutil.which("gcc") or shutil.which("cc")
    return [gcc] if gcc else [sys.executable, "-m", "ziglang", "cc"]


def _headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


@functools.cache
def _build_dir() -> Path:
    directory = Path(tempfile.mkdtemp(prefix="robocosim-c-fmus-"))
    atexit.register(shutil.rmtree, directory, True)
    return directory


@functools.cache
def c_fmu(name: str, fmi_version: int = 2) -> Path:
    """The ``.fmu`` of test model ``name`` (a key of :data:`MODELS`) for FMI ``fmi_version``
    (2 or 3), compiled and packaged on first use in this process."""
    spec = MODELS[name]
    if fmi_version not in spec.fmi_versions:
        raise ValueError(f"{name} is built for FMI {' and '.join(map(str, spec.fmi_versions))}, not {fmi_version!r}")
    root = _build_dir() / f"{name}-fmi{fmi_version}"
    platform = "linux64" if fmi_version == 2 else "x86_64-linux"
    binaries = root / "binaries" / platform
    binaries.mkdir(parents=True)
    sources = [SOURCES / f"fmi{fmi_version}_shell.c", SOURCES / spec.source]
    if fmi_version == 3:
        sources.append(SOURCES / "fmi3_stubs.c")
    command = [*compiler(), "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Werror", "-Wno-unused-parameter",
               f"-I{_headers()}", f"-I{SOURCES}", *map(str, sources), "-o", str(binaries / f"{name}.so"), "-lm"]
    completed = subprocess.run(command, capture_output=True, text=True)
    if completed.returncode != 0:
        raise RuntimeError(f"compiling {name} (FMI {fmi_version}.0) failed:\n{completed.stderr}")
    description = _fmi2_description(name, spec) if fmi_version == 2 else _fmi3_description(name, spec)
    (root / "modelDescription.xml").write_text(description)
    path = _build_dir() / f"{name}-fmi{fmi_version}.fmu"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.write(root / "modelDescription.xml", "modelDescription.xml")
        archive.write(binaries / f"{name}.so", f"binaries/{platform}/{name}.so")
    return path
