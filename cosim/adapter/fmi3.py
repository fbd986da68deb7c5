"""The FMI 3.0 adapter: a pythonfmu3 slave that runs any declared robocosim model.

This package (``cosim/adapter/``, without the FMI 2.0 slave and so without pythonfmu) is copied
into every FMI 3.0 FMU, beside ``plant_models`` and ``controller_models``; the variables are
:func:`cosim.adapter.layout.fmi3_layout`'s, so both FMI versions have the same variables with
the same value references.
A generated FMU script only names the model class::

    from pythonfmu3 import Fmi3SlaveBase

    from cosim.adapter.fmi3 import Fmi3PlantSlave
    from plant_models.scara import Scara

    class robocosim_scara_fmi3(Fmi3PlantSlave, Fmi3SlaveBase):
        model_class = Scara

(pythonfmu3 finds the slave class by a regular expression on the script's ``class`` line,
which must name ``Fmi3SlaveBase`` literally.)

Interfaces. Every model gets the CoSimulation interface with the FMI 2.0 adapter's
semantics (outputs evaluated lazily at the current time, ``fmi3DoStep(t, h)`` calls
``model.advance(t, h)``). A plant also gets ModelExchange: its continuous states are the
segments of ``Plant.states`` (a state whose name is an output, ``q[1]``, *is* that output
variable; any other becomes a local variable), each with a ``der(...)`` variable, and
``fmi3GetContinuousStateDerivatives`` returns ``model.derivatives(t, x)`` with the inputs
as last set. A plant whose ``advance`` does more than integrate (the revolute arms latch
their actuator limits there, once per held input) is given ``advance(t, 0)`` -- a
zero-length step that moves no state -- before the first derivative evaluation after its
inputs changed, so its model code runs unchanged under both interfaces.

pythonfmu3 0.3.4 defects worked around here (docs/architecture.md has the list):

* an exception reaching its C++ wrapper releases the slave class, instance and log queue
  there and again in ``fmi3FreeInstance`` (as pythonfmu 0.7 did): every entry point is
  :func:`_guarded`; a failure is logged, ``fmi3DoStep`` discards, values read NaN;
* it reads the result of ``update_discrete_states`` under attribute names its own
  ``Fmi3UpdateDiscreteStatesResult`` does not have (``discreteStatesNeedUpdate``,
  ``nominalContinuousStatesChanged``), so those flags would be left unwritten: this adapter
  returns an object with the names the wrapper reads;
* ``fmi3EnterInitializationMode`` drops the start time (the Python side is never told it):
  the slave's clock starts at 0 and follows ``fmi3SetTime`` (ME) and ``fmi3DoStep`` (CS);
* it inserts the resources folder into ``sys.path`` at every instantiation; the duplicates
  are removed here so that the path does not grow with every instance.
"""
from __future__ import annotations

import functools
import math
import traceback
from typing import Any, Callable, ClassVar

import numpy as np
from pythonfmu3 import Fmi3SlaveBase, Fmi3Status, ModelExchange
from pythonfmu3.cosimulation import CoSimulation

from cosim.adapter import fallbacks
from cosim.adapter.hosting import (
    demote_resources_path,
    drop_duplicate_path,
    forget_resources_path,
    release_pythonfmu_state,
)
from cosim.adapter.layout import FMI3_TYPES, fmi3_layout
from plant_models.base import Plant

__all__ = ["Fmi3ModelSlave", "Fmi3PlantSlave", "DiscreteStatesResult"]


# -- failure handling ------------------------------------------------------------------------

def _guarded(fallback: Callable[..., Any]) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Run an FMI entry point; on an exception log it, mark the slave failed, return ``fallback(self, *args)``."""

    def decorate(method: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(method)
        def guarded(self: "Fmi3ModelSlave", *args: Any) -> Any:
            try:
                return method(self, *args)
            except Exception as error:  # noqa: BLE001 -- see the module docstring
                self._fail(error)
                return fallback(self, *args)

        return guarded

    return decorate


class DiscreteStatesResult:
    """What ``update_discrete_states`` returns, under the attribute names pythonfmu3's
    C++ wrapper reads (its own ``Fmi3UpdateDiscreteStatesResult`` spells two of them
    differently, so those would never be written)."""

    __slots__ = ("discreteStatesNeedUpdate", "terminateSimulation", "nominalContinuousStatesChanged",
                 "valuesOfContinuousStatesChanged", "nextEventTimeDefined", "nextEventTime")

    def __init__(self, terminate: bool = False) -> None:
        self.discreteStatesNeedUpdate = False
        self.terminateSimulation = terminate
        self.nominalContinuousStatesChanged = False
        self.valuesOfContinuousStatesChanged = False
        self.nextEventTimeDefined = False
        self.nextEventTime = 0.0


def _terminate(self: Any, *args: Any) -> DiscreteStatesResult:
    return DiscreteStatesResult(terminate=True)


# -- the slaves ------------------------------------------------------------------------------

class Fmi3ModelSlave(Fmi3SlaveBase, CoSimulation):
    """pythonfmu3 co-simulation slave around one robocosim model class.

    One float buffer holds every Float64 variable, indexed by value reference; inputs
    and outputs are the same contiguous ranges as in the FMI 2.0 FMU, so the master's
    per-step ``fmi3SetFloat64``/``fmi3GetFloat64`` are numpy gather/scatter operations.
    """

    model_class: ClassVar[type]

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        drop_duplicate_path(kwargs.get("resources"))
        # pythonfmu3's library keeps pythonfmu 0.7's global PyState and its exit-time use
        # after free (docs/architecture.md, pythonfmu3 defects): the same work-around
        release_pythonfmu_state(kwargs.get("resources"), type(self).__name__, "x86_64-linux",
                                 "fmi3InstantiateCoSimulation")
        demote_resources_path(kwargs.get("resources"))
        self._resources_folder = kwargs.get("resources")
        cls = self.model_class
        self.description = cls.description
        layout = fmi3_layout(cls)
        self._layout = layout
        self._specs = layout.variables
        self._n_inputs = sum(1 for s in self._specs if s.role == "input")
        self._n_outputs = sum(1 for s in self._specs if s.role == "output")
        self._output_end = self._n_inputs + self._n_outputs
        self._time_vr = layout.time_reference
        self._real = np.zeros(layout.size)
        for spec in self._specs:
            if spec.type == "Real" and spec.start is not None:
                self._real[spec.value_reference] = spec.start
        self._others: dict[int, Any] = {s.value_reference: s.start for s in self._specs if s.type != "Real"}
        self._params = [s for s in self._specs if s.role == "parameter"]
        self._types = {s.value_reference: s.type for s in self._specs}
        self._types[self._time_vr] = "Real"
        self._n_states = len(layout.states)
        self._state_vr = np.array([s.value_reference for s in layout.states], dtype=int)
        self._derivative_vr = np.array([s.derivative_reference for s in layout.states], dtype=int)
        for state in layout.states:
            self._types[state.value_reference] = "Real"
            self._types[state.derivative_reference] = "Real"
        self._extra_begin = self._time_vr  # time, local states and derivatives are computed on read
        self._nominals = [s.nominal for s in layout.states]
        self._model: Any = None
        self._initialized = False
        self._dirty = True
        self._time = 0.0
        self.time = 0.0  # pythonfmu3's ModelExchange mixin requires the attribute
        self._failure: str | None = None
        self._feedthrough = bool(cls.feedthrough)

    # -- model life cycle -----------------------------------------------------------------

    def _parameter_values(self) -> dict[str, Any]:
        values: dict[str, Any] = {}
        for spec in self._params:
            vr = spec.value_reference
            values[spec.name] = self._real[vr] if spec.type == "Real" else self._others[vr]
        return values

    def _fail(self, error: Exception) -> None:
        """Log ``error`` (first line: the message; then the traceback) and fail from now on."""
        message = str(error) or type(error).__name__
        if self._failure is None:
            self._failure = message
        self.log(f"{message}\n{traceback.format_exc()}", Fmi3Status.error)

    def _ensure_model(self) -> Any:
        if self._model is None:
            self._model = self.model_class.from_scalars(self._parameter_values())
            self._model.reset(self._time)
            self._model.u[:] = self._real[: self._n_inputs]
            self._dirty = True
            self._model_changed()
        return self._model

    def _model_changed(self) -> None:
        """Hook: the model was (re)built or its inputs changed."""

    @_guarded(fallbacks.nothing)
    def enter_initialization_mode(self) -> None:
        forget_resources_path(self._resources_folder)

    @_guarded(fallbacks.nothing)
    def exit_initialization_mode(self) -> None:
        self._ensure_model()
        self._initialized = True

    @_guarded(fallbacks.nothing)
    def terminate(self) -> None:
        pass

    @_guarded(fallbacks.refused)
    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failure is not None:
            self.log(f"cannot step: {self._failure}", Fmi3Status.error)
            return False
        model = self._ensure_model()
        if self._dirty or current_time != self._time:
            self._time = current_time
            model.evaluate(current_time)
        model.advance(current_time, step_size)
        self._time = current_time + step_size
        self._dirty = True
        return True

    # -- variable access (called by pythonfmu3's C++ wrapper) ---------------------------------

    def _refresh_outputs(self) -> None:
        model = self._ensure_model()
        model.evaluate(self._time)
        self._real[self._n_inputs : self._output_end] = model.y
        self._dirty = False

    def _refresh_computed(self) -> None:
        """Time, local states and state derivatives (value references from ``time`` on)."""
        self._real[self._time_vr] = self._time

    def _write(self, vrs: list[int], values: list[Any]) -> None:
        n_in = self._n_inputs
        for vr, value in zip(vrs, values):
            if vr >= len(self._specs):
                raise RuntimeError(f"value reference {vr} cannot be set")
            spec = self._specs[vr]
            if spec.role == "parameter":
                if self._initialized:
                    raise RuntimeError(f"parameter {spec.name} is fixed after initialisation")
                self._model = None  # rebuilt with the new value when next needed
            elif spec.role != "input":
                raise RuntimeError(f"{spec.name} is an output and cannot be set")
            if spec.type == "Real":
                self._real[vr] = value
            else:
                self._others[vr] = value
        if self._model is not None and vrs and min(vrs) < n_in:
            self._model.u[:] = self._real[:n_in]
            self._model_changed()
        self._dirty = self._dirty or self._feedthrough or any(
            self._specs[vr].role == "parameter" for vr in vrs)

    def _check_type(self, vrs: list[int], kind: str) -> None:
        for vr in vrs:
            if self._types.get(vr) != kind:
                raise TypeError(f"value reference {vr} is not a {FMI3_TYPES.get(kind, kind)} variable")

    def _read(self, vr: int) -> Any:
        spec = self._specs[vr]
        if spec.role == "output" and self._dirty:
            self._refresh_outputs()
        if spec.role == "text":
            return self._ensure_model().text(spec.name)
        return self._real[vr] if spec.type == "Real" else self._others[vr]

    @_guarded(fallbacks.nothing)
    def set_float64(self, vrs: list[int], values: list[float]) -> None:
        n_in = self._n_inputs
        if vrs and max(vrs) < n_in:  # the per-step case: inputs only
            self._real[vrs] = values
            if self._model is not None:
                self._model.u[:] = self._real[:n_in]
                self._model_changed()
            self._dirty = self._dirty or self._feedthrough
        else:
            self._check_type(vrs, "Real")
            self._write(vrs, values)

    @_guarded(fallbacks.nan_values)
    def get_float64(self, vrs: list[int]) -> list[float]:
        if self._dirty:
            for vr in vrs:
                if self._n_inputs <= vr < self._output_end:
                    self._refresh_outputs()
                    break
        if vrs and max(vrs) >= self._extra_begin:
            self._check_type(vrs, "Real")
            self._refresh_computed()
        return self._real[vrs].tolist()

    @_guarded(fallbacks.nothing)
    def set_int32(self, vrs: list[int], values: list[int]) -> None:
        self._check_type(vrs, "Integer")
        self._write(vrs, values)

    @_guarded(fallbacks.nothing)
    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        self._check_type(vrs, "Boolean")
        self._write(vrs, values)

    @_guarded(fallbacks.nothing)
    def set_string(self, vrs: list[int], values: list[str]) -> None:
        self._check_type(vrs, "String")
        self._write(vrs, values)

    @_guarded(fallbacks.zeros)
    def get_int32(self, vrs: list[int]) -> list[int]:
        self._check_type(vrs, "Integer")
        return [int(self._read(vr)) for vr in vrs]

    @_guarded(fallbacks.falses)
    def get_boolean(self, vrs: list[int]) -> list[bool]:
        self._check_type(vrs, "Boolean")
        return [bool(self._read(vr)) for vr in vrs]

    @_guarded(fallbacks.empty_strings)
    def get_string(self, vrs: list[int]) -> list[str]:
        self._check_type(vrs, "String")
        return [str(self._read(vr)) for vr in vrs]

    # -- ModelExchange entry points (no states unless the model is a plant) -----------------------

    @_guarded(fallbacks.nothing)
    def set_time(self, time: float) -> None:
        self._time = time
        self.time = time
        self._dirty = True

    @_guarded(lambda self: 0)
    def get_number_of_continuous_states(self) -> int:
        return self._n_states

    @_guarded(lambda self: 0)
    def get_number_of_event_indicators(self) -> int:
        return 0

    @_guarded(lambda self: [])
    def get_event_indicators(self) -> list[float]:
        return []

    @_guarded(fallbacks.unit_nominals)
    def get_nominals_of_continuous_states(self, n: int) -> list[float]:
        return list(self._nominals)

    @_guarded(_terminate)
    def update_discrete_states(self) -> DiscreteStatesResult:
        return DiscreteStatesResult(terminate=self._failure is not None)

    @_guarded(fallbacks.nan_states)
    def get_continuous_states(self) -> list[float]:
        return []

    @_guarded(fallbacks.nothing)
    def set_continuous_states(self, values: list[float]) -> None:
        if values:
            raise RuntimeError(f"{self.model_class.name} has no continuous states")

    @_guarded(fallbacks.nan_states)
    def get_continuous_state_derivatives(self) -> list[float]:
        return []

    # -- FMU state: the buffers plus the model's own state ---------------------------------------

    @_guarded(fallbacks.empty_state)
    def _get_fmu_state(self) -> dict[str, Any]:
        model = self._ensure_model()
        return {
            "time": self._time,
            "real": self._real.tolist(),
            "others": {str(vr): value for vr, value in self._others.items()},
            "initialized": self._initialized,
            "model": model.get_state(),
        }

    @_guarded(fallbacks.nothing)
    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self._time = float(state["time"])
        self.time = self._time
        self._real[:] = state["real"]
        self._others = {int(vr): value for vr, value in state["others"].items()}
        self._initialized = bool(state["initialized"])
        self._model = None
        model = self._ensure_model()
        model.set_state(state["model"])
        self._dirty = True
        self._model_changed()


class Fmi3PlantSlave(Fmi3ModelSlave, ModelExchange):
    """A plant's slave: co-simulation as :class:`Fmi3ModelSlave`, plus ModelExchange.

    The continuous states are the model's ``x`` (laid out by ``Plant.states``); setting
    them, or the time, or the inputs, makes the outputs stale; derivatives are computed
    on every request (the integrator asks once per state vector).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._latches_inputs = type(self).model_class.advance is not Plant.advance
        self._inputs_latched = False
        local = [s for s in self._layout.states if not s.is_output]
        self._local_vr = np.array([s.value_reference for s in local], dtype=int)
        self._local_index = np.array([i for i, s in enumerate(self._layout.states) if not s.is_output], dtype=int)

    def _model_changed(self) -> None:
        self._inputs_latched = False

    def _derivatives(self) -> "list[float] | np.ndarray":
        model = self._ensure_model()
        if self._latches_inputs and not self._inputs_latched:
            model.advance(self._time, 0.0)  # samples the held inputs; moves no state
            self._inputs_latched = True
        return model.derivatives(self._time, model.x)

    def _refresh_computed(self) -> None:
        self._real[self._time_vr] = self._time
        if self._n_states:
            model = self._ensure_model()
            self._real[self._local_vr] = model.x[self._local_index]
            self._real[self._derivative_vr] = self._derivatives()

    @_guarded(fallbacks.nan_states)
    def get_continuous_states(self) -> list[float]:
        return self._ensure_model().x.tolist()

    @_guarded(fallbacks.nothing)
    def set_continuous_states(self, values: list[float]) -> None:
        model = self._ensure_model()
        model.x[:] = values
        self._dirty = True

    @_guarded(fallbacks.nan_states)
    def get_continuous_state_derivatives(self) -> list[float]:
        if self._failure is not None:
            return [math.nan] * self._n_states
        return list(self._derivatives())  # a list of floats (Plant.derivatives) or an array
