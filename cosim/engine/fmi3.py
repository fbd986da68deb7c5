"""Master components for FMI 3.0 FMUs: co-simulation, and model exchange integrated by the master.

Both sit behind the master's narrow seam (:class:`cosim.engine.components.Component`):
``connect_inputs / start / write_outputs_into / set_inputs / get_outputs / do_step /
text_outputs / close / diagnostic``, with ``output_names``, ``variables`` and
``feedthrough``; both take the master's row as their outputs' buffer
(:class:`cosim.engine.components.BufferedOutputs`).

:class:`Fmi3CoSimulationComponent`
    An FMI 3.0 co-simulation FMU: ``fmi3SetFloat64`` / ``fmi3GetFloat64`` /
    ``fmi3DoStep`` straight through ctypes with preallocated arrays, as
    :class:`cosim.engine.fmi2.Fmi2CoSimulationComponent` does for FMI 2.0.
:class:`Fmi3ModelExchangeComponent`
    An FMI 3.0 model-exchange FMU whose continuous states the master integrates over each
    communication interval with the inputs held (zero-order hold): fixed-step RK4 with
    ``substeps`` steps per interval (:func:`plant_models.integrators.rk4_step`, the very
    method of the plants' own co-simulation integrator, so both interfaces of one plant
    agree to round-off), or CVODE (SUNDIALS, through ``fmpy.sundials.CVodeSolver``) with
    ``rtol``, ``atol`` and ``max_step``.

Model-exchange calling sequence (FMI 3.0, section 3): ``fmi3InstantiateModelExchange``,
parameters, ``fmi3EnterInitializationMode(t0)``, ``fmi3ExitInitializationMode`` (now in
Event Mode), ``fmi3SetTime(t0)``, ``fmi3UpdateDiscreteStates`` until no update is needed,
``fmi3EnterContinuousTimeMode``, ``fmi3GetContinuousStates``; then per interval
``fmi3SetTime`` / ``fmi3SetContinuousStates`` / ``fmi3GetContinuousStateDerivatives`` for
every stage the integrator needs, the FMU left at the interval's end state and time (so
outputs read there belong to ``t + h``), ``fmi3CompletedIntegratorStep`` after each
integrator step if the FMU needs it. Events: a step event (from
``fmi3CompletedIntegratorStep``) or a time event (``nextEventTime`` of
``fmi3UpdateDiscreteStates``, the interval is split there) is handled in Event Mode
(``fmi3EnterEventMode``, ``fmi3UpdateDiscreteStates`` until converged, states and
nominals re-read if the FMU says they changed, CVODE restarted); discrete inputs are set in
Event Mode. State events: the event indicators are read after every integrator step; a
domain change (``z > 0`` <-> ``z <= 0``) is located inside the step -- by RK4 re-integrated
from the step's start (:func:`cosim.engine.events.locate_crossing`, to 1e-12 s), by CVODE's
own root finding -- the step is cut at the first point past the crossing, the event handled
there as above, the indicators re-read as the new reference, and the integration resumed
(a chain of events that does not settle is an error: :class:`cosim.engine.events.EventStorm`).
The FMI 2.0 model-exchange component (:mod:`cosim.engine.fmi2_me`) is a subclass that
replaces only the FMI calls. Clocks are refused.

The per-step calls skip what the FMU already has: with RK4 the first stage's state and
time are the previous step's end, and the second and third stages share a time, so an RK4
step costs 4 derivative calls, 4 state calls and 2 or 3 time calls
(benchmarks/bench_interfaces.py measures what that costs).
"""
from __future__ import annotations

import ctypes
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from cosim.adapter.layout import VariableSpec
from cosim.core.errors import ConfigurationError, SimulationError
from cosim.engine.components import STATUS_LABELS, BufferedOutputs, Component, FmuCache
from cosim.engine.events import EventStorm, crossed, locate_crossing
from cosim.engine.fmu_info import array_shape, check_interface, check_model_exchange, interfaces_of, read_fmu
from cosim.engine.settings import SolverSettings
from plant_models.integrators import rk4_step

__all__ = ["Fmi3CoSimulationComponent", "Fmi3ModelExchangeComponent", "fmi3_component"]

MAX_EVENT_ITERATIONS = 100


# -- components ----------------------------------------------------------------------------------

class _Fmi3Component(BufferedOutputs):
    """What both FMI 3.0 components share: logging, parameters, input/output transfer."""

    interface = ""

    def __init__(self, name: str, variables: dict[str, VariableSpec], path: Path,
                 parameters: dict[str, Any], cache: FmuCache, feedthrough: bool | None = None) -> None:
        super().__init__(name, variables)
        self.path = Path(path)
        self.parameters = parameters
        self.cache = cache
        self.info = read_fmu(self.path)
        self.feedthrough = bool(self.info.feedthrough if feedthrough is None else feedthrough)
        self.messages: list[str] = []
        self._fmu: Any = None
        self._instantiated = False
        self._initialized = False

    # -- logging -----------------------------------------------------------------------------

    def _log(self, environment: Any, status: int, category: bytes, message: bytes) -> None:
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
        text = message.decode("utf-8", "replace") if message else ""
        self.messages.append(f"[{label}] {text}")

    def diagnostic(self) -> str:
        return self.last_error()

    def last_error(self) -> str:
        """First line of the FMU's most recent error message (a model's own error comes
        before the wrapper's generic fatal one, so errors are preferred)."""
        for level in ("[error]", "[fatal]"):
            for message in reversed(self.messages):
                if message.startswith(level):
                    first = message[len(level):].strip().split("\n", 1)[0]
                    return first or message
        return ""

    def _failed(self, call: str, detail: str = "", t: float | None = None) -> SimulationError:
        when = f" at t = {t:g} s" if t is not None else ""
        reason = self.last_error() or detail
        return SimulationError(f"{self.name}: {call} failed{when}" + (f": {reason}" if reason else ""))

    def _guard(self, call: str, function: Any, *args: Any) -> Any:
        """Call an fmpy wrapper; an FMI error becomes a SimulationError with the FMU's message."""
        from fmpy.fmi1 import FMICallException

        try:
            return function(*args)
        except FMICallException as error:
            raise self._failed(call, str(error)) from None

    def _raise_logged_error(self, call: str) -> None:
        """pythonfmu3 returns fmi3OK unless Python raised (which our adapter never lets
        happen): a failed call is known by the error it logged."""
        if self.last_error():
            raise self._failed(call)

    def _check(self, status: int, call: str, t: float | None = None) -> None:
        if status > 1:  # worse than fmi3Warning
            label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
            raise self._failed(call, f"status {label}", t)

    # -- life cycle ----------------------------------------------------------------------------

    def _description(self) -> tuple[str, Any]:
        unzipped, description = self.cache.get(self.path)
        if not description.fmiVersion.startswith("3."):
            raise ConfigurationError(f"{self.name}: {self.path.name} is an FMI {description.fmiVersion} FMU, not FMI 3.0")
        return unzipped, description

    def _apply_parameters(self, description: Any) -> None:
        types = {v.name: v.type for v in description.modelVariables}
        setters = {"Float64": self._fmu.setFloat64, "Float32": self._fmu.setFloat32,
                   "Int8": self._fmu.setInt8, "UInt8": self._fmu.setUInt8, "Int16": self._fmu.setInt16,
                   "UInt16": self._fmu.setUInt16, "Int32": self._fmu.setInt32, "UInt32": self._fmu.setUInt32,
                   "Int64": self._fmu.setInt64, "UInt64": self._fmu.setUInt64, "Enumeration": self._fmu.setInt64,
                   "Boolean": self._fmu.setBoolean, "String": self._fmu.setString}
        grouped: dict[str, tuple[list[int], list[Any]]] = {}
        arrays: dict[str, list[Any]] = {}  # an array parameter is set whole: its start values, then the given ones
        for name, value in self.parameters.items():
            spec = self.variables[name]
            if name not in types:  # an element of an FMI 3.0 array
                elements = arrays.setdefault(spec.owner, [s.start for s in self.variables.values()
                                                          if s.owner == spec.owner])
                elements[spec.index] = value
                continue
            kind = types[name]
            refs, values = grouped.setdefault(kind, ([], []))
            refs.append(spec.value_reference)
            if kind.startswith("Float"):
                value = float(value)
            elif kind == "Boolean":
                value = bool(value)
            elif kind == "String":
                value = str(value)
            else:
                value = int(value)
            values.append(value)
        for kind, (refs, values) in grouped.items():
            if kind not in setters:
                raise ConfigurationError(f"{self.name}: cannot set {kind} parameters")
            self._guard(f"setting {kind} parameters", setters[kind], refs, values)
        for owner, elements in arrays.items():
            kind = types[owner]
            if kind not in setters:
                raise ConfigurationError(f"{self.name}: cannot set {kind} parameters")
            convert = float if kind.startswith("Float") else bool if kind == "Boolean" else int
            reference = next(s.value_reference for s in self.variables.values() if s.owner == owner)
            self._guard(f"setting array {owner}", setters[kind], [reference], [convert(v) for v in elements])

    def _prepare_transfer(self) -> None:
        from fmpy.fmi3 import fmi3Float64, fmi3ValueReference

        dll = self._fmu.dll
        self._set_float64, self._get_float64 = dll.fmi3SetFloat64, dll.fmi3GetFloat64
        self._instance = self._fmu.component
        self._split_transfers()
        self._real_buffers(fmi3ValueReference, fmi3Float64)

    def _real_buffers(self, reference_type: type, real_type: type) -> None:
        """The value references and ctypes buffers of the Real inputs and outputs (typed ones
        after them in the output row), in the FMI version's ctypes types."""
        real_in, real_out = self._typed_in.float_names, self._typed_out.float_names  # Real outputs come first
        n_in, n_out = len(real_in), len(self.output_names)
        self._in_vr = (reference_type * n_in)(*[self.variables[n].value_reference for n in real_in])
        self._out_vr = (reference_type * len(real_out))(*[self.variables[n].value_reference for n in real_out])
        self._in_buf = (real_type * n_in)()
        self._out_buf = (real_type * n_out)()
        self._in_view = np.ctypeslib.as_array(self._in_buf) if n_in else np.zeros(0)
        self._out_view = np.ctypeslib.as_array(self._out_buf) if n_out else np.zeros(0)
        self._n_in, self._n_out, self._n_real_out = n_in, n_out, len(real_out)

    def _split_transfers(self) -> None:
        """The inputs' and outputs' typed (non-Float64) transfers (:mod:`cosim.engine.typed`)."""
        from cosim.engine.typed import TypedTransfer

        description = self.cache.get(self.path)[1]
        self._typed_in = TypedTransfer(self._fmu, description, self.input_names, self.variables)
        self._typed_out = TypedTransfer(self._fmu, description, self.output_names, self.variables)

    def _real_inputs(self, values: np.ndarray) -> np.ndarray:
        """Set the typed inputs of ``values``; return its Float64 part."""
        if self._typed_in.typed:
            self._guard("setting non-Float64 inputs", self._typed_in.write_from, values)
            return values[self._typed_in.float_positions]
        return values

    def set_inputs(self, values: np.ndarray) -> None:
        values = self._real_inputs(values)
        if self._n_in:
            self._in_view[:] = values
            status = self._set_float64(self._instance, self._in_vr, self._n_in, self._in_buf, self._n_in)
            if status > 1:
                self._check(status, "fmi3SetFloat64")

    def get_outputs(self) -> np.ndarray:
        if self._n_out:
            n = self._n_real_out
            status = self._get_float64(self._instance, self._out_vr, n, self._out_buf, n)
            if status > 1:
                self._check(status, "fmi3GetFloat64")
            if self._typed_out.typed:
                self._guard("getting non-Float64 outputs", self._typed_out.read_into, self._out_view)
        return self._out_view

    def text_outputs(self) -> dict[str, str]:
        if not self.text_output_names or not self._initialized:
            return {}
        refs = [self.variables[n].value_reference for n in self.text_output_names]
        values = self._guard("fmi3GetString", self._fmu.getString, refs)
        return {name: value.decode("utf-8") if isinstance(value, bytes) else value
                for name, value in zip(self.text_output_names, values)}

    def close(self) -> None:
        fmu, self._fmu = self._fmu, None
        if fmu is None:
            return
        try:
            if self._initialized:
                fmu.fmi3Terminate(fmu.component)
        except Exception:  # closing must not mask the error that ended the run
            pass
        finally:
            if self._instantiated:
                fmu.freeInstance()

    def _instantiate(self, fmu_class: type, identifier: str, unzipped: str, description: Any,
                     **kwargs: Any) -> None:
        self._fmu = fmu_class(guid=description.guid, unzipDirectory=unzipped, modelIdentifier=identifier,
                              instanceName=self.name)
        self.messages.clear()
        try:
            self._fmu.instantiate(logMessage=self._log, **kwargs)
        except Exception as error:
            raise SimulationError(f"{self.name}: cannot instantiate {self.path.name}: {error}"
                                  + (f": {self.last_error()}" if self.last_error() else "")) from None
        self._instantiated = True


class Fmi3CoSimulationComponent(_Fmi3Component):
    """An FMI 3.0 co-simulation FMU driven through fmpy's ctypes bindings.

    Parameters
    ----------
    name : str
        Instance name.
    variables : dict of str to VariableSpec
        The FMU's variables (:func:`read_fmu`, or ``cosim.adapter.layout.variable_layout`` of
        a catalogue model: its FMI 3.0 FMU has the same value references).
    path : path
        The ``.fmu`` file.
    parameters : dict
        Scalar name -> value, applied before initialisation.
    cache : FmuCache
        Extracts the FMU once per run.
    feedthrough : bool, optional
        Whether outputs depend directly on inputs; default from the ModelStructure.
    """

    interface = "cs"

    def start(self, start_time: float, stop_time: float) -> None:
        from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64

        unzipped, description = self._description()
        if description.coSimulation is None:
            raise ConfigurationError(f"{self.name}: {self.path.name} has no CoSimulation interface")
        if start_time != 0 and "pythonfmu3" in (description.generationTool or "").lower():
            raise ConfigurationError(
                f"{self.name}: {self.path.name} cannot start at t = {start_time:g} s as a co-simulation FMU: "
                "pythonfmu3 does not pass the start time on (its outputs before the first step would be at t = 0)")
        self._instantiate(FMU3Slave, description.coSimulation.modelIdentifier, unzipped, description)
        fmu = self._fmu
        self._apply_parameters(description)
        self._guard("fmi3EnterInitializationMode", fmu.enterInitializationMode, None, start_time, stop_time)
        self._guard("fmi3ExitInitializationMode", fmu.exitInitializationMode)
        self._initialized = True
        self._raise_logged_error("initialisation")
        self._prepare_transfer()
        self._do_step = fmu.dll.fmi3DoStep
        self._event = fmi3Boolean()
        self._terminate = fmi3Boolean()
        self._early = fmi3Boolean()
        self._last_time = fmi3Float64()
        self._flags = (ctypes.byref(self._event), ctypes.byref(self._terminate), ctypes.byref(self._early),
                       ctypes.byref(self._last_time))

    def do_step(self, t: float, h: float) -> None:
        status = self._do_step(self._instance, t, h, True, *self._flags)
        if status > 1:
            self._check(status, "fmi3DoStep", t)
        if self._terminate.value:
            raise self._failed("fmi3DoStep", "the FMU requested termination", t)


def _continuous_states(description: Any, path: Path) -> int:
    """The number of continuous states an FMI 3.0 modelDescription declares (an array
    derivative counts its elements)."""
    by_reference = {v.valueReference: v for v in description.modelVariables}
    count = 0
    for unknown in description.derivatives:
        variable = unknown.variable
        count += int(np.prod(array_shape(variable, by_reference, path))) if variable.dimensions else 1
    return count


class _NoInput:
    """The ``input`` fmpy's CVodeSolver applies in its root function: the master holds the
    inputs over the interval, so there is nothing to apply."""

    def apply(self, time: float, **kwargs: Any) -> None:
        pass


class Fmi3ModelExchangeComponent(_Fmi3Component):
    """An FMI 3.0 model-exchange FMU, integrated by the master with its inputs held.

    Parameters
    ----------
    name, variables, path, parameters, cache, feedthrough
        As for :class:`Fmi3CoSimulationComponent`. ``feedthrough`` defaults to the
        ModelStructure (our plants: no output depends on an input).
    solver : SolverSettings
        RK4 (``substeps`` per interval; default the FMU's ``substeps`` parameter, else 1)
        or CVODE (``rtol``, ``atol`` times each state's nominal, ``max_step``).

    Attributes
    ----------
    derivative_calls : int
        ``fmi3GetContinuousStateDerivatives`` calls so far (the benchmark reports it).
    """

    interface = "me"
    _api = "fmi3"  # prefix of the FMI calls named in messages
    _derivatives_name = "fmi3GetContinuousStateDerivatives"

    def __init__(self, name: str, variables: dict[str, VariableSpec], path: Path,
                 parameters: dict[str, Any], cache: FmuCache, feedthrough: bool | None = None,
                 solver: SolverSettings | None = None) -> None:
        super().__init__(name, variables, path, parameters, cache, feedthrough)
        check_model_exchange(self.info, f"{name}: {self.path.name}")
        self.solver = solver or SolverSettings()
        self.substeps = self.solver.substeps or self._substeps_parameter()
        self.derivative_calls = 0
        self._cvode: Any = None

    def _substeps_parameter(self) -> int:
        spec = self.variables.get("substeps")
        if spec is None or spec.causality != "parameter" or spec.type != "Integer":
            return 1
        return int(self.parameters.get("substeps", spec.start or 1))

    # -- start ------------------------------------------------------------------------------------

    def start(self, start_time: float, stop_time: float) -> None:
        from fmpy.fmi3 import FMU3Model, fmi3Boolean

        unzipped, description = self._description()
        self._instantiate(FMU3Model, description.modelExchange.modelIdentifier, unzipped, description)
        fmu = self._fmu
        self._apply_parameters(description)
        self._guard("fmi3EnterInitializationMode", fmu.enterInitializationMode, None, start_time, stop_time)
        self._guard("fmi3ExitInitializationMode", fmu.exitInitializationMode)
        self._initialized = True
        self._raise_logged_error("initialisation")
        dll = fmu.dll
        self._instance = fmu.component
        self._set_time_call = dll.fmi3SetTime
        self._set_states_call = dll.fmi3SetContinuousStates
        self._get_derivatives_call = dll.fmi3GetContinuousStateDerivatives
        self._get_states_call = dll.fmi3GetContinuousStates
        self._get_nominals_call = dll.fmi3GetNominalsOfContinuousStates
        self._get_indicators_call = dll.fmi3GetEventIndicators
        self._completed_step_call = dll.fmi3CompletedIntegratorStep
        self._needs_completed_step = bool(description.modelExchange.needsCompletedIntegratorStep)
        self._enter_event, self._terminate = fmi3Boolean(), fmi3Boolean()
        self._completed_flags = (ctypes.byref(self._enter_event), ctypes.byref(self._terminate))
        nx = _continuous_states(description, self.path)
        reported = self._guard("fmi3GetNumberOfContinuousStates", fmu.getNumberOfContinuousStates)
        if reported != nx:
            raise SimulationError(f"{self.name}: the FMU reports {reported} continuous states, "
                                  f"its modelDescription.xml {nx}")
        self._nx = nx
        self._fmu_time = math.nan
        self._set_time(start_time)  # pythonfmu3 FMUs do not learn the start time otherwise
        self._begin_integration(description, start_time)

    def _begin_integration(self, description: Any, start_time: float) -> None:
        """What follows initialisation in both FMI versions, the FMU in Event Mode at
        ``start_time``: buffers, the event iteration, Continuous-Time Mode, states, nominals,
        event indicators, inputs and outputs, CVODE."""
        fmu = self._fmu
        nx = self._nx
        self._nz = description.numberOfEventIndicators
        self._z_buf = (ctypes.c_double * max(self._nz, 1))()
        self._z_view = np.ctypeslib.as_array(self._z_buf)[: self._nz]
        self._storm = EventStorm(self.name)
        self.events = {"time": 0, "state": 0, "step": 0, "input": 0}
        self.event_times: list[float] = []
        self._x_buf = (ctypes.c_double * max(nx, 1))()
        self._x_view = np.ctypeslib.as_array(self._x_buf)[:nx]
        self._dx_buf = (ctypes.c_double * max(nx, 1))()
        self._dx_view = np.ctypeslib.as_array(self._dx_buf)[:nx]
        self._nominal_buf = (ctypes.c_double * max(nx, 1))()
        self._time = start_time
        self._next_event = math.inf
        self._update_discrete_states(start_time)
        self._guard(f"{self._api}EnterContinuousTimeMode", fmu.enterContinuousTimeMode)
        self._read_states()
        self._read_nominals()
        self._z = self._indicators()
        self._prepare_transfer()
        self._discrete_positions = np.array([k for k, n in enumerate(self.input_names)
                                             if self.variables[n].variability == "discrete"], dtype=int)
        self._discrete_inputs = bool(len(self._discrete_positions))
        self._continuous_inputs = np.array([self.variables[n].variability != "discrete" for n in self.input_names],
                                           dtype=bool)
        self._last_inputs = np.full(len(self.input_names), np.nan)
        self._last_discrete = np.full(len(self._discrete_positions), np.nan)
        self._held = np.full(self._n_in, np.nan)  # inputs of the last (re)start of CVODE
        if self.solver.solver == "cvode" and nx:
            self._start_cvode(start_time)

    def _read_states(self) -> None:
        if self._nx:
            self._check(self._get_states_call(self._instance, self._x_buf, self._nx),
                        f"{self._api}GetContinuousStates")
        self._x = self._x_view.copy()
        self._fmu_x = self._x  # the state vector the FMU holds
        self._restart = True

    def _read_nominals(self) -> None:
        if self._nx:
            self._check(self._get_nominals_call(self._instance, self._nominal_buf, self._nx),
                        f"{self._api}GetNominalsOfContinuousStates")
        self._nominals = np.ctypeslib.as_array(self._nominal_buf)[: self._nx].copy()
        if self._cvode is not None:
            self._set_tolerances()

    # -- FMU calls ------------------------------------------------------------------------------

    def _set_time(self, t: float) -> None:
        if t != self._fmu_time:
            status = self._set_time_call(self._instance, t)
            if status > 1:
                self._check(status, f"{self._api}SetTime", t)
            self._fmu_time = t

    def _set_states(self, x: Sequence[float]) -> None:
        if x is not self._fmu_x:
            self._x_buf[: self._nx] = x  # a list (RK4's stages) or an array, into the ctypes buffer
            status = self._set_states_call(self._instance, self._x_buf, self._nx)
            if status > 1:
                self._check(status, f"{self._api}SetContinuousStates", self._fmu_time)
            self._fmu_x = x

    def _derivatives(self, t: float, x: Sequence[float]) -> list[float]:
        """``dx/dt`` at ``(t, x)`` with the held inputs: the right-hand side RK4 sees (floats,
        as ``plant_models.integrators.rk4_step`` works on lists: numpy scalars in its list
        arithmetic cost more than the FMU call)."""
        self._set_time(t)
        self._set_states(x)
        self.derivative_calls += 1
        status = self._get_derivatives_call(self._instance, self._dx_buf, self._nx)
        if status > 1:
            self._check(status, self._derivatives_name, t)
        return self._dx_view.tolist()

    def _completed_integrator_step(self, t: float) -> None:
        if not self._needs_completed_step:
            return
        status = self._completed_step_call(self._instance, True, *self._completed_flags)
        if status > 1:
            self._check(status, f"{self._api}CompletedIntegratorStep", t)
        if self._terminate.value:
            raise self._failed(f"{self._api}CompletedIntegratorStep", "the FMU requested termination", t)
        if self._enter_event.value:
            self._event(t, kind="step")

    # -- events ---------------------------------------------------------------------------------

    _update_name = "fmi3UpdateDiscreteStates"

    def _discrete_update(self) -> tuple[bool, bool, bool, bool, bool, float]:
        """One call of the event iteration: (update needed, terminate, nominals changed,
        states changed, next event time defined, next event time)."""
        return self._guard(self._update_name, self._fmu.updateDiscreteStates)

    def _update_discrete_states(self, t: float) -> None:
        """Event iteration in Event Mode at ``t`` (the FMU must be in Event Mode)."""
        for _ in range(MAX_EVENT_ITERATIONS):
            need_update, terminate, nominals_changed, values_changed, next_defined, next_time = self._discrete_update()
            if terminate:
                raise self._failed(self._update_name, "the FMU requested termination", t)
            if not need_update:
                break
        else:
            raise SimulationError(f"{self.name}: event iteration at t = {t:g} s did not converge "
                                  f"in {MAX_EVENT_ITERATIONS} {self._update_name} calls")
        self._next_event = next_time if next_defined else math.inf
        if next_defined and next_time <= t:
            raise SimulationError(f"{self.name}: next time event {next_time:g} s is not after t = {t:g} s")
        self._pending = (nominals_changed, values_changed)

    def _event(self, t: float, apply_inputs: bool = False, kind: str = "time") -> None:
        """Handle an event at ``t``: Event Mode, event iteration, back to Continuous-Time Mode.
        ``kind`` (``"time"``, ``"state"``, ``"step"``, ``"input"``) is what is counted."""
        fmu = self._fmu
        self.events[kind] += 1
        self._guard(f"{self._api}EnterEventMode", fmu.enterEventMode)
        if apply_inputs:
            self._in_view[:] = self._real_inputs(self._last_inputs)
            self._send_inputs()
        self._update_discrete_states(t)
        self._guard(f"{self._api}EnterContinuousTimeMode", fmu.enterContinuousTimeMode)
        nominals_changed, values_changed = self._pending
        if values_changed:
            self._read_states()
        if nominals_changed:
            self._read_nominals()
        self._z = self._indicators()  # the new reference of the indicators' domains
        self._restart = True

    def _state_event(self, t: float) -> None:
        """A state event located at ``t`` (the FMU at ``t``, past the crossing)."""
        self.event_times.append(t)
        self._storm.note(t)
        self._event(t, kind="state")

    def _indicators(self) -> np.ndarray:
        """The event indicators at the FMU's current time and states (a copy)."""
        if self._nz:
            status = self._get_indicators_call(self._instance, self._z_buf, self._nz)
            if status > 1:
                self._check(status, f"{self._api}GetEventIndicators", self._fmu_time)
        return self._z_view.copy()

    # -- the seam -------------------------------------------------------------------------------

    def _send_inputs(self) -> None:
        status = self._set_float64(self._instance, self._in_vr, self._n_in, self._in_buf, self._n_in)
        if status > 1:
            self._check(status, "fmi3SetFloat64")

    def set_inputs(self, values: np.ndarray) -> None:
        if not len(self.input_names):
            return
        self._last_inputs = np.array(values, dtype=float)
        if self._discrete_inputs:
            # discrete inputs change only in Event Mode, entered where one of them changed
            discrete = self._last_inputs[self._discrete_positions]
            if not np.array_equal(discrete, self._last_discrete):
                self._last_discrete = discrete
                self._event(self._time, apply_inputs=True, kind="input")
                return
        # Continuous-Time Mode: the continuous inputs only (Float64 through the fast path)
        floats = self._typed_in.float_positions
        if floats is not None:
            self._guard("setting Float32 inputs", self._typed_in.write_from, values, self._continuous_inputs)
            values = values[floats]
        self._in_view[:] = values
        self._send_inputs()

    def do_step(self, t: float, h: float) -> None:
        self._set_time(t)
        end = t + h
        start = t
        while start < self._next_event < end and not math.isclose(self._next_event, end):
            event_time = self._next_event  # a time event inside the interval: stop there
            self._integrate(start, event_time - start, h)
            self._set_time(event_time)
            self._event(event_time)
            start = event_time
        self._integrate(start, h if start == t else end - start, h)
        self._set_time(end)
        if math.isclose(self._next_event, end):
            self._event(end)
        self._time = end

    def _integrate(self, t: float, length: float, h: float) -> None:
        """Advance the states from ``t`` over ``length`` (a whole interval ``h`` or part of one)."""
        if not self._nx:
            return
        if self.solver.solver == "rk4":
            n = self.substeps if length == h else max(1, math.ceil(self.substeps * length / h - 1e-9))
            dt = length / n
            start = t
            for k in range(n):
                end = t + (k + 1) * dt
                while True:  # one RK4 step, or several where state events cut it
                    x = self._x
                    x_end = rk4_step(self._derivatives, start, x, end - start)
                    self._set_states(x_end)
                    if self._nz:
                        z_end = self._indicators()
                        if crossed(self._z, z_end):
                            start = self._rk4_state_event(start, x, end, x_end, z_end)
                            if start < end:
                                continue
                            break
                        self._z = z_end
                    self._x = x_end
                    self._completed_integrator_step(end)
                    start = end
                    break
        else:
            self._cvode_step(t, t + length)

    def _rk4_state_event(self, start: float, x: Sequence[float], end: float, x_end: Sequence[float],
                         z_end: np.ndarray) -> float:
        """Locate a crossing inside the RK4 step ``start -> end`` from ``x`` (re-integrated
        from ``start`` for each trial time), finish the shortened step at the first point
        past it, handle the event there and return its time."""
        def indicators_at(time: float) -> np.ndarray:
            self._set_states(rk4_step(self._derivatives, start, x, time - start))
            self._set_time(time)
            return self._indicators()

        crossing = locate_crossing(indicators_at, start, end, self._z, z_end)
        if crossing.time < end:
            x_end = rk4_step(self._derivatives, start, x, crossing.time - start)
        self._set_states(x_end)
        self._set_time(crossing.time)
        self._x = x_end
        self._completed_integrator_step(crossing.time)  # the accepted, shortened step
        self._state_event(crossing.time)
        return crossing.time

    # -- CVODE ----------------------------------------------------------------------------------

    def _start_cvode(self, start_time: float) -> None:
        from fmpy.sundials import CVodeSolver
        from fmpy.sundials.libraries import sundials_cvode
        from fmpy.sundials.sundials_types import sunrealtype

        nx = self._nx
        instance = self._instance

        def get_x(pointer: Any, n: int) -> None:
            ctypes.memmove(pointer, self._x.ctypes.data, 8 * n)

        def set_x(pointer: Any, n: int) -> None:
            self._fmu_x = None  # the FMU holds a trial state now
            status = self._set_states_call(instance, pointer, n)
            if status > 1:
                self._callback_status = status

        def get_dx(pointer: Any, n: int) -> None:
            self.derivative_calls += 1
            status = self._get_derivatives_call(instance, pointer, n)
            if status > 1:
                self._callback_status = status

        def set_time(t: float) -> None:
            self._fmu_time = t
            status = self._set_time_call(instance, t)
            if status > 1:
                self._callback_status = status

        def get_nominals(pointer: Any, n: int) -> None:
            ctypes.memmove(pointer, self._nominals.ctypes.data, 8 * n)

        def get_z(pointer: Any, n: int) -> None:
            status = self._get_indicators_call(instance, pointer, n)
            if status > 1:
                self._callback_status = status

        self._callback_status = 0
        max_step = self.solver.max_step if self.solver.max_step is not None else math.inf
        self._cvode = CVodeSolver(nx=nx, nz=self._nz, get_x=get_x, set_x=set_x, get_dx=get_dx, get_z=get_z,
                                  get_nominals=get_nominals, set_time=set_time, input=_NoInput(),
                                  startTime=start_time, maxStep=max_step,
                                  relativeTolerance=self.solver.rtol, maxNumSteps=100_000)
        self._cvode_x = np.ctypeslib.as_array(self._cvode.px, (nx,))
        self._set_stop_time = sundials_cvode.CVodeSetStopTime
        self._set_stop_time.argtypes = [ctypes.c_void_p, sunrealtype]
        self._set_stop_time.restype = ctypes.c_int
        self._cvode_time = sunrealtype(0.0)
        self._set_tolerances()
        if self._nz:  # CVODE's dense output, to step past a root where an indicator is exactly 0
            from fmpy.sundials.nvector_serial import NV_DATA_S, N_VNew_Serial
            from fmpy.sundials.sundials_nvector import N_Vector

            self._get_dky = sundials_cvode.CVodeGetDky
            self._get_dky.argtypes = [ctypes.c_void_p, sunrealtype, ctypes.c_int, N_Vector]
            self._get_dky.restype = ctypes.c_int
            self._get_current_time = sundials_cvode.CVodeGetCurrentTime
            self._get_current_time.argtypes = [ctypes.c_void_p, ctypes.POINTER(sunrealtype)]
            self._get_current_time.restype = ctypes.c_int
            self._dky = N_VNew_Serial(nx, self._cvode.sunctx)
            self._dky_view = np.ctypeslib.as_array(NV_DATA_S(self._dky), (nx,))

    def _set_tolerances(self) -> None:
        from fmpy.sundials.cvode import CVodeSVtolerances

        solver = self._cvode
        solver.npabstol[:] = self.solver.atol * self._nominals
        if CVodeSVtolerances(solver.cvode_mem, self.solver.rtol, solver.abstol) != 0:
            raise SimulationError(f"{self.name}: CVODE rejected the tolerances")

    def _cvode_step(self, t: float, end: float) -> None:
        """CVODE from ``t`` to ``end``; at each root it returns (the first point past a
        crossing), the step is accepted there, the state event handled and CVODE restarted."""
        from fmpy.sundials.cvode import CV_NORMAL, CV_ROOT_RETURN, CVode, CVodeReInit

        solver = self._cvode
        while True:
            if self._restart or not np.array_equal(self._held, self._in_view):
                # the held inputs jump at t (or an event changed the FMU): restart the BDF history
                self._cvode_x[:] = self._x
                if CVodeReInit(solver.cvode_mem, t, solver.x) != 0:
                    raise SimulationError(f"{self.name}: CVODE could not restart at t = {t:g} s")
                self._held[:] = self._in_view
                self._restart = False
            self._set_stop_time(solver.cvode_mem, end)
            self._callback_status = 0
            flag = CVode(solver.cvode_mem, end, solver.x, ctypes.byref(self._cvode_time), CV_NORMAL)
            if self._callback_status > 1:
                self._check(self._callback_status, "a model-exchange call during CVODE's step", t)
            if flag < 0:
                info = solver.error_info
                detail = info[3] if info else f"flag {flag}"
                raise SimulationError(f"{self.name}: CVODE failed between t = {t:g} s and {end:g} s: {detail}"
                                      + (f" ({self.last_error()})" if self.last_error() else ""))
            reached = self._cvode_time.value if flag == CV_ROOT_RETURN else end
            self._x = self._cvode_x.copy()
            self._set_time(reached)
            self._fmu_x = None
            self._set_states(self._x)
            event_time = None
            if self._nz:
                z = self._indicators()
                if crossed(self._z, z):
                    event_time = reached
                elif flag == CV_ROOT_RETURN:  # CVODE stops where z = 0; FMI's domain changes just past
                    event_time = self._past_cvode_root(reached, z)
                else:
                    self._z = z
            if event_time is None:
                if flag == CV_ROOT_RETURN:  # z touched 0 and turned back: no event, CVODE goes on
                    t = reached
                    continue
                self._completed_integrator_step(end)
                return
            self._completed_integrator_step(event_time)
            self._state_event(event_time)
            if event_time >= end:
                return
            t = event_time

    def _past_cvode_root(self, root: float, z_root: np.ndarray) -> float | None:
        """The first point past CVODE's root ``root`` where an indicator has changed domain
        (located to 1e-12 s on CVODE's dense output over its last step), with the FMU and
        ``_x`` set there; None, the FMU left at ``root``, if none changes in that step."""
        from fmpy.sundials.sundials_types import sunrealtype

        mem = self._cvode.cvode_mem
        current = sunrealtype(0.0)
        self._get_current_time(mem, ctypes.byref(current))

        def indicators_at(time: float) -> np.ndarray:
            if self._get_dky(mem, time, 0, self._dky) != 0:
                raise SimulationError(f"{self.name}: CVODE cannot interpolate at t = {time:.12g} s")
            self._set_time(time)
            self._set_states(self._dky_view.copy())
            return self._indicators()

        end = current.value
        z_end = indicators_at(end) if end > root else z_root
        if not crossed(self._z, z_end):
            self._set_time(root)
            self._set_states(self._x)
            return None
        crossing = locate_crossing(indicators_at, root, end, z_root, z_end)
        indicators_at(crossing.time)
        self._x = self._fmu_x
        return crossing.time


# -- glue for the master -------------------------------------------------------------------------

def fmi3_component(name: str, variables: dict[str, VariableSpec], path: Path, parameters: dict[str, Any],
                   cache: FmuCache, interface: str = "cs", solver: SolverSettings | None = None,
                   feedthrough: bool | None = None) -> Component:
    """The component for one FMI 3.0 FMU and interface (``"cs"`` or ``"me"``)
    (:func:`cosim.engine.master.fmu_component` takes an FMU of either version).

    Refuses, with a one-line ConfigurationError, an unknown interface or one the FMU does
    not offer (``interfaces_of(path)``).
    """
    check_interface(interface, interfaces_of(path), f"{name} ({Path(path).name})")
    if interface == "me":
        return Fmi3ModelExchangeComponent(name, variables, path, parameters, cache, feedthrough, solver)
    return Fmi3CoSimulationComponent(name, variables, path, parameters, cache, feedthrough)
