"""The master's view of a component: set inputs, read outputs, step -- nothing more.

Two implementations of one narrow interface (so a model-exchange component can later sit
behind it too):

:class:`FmuComponent`
    An FMI 2.0 co-simulation FMU loaded with fmpy. The per-step calls go straight to the
    FMU's ``fmi2SetReal``/``fmi2GetReal``/``fmi2DoStep`` through ctypes function pointers
    without argument types, called with prebuilt ctypes arguments (value-reference and
    value arrays, the instance pointer, the counts), so ctypes converts nothing per call;
    fmpy's convenience wrappers build those arrays on every call, which costs more than
    the model itself for small models. A Python (pythonfmu) FMU is called with the GIL
    held: it takes the GIL for its Python code anyway, and releasing it only to have the
    FMU take it back costs two GIL hand-overs per call.
:class:`NativeComponent`
    The same catalogue model class run directly in Python: the reference that the FMU
    path must reproduce, and the floor in benchmarks. It evaluates by the FMU adapter's
    rule (:class:`cosim.fmu_slave.LazyEvaluation`, the same class) so both give identical
    numbers.

Call order (documented for both): ``start(t0)`` -> optionally ``write_outputs_into(view)``
(again after every ``start``, which drops it) -> repeatedly ``set_inputs`` /
``get_outputs`` / ``do_step`` -> ``text_outputs()`` -> ``close()`` (always, also after an
error). An FMU component takes the master's row as the buffer its get call fills, so its
outputs are not copied again; the values ``set_inputs`` receives may be a view of that
row, valid during the call only.
"""
from __future__ import annotations

import ctypes
import functools
import shutil
from collections import defaultdict
import tempfile
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import numpy as np

from plant_models.base import Model

from cosim.engine.typed import ROW_TYPES as _ROW_TYPES
from cosim.errors import SimulationError
from cosim.fmu_slave import LazyEvaluation, VariableSpec

__all__ = ["Component", "BufferedOutputs", "NativeComponent", "FmuComponent", "FmuCache"]


class Component(ABC):
    """One running component instance.

    Parameters
    ----------
    name : str
        Instance name (``"plant"``).
    variables : dict of str to VariableSpec
        The component's FMI variables by name.
    """

    def __init__(self, name: str, variables: dict[str, VariableSpec]) -> None:
        self.name = name
        self.variables = variables
        # Real outputs first (the FMU components' fast path reads them as one block), then the
        # others the row carries (cosim.engine.typed)
        self.output_names = [n for n, v in variables.items() if v.causality == "output" and v.type == "Real"]
        self.output_names += [n for n, v in variables.items() if v.causality == "output"
                              and v.type != "Real" and v.type in _ROW_TYPES]
        self.text_output_names = [n for n, v in variables.items() if v.causality == "output" and v.type == "String"]
        self.input_names: list[str] = []
        self.feedthrough = True

    def connect_inputs(self, names: list[str]) -> None:
        """Declare which inputs :meth:`set_inputs` will set, in that order."""
        self.input_names = list(names)

    @abstractmethod
    def start(self, start_time: float, stop_time: float) -> None:
        """Instantiate, apply parameters and initialise at ``start_time``."""

    @abstractmethod
    def set_inputs(self, values: np.ndarray) -> None:
        """Set the connected inputs (order of :meth:`connect_inputs`).

        ``values`` may be a view of the master's row, valid during the call only: copy
        what is kept."""

    @abstractmethod
    def get_outputs(self) -> np.ndarray:
        """All Real outputs (order of ``output_names``) at the current time."""

    @abstractmethod
    def do_step(self, t: float, h: float) -> None:
        """Advance from ``t`` to ``t + h``."""

    def write_outputs_into(self, view: np.ndarray) -> bool:
        """Have :meth:`get_outputs` write the outputs into ``view`` (a writable slice of the
        master's row) and return ``view``, until the next :meth:`start`. True if it will;
        False where the component cannot, and the master copies what it returns."""
        return False

    @abstractmethod
    def text_outputs(self) -> dict[str, str]:
        """Current values of the String outputs."""

    @abstractmethod
    def close(self) -> None:
        """Terminate and free; safe to call more than once and after a failure."""

    def diagnostic(self) -> str:
        """What the component last reported as an error (empty if nothing)."""
        return ""


class BufferedOutputs(Component):
    """A component whose get call fills ``_out_buf``, a ctypes array of its ``_n_out`` Real
    outputs, returned by :meth:`get_outputs` as the numpy view ``_out_view`` (the FMU
    components; ``start`` builds both). It takes the master's row as that buffer."""

    _n_out: int
    _out_buf: Any
    _out_view: np.ndarray

    def write_outputs_into(self, view: np.ndarray) -> bool:
        """The get call then fills ``view`` itself: the copy into the row is saved."""
        if not self._n_out or len(view) != self._n_out or view.dtype != np.float64 or not view.flags.c_contiguous:
            return False
        self._out_buf, self._out_view = (ctypes.c_double * self._n_out).from_buffer(view), view
        return True


class NativeComponent(Component):
    """A catalogue model run in-process, evaluated by the FMU adapter's rule."""

    def __init__(self, name: str, variables: dict[str, VariableSpec], model_class: type[Model],
                 parameters: dict[str, Any]) -> None:
        super().__init__(name, variables)
        self.model_class = model_class
        self.parameters = parameters
        self.feedthrough = bool(model_class.feedthrough)
        self.model: Model | None = None
        self._lazy: LazyEvaluation | None = None

    def start(self, start_time: float, stop_time: float) -> None:
        self.model = self.model_class.from_scalars(self.parameters)
        self.model.reset(start_time)
        self._lazy = LazyEvaluation(self.model, start_time)
        self._input_index = np.array([self.variables[n].value_reference for n in self.input_names], dtype=int)

    def set_inputs(self, values: np.ndarray) -> None:
        self.model.u[self._input_index] = values
        self._lazy.inputs_changed()

    def get_outputs(self) -> np.ndarray:
        return self._lazy.outputs()

    def do_step(self, t: float, h: float) -> None:
        self._lazy.step(t, h)

    def text_outputs(self) -> dict[str, str]:
        return {name: self.model.text(name) for name in self.text_output_names} if self.model else {}

    def close(self) -> None:
        self.model = None
        self._lazy = None


class FmuCache:
    """Extracts each FMU file once per run (or per worker, when shared across runs), and
    removes the extracted files afterwards.

    An FMU is known by its path *and* its file's size and modification time, so an FMU
    rebuilt at the same path while the cache lives (``run`` rebuilding a stale one) is
    extracted afresh instead of the old extraction being reused.
    """

    def __init__(self) -> None:
        self._dirs: dict[tuple[Path, int, int], tuple[str, Any]] = {}
        self._root = Path(tempfile.mkdtemp(prefix="robocosim_run_"))

    def get(self, path: Path) -> tuple[str, Any]:
        """``(unzip directory, model description)`` of the FMU at ``path``."""
        from fmpy import extract, read_model_description

        path = Path(path).resolve()
        status = path.stat()
        key = (path, status.st_mtime_ns, status.st_size)
        if key not in self._dirs:
            description = read_model_description(str(path))
            unzipped = extract(str(path), unzipdir=str(self._root / f"{len(self._dirs)}_{path.stem}"))
            self._dirs[key] = (unzipped, description)
        return self._dirs[key]

    def cleanup(self) -> None:
        shutil.rmtree(self._root, ignore_errors=True)


_LABELS = ["ok", "warning", "discard", "error", "fatal", "pending"]


class _LogRouter:
    """The one FMI logger of the process, filing every message under its instance name.

    fmpy's logger proxy (which formats the printf-style messages FMUs log) keeps a single
    target logger for the whole process: with one logger per instance, every instance's
    messages would reach the logger registered last (and a freed one would crash the host).
    So all instances share these callbacks, which live as long as the process.
    """

    def __init__(self) -> None:
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

        self.messages: defaultdict[str, list[str]] = defaultdict(list)
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(self.callbacks))
        except Exception:  # without the proxy messages arrive unformatted, still usable
            pass

    def _log(self, component: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        name = instance.decode("utf-8", "replace") if instance else ""
        text = message.decode("utf-8", "replace") if message else ""
        label = _LABELS[status] if 0 <= status < len(_LABELS) else str(status)
        self.messages[name].append(f"[{label}] {text}")


@functools.cache
def _log_router() -> _LogRouter:
    return _LogRouter()


def _is_python_fmu(description: Any) -> bool:
    """Whether an FMU runs on pythonfmu's C++ wrapper (ours, or anyone's built with pythonfmu)."""
    return "pythonfmu" in (description.generationTool or "").lower()


class FmuComponent(BufferedOutputs):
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
        return _log_router().messages[self.name]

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
        entry to it: ``cosim.fmu_slave``) is logged by the wrapper as a fatal FMU error;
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
            label = _LABELS[status] if 0 <= status < len(_LABELS) else str(status)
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
            router = _log_router()
            router.messages[self.name] = []
            self._fmu.instantiate(callbacks=router.callbacks, loggingOn=True)
        except Exception as error:
            self._raise_if_interrupted()
            raise SimulationError(f"{self.name}: cannot instantiate {self.path.name}: {error}"
                                  + (f": {self.last_error()}" if self.last_error() else "")) from None
        finally:
            if python_fmu:
                _release_pythonfmu_state(self._fmu.dll)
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


def _release_pythonfmu_state(dll: Any) -> None:
    """Destroy the helper object that pythonfmu 0.7 keeps per loaded library, now.

    pythonfmu 0.7's library keeps a global ``std::shared_ptr<PyState>`` (a thread that
    would initialise and finalise Python for a non-Python host; in a Python process it does
    nothing and has finished by the time ``fmi2Instantiate`` returns; instances do not hold
    it). Two destructors release that pointer when the library goes away: its C++ static
    destructor and an ``__attribute__((destructor))`` calling ``finalizePythonInterpreter``.
    On ``dlclose`` they run in a harmless order, but the first pythonfmu library loaded in a
    process cannot be unloaded (glibc pins it for its ``STB_GNU_UNIQUE`` symbols), so its
    destructors run at process exit, where glibc runs the static destructor first: it frees
    the object and leaves the pointer set, and ``finalizePythonInterpreter`` then
    decrements a reference count inside freed heap memory -- which aborts the process, now
    and then, with glibc's "corrupted double-linked list" after all results are saved.
    Calling the exported ``finalizePythonInterpreter`` ourselves, right after each
    instantiation, empties the pointer, so that both destructors find nothing to release
    (docs/architecture.md, "Known pythonfmu 0.7 defects worked around"). Our own FMUs'
    adapter already does this for any host (``cosim.fmu_slave``); here it also covers
    pythonfmu 0.7 FMUs built elsewhere (a second call finds the pointer empty).
    """
    try:
        finalize = dll.finalizePythonInterpreter
    except AttributeError:  # not pythonfmu 0.7's wrapper
        return
    finalize.argtypes = []
    finalize.restype = None
    finalize()
