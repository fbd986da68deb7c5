"""The engine's FMI 2.0 co-simulation component: an FMU driven through fmpy (ctypes).

The per-step calls go straight to the FMU's ``fmi2SetReal``/``fmi2GetReal``/``fmi2DoStep``
through ctypes function pointers without argument types, called with prebuilt ctypes
arguments (value-reference and value arrays, the instance pointer, the counts), so ctypes
converts nothing per call; fmpy's convenience wrappers build those arrays on every call,
which costs more than the model itself for small models. A Python (pythonfmu) FMU is called
with the GIL held: it takes the GIL for its Python code anyway, and releasing it only to
have the FMU take it back costs two GIL hand-overs per call. Call order:
:class:`cosim.engine.components.Component`.
"""
from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np

from cosim.adapter.hosting import finalize_pythonfmu_library
from cosim.adapter.layout import VariableSpec
from cosim.core.errors import SimulationError
from cosim.engine.components import STATUS_LABELS, BufferedOutputs, FmuCache, log_router

__all__ = ["Fmi2CoSimulationComponent"]


def _is_python_fmu(description: Any) -> bool:
    """Whether an FMU runs on pythonfmu's C++ wrapper (ours, or anyone's built with pythonfmu)."""
    return "pythonfmu" in (description.generationTool or "").lower()


class Fmi2CoSimulationComponent(BufferedOutputs):
    """An FMI 2.0 co-simulation FMU driven through fmpy (ctypes)."""

    def __init__(self, name: str, variables: dict[str, VariableSpec], path: Path,
                 parameters: dict[str, Any], cache: FmuCache, feedthrough: bool = True) -> None:
        super().__init__(name, variables)
        self.path = Path(path)
        self.parameters = parameters
        self.cache = cache
        self.feedthrough = feedthrough
        self._fmu: Any = None
        self._instantiated = False
        self._initialized = False

    # -- logging -----------------------------------------------------------------------------

    @property
    def messages(self) -> list[str]:
        """What this instance logged, ``"[status] text"`` per message."""
        return log_router().messages[self.name]

    def diagnostic(self) -> str:
        return self.last_error()

    def last_error(self) -> str:
        """First line of the FMU's most recent error message (pythonfmu follows a model's
        own error with a generic fatal one; the model's is the informative one)."""
        for level in ("[error]", "[fatal]"):
            for message in reversed(self.messages):
                if message.startswith(level):
                    lines = message[len(level):].strip().split("\n")
                    if lines[0].startswith("Fatal py exception encountered") and len(lines) > 1:
                        return f"{lines[0]}: {lines[1]}"  # pythonfmu's own report: what, then the exception
                    return lines[0] or message
        return ""

    def _raise_if_interrupted(self) -> None:
        """Raise ``KeyboardInterrupt`` if the FMU's last fatal error is one.

        A Ctrl-C that reaches pythonfmu's wrapper as a Python exception (our adapter
        contains every exception raised inside its code, but cannot catch one raised on
        entry to it: ``cosim.adapter.fmi2``) is logged by the wrapper as a fatal FMU error;
        it is an interrupt, and is reported as one. pythonfmu writes the exception's repr
        (``KeyboardInterrupt()`` when Python code raised it) or, for one raised without a
        value -- which only C code does, and during an FMU call that is the interpreter's
        default SIGINT handler -- "unknown error".
        """
        for message in reversed(self.messages):
            if message.startswith("[fatal]"):
                lines = message.split("\n")
                if "Fatal py exception encountered" in lines[0] and len(lines) > 1 and (
                        lines[1].startswith("KeyboardInterrupt") or lines[1] == "unknown error"):
                    raise KeyboardInterrupt
                return

    def _call_or_raise(self, call: str, function: Any, *args: Any, **kwargs: Any) -> Any:
        """Call an fmpy wrapper; an FMI error becomes a SimulationError with the FMU's message."""
        from fmpy.fmi1 import FMICallException

        try:
            return function(*args, **kwargs)
        except FMICallException as error:
            self._raise_if_interrupted()
            detail = self.last_error()
            raise SimulationError(f"{self.name}: {call} failed" + (f": {detail}" if detail else f" ({error})")) from None

    def _check(self, status: int, call: str, t: float | None = None) -> None:
        if status > 1:  # worse than fmi2Warning
            self._raise_if_interrupted()
            label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
            when = f" at t = {t:g} s" if t is not None else ""
            detail = self.last_error()
            raise SimulationError(
                f"{self.name}: {call} failed{when}" + (f": {detail}" if detail else f" (status {label})"))

    # -- life cycle --------------------------------------------------------------------------

    def start(self, start_time: float, stop_time: float) -> None:
        from fmpy.fmi2 import FMU2Slave

        unzipped, description = self.cache.get(self.path)
        self._fmu = FMU2Slave(guid=description.guid, unzipDirectory=unzipped,
                              modelIdentifier=description.coSimulation.modelIdentifier,
                              instanceName=self.name)
        python_fmu = _is_python_fmu(description)
        try:
            router = log_router()
            router.messages[self.name] = []
            self._fmu.instantiate(callbacks=router.callbacks, loggingOn=True)
        except Exception as error:
            self._raise_if_interrupted()
            raise SimulationError(f"{self.name}: cannot instantiate {self.path.name}: {error}"
                                  + (f": {self.last_error()}" if self.last_error() else "")) from None
        finally:
            if python_fmu:
                finalize_pythonfmu_library(self._fmu.dll)
        self._instantiated = True
        fmu = self._fmu
        self._call_or_raise("fmi2SetupExperiment", fmu.setupExperiment, startTime=start_time, stopTime=stop_time)
        self._apply_parameters()
        self._call_or_raise("fmi2EnterInitializationMode", fmu.enterInitializationMode)
        self._call_or_raise("fmi2ExitInitializationMode", fmu.exitInitializationMode)
        self._initialized = True
        self._prepare_calls(python_fmu)

    def _prepare_calls(self, python_fmu: bool) -> None:
        """Prebuild the per-step calls: raw function pointers and their ctypes arguments."""
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        prototype = (ctypes.PYFUNCTYPE if python_fmu else ctypes.CFUNCTYPE)(ctypes.c_int)

        def raw(name: str) -> Any:
            return prototype(ctypes.cast(getattr(self._fmu.dll, name), ctypes.c_void_p).value)

        from cosim.engine.typed import TypedTransfer

        self._set_real, self._get_real, self._do_step = raw("fmi2SetReal"), raw("fmi2GetReal"), raw("fmi2DoStep")
        description = self.cache.get(self.path)[1]
        self._typed_in = TypedTransfer(self._fmu, description, self.input_names, self.variables)
        self._typed_out = TypedTransfer(self._fmu, description, self.output_names, self.variables)
        real_in, real_out = self._typed_in.float_names, self._typed_out.float_names  # Real outputs come first
        n_in, n_out = len(real_in), len(self.output_names)
        self._instance = ctypes.c_void_p(self._fmu.component)
        self._in_vr = (fmi2ValueReference * n_in)(*[self.variables[n].value_reference for n in real_in])
        self._out_vr = (fmi2ValueReference * len(real_out))(*[self.variables[n].value_reference for n in real_out])
        self._in_buf = (fmi2Real * n_in)()
        self._out_buf = (fmi2Real * n_out)()
        self._in_count, self._out_count = ctypes.c_size_t(n_in), ctypes.c_size_t(len(real_out))
        self._in_view = np.ctypeslib.as_array(self._in_buf) if n_in else np.zeros(0)
        self._out_view = np.ctypeslib.as_array(self._out_buf) if n_out else np.zeros(0)
        self._n_in, self._n_out = n_in, n_out
        self._step_start, self._step_size = ctypes.c_double(), ctypes.c_double()  # ctypes passes no floats
        self._no_rollback = ctypes.c_int(1)  # fmi2True: noSetFMUStatePriorToCurrentPoint

    def _apply_parameters(self) -> None:
        by_type: dict[str, tuple[list[int], list[Any]]] = {}
        for name, value in self.parameters.items():
            spec = self.variables[name]
            refs, values = by_type.setdefault(spec.type, ([], []))
            refs.append(spec.value_reference)
            values.append(value)
        setters = {"Real": self._fmu.setReal, "Integer": self._fmu.setInteger, "Enumeration": self._fmu.setInteger,
                   "Boolean": self._fmu.setBoolean, "String": self._fmu.setString}
        for kind, (refs, values) in by_type.items():
            if kind == "Real":
                values = [float(v) for v in values]
            elif kind in ("Integer", "Enumeration"):
                values = [int(v) for v in values]
            elif kind == "Boolean":
                values = [bool(v) for v in values]
            else:
                values = [str(v) for v in values]
            self._call_or_raise(f"setting {kind} parameters", setters[kind], refs, values)

    # -- the per-step calls --------------------------------------------------------------------

    def set_inputs(self, values: np.ndarray) -> None:
        if self._typed_in.typed:
            self._call_or_raise("setting non-Real inputs", self._typed_in.write_from, values)
            values = values[self._typed_in.float_positions]
        if self._n_in:
            self._in_view[:] = values
            status = self._set_real(self._instance, self._in_vr, self._in_count, self._in_buf)
            if status > 1:
                self._check(status, "fmi2SetReal")

    def get_outputs(self) -> np.ndarray:
        if self._n_out:
            status = self._get_real(self._instance, self._out_vr, self._out_count, self._out_buf)
            if status > 1:
                self._check(status, "fmi2GetReal")
            if self._typed_out.typed:
                self._call_or_raise("getting non-Real outputs", self._typed_out.read_into, self._out_view)
        return self._out_view

    def do_step(self, t: float, h: float) -> None:
        self._step_start.value = t
        self._step_size.value = h
        status = self._do_step(self._instance, self._step_start, self._step_size, self._no_rollback)
        if status > 1:
            self._check(status, "fmi2DoStep", t)

    def text_outputs(self) -> dict[str, str]:
        if not self.text_output_names or not self._initialized:
            return {}
        refs = [self.variables[n].value_reference for n in self.text_output_names]
        values = self._fmu.getString(refs)  # fmpy returns the C strings as bytes
        return {name: value.decode("utf-8") if isinstance(value, bytes) else value
                for name, value in zip(self.text_output_names, values)}

    def get_state(self) -> Any:
        """An FMU state snapshot (fmi2GetFMUstate); free it with :meth:`free_state`."""
        return self._fmu.getFMUstate()

    def set_state(self, state: Any) -> None:
        self._fmu.setFMUstate(state)

    def free_state(self, state: Any) -> None:
        self._fmu.freeFMUstate(state)

    def close(self) -> None:
        """Terminate, free the instance, unload the library; the per-step calls are then gone."""
        fmu, self._fmu = self._fmu, None
        self._set_real = self._get_real = self._do_step = None
        if fmu is None:
            return
        try:
            if self._initialized:
                fmu.fmi2Terminate(fmu.component)
        except Exception:  # closing must not mask the error that ended the run
            pass
        finally:
            if self._instantiated:
                fmu.freeInstance()  # fmi2FreeInstance, then dlclose
