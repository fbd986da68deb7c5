"""Trace a catalogue model's own Python code to CasADi SX and write the C of a standalone FMU.

The model is constructed and run on symbols (:func:`plant_models.ops.tracing`): its Real
parameters are the elements of one symbol vector ``P``, its inputs ``u``, its states ``x`` and
the time ``t``; a string parameter with declared ``choices`` is a :class:`plant_models.ops.Choice`
whose index is a further element of ``P``. Running ``setup`` then ``evaluate`` (and for a plant
``derivatives`` and ``initial_state``) records every operation, and CasADi's code generator
writes the four functions the generic runtime calls (``robocosim_model.h``):

``output(t, x, u, P) -> y``, ``derivative(t, x, u, P) -> dx/dt``,
``initial_state(t, x, u, P) -> x0`` and ``checks(t, x, u, P) -> flags``
(the :func:`plant_models.ops.require` checks of ``setup``, each with its message).

Integer and Boolean parameters, and string parameters without choices, are structural: the
trace uses their start values and the C FMU refuses other values with a message -- except a
plant's ``integrator`` and ``substeps``, which the runtime's integrators take at initialisation.

What is generated is one C translation unit per model, ``<identifier>.c``: the CasADi code
(``<identifier>_casadi.c``, included), the model's variable table and the generic runtime
(``robocosim_fmi2.c``, included), so that nothing but the FMI functions has external linkage.
"""
from __future__ import annotations

import contextlib
import json
import math
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.adapter.layout import VariableSpec, variable_layout
from cosim.core.errors import BuildError
from plant_models import ops
from plant_models.base import Plant

__all__ = ["RUNTIME_DIR", "RUNTIME_FILES", "TracedModel", "trace_model", "write_sources"]

RUNTIME_DIR = Path(__file__).with_name("runtime")
#: the generic runtime, copied into every standalone FMU's sources/
RUNTIME_FILES = ("robocosim_model.h", "robocosim_fmi2.c", "robocosim_integrators.c",
                 "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")

#: string parameters the runtime handles itself on plants (its integrators)
RUNTIME_STRING_PARAMETERS = {"integrator"}
RUNTIME_INTEGER_PARAMETERS = {"substeps"}


@dataclass
class TracedModel:
    """A model's arithmetic as CasADi functions, and what the runtime needs to know about it."""

    model_class: type
    specs: list[VariableSpec]
    functions: dict[str, Any]  # "output", "derivative", "initial_state", "checks" -> casadi.Function
    check_messages: list[tuple[str, list[int]]]  # C format, indices in P of the values it prints
    choice_slots: dict[str, int]  # string parameter scalar name -> index in P
    n_states: int
    n_discrete: int = 0  # a plant's discrete state after its continuous one (x = [x_c, d])

    @property
    def n_symbolic(self) -> int:
        return len([s for s in self.specs if s.role == "parameter" and s.type == "Real"]) + len(self.choice_slots)


def _as_sx(value: Any, what: str) -> Any:
    import casadi

    if isinstance(value, casadi.SX):
        if value.numel() != 1:
            raise BuildError(f"{what} is not a scalar ({value.shape})")
        if value.is_constant() and not math.isfinite(float(value)):
            raise BuildError(f"{what} traced to the constant {float(value)}: the model computes it outside "
                             "plant_models.ops (a float-only routine fell back on the symbols); "
                             "see docs/architecture.md, 'Standalone FMUs'")
        return value
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise BuildError(f"{what} is {value!r}, not a number or a traced expression") from None
    if not math.isfinite(number):  # a float-only routine gave up on the symbols: never a silent NaN FMU
        raise BuildError(f"{what} traced to the constant {number}: the model computes it outside plant_models.ops "
                         "(a float-only routine fell back on the symbols); see docs/architecture.md, "
                         "'Standalone FMUs'")
    return casadi.SX(number)


def trace_model(model_class: type) -> TracedModel:
    """Run ``model_class``'s own ``setup``/``evaluate`` (and ``derivatives``, ``initial_state``
    for a plant) on CasADi symbols.

    Raises
    ------
    BuildError
        One line naming what does not trace (a ``math`` function on a symbol, a Python
        branch on a symbolic value, a model kind the runtime does not run yet).
    """
    import casadi

    name = model_class.name
    specs = variable_layout(model_class)
    if model_class.text_outputs:
        raise BuildError(f"{name}: text outputs are not supported by standalone FMUs yet")
    n_inputs = sum(1 for s in specs if s.role == "input")
    real_parameters = [s for s in specs if s.role == "parameter" and s.type == "Real"]
    is_plant = issubclass(model_class, Plant)
    choice_slots: dict[str, int] = {}
    declared = {p.name: p for p in model_class.parameters}
    for spec in specs:
        if (spec.role == "parameter" and spec.type == "String" and declared[spec.owner].choices
                and not (is_plant and spec.owner in RUNTIME_STRING_PARAMETERS)):
            choice_slots[spec.name] = len(real_parameters) + len(choice_slots)
    P = casadi.SX.sym("P", len(real_parameters) + len(choice_slots))
    t = casadi.SX.sym("t")
    h = casadi.SX.sym("h")
    u = casadi.SX.sym("u", n_inputs)
    specimen = model_class()
    # a controller's or source's discrete state: its state_attributes, flattened; a plant's
    # attributes beside x (the revolute arm's saturation flags) follow its continuous state
    layout: list[tuple[str, tuple[int, ...] | None]] = [
        (attr, np.shape(value) if isinstance(value, np.ndarray) else None)
        for attr, value in ((a, getattr(specimen, a)) for a in model_class.state_attributes if a != "x")]
    n_continuous = len(specimen.initial_state()) if is_plant else 0
    if layout:
        for attr, shape in layout:
            value = getattr(specimen, attr)
            if not isinstance(value, (np.ndarray, float, int)) or isinstance(value, bool):
                raise BuildError(f"{name}: state attribute {attr} is a {type(value).__name__}, "
                                 "not a number or an array of numbers")
    n_discrete = sum(int(np.prod(shape)) if shape is not None else 1 for _, shape in layout)
    n_states = n_continuous + n_discrete
    x = casadi.SX.sym("x", n_states)

    def set_discrete_state(model: Any) -> None:
        offset = n_continuous
        for attr, shape in layout:
            size = int(np.prod(shape)) if shape is not None else 1
            elements = [x[offset + k] for k in range(size)]
            if shape is None:
                setattr(model, attr, elements[0])
            else:
                array = np.empty(size, dtype=object)
                array[:] = elements
                setattr(model, attr, array.reshape(shape))
            offset += size

    def discrete_state(model: Any) -> list[Any]:
        flat: list[Any] = []
        for attr, shape in layout:
            value = getattr(model, attr)
            flat.extend(np.asarray(value, dtype=object).ravel().tolist() if shape is not None else [value])
        return flat

    values: dict[str, Any] = {}
    position = {s.name: k for k, s in enumerate(real_parameters)}
    for param in model_class.parameters:
        scalars = param.scalar_names()
        if param.type is float:
            elements = [P[position[s]] for s in scalars]
        elif param.type is str and any(s in choice_slots for s in scalars):
            elements = [ops.Choice(f"{name}.{s}", P[choice_slots[s]], param.choices) for s in scalars]
        else:
            continue  # structural: traced at its start value
        if param.shape:
            array = np.empty(len(elements), dtype=object)
            array[:] = elements
            values[param.name] = array.reshape(param.shape)
        else:
            values[param.name] = elements[0]

    try:
        with ops.tracing() as trace:
            model = model_class(**values)
            for i in range(n_inputs):
                model.u[i] = u[i]
            if is_plant:
                continuous = [x[i] for i in range(n_continuous)]
                x0 = list(model.initial_state())
                if layout:  # the plant's own reset of its discrete state (Plant.reset's x: above)
                    with _without_integration():
                        model.reset(t)
                    x0 += discrete_state(model)
                model.x = np.empty(n_continuous, dtype=object)
                model.x[:] = continuous
                set_discrete_state(model)
                dx = list(model.derivatives(t, continuous)) + [0.0] * n_discrete
            elif layout:
                model.reset(t)
                x0 = discrete_state(model)
                set_discrete_state(model)
            model.evaluate(t)
            y = list(model.y)
            if layout:  # advance after evaluate, as LazyEvaluation.step calls them
                if is_plant:  # what the plant's advance does before it integrates (the C integrates)
                    with _without_integration():
                        model.advance(t, h)
                    x_next = continuous + discrete_state(model)
                else:
                    model.advance(t, h)
                    x_next = discrete_state(model)
    except BuildError:
        raise
    except Exception as error:  # what does not trace: say where
        detail = str(error).strip().splitlines()[-1] if str(error).strip() else ""
        raise BuildError(f"{name}: its code does not trace to symbols{_model_line(error)} "
                         f"({type(error).__name__}: {detail}); see docs/architecture.md, 'Standalone FMUs'") from error

    arguments = [t, x, u, P, h]
    names = ["t", "x", "u", "P", "h"]

    def function(label: str, results: list[Any]) -> Any:
        column = casadi.vertcat(*[_as_sx(v, f"{name}: {label}[{k}]") for k, v in enumerate(results)]) \
            if results else casadi.SX(0, 1)
        return casadi.Function(f"{label}", arguments, [column], names, [label])

    functions = {"output": function("output", y)}
    if is_plant:
        if len(dx) != n_states or len(x0) != n_states:
            raise BuildError(f"{name}: {len(dx)} derivatives and {len(x0)} initial states for {n_states} states")
        functions["derivative"] = function("derivative", dx)
        functions["initial_state"] = function("initial_state", x0)
        if layout:
            functions["advance"] = function("advance", x_next)
    elif layout:
        if len(x0) != n_states or len(x_next) != n_states:
            raise BuildError(f"{name}: its state attributes changed size in reset or advance")
        functions["initial_state"] = function("initial_state", x0)
        functions["advance"] = function("advance", x_next)
    if trace.checks:
        functions["checks"] = function("checks", [casadi.if_else(c, 1.0, 0.0) for c, _, _ in trace.checks])
    messages = [_c_message(name, message, values, P) for _, message, values in trace.checks]
    return TracedModel(model_class, specs, functions, messages, choice_slots, n_states,
                       n_discrete if is_plant else 0)


@contextlib.contextmanager
def _without_integration() -> Any:
    """``Plant.reset`` and ``Plant.advance`` as no-ops: a plant's own ``reset``/``advance``
    then does only what it adds to them (its discrete state); the C runtime integrates."""
    reset, advance = Plant.reset, Plant.advance
    Plant.reset = lambda self, t0: None  # type: ignore[method-assign]
    Plant.advance = lambda self, t, dt: None  # type: ignore[method-assign]
    try:
        yield
    finally:
        Plant.reset, Plant.advance = reset, advance


MAX_MESSAGE_VALUES = 4


def _c_message(name: str, message: str, values: tuple[Any, ...], P: Any) -> tuple[str, list[int]]:
    """A check's message as a C format and the indices in ``P`` of the parameters it prints.

    ``message`` is a :func:`plant_models.ops.require` template: each ``{...}`` field shows one
    of ``values``; a traced value must be a parameter (an element of ``P``), printed with ``%g``.
    """
    import casadi

    fields = re.findall(r"\{[^{}]*\}", message)
    if len(fields) != len(values) or len(values) > MAX_MESSAGE_VALUES:
        raise BuildError(f"{name}: the check message {message!r} has {len(fields)} fields for {len(values)} values "
                         f"(at most {MAX_MESSAGE_VALUES})")
    pieces = re.split(r"\{[^{}]*\}", message)
    text = pieces[0].replace("%", "%%")
    indices: list[int] = []
    for field, value, piece in zip(fields, values, pieces[1:]):
        if isinstance(value, casadi.SX):
            index = next((k for k in range(P.numel()) if casadi.is_equal(value, P[k])), None)
            if index is None:
                raise BuildError(f"{name}: the check message {message!r} shows a computed value; "
                                 "only parameters can be shown")
            text += "%g"
            indices.append(index)
        else:
            text += field.format(value).replace("%", "%%")
        text += piece.replace("%", "%%")
    return text, indices


def _model_line(error: BaseException) -> str:
    """`` at plant_models/revolute.py:123``: the last frame of the models' own code in the traceback."""
    import traceback

    frames = [f for f in traceback.extract_tb(error.__traceback__)
              if "/plant_models/" in f.filename or "/controller_models/" in f.filename]
    if not frames:
        return ""
    frame = frames[-1]
    path = Path(frame.filename)
    return f" at {path.parent.name}/{path.name}:{frame.lineno} ({frame.line.strip() if frame.line else ''})"


# -- C ------------------------------------------------------------------------------------------

def _c_string(text: str) -> str:
    return json.dumps(text)  # a JSON string literal is a valid C string literal for these texts


def _c_double(value: float | None) -> str:
    if value is None:
        return "0.0"
    value = float(value)
    if math.isinf(value):
        return "HUGE_VAL" if value > 0 else "-HUGE_VAL"
    return repr(value) if "." in repr(value) or "e" in repr(value) else repr(value) + ".0"


def _c_array(ctype: str, name: str, items: list[str]) -> str:
    body = ",\n    ".join(items) if items else "0"
    return f"static const {ctype} {name}[] = {{\n    {body}\n}};\n"


def _function_entry(prefix: str, traced: TracedModel, label: str) -> str:
    f = traced.functions.get(label)
    if f is None:
        return "{NULL, 0, 0, 0, 0}"
    return f"{{{prefix}{label}, {f.sz_arg()}, {f.sz_res()}, {f.sz_iw()}, {f.sz_w()}}}"


def write_sources(traced: TracedModel, identifier: str, guid: str, directory: Path) -> list[str]:
    """Write the C sources of the standalone FMU ``identifier`` into ``directory``.

    Returns the file names to compile (one translation unit; the others are included).
    """
    import casadi

    directory.mkdir(parents=True, exist_ok=True)
    prefix = f"{identifier}_"
    casadi_file = f"{identifier}_casadi.c"
    generator = casadi.CodeGenerator(casadi_file, {"with_header": False, "with_export": False,
                                                   "casadi_real": "double", "casadi_int": "long long int",
                                                   "prefix": prefix})
    for label in ("output", "derivative", "initial_state", "checks", "advance"):
        f = traced.functions.get(label)
        if f is not None:  # the same expressions, under the FMU's own name
            inputs = f.sx_in()
            generator.add(casadi.Function(prefix + label, inputs, f.call(inputs), f.name_in(), f.name_out()))
    generator.generate(str(directory) + "/")
    for runtime_file in RUNTIME_FILES:
        shutil.copy2(RUNTIME_DIR / runtime_file, directory / runtime_file)

    model_class = traced.model_class
    specs = traced.specs
    reals = [s for s in specs if s.type == "Real"]
    integers = [s for s in specs if s.type == "Integer"]
    booleans = [s for s in specs if s.type == "Boolean"]
    strings = [s for s in specs if s.type == "String"]
    declared = {p.name: p for p in model_class.parameters}
    is_plant = issubclass(model_class, Plant)
    kind = {"plant": "RC_PLANT", "controller": "RC_CONTROLLER"}.get(model_class.kind, "RC_SOURCE")

    lines = [
        f"/* Standalone FMU {identifier}: robocosim model {model_class.name!r}, generated by",
        " * cosim/fmu/standalone/codegen.py from the model's Python code. Do not edit. */",
        "#define CASADI_CODEGEN_PREFIX",
        f"#define CODEGEN_PREFIX {prefix}",
        "#include <math.h>",
        "#include <stddef.h>",
        f'#include "{casadi_file}"',
        '#include "robocosim_model.h"',
        "",
        _c_array("char* const", "rc_real_names", [_c_string(s.name) for s in reals]),
        _c_array("double", "rc_real_start", [_c_double(0.0 if s.start is None else s.start) for s in reals]),
        _c_array("unsigned char", "rc_real_has_min", ["1" if s.minimum is not None else "0" for s in reals]),
        _c_array("unsigned char", "rc_real_has_max", ["1" if s.maximum is not None else "0" for s in reals]),
        _c_array("double", "rc_real_min", [_c_double(s.minimum) for s in reals]),
        _c_array("double", "rc_real_max", [_c_double(s.maximum) for s in reals]),
    ]
    integer_items = []
    for s in integers:
        role = "RC_SUBSTEPS" if is_plant and s.owner in RUNTIME_INTEGER_PARAMETERS else "RC_FIXED"
        integer_items.append(
            f"{{{_c_string(s.name)}, {s.value_reference}, {role}, {int(s.start)}, "
            f"{int(s.minimum is not None)}, {int(s.maximum is not None)}, "
            f"{int(s.minimum) if s.minimum is not None else 0}, {int(s.maximum) if s.maximum is not None else 0}}}")
    lines.append(_c_array("rc_integer_parameter", "rc_integers", integer_items))
    lines.append(_c_array("rc_boolean_parameter", "rc_booleans",
                          [f"{{{_c_string(s.name)}, {s.value_reference}, {int(bool(s.start))}}}" for s in booleans]))
    string_items = []
    for k, s in enumerate(strings):
        choices = declared[s.owner].choices if s.owner in declared else ()
        if is_plant and s.owner in RUNTIME_STRING_PARAMETERS:
            role, slot = "RC_INTEGRATOR", -1
        elif s.name in traced.choice_slots:
            role, slot = "RC_CHOICE", traced.choice_slots[s.name]
        else:
            role, slot, choices = "RC_FIXED", -1, ()
        lines.append(_c_array("char* const", f"rc_choices_{k}", [_c_string(c) for c in choices]))
        string_items.append(f"{{{_c_string(s.name)}, {s.value_reference}, {role}, {_c_string(str(s.start))}, "
                            f"rc_choices_{k}, {len(choices)}, {slot}}}")
    lines.append(_c_array("rc_string_parameter", "rc_strings", string_items))
    lines.append(_c_array("char* const", "rc_check_messages", [_c_string(m) for m, _ in traced.check_messages]))
    lines.append(_c_array("int", "rc_check_values",
                          [", ".join(str(i) for i in (v + [-1] * (MAX_MESSAGE_VALUES - len(v))))
                           for _, v in traced.check_messages]))
    first = {kind_name: next((s.value_reference for s in specs if s.type == kind_name), len(specs))
             for kind_name in ("Integer", "Boolean", "String")}
    n_of = {role: sum(1 for s in reals if s.role == role) for role in ("input", "output", "parameter")}
    lines += [
        "static const rc_model RC_MODEL = {",
        f"    {_c_string(model_class.name)}, {_c_string(identifier)}, {_c_string(guid)},",
        f"    {kind}, {int(bool(model_class.feedthrough))},",
        f"    {n_of['input']}, {n_of['output']}, {n_of['parameter']}, {traced.n_states}, {traced.n_symbolic},",
        "    rc_real_names, rc_real_start, rc_real_has_min, rc_real_has_max, rc_real_min, rc_real_max,",
        f"    {len(integers)}, {len(booleans)}, {len(strings)}, rc_integers, rc_booleans, rc_strings,",
        f"    {first['Integer']}, {first['Boolean']}, {first['String']}, {len(specs)},",
        f"    {_function_entry(prefix, traced, 'output')},",
        f"    {_function_entry(prefix, traced, 'derivative')},",
        f"    {_function_entry(prefix, traced, 'initial_state')},",
        f"    {_function_entry(prefix, traced, 'checks')},",
        f"    {len(traced.check_messages)}, rc_check_messages, rc_check_values,",
        f"    {_function_entry(prefix, traced, 'advance')},",
        f"    {traced.n_discrete},",
        "};",
        "",
        '#include "robocosim_fmi2.c"',
        "",
    ]
    main_file = f"{identifier}.c"
    (directory / main_file).write_text("\n".join(lines))
    return [main_file]
