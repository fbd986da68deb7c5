"""The arithmetic a model's equations call, on floats (always) or on symbols (while tracing).

A model writes its non-elementary operations against this module -- ``ops.cos(q2)``,
``ops.if_else(t >= t0, q1, q0)``, ``ops.fmax(t - t0, 0.0)`` -- instead of ``math`` and
Python branches. On the float path (the Python FMUs, the native backend) every name here is
the plain float operation: ``ops.cos`` *is* ``math.cos``, ``ops.fmin`` *is* ``min``, so the
numbers are bit for bit what they were and a call costs what ``math.cos`` costs (one global
and one attribute lookup).

While :func:`tracing` is active (building a standalone FMU, :mod:`cosim.fmu.standalone`)
the same names are CasADi's symbolic operations, so running the model's own ``setup``,
``derivatives`` and ``evaluate`` on ``casadi.SX`` values records its arithmetic as an
expression graph, from which CasADi writes dependency-free C. What a model may use so that
it still traces (docs/architecture.md, "Standalone FMUs"):

* ``+ - * / **``, comparisons, and the functions below (not ``math.*``);
* a branch on a value as :func:`if_else` (both sides are evaluated; the C takes one),
  ``and``/``or``/``not`` of conditions as :func:`logic_and`/:func:`logic_or`/:func:`logic_not`;
* a branch on a *string* parameter (a choice from a declared set, ``Parameter(choices=...)``)
  as :func:`select` over a dict of functions: on floats one dict lookup at set-up; traced,
  every entry is evaluated and the C picks by the parameter's value at initialisation;
* a check of parameter values as :func:`require` (on floats a ``ParameterError`` at once;
  traced, the same check and message in the C FMU's initialisation);
* Python ``if`` only on what is known at build time: integer and string parameters'
  structure, sizes, ``isinstance``.

Tracing switches this module's globals, so it is one at a time per process (a lock); the
float path never looks at the switch.
"""
from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from plant_models.errors import ParameterError

__all__ = [
    "TRACING",
    "Choice",
    "atan2",
    "clip",
    "cos",
    "exp",
    "fabs",
    "floor",
    "fmax",
    "fmin",
    "if_else",
    "log",
    "logic_and",
    "logic_not",
    "logic_or",
    "require",
    "select",
    "sign",
    "sin",
    "sqrt",
    "tan",
    "tanh",
    "tracing",
]

#: whether a trace is running (read by model code only at set-up, never per step)
TRACING = False

# -- the float path: the plain operations themselves ------------------------------------------

cos = math.cos
sin = math.sin
tan = math.tan
exp = math.exp
log = math.log
sqrt = math.sqrt
tanh = math.tanh
atan2 = math.atan2
fabs = abs
floor = math.floor
fmin = min
fmax = max


def sign(x: Any) -> Any:
    """-1, 0 or 1 as ``x`` is negative, zero or positive (numpy's ``sign`` of a finite value)."""
    return (x > 0) - (x < 0)


def if_else(condition: Any, if_true: Any, if_false: Any) -> Any:
    """``if_true`` where ``condition`` holds, else ``if_false`` (both are evaluated)."""
    return if_true if condition else if_false


def clip(x: Any, limit: Any) -> Any:
    """``x`` limited to ``[-limit, limit]``; a NaN passes through (unlike C's ``fmin``/``fmax``,
    which would clip it)."""
    return limit if x > limit else -limit if x < -limit else x


def logic_and(a: Any, b: Any) -> Any:
    """``a and b`` of two conditions."""
    return a and b


def logic_or(a: Any, b: Any) -> Any:
    """``a or b`` of two conditions."""
    return a or b


def logic_not(a: Any) -> Any:
    """``not a`` of a condition."""
    return not a


def select(choice: Any, table: Mapping[str, Callable[..., Any]]) -> Callable[..., Any]:
    """The entry of ``table`` named by the string parameter value ``choice``.

    Traced, ``choice`` is a :class:`Choice` and the result is a function that evaluates every
    entry of ``table`` on its arguments and combines the results by the choice's index.
    """
    return table[choice]


def require(condition: Any, message: str, *values: Any) -> None:
    """Raise :class:`ParameterError` with ``message.format(*values)`` unless ``condition`` holds.

    ``values`` are what the message shows (``"period[2] = {:g} must be > 0"``); traced, they
    are parameters, which the C FMU prints with ``%g`` in the same place.
    """
    if not condition:
        raise ParameterError(message.format(*values))


_FLOAT_NAMES = {name: globals()[name] for name in
                ("cos", "sin", "tan", "exp", "log", "sqrt", "tanh", "atan2", "fabs", "floor", "fmin", "fmax",
                 "sign", "if_else", "clip", "logic_and", "logic_or", "logic_not", "select", "require")}

# -- the traced path ----------------------------------------------------------------------------


class Choice:
    """A string parameter element while tracing: one of ``choices``, by a symbolic index.

    ``choice == "quintic"`` is the symbolic condition ``index == k``; :func:`select` branches on it.
    """

    def __init__(self, name: str, index: Any, choices: tuple[str, ...]) -> None:
        self.name = name
        self.index = index
        self.choices = tuple(choices)

    def _position(self, value: str) -> int:
        try:
            return self.choices.index(value)
        except ValueError:
            raise ParameterError(f"{self.name}: {value!r} is not one of {', '.join(self.choices)}") from None

    def __eq__(self, value: object) -> Any:  # type: ignore[override]
        return self.index == self._position(str(value))

    def __ne__(self, value: object) -> Any:  # type: ignore[override]
        return self.index != self._position(str(value))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"Choice({self.name}, {self.choices})"


class Trace:
    """What a trace collects besides the expressions: the checks :func:`require` met."""

    def __init__(self) -> None:
        self.checks: list[tuple[Any, str, tuple[Any, ...]]] = []  # condition, message, its values


_LOCK = threading.Lock()
_current: Trace | None = None


def current_trace() -> Trace:
    """The running trace (only while :func:`tracing`)."""
    if _current is None:
        raise RuntimeError("no trace is running")
    return _current


@contextlib.contextmanager
def tracing() -> Iterator[Trace]:
    """Make this module's operations CasADi's symbolic ones for the duration of the block."""
    import casadi

    global _current, TRACING
    namespace = globals()

    def symbolic_if_else(condition: Any, if_true: Any, if_false: Any) -> Any:
        if isinstance(condition, (bool, int)) and not isinstance(condition, casadi.SX):
            return if_true if condition else if_false
        return casadi.if_else(condition, if_true, if_false)

    def symbolic_select(choice: Any, table: Mapping[str, Callable[..., Any]]) -> Callable[..., Any]:
        if not isinstance(choice, Choice):
            return table[choice]
        missing = [c for c in choice.choices if c not in table]
        if missing:
            raise ParameterError(f"{choice.name}: no entry for {', '.join(missing)}")

        def every_entry(*args: Any) -> Any:
            results = [table[c](*args) for c in choice.choices]
            combined = results[-1]
            for k in range(len(results) - 2, -1, -1):
                combined = _combine(choice.index == k, results[k], combined, symbolic_if_else)
            return combined

        return every_entry

    def symbolic_require(condition: Any, message: str, *values: Any) -> None:
        if isinstance(condition, casadi.SX):
            current_trace().checks.append((condition, message, values))
        elif not condition:
            raise ParameterError(message.format(*values))

    def symbolic_clip(x: Any, limit: Any) -> Any:
        return casadi.if_else(x > limit, limit, casadi.if_else(x < -limit, -limit, x))

    symbolic = {
        "cos": casadi.cos, "sin": casadi.sin, "tan": casadi.tan, "exp": casadi.exp, "log": casadi.log,
        "sqrt": casadi.sqrt, "tanh": casadi.tanh, "atan2": casadi.atan2, "fabs": casadi.fabs,
        "floor": casadi.floor,
        "fmin": casadi.fmin, "fmax": casadi.fmax, "sign": casadi.sign, "if_else": symbolic_if_else, "clip": symbolic_clip,
        "logic_and": casadi.logic_and, "logic_or": casadi.logic_or, "logic_not": casadi.logic_not,
        "select": symbolic_select, "require": symbolic_require,
    }
    with _LOCK:
        _current = Trace()
        namespace.update(symbolic)
        TRACING = True
        try:
            yield _current
        finally:
            namespace.update(_FLOAT_NAMES)
            TRACING = False
            _current = None


def _combine(condition: Any, first: Any, second: Any, if_else_: Callable[..., Any]) -> Any:
    """``if_else`` element by element over (nested) tuples and lists of results."""
    if isinstance(first, (tuple, list)):
        return type(first)(_combine(condition, a, b, if_else_) for a, b in zip(first, second))
    return if_else_(condition, first, second)
