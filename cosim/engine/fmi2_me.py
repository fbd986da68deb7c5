"""The master's component for an FMI 2.0 model-exchange FMU.

:class:`Fmi2ModelExchangeComponent` is the FMI 3.0 model-exchange component
(:class:`cosim.engine.fmi3.Fmi3ModelExchangeComponent`) with the FMI 2.0 calls: the
integration (RK4 or CVODE), time, step and state events, the event iteration and the
event-storm guard are that class's, unchanged. What differs is the FMI 2.0 sequence
(FMI 2.0 section 3.1, figure 6):

``fmi2Instantiate(fmi2ModelExchange)``, ``fmi2SetupExperiment(t0)``, parameters,
``fmi2EnterInitializationMode``, ``fmi2ExitInitializationMode`` -- which leaves the FMU in
Event Mode, so no ``fmi2EnterEventMode`` there -- ``fmi2NewDiscreteStates`` until
``newDiscreteStatesNeeded`` is false, ``fmi2EnterContinuousTimeMode``,
``fmi2GetContinuousStates`` and ``fmi2GetNominalsOfContinuousStates``; per stage
``fmi2SetTime``, ``fmi2SetContinuousStates``, ``fmi2GetDerivatives``, and
``fmi2GetEventIndicators`` after each step; ``fmi2CompletedIntegratorStep`` once per
accepted (possibly shortened) step, after the indicator check, unless the FMU declares
``completedIntegratorStepNotNeeded``. ``fmi2Boolean`` is a C ``int`` (FMI 3.0's a ``bool``):
the flags of ``fmi2CompletedIntegratorStep`` are ``fmi2Boolean`` buffers. Inputs and outputs
go through ``fmi2SetReal`` / ``fmi2GetReal`` with prebuilt arrays.
"""
from __future__ import annotations

import ctypes
import math
from typing import Any

import numpy as np

from cosim.core.errors import ConfigurationError, SimulationError
from cosim.engine.components import log_router
from cosim.engine.fmi3 import Fmi3ModelExchangeComponent

__all__ = ["Fmi2ModelExchangeComponent"]


class Fmi2ModelExchangeComponent(Fmi3ModelExchangeComponent):
    """An FMI 2.0 model-exchange FMU, integrated by the master with its inputs held.

    Parameters
    ----------
    name, variables, path, parameters, cache, feedthrough, solver
        As for :class:`cosim.engine.fmi3.Fmi3ModelExchangeComponent`.

    Attributes
    ----------
    events : dict of str to int
        Events handled so far by kind: ``"time"``, ``"state"``, ``"step"``, ``"input"``.
    event_times : list of float
        Times of the state events (the first point past each crossing).
    derivative_calls : int
        ``fmi2GetDerivatives`` calls so far.
    """

    _api = "fmi2"
    _derivatives_name = "fmi2GetDerivatives"
    _update_name = "fmi2NewDiscreteStates"

    def _description(self) -> tuple[str, Any]:
        unzipped, description = self.cache.get(self.path)
        if description.fmiVersion != "2.0":
            raise ConfigurationError(f"{self.name}: {self.path.name} is an FMI {description.fmiVersion} FMU, not FMI 2.0")
        if description.modelExchange is None:
            raise ConfigurationError(f"{self.name}: {self.path.name} has no ModelExchange interface")
        return unzipped, description

    def start(self, start_time: float, stop_time: float) -> None:
        from fmpy.fmi2 import FMU2Model, fmi2Boolean

        unzipped, description = self._description()
        self._fmu = FMU2Model(guid=description.guid, unzipDirectory=unzipped,
                              modelIdentifier=description.modelExchange.modelIdentifier, instanceName=self.name)
        router = log_router()
        router.messages[self.name] = []
        self.messages = router.messages[self.name]  # the FMI 2.0 logger files them by instance name
        try:
            self._fmu.instantiate(callbacks=router.callbacks, loggingOn=True)
        except Exception as error:
            raise SimulationError(f"{self.name}: cannot instantiate {self.path.name}: {error}"
                                     + (f": {self.last_error()}" if self.last_error() else "")) from None
        self._instantiated = True
        fmu = self._fmu
        self._guard("fmi2SetupExperiment", fmu.setupExperiment, None, start_time, stop_time)
        self._apply_parameters(description)
        self._guard("fmi2EnterInitializationMode", fmu.enterInitializationMode)
        self._guard("fmi2ExitInitializationMode", fmu.exitInitializationMode)  # now in Event Mode
        self._initialized = True
        dll = fmu.dll
        self._instance = fmu.component
        self._set_time_call = dll.fmi2SetTime
        self._set_states_call = dll.fmi2SetContinuousStates
        self._get_derivatives_call = dll.fmi2GetDerivatives
        self._get_states_call = dll.fmi2GetContinuousStates
        self._get_nominals_call = dll.fmi2GetNominalsOfContinuousStates
        self._get_indicators_call = dll.fmi2GetEventIndicators
        self._completed_step_call = dll.fmi2CompletedIntegratorStep
        self._needs_completed_step = not description.modelExchange.completedIntegratorStepNotNeeded
        self._enter_event, self._terminate = fmi2Boolean(), fmi2Boolean()
        self._completed_flags = (ctypes.byref(self._enter_event), ctypes.byref(self._terminate))
        self._fmu_time = math.nan
        self._set_time(start_time)
        self._nx = description.numberOfContinuousStates
        self._begin_integration(description, start_time)

    def _discrete_update(self) -> tuple[bool, bool, bool, bool, bool, float]:
        return self._guard(self._update_name, self._fmu.newDiscreteStates)

    def _apply_parameters(self, description: Any) -> None:
        setters = {"Real": (self._fmu.setReal, float), "Integer": (self._fmu.setInteger, int),
                   "Enumeration": (self._fmu.setInteger, int), "Boolean": (self._fmu.setBoolean, bool),
                   "String": (self._fmu.setString, str)}
        types = {v.name: v.type for v in description.modelVariables}
        grouped: dict[str, tuple[list[int], list[Any]]] = {}
        for name, value in self.parameters.items():
            kind = types[name]
            if kind not in setters:
                raise ConfigurationError(f"{self.name}: cannot set {kind} parameter {name}")
            refs, values = grouped.setdefault(kind, ([], []))
            refs.append(self.variables[name].value_reference)
            values.append(setters[kind][1](value))
        for kind, (refs, values) in grouped.items():
            self._guard(f"setting {kind} parameters", setters[kind][0], refs, values)

    def _prepare_transfer(self) -> None:
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        dll = self._fmu.dll
        self._set_real, self._get_real = dll.fmi2SetReal, dll.fmi2GetReal
        self._split_transfers()
        self._real_buffers(fmi2ValueReference, fmi2Real)

    def _send_inputs(self) -> None:
        status = self._set_real(self._instance, self._in_vr, self._n_in, self._in_buf)
        if status > 1:
            self._check(status, "fmi2SetReal")

    def get_outputs(self) -> np.ndarray:
        if self._n_out:
            status = self._get_real(self._instance, self._out_vr, self._n_real_out, self._out_buf)
            if status > 1:
                self._check(status, "fmi2GetReal")
            if self._typed_out.typed:
                self._guard("getting non-Real outputs", self._typed_out.read_into, self._out_view)
        return self._out_view

    def close(self) -> None:
        fmu, self._fmu = self._fmu, None
        if fmu is None:
            return
        try:
            if self._initialized:
                fmu.fmi2Terminate(fmu.component)
        except Exception:  # closing must not mask the error that ended the run
            pass
        finally:
            if self._instantiated:
                fmu.freeInstance()
