"""Declarations every model shares, and the model protocol the co-simulation relies on.

A model (plant, controller, reference or disturbance source) is a Python class that
*declares* its interface as data -- :class:`Parameter` and :class:`Port` tuples -- and
implements two methods:

``evaluate(t)``
    Compute the outputs at time ``t`` from the current state and inputs. It must not
    change the state: it may be called more than once at the same instant.
``advance(t, dt)``
    Advance the internal state from ``t`` to ``t + dt`` with the inputs held constant
    (zero-order hold). It is called once per communication step, after ``evaluate(t)``
    with the same inputs.

Nothing here knows about FMI: ``cosim.fmu.build`` turns the declarations into FMU variables
and ``cosim.engine.master`` calls ``evaluate``/``advance`` directly (native backend) or through
the FMU (FMU backend). Scalar names follow the Modelica convention that FMI tools use:
``q[1]`` for the first element of the vector ``q``, ``Q[1,2]`` for a matrix element.
"""
from __future__ import annotations

import itertools
import math
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np

from plant_models import ops
from plant_models.errors import ParameterError
from plant_models.integrators import stepper

__all__ = [
    "ParameterError",
    "Parameter",
    "Port",
    "TextOutput",
    "Model",
    "Plant",
    "Source",
    "scalar_names",
    "split_scalar_name",
]

ParameterValue = float | int | bool | str


@dataclass(frozen=True)
class Parameter:
    """A model parameter, fixed for the duration of a run.

    Parameters
    ----------
    name : str
        The paper's symbol where there is one (``m1``, ``Kp``, ``gamma``).
    default : float, int, bool, str or nested tuple of those
        Default value. Its Python type sets the FMI type (``float`` -> Real,
        ``int`` -> Integer, ``bool`` -> Boolean, ``str`` -> String); a tuple declares a
        vector, a tuple of tuples a matrix.
    unit : str or tuple of str
        SI unit (FMI/Modelica spelling, e.g. ``"kg.m2"``); a tuple gives one unit per
        vector element.
    description : str
        One line for modelDescription.xml and ``robocosim list``.
    min, max : float, optional
        Inclusive bounds checked when the model is set up.
    group : {"physical", "initial", "numerical", "control"}
        What the parameter is about. A controller that keeps a nominal copy of a plant
        copies the plant's ``physical`` parameters.
    choices : tuple of str, optional
        For a string parameter: the values it may take. A standalone (C) FMU branches on
        such a parameter by its position in ``choices`` (:func:`plant_models.ops.select`).
    """

    name: str
    default: Any
    unit: str | tuple[str, ...] = ""
    description: str = ""
    min: float | None = None
    max: float | None = None
    group: str = "physical"
    choices: tuple[str, ...] = ()
    shape: tuple[int, ...] = field(init=False)
    type: type = field(init=False)

    def __post_init__(self) -> None:
        default = self.default
        if isinstance(default, list):
            default = tuple(tuple(r) if isinstance(r, list) else r for r in default)
            object.__setattr__(self, "default", default)
        shape = np.shape(np.array(default, dtype=object)) if isinstance(default, tuple) else ()
        object.__setattr__(self, "shape", tuple(int(n) for n in shape))
        first = np.array(default, dtype=object).flat[0] if shape else default
        kind = type(first)
        if kind not in (float, int, bool, str):
            raise TypeError(f"parameter {self.name}: unsupported default type {kind.__name__}")
        object.__setattr__(self, "type", kind)

    @property
    def size(self) -> int:
        """Number of scalar elements."""
        return math.prod(self.shape)

    def scalar_names(self) -> list[str]:
        """Modelica-style scalar names of the elements (``["Kp[1]", "Kp[2]"]``)."""
        return scalar_names(self.name, self.shape)

    def unit_of(self, flat_index: int) -> str:
        """Unit of one element (``flat_index`` in row-major order)."""
        return self.unit[flat_index] if isinstance(self.unit, tuple) else self.unit

    def scalar_defaults(self) -> list[ParameterValue]:
        """Defaults of the elements, in row-major order."""
        if not self.shape:
            return [self.default]
        return list(np.array(self.default, dtype=object).ravel())


@dataclass(frozen=True)
class Port:
    """A vector-valued input or output signal (FMI type Real).

    Parameters
    ----------
    name : str
        Base name from DESIGN.md's contract (``q``, ``qd``, ``tau``, ``q_ref`` ...).
    size : int
        Number of elements; FMI variables are ``name[1]`` ... ``name[size]``.
    unit : str or tuple of str
        SI unit, or one unit per element (``("rad", "rad", "m")`` for a SCARA).
    description : str
        One line for modelDescription.xml.
    start : float or tuple of float
        Value of an input before anything sets it (the FMI start value): what it holds when
        nothing is connected, and what an engine's first exchange reads the model with. A
        tuple gives one value per element.
    """

    name: str
    size: int
    unit: str | tuple[str, ...] = ""
    description: str = ""
    start: float | tuple[float, ...] = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.start, tuple) and len(self.start) != self.size:
            raise ValueError(f"port {self.name}: {len(self.start)} start values for {self.size} elements")

    def scalar_names(self) -> list[str]:
        return scalar_names(self.name, (self.size,))

    def unit_of(self, index: int) -> str:
        return self.unit[index] if isinstance(self.unit, tuple) else self.unit

    def start_of(self, index: int) -> float:
        return float(self.start[index] if isinstance(self.start, tuple) else self.start)


@dataclass(frozen=True)
class TextOutput:
    """A string-valued output (FMI type String), read with :meth:`Model.text`.

    For data that is not a signal but the result of a run, such as a learned rule base
    that the next run takes as a parameter.
    """

    name: str
    description: str = ""


def scalar_names(name: str, shape: tuple[int, ...]) -> list[str]:
    """Modelica-style names of the elements of an array variable, row-major, 1-based.

    >>> scalar_names("Q", (2, 2))
    ['Q[1,1]', 'Q[1,2]', 'Q[2,1]', 'Q[2,2]']
    """
    if not shape:
        return [name]
    ranges = [range(1, n + 1) for n in shape]
    return [f"{name}[{','.join(map(str, idx))}]" for idx in itertools.product(*ranges)]


_SCALAR_NAME = re.compile(r"^(?P<base>[A-Za-z_][A-Za-z0-9_]*)(\[(?P<index>[0-9, ]+)\])?$")


def split_scalar_name(scalar: str) -> tuple[str, tuple[int, ...]]:
    """Split ``"Q[1,2]"`` into ``("Q", (1, 2))`` (1-based); ``"m1"`` into ``("m1", ())``."""
    match = _SCALAR_NAME.match(scalar.strip())
    if match is None:
        raise ParameterError(f"{scalar!r} is not a variable name (expected e.g. 'm1' or 'Kp[2]')")
    index = match.group("index")
    return match.group("base"), tuple(int(i) for i in index.split(",")) if index else ()


def _coerce(param: Parameter, value: Any, label: str) -> Any:
    """Convert one scalar value to the parameter's declared type, or raise ParameterError."""
    kind = param.type
    if kind is str:
        if not isinstance(value, str):
            raise ParameterError(f"{label} must be a string, got {value!r}")
        return value
    if kind is bool:
        if isinstance(value, (bool, np.bool_)) or value in (0, 1):
            return bool(value)
        raise ParameterError(f"{label} must be true or false, got {value!r}")
    if isinstance(value, (bool, np.bool_, str)) or not isinstance(value, (int, float, np.number)):
        raise ParameterError(f"{label} must be a number, got {value!r}")
    if kind is int:
        if float(value) != int(value):
            raise ParameterError(f"{label} must be an integer, got {value!r}")
        value = int(value)
    else:
        value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{label} must be finite, got {value!r}")
    if param.min is not None and value < param.min:
        raise ParameterError(f"{label} = {value:g} is below its minimum {param.min:g}")
    if param.max is not None and value > param.max:
        raise ParameterError(f"{label} = {value:g} is above its maximum {param.max:g}")
    return value


class Model:
    """Base of every plant, controller and source.

    Subclasses set the class attributes below and implement :meth:`evaluate` (and
    :meth:`advance` if they have state). Construct with keyword arguments named after
    the declared parameters (arrays for vector parameters), or with
    :meth:`from_scalars` using FMI scalar names.

    Attributes
    ----------
    name : str
        Catalogue name (``"scara"``); the FMU is ``robocosim_<name>.fmu``.
    kind : str
        ``"plant"``, ``"controller"``, ``"reference"`` or ``"disturbance"``.
    parameters, inputs, outputs, text_outputs : tuple
        The declared interface.
    feedthrough : bool
        Whether outputs depend directly on the inputs of the same instant (controllers)
        or only on the state (plants, sources).
    state_attributes : tuple of str
        Attributes that hold the model's state; :meth:`get_state` saves them.
    p : types.SimpleNamespace
        Parameter values after validation; vectors and matrices as float arrays.
    u, y : numpy.ndarray
        Flat input and output vectors; ``input[name]``/``output[name]`` are views.
    """

    name: ClassVar[str] = ""
    kind: ClassVar[str] = ""
    description: ClassVar[str] = ""
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    inputs: ClassVar[tuple[Port, ...]] = ()
    outputs: ClassVar[tuple[Port, ...]] = ()
    text_outputs: ClassVar[tuple[TextOutput, ...]] = ()
    feedthrough: ClassVar[bool] = False
    state_attributes: ClassVar[tuple[str, ...]] = ()

    def __init__(self, **values: Any) -> None:
        if ops.TRACING:  # building a standalone FMU: the values are symbols (plant_models.ops)
            self._init_traced(values)
            return
        self.p = SimpleNamespace(**self._validated(values))
        self.u = np.array([port.start_of(k) for port in self.inputs for k in range(port.size)], dtype=float)
        self.y = np.zeros(sum(port.size for port in self.outputs))
        self._bind_views()
        self.setup()
        self.reset(0.0)

    def _init_traced(self, values: dict[str, Any]) -> None:
        """Construct on symbols: parameters as given (defaults for the others), arrays of
        objects, ``setup`` run; no validation (the C FMU checks at initialisation) and no
        state (the tracer supplies it)."""
        resolved: dict[str, Any] = {}
        for param in self.parameters:
            value = values.get(param.name)
            if value is None:
                value = param.scalar_defaults() if param.shape else param.default
            if param.shape:
                value = np.array(value, dtype=object).reshape(param.shape)
            resolved[param.name] = value
        unknown = set(values) - set(resolved)
        if unknown:
            raise ParameterError(f"{self.name} has no parameter {sorted(unknown)[0]!r}")
        self.p = SimpleNamespace(**resolved)
        self.u = np.array([port.start_of(k) for port in self.inputs for k in range(port.size)], dtype=object)
        self.y = np.zeros(sum(port.size for port in self.outputs), dtype=object)
        self._bind_views()
        self.setup()

    # -- construction ------------------------------------------------------------------

    @classmethod
    def parameter(cls, name: str) -> Parameter:
        """The declaration of parameter ``name``."""
        for param in cls.parameters:
            if param.name == name:
                return param
        raise ParameterError(
            f"{cls.name or cls.__name__} has no parameter {name!r}; "
            f"valid: {', '.join(p.name for p in cls.parameters) or 'none'}"
        )

    @classmethod
    def _validated(cls, values: dict[str, Any]) -> dict[str, Any]:
        resolved: dict[str, Any] = {}
        for name, value in values.items():
            param = cls.parameter(name)
            label = f"{cls.name}.{name}"
            if param.shape:
                array = np.array(value, dtype=object)
                if array.ndim == 0:  # a scalar given for a vector: every element
                    array = np.full(param.shape, value, dtype=object)
                if array.shape != param.shape:
                    raise ParameterError(
                        f"{label} must have shape {param.shape}, got {array.shape}"
                    )
                flat = [_coerce(param, v, f"{label}[{','.join(str(k + 1) for k in i)}]")
                        for i, v in np.ndenumerate(array)]
                resolved[name] = flat
            else:
                resolved[name] = _coerce(param, value, label)
        out: dict[str, Any] = {}
        for param in cls.parameters:
            value = resolved.get(param.name)
            if value is None:
                value = param.scalar_defaults() if param.shape else param.default
            if param.shape:
                dtype = float if param.type in (float, int) else object
                value = np.array(value, dtype=dtype).reshape(param.shape)
            out[param.name] = value
        return out

    @classmethod
    def from_scalars(cls, values: dict[str, Any]) -> "Model":
        """Construct from FMI scalar names: ``{"Kp[1]": 200.0, "m1": 9.0}``."""
        grouped: dict[str, Any] = {}
        for scalar, value in values.items():
            base, index = split_scalar_name(scalar)
            param = cls.parameter(base)
            if len(index) != len(param.shape) or any(
                not 1 <= i <= n for i, n in zip(index, param.shape)
            ):
                raise ParameterError(
                    f"{cls.name}.{scalar}: no such element; {base} has "
                    + (f"shape {param.shape}" if param.shape else "no elements (it is a scalar)")
                )
            if not param.shape:
                grouped[base] = value
                continue
            array = grouped.setdefault(base, np.array(param.scalar_defaults(), dtype=object).reshape(param.shape))
            array[tuple(i - 1 for i in index)] = value
        return cls(**grouped)

    @classmethod
    def scalar_parameters(cls) -> Iterator[tuple[str, Parameter, int]]:
        """Every scalar parameter element as ``(scalar_name, declaration, flat_index)``."""
        for param in cls.parameters:
            for k, scalar in enumerate(param.scalar_names()):
                yield scalar, param, k

    def _bind_views(self) -> None:
        self.input: dict[str, np.ndarray] = {}
        self.output: dict[str, np.ndarray] = {}
        start = 0
        for port in self.inputs:
            self.input[port.name] = self.u[start : start + port.size]
            start += port.size
        start = 0
        for port in self.outputs:
            self.output[port.name] = self.y[start : start + port.size]
            start += port.size

    # -- behaviour (overridden by subclasses) -----------------------------------------------

    def setup(self) -> None:
        """Derive constants from ``self.p`` and check combinations; raise ParameterError."""

    def reset(self, t0: float) -> None:
        """Initialise the state at time ``t0``."""

    def evaluate(self, t: float) -> None:
        """Write the outputs at time ``t`` into ``self.y``; must not change the state."""
        raise NotImplementedError

    def advance(self, t: float, dt: float) -> None:
        """Advance the state from ``t`` to ``t + dt`` with the inputs held."""

    def text(self, name: str) -> str:
        """Current value of the text output ``name`` (see :class:`TextOutput`)."""
        raise NotImplementedError(f"{self.name} declares no text output {name!r}")

    # -- state ------------------------------------------------------------------------------

    def __reduce__(self) -> tuple[Any, ...]:
        """Copies (``copy.deepcopy``) and pickles rebuild the model from its parameters, so that
        its ports and what ``setup`` keeps of them are views of the copy's own ``u`` and ``y``,
        then take over the values of ``u`` and ``y`` and every other attribute (the state and
        what ``evaluate`` leaves for ``advance``): a copy goes on exactly as the original.

        A field-by-field copy would leave those views pointing at arrays other than the copy's
        ``u`` and ``y``: the copy would read inputs nobody sets and write outputs nobody reads.
        """
        bound = (self.u, self.y)
        attributes = {name: value for name, value in vars(self).items() if not _holds_view_of(value, bound)}
        return _rebuilt, (type(self), vars(self.p).copy()), (self.u.copy(), self.y.copy(), attributes)

    def __setstate__(self, state: tuple[np.ndarray, np.ndarray, dict[str, Any]]) -> None:
        u, y, attributes = state
        self.u[:] = u
        self.y[:] = y
        vars(self).update(attributes)

    def get_state(self) -> dict[str, Any]:
        """The model's state as plain (JSON-serialisable) data."""
        state: dict[str, Any] = {}
        for attr in self.state_attributes:
            value = getattr(self, attr)
            state[attr] = value.tolist() if isinstance(value, np.ndarray) else value
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state obtained from :meth:`get_state`."""
        for attr in self.state_attributes:
            current = getattr(self, attr)
            value = state[attr]
            if isinstance(current, np.ndarray):
                current[...] = np.asarray(value, dtype=current.dtype)
            else:
                setattr(self, attr, value)


def _rebuilt(model_class: type[Model], parameters: dict[str, Any]) -> Model:
    """The model of :meth:`Model.__reduce__`, constructed anew (``__setstate__`` does the rest)."""
    return model_class(**parameters)


def _holds_view_of(value: Any, arrays: tuple[np.ndarray, ...]) -> bool:
    """Whether ``value`` is, or a list, tuple or dict in it holds, an array over the memory of ``arrays``."""
    if isinstance(value, np.ndarray):
        return any(np.may_share_memory(value, a) for a in arrays)
    if isinstance(value, dict):
        return any(_holds_view_of(v, arrays) for v in value.values())
    if isinstance(value, (list, tuple)):
        return any(_holds_view_of(v, arrays) for v in value)
    return False


INTEGRATION_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("integrator", "rk4", "", "fixed-step method: 'rk4' or 'trapezoidal' (Tustin)",
              group="numerical", choices=("rk4", "trapezoidal")),
    Parameter("substeps", 1, "", "integration steps per communication step", min=1, max=100_000,
              group="numerical"),
)


class Plant(Model):
    """A continuous-time plant ``dx/dt = f(t, x, u)`` integrated with a fixed step.

    Subclasses declare ``states`` (ports describing the layout of ``x``), implement
    :meth:`derivatives` and :meth:`initial_state`, and add ``INTEGRATION_PARAMETERS`` to
    their parameters. By default each output port copies the state segment of the same
    name; override :meth:`evaluate` for anything else.

    The state ``self.x`` is a float array updated in place (its identity does not change);
    inside :meth:`advance` the integrator works on it as a list of Python floats, which
    for a handful of states is several times cheaper than numpy arithmetic. A motion that
    leaves the range of floats (a diverged run) leaves a NaN state, for the master to report.
    """

    kind = "plant"
    feedthrough = False
    states: ClassVar[tuple[Port, ...]] = ()
    state_attributes = ("x",)

    def setup(self) -> None:
        self._step = stepper(self.p.integrator)
        self._substeps = self.p.substeps
        offsets: dict[str, slice] = {}
        start = 0
        for port in self.states:
            offsets[port.name] = slice(start, start + port.size)
            start += port.size
        self.state_slices = offsets
        # outputs that copy a state segment, as (y start, x start, size) runs: neighbours in
        # both merged, so that outputs which are the whole state in order are one copy
        runs: list[list[int]] = []
        y_start = 0
        for port in self.outputs:
            if port.name in offsets:
                x_start = offsets[port.name].start
                if runs and runs[-1][0] + runs[-1][2] == y_start and runs[-1][1] + runs[-1][2] == x_start:
                    runs[-1][2] += port.size
                else:
                    runs.append([y_start, x_start, port.size])
            y_start += port.size
        self._output_slices = [(self.y[y0 : y0 + n], slice(x0, x0 + n)) for y0, x0, n in runs]

    def reset(self, t0: float) -> None:
        self.x = np.array(self.initial_state(), dtype=float)

    def initial_state(self) -> np.ndarray:
        """State at the start of a run, from the parameters."""
        raise NotImplementedError

    def derivatives(self, t: float, x: Sequence[float]) -> list[float]:
        """``dx/dt`` at ``(t, x)`` with the current inputs ``self.u``.

        ``x`` is any sequence of floats in the layout of ``states`` (the integrators pass a
        list); the result is a list of floats of the same length.
        """
        raise NotImplementedError

    def evaluate(self, t: float) -> None:
        for view, segment in self._output_slices:
            view[:] = self.x[segment]

    def advance(self, t: float, dt: float) -> None:
        n = self._substeps
        h = dt / n
        x = self.x.tolist()
        try:
            for k in range(n):
                x = self._step(self.derivatives, t + k * h, x, h)
        except (ValueError, ArithmeticError) as error:
            if not _left_float_range(error):
                raise
            x = [math.nan] * len(x)
        if not math.isfinite(sum(x)):
            x = [math.nan] * len(x)
        self.x[:] = x


def _left_float_range(error: Exception) -> bool:
    """Whether ``error`` is how Python float arithmetic reports a motion that has diverged
    (``math.cos(inf)``, an overflow, a division by a zero that NaN or inf produced).

    numpy arithmetic would have returned inf or NaN there; :meth:`Plant.advance` sets the
    state to NaN instead, so that the master's check of non-finite outputs names the variable
    and the time, as it does for any diverged run (a plant's own ParameterError is raised).
    """
    if isinstance(error, ParameterError):
        return False
    if isinstance(error, ValueError):
        return str(error) == "math domain error"
    return isinstance(error, (OverflowError, ZeroDivisionError))


class Source(Model):
    """A signal source: outputs are a function of time only (references, disturbances)."""

    feedthrough = False

    def evaluate(self, t: float) -> None:
        raise NotImplementedError
