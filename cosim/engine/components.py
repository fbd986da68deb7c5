"""The master's view of a component: set inputs, read outputs, step -- nothing more.

Two implementations of one narrow interface (so a model-exchange component can later sit
behind it too):

:class:`~cosim.engine.fmi2.Fmi2CoSimulationComponent`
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
    rule (:class:`cosim.adapter.lazy.LazyEvaluation`, the same class) so both give identical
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
import tempfile
from abc import ABC, abstractmethod
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from cosim.adapter.layout import VariableSpec
from cosim.adapter.lazy import LazyEvaluation
from cosim.engine.typed import ROW_TYPES as _ROW_TYPES
from plant_models.base import Model

__all__ = ["Component", "BufferedOutputs", "NativeComponent", "FmuCache", "STATUS_LABELS", "log_router"]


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
                              and v.type not in ("Real", "String") and v.type in _ROW_TYPES]
        self.text_output_names = [n for n, v in variables.items() if v.causality == "output" and v.type == "String"]
        self.input_names: list[str] = []
        self.feedthrough = True

    def record_strings(self) -> None:
        """Carry the String outputs in the row too, last (an external FMU's; the master
        calls this before ``start``)."""
        self.output_names += [n for n in self.text_output_names if n not in self.output_names]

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


#: FMI status codes as the logger prints them (FMI 2.0; FMI 3.0 has the first five)
STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")


class _LogRouter:
    """The one FMI logger of the process, filing every message under its instance name.

    fmpy's logger proxy (which formats the printf-style messages FMUs log) keeps a single
    target logger for the whole process: with one logger per instance, every instance's
    messages would reach the logger registered last (and a freed one would crash the host).
    So all instances share these callbacks, which live as long as the process.
    """

    def __init__(self) -> None:
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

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
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
        self.messages[name].append(f"[{label}] {text}")


@functools.cache
def log_router() -> _LogRouter:
    return _LogRouter()
