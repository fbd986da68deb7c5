"""System files: a TOML (or dict) ``[experiment]`` / ``[components]`` / ``[connections]``
table read, validated against the schema (:mod:`cosim.io.schema`), into the engine's plain
:class:`~cosim.engine.system.SystemDescription`."""
from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any, Mapping

from cosim.core.catalog import get_model
from cosim.core.errors import ConfigurationError
from cosim.engine.system import ComponentSpec, Connection, SystemDescription, component_variables, flatten_parameters
from cosim.io import schema

__all__ = ["load_toml", "resolve_fmu", "system_from_dict", "system_from_table"]


def load_toml(path: Path) -> dict[str, Any]:
    """Read a TOML file; a syntax error becomes a one-line error naming file and line."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except IsADirectoryError:
        raise ConfigurationError(f"{path} is a directory, not a TOML file") from None
    except OSError as error:
        raise ConfigurationError(f"cannot read {path}: {error.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        line = raw[: error.start].count(b"\n") + 1
        raise ConfigurationError(f"{path}: not a UTF-8 text file (byte {error.start + 1}, line {line})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        hint = ""
        if "Cannot overwrite a value" in str(error):
            hint = ("; a key can appear only once in a table -- to feed several inputs from one output "
                    'write "plant.q" = ["ctl.q", "obs.q"]')
        raise ConfigurationError(f"{path}: malformed TOML: {error}{hint}") from None


def _expand_end(text: str, components: Mapping[str, ComponentSpec], where: str,
                problems: list[str], broken: set[str]) -> list[tuple[str, str]] | None:
    instance, dot, variable = text.strip().partition(".")
    if not dot or not variable:
        problems.append(f"{where}: connection end {text!r} must be 'instance.variable'")
        return None
    if instance in broken:
        return None  # its own problem is reported
    if instance not in components:
        problems.append(
            f"{where}: connection end {text!r}: no component {instance!r}; "
            f"components: {', '.join(components)}")
        return None
    try:
        variables = component_variables(components[instance])
    except ConfigurationError:
        return None  # reported with the component
    if variable in variables:
        return [(instance, variable)]
    elements = [name for name in variables if name.startswith(variable + "[")]
    if not elements:
        ports = sorted({v.owner for v in variables.values() if v.causality in ("input", "output")})
        problems.append(
            f"{where}: connection end {text!r}: {instance} has no variable {variable!r}; "
            f"inputs and outputs: {', '.join(ports)}")
        return None
    return [(instance, name) for name in elements]


def resolve_fmu(text: str, source: str) -> Path:
    """An FMU path of a system file, relative to that file."""
    fmu = Path(text).expanduser()
    if not fmu.is_absolute() and source and not source.startswith("<"):
        fmu = Path(source.split(" (case ")[0]).parent / fmu
    return fmu


def system_from_dict(data: Mapping[str, Any], source: str = "<system>") -> SystemDescription:
    """Build and validate a :class:`SystemDescription` from parsed TOML.

    Raises
    ------
    ConfigurationError
        With one line per problem found, all at once.
    """
    table = schema.parse(schema.SystemTable, dict(data), source)
    return system_from_table(table, source)


def system_from_table(table: schema.SystemTable, source: str) -> SystemDescription:
    """The validated system of a parsed system table (see :mod:`cosim.io.schema`)."""
    problems: list[str] = []
    experiment = table.experiment
    for key in ("step", "stop_time"):
        if getattr(experiment, key) is None:
            problems.append(f"{source}: experiment.{key} is missing")
    components: dict[str, ComponentSpec] = {}
    for name, entry in table.components.items():
        if "." in name or "[" in name or not name:
            problems.append(f"{source}: component name {name!r} must not be empty or contain '.' or '['")
            continue
        if (entry.model is None) == (entry.fmu is None):
            problems.append(f"{source}: components.{name} needs exactly one of 'model' or 'fmu'")
            continue
        spec = ComponentSpec(name=name, model=entry.model,
                             fmu=resolve_fmu(entry.fmu, source) if entry.fmu is not None else None,
                             interface=entry.interface or "cs", feedthrough=entry.feedthrough)
        try:
            if spec.model is not None:
                get_model(spec.model)  # unknown model -> ConfigurationError listing the known ones
            variables = component_variables(spec)
        except ConfigurationError as error:
            problems.append(f"{source}: components.{name}: {error}")
            continue
        flat = flatten_parameters(name, dict(entry.parameters), variables, source, problems)
        components[name] = dataclasses.replace(spec, parameters=flat)
    connections: list[Connection] = []
    for src_text, targets in table.connections.items():
        for target in targets if isinstance(targets, list) else [targets]:
            transform = target if isinstance(target, schema.ConnectionTarget) else schema.ConnectionTarget(to=target)
            dst_text = transform.to
            broken = set(table.components) - set(components)
            sources = _expand_end(src_text, components, source, problems, broken)
            destinations = _expand_end(dst_text, components, source, problems, broken)
            if sources is None or destinations is None:
                continue
            if len(sources) != len(destinations):
                problems.append(
                    f"{source}: connection {src_text} -> {dst_text}: {len(sources)} outputs "
                    f"but {len(destinations)} inputs")
                continue
            if not (math.isfinite(transform.factor) and math.isfinite(transform.offset)):
                problems.append(f"{source}: connection {src_text} -> {dst_text}: factor and offset must be finite")
                continue
            connections.extend(Connection(s, d, transform.factor, transform.offset, transform.convert)
                               for s, d in zip(sources, destinations))
    if problems:
        raise ConfigurationError.from_problems(list(dict.fromkeys(problems)))
    system = SystemDescription(
        components=components, connections=tuple(connections),
        step=experiment.step, stop_time=experiment.stop_time,
        start_time=experiment.start_time if experiment.start_time is not None else 0.0,
        algorithm=experiment.algorithm or "gauss-seidel", solver=experiment.solver or "rk4",
        substeps=experiment.substeps, rtol=experiment.rtol, atol=experiment.atol, max_step=experiment.max_step,
        source=source)
    return system.validate()
