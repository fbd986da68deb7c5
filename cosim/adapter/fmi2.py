"""The FMI 2.0 adapter: a pythonfmu slave that runs any declared robocosim model.

This package (``cosim/adapter/``) is copied into every FMU (with ``plant_models`` and
``controller_models``); it must import nothing from ``cosim`` but itself, and nothing beyond
pythonfmu, numpy and the standard library. A generated FMU script only names the model class::

    from cosim.adapter.fmi2 import Fmi2ModelSlave
    from plant_models.scara import Scara

    class robocosim_scara(Fmi2ModelSlave):
        model_class = Scara

Variables are laid out by :func:`cosim.adapter.layout.variable_layout`, which ``cosim.fmu.build`` also uses to
write modelDescription.xml, so value references always agree: Real variables come first
and a Real's value reference is its index in the slave's buffer (inputs, then outputs,
then parameters), which is also its ModelStructure index minus one
(:func:`~cosim.adapter.layout.check_value_reference_layout`).

Semantics (DESIGN.md, "Master semantics"): :class:`~cosim.adapter.lazy.LazyEvaluation` states once when a
model's outputs are recomputed; the native backend (``cosim.engine.components``) uses the same
class, so both backends give identical numbers.

The boundary is thin. pythonfmu's C++ wrapper calls ``set_real``/``get_real``/``do_step``
once per FMU per step with Python lists; the per-step shapes ("every input, in value
reference order" and "every Real output, in order") are recognised with one list
comparison and served straight from the model's own ``u``/``y`` arrays, without
decorators, generators or numpy indexing. Anything else takes a general path.

No exception ever leaves this class for pythonfmu's C++ wrapper. pythonfmu 0.7 releases
its references to the slave, its class and its log queue once when it handles a Python
exception and again in ``fmi2FreeInstance``, which frees live objects and corrupts the
host's memory (docs/architecture.md, "Known pythonfmu 0.7 defects worked around"). So
every entry point catches ``BaseException``:

* an ``Exception`` (or ``SystemExit``, ...) is logged through the FMI logger, the FMU fails
  cleanly -- ``fmi2DoStep`` returns ``fmi2Discard`` from then on, outputs read NaN;
* a ``KeyboardInterrupt`` (Ctrl-C reaching Python code of the FMU under the default signal
  handler) is not an FMU error: the FMU stops stepping, nothing is logged, and the signal is
  raised again for the host as the very last thing the entry point does, so the host sees it
  right after the FMI call returns (:data:`cosim.adapter.hosting.SIGINT`).

An asynchronous exception can still arrive before the first line of an entry point runs
(CPython checks for pending signals on entering a function), where no ``try`` can catch
it. For that case each instance holds one spare reference to the objects the wrapper
over-releases (:meth:`Fmi2ModelSlave._get_log_queue`), so the wrapper's extra release frees
nothing; ``terminate`` returns the spare when no exception escaped.
"""
from __future__ import annotations

import ctypes
import functools
import math
import sys
import traceback
from typing import Any, Callable, ClassVar

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from cosim.adapter import fallbacks
from cosim.adapter.hosting import (
    SIGINT,
    decref,
    demote_resources_path,
    forget_resources_path,
    incref,
    release_pythonfmu_state,
)
from cosim.adapter.layout import VariableSpec, variable_layout
from cosim.adapter.lazy import LazyEvaluation

__all__ = ["Fmi2ModelSlave"]


def _contained(fallback: Callable[..., Any]) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Make a (rarely called) FMI entry point contain every exception (see the module docstring).

    On an exception the slave records it (:meth:`Fmi2ModelSlave._contain`) and the call returns
    ``fallback(self, *args)`` (:mod:`cosim.adapter.fallbacks`). The hot entry points (``set_real``, ``get_real``, ``do_step``)
    spell the same pattern out inline, to save the extra call.
    """

    def decorate(method: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(method)
        def entry(self: "Fmi2ModelSlave", *args: Any) -> Any:
            try:
                return method(self, *args)
            except BaseException as error:  # noqa: BLE001 -- see the module docstring
                result = self._contain(error, fallback(self, *args))
            if self._interrupted_now:
                self._interrupted_now = False
                SIGINT.raise_again  # noqa: B018 -- the attribute read raises the signal
            return result

        return entry

    return decorate


class Fmi2ModelSlave(Fmi2Slave):
    """pythonfmu co-simulation slave around one robocosim model class."""

    model_class: ClassVar[type]

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        cls = self.model_class
        self.description = cls.description
        self._specs = variable_layout(cls)
        reals = [s for s in self._specs if s.type == "Real"]
        self._n_inputs = sum(1 for s in reals if s.role == "input")
        self._n_outputs = sum(1 for s in reals if s.role == "output")
        # start values, parameters, and the inputs until the model exists (then: model.u)
        self._real = np.array([0.0 if s.start is None else s.start for s in reals], dtype=float)
        self._others: dict[int, Any] = {s.value_reference: s.start for s in self._specs if s.type != "Real"}
        self._params = [s for s in self._specs if s.role == "parameter"]
        self._time = 0.0
        self._initialized = False
        self._failure: str | None = None
        self._interrupted_now = False
        self._lazy: LazyEvaluation | None = None
        # the per-step call shapes, recognised once the model exists (see _bind)
        self._all_inputs: list[int] | None = None
        self._all_outputs: list[int] | None = None
        self._inputs_view: Any = None
        self._some_inputs: list[int] | None = None  # a subset of the inputs set before, and where
        self._some_index: slice | np.ndarray | None = None
        self._spare_taken = False
        self._queue_refs_healthy = 0
        release_pythonfmu_state(self.resources, type(self).__name__)
        demote_resources_path(self.resources)

    def to_xml(self, model_options: dict[str, str] = dict()) -> Any:  # noqa: B006 -- pythonfmu's signature
        """pythonfmu's modelDescription (only used while building; ``cosim.fmu.build`` writes the real one)."""
        if not self.vars:
            for spec in self._specs:
                self.register_variable(self._pythonfmu_variable(spec))
        return super().to_xml(model_options)

    def _pythonfmu_variable(self, spec: VariableSpec) -> Any:
        kind = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}[spec.type]
        return kind(spec.name, causality=getattr(Fmi2Causality, spec.causality),
                    variability=getattr(Fmi2Variability, spec.variability), start=spec.start,
                    description=spec.description, getter=lambda: None, setter=lambda value: None)

    # -- containing exceptions (module docstring) -------------------------------------------

    def _contain(self, error: BaseException, result: Any) -> Any:
        """Record ``error`` so that it goes no further; return ``result``.

        A ``KeyboardInterrupt`` stops the FMU and asks the entry point to raise SIGINT again
        for the host; it is not logged (the host's logger callback would run Python code and
        see the interrupt inside the FMI call). Anything else is logged as an FMU error
        (first line: the message; then the traceback) and fails the FMU from now on.
        """
        if isinstance(error, KeyboardInterrupt):
            if self._failure is None:
                self._failure = "interrupted"
            self._interrupted_now = True
            return result
        message = str(error) or type(error).__name__
        if self._failure is None:
            self._failure = message
        self.log(f"{message}\n{''.join(traceback.format_exception(error))}", Fmi2Status.error)
        return result

    def _get_log_queue(self) -> list[Any]:
        """The log queue, for pythonfmu's wrapper, which calls this once after construction.

        Also takes the spare references of the module docstring: one on this instance, its
        class and the queue, which are what the wrapper releases twice when an exception
        reaches it. The queue's reference count then tells :meth:`terminate` whether that
        happened.
        """
        if not self._spare_taken:
            incref(self)
            incref(type(self))
            incref(self.log_queue)
            self._spare_taken = True
            # what sys.getrefcount reports in terminate() when nothing escaped: the same
            # expression then also counts the wrapper's reference, taken when this returns
            self._queue_refs_healthy = sys.getrefcount(self.log_queue) + 1
        return self.log_queue

    def _settle_spare_references(self) -> None:
        """Give the spare references back unless the wrapper over-released the objects.

        After ``n`` escaped exceptions the wrapper will have released each object ``n``
        times too often by the time it frees the instance; keep enough spares to cover that.
        """
        if not self._spare_taken:
            return
        escaped = self._queue_refs_healthy - sys.getrefcount(self.log_queue)
        objects = (self, type(self), self.log_queue)
        self._spare_taken = False  # settled, whatever happens next
        if escaped <= 0:
            for obj in objects:
                decref(obj)
        else:
            for _ in range(escaped - 1):
                for obj in objects:
                    incref(obj)

    # -- model life cycle -----------------------------------------------------------------

    def _parameter_values(self) -> dict[str, Any]:
        values: dict[str, Any] = {}
        for spec in self._params:
            vr = spec.value_reference
            values[spec.name] = self._real[vr] if spec.type == "Real" else self._others[vr]
        return values

    def _ensure_model(self) -> LazyEvaluation:
        if self._lazy is None:
            model = self.model_class.from_scalars(self._parameter_values())
            model.reset(self._time)
            model.u[:] = self._real[: self._n_inputs]
            self._bind(LazyEvaluation(model, self._time))
        return self._lazy

    def _bind(self, lazy: LazyEvaluation | None) -> None:
        """Use ``lazy`` (or no model); set up the per-step fast paths on its arrays."""
        if self._lazy is not None:  # keep what the model held: its inputs and its time
            self._real[: self._n_inputs] = self._lazy.model.u
            self._time = self._lazy.time
        self._lazy = lazy
        self._some_inputs = self._some_index = None
        if lazy is None:
            self._all_inputs = self._all_outputs = self._inputs_view = None
            return
        u = lazy.model.u
        if u.dtype != np.float64 or not u.flags.c_contiguous or len(u) != self._n_inputs:
            raise TypeError(f"{self.model_class.__name__}.u must be a contiguous float64 vector "
                            f"of {self._n_inputs} inputs")
        self._inputs_view = (ctypes.c_double * len(u)).from_buffer(u) if len(u) else None
        self._all_inputs = list(range(self._n_inputs)) if self._n_inputs else None
        self._all_outputs = list(range(self._n_inputs, self._n_inputs + self._n_outputs)) or None

    @_contained(fallbacks.nothing)
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self._time = float(start_time)
        forget_resources_path(self.resources)

    @_contained(fallbacks.nothing)
    def enter_initialization_mode(self) -> None:
        pass

    @_contained(fallbacks.nothing)
    def exit_initialization_mode(self) -> None:
        self._ensure_model()
        self._initialized = True

    @_contained(fallbacks.nothing)
    def terminate(self) -> None:
        self._settle_spare_references()

    # -- the per-step calls (inline containment: see _contained) ---------------------------

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        try:
            if vrs == self._all_inputs:
                self._inputs_view[:] = values
                self._lazy.inputs_changed()
            elif vrs == self._some_inputs:  # the connected inputs when not all are
                self._lazy.model.u[self._some_index] = values
                self._lazy.inputs_changed()
            else:
                self._write(vrs, values)
            return None
        except BaseException as error:  # noqa: BLE001 -- see the module docstring
            self._contain(error, None)
        if self._interrupted_now:
            self._interrupted_now = False
            SIGINT.raise_again  # noqa: B018 -- the attribute read raises the signal
        return None

    def get_real(self, vrs: list[int]) -> list[float]:
        try:
            if vrs == self._all_outputs and self._failure is None:
                return self._lazy.outputs().tolist()
            return [float(self._read(vr)) for vr in vrs]
        except BaseException as error:  # noqa: BLE001 -- see the module docstring
            result = self._contain(error, fallbacks.nan_values(self, vrs))
        if self._interrupted_now:
            self._interrupted_now = False
            SIGINT.raise_again  # noqa: B018 -- the attribute read raises the signal
        return result

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            if self._failure is None:
                (self._lazy or self._ensure_model()).step(current_time, step_size)
                return True
            if self._failure != "interrupted":
                self.log(f"cannot step: {self._failure}", Fmi2Status.error)
            return False
        except BaseException as error:  # noqa: BLE001 -- see the module docstring
            result = self._contain(error, False)
        if self._interrupted_now:
            self._interrupted_now = False
            SIGINT.raise_again  # noqa: B018 -- the attribute read raises the signal
        return result

    # -- variable access: the general path -------------------------------------------------------

    def _write(self, vrs: list[int], values: list[Any]) -> None:
        into_model = 0  # Real inputs written into the model's u
        for vr, value in zip(vrs, values):
            spec = self._specs[vr]
            if spec.role == "parameter":
                if self._initialized:
                    raise RuntimeError(f"parameter {spec.name} is fixed after initialisation")
                self._bind(None)  # the model is rebuilt with the new value when next needed
            elif spec.role != "input":
                raise RuntimeError(f"{spec.name} is an output and cannot be set")
            if spec.type == "Real":
                self._real[vr] = value
                if spec.role == "input" and self._lazy is not None:
                    self._lazy.model.u[vr] = value
                    into_model += 1
            else:
                self._others[vr] = value
        if into_model and self._lazy is not None:  # (a parameter in the list drops the model)
            self._lazy.inputs_changed()
            if into_model == len(vrs):
                # only Real inputs: a master sets the same ones every step; next time in one assignment
                first = vrs[0]
                contiguous = list(vrs) == list(range(first, first + len(vrs)))
                self._some_index = slice(first, first + len(vrs)) if contiguous else np.array(vrs)
                self._some_inputs = list(vrs)

    def _read(self, vr: int) -> Any:
        if self._failure is not None and self._specs[vr].role in ("output", "text"):
            return math.nan if self._specs[vr].type == "Real" else ""
        spec = self._specs[vr]
        if spec.role == "output":
            return self._ensure_model().outputs()[vr - self._n_inputs]
        if spec.role == "text":
            return self._ensure_model().model.text(spec.name)
        if spec.role == "input" and self._lazy is not None:
            return self._lazy.model.u[vr]
        return self._real[vr] if spec.type == "Real" else self._others[vr]

    @_contained(fallbacks.nothing)
    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        self._write(vrs, values)

    @_contained(fallbacks.nothing)
    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        self._write(vrs, values)

    @_contained(fallbacks.nothing)
    def set_string(self, vrs: list[int], values: list[str]) -> None:
        self._write(vrs, values)

    @_contained(fallbacks.zeros)
    def get_integer(self, vrs: list[int]) -> list[int]:
        return [int(self._read(vr)) for vr in vrs]

    @_contained(fallbacks.falses)
    def get_boolean(self, vrs: list[int]) -> list[bool]:
        return [bool(self._read(vr)) for vr in vrs]

    @_contained(fallbacks.empty_strings)
    def get_string(self, vrs: list[int]) -> list[str]:
        return [str(self._read(vr)) for vr in vrs]

    # -- FMU state: the buffers plus the model's own state ---------------------------------------

    @_contained(fallbacks.empty_state)
    def _get_fmu_state(self) -> dict[str, Any]:
        lazy = self._ensure_model()
        real = self._real.copy()
        real[: self._n_inputs] = lazy.model.u
        return {
            "time": lazy.time,
            "real": real.tolist(),
            "others": {str(vr): value for vr, value in self._others.items()},
            "initialized": self._initialized,
            "model": lazy.model.get_state(),
        }

    @_contained(fallbacks.nothing)
    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self._bind(None)
        self._time = float(state["time"])
        self._real[:] = state["real"]
        self._others = {int(vr): value for vr, value in state["others"].items()}
        self._initialized = bool(state["initialized"])
        self._ensure_model().model.set_state(state["model"])
