"""The one FMI adapter: a pythonfmu slave that runs any declared robocosim model.

This module is copied into every FMU (with ``plant_models`` and ``controller_models``);
it must import nothing from ``cosim`` but itself, and nothing beyond pythonfmu, numpy and
the standard library. A generated FMU script only names the model class::

    from cosim.fmu_slave import ModelSlave
    from plant_models.scara import Scara

    class robocosim_scara(ModelSlave):
        model_class = Scara

Variables are laid out by :func:`variable_layout`, which ``cosim.export`` also uses to
write modelDescription.xml, so value references always agree: Real variables come first
and a Real's value reference is its index in the slave's buffer (inputs, then outputs,
then parameters), which is also its ModelStructure index minus one
(:func:`check_value_reference_layout`).

Semantics (DESIGN.md, "Master semantics"): :class:`LazyEvaluation` states once when a
model's outputs are recomputed; the native backend (``cosim.components``) uses the same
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
  right after the FMI call returns (:data:`_SIGINT`).

An asynchronous exception can still arrive before the first line of an entry point runs
(CPython checks for pending signals on entering a function), where no ``try`` can catch
it. For that case each instance holds one spare reference to the objects the wrapper
over-releases (:meth:`ModelSlave._get_log_queue`), so the wrapper's extra release frees
nothing; ``terminate`` returns the spare when no exception escaped.
"""
from __future__ import annotations

import _thread
import ctypes
import functools
import math
import signal
import sys
import traceback
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

__all__ = ["VariableSpec", "variable_layout", "check_value_reference_layout", "LazyEvaluation",
           "ModelSlave"]

FMI_TYPES = {float: "Real", int: "Integer", bool: "Boolean", str: "String"}


@dataclass(frozen=True)
class VariableSpec:
    """One FMI scalar variable of a model: what modelDescription.xml says about it."""

    name: str
    value_reference: int
    type: str  # "Real" | "Integer" | "Boolean" | "String"
    causality: str  # "input" | "output" | "parameter"
    variability: str  # "continuous" | "discrete" | "fixed"
    start: Any  # None for calculated outputs
    unit: str
    description: str
    role: str  # "input" | "output" | "parameter" | "text"
    owner: str  # port / parameter / text-output name
    index: int  # element index within the owner (flat, 0-based)
    minimum: float | None = None
    maximum: float | None = None


def variable_layout(model_class: type) -> list[VariableSpec]:
    """Every FMI variable of ``model_class``, in value-reference order.

    Real inputs, Real outputs and Real parameters come first (value reference = index in
    the slave's float buffer), then Integer, Boolean and String parameters and String
    (text) outputs. The layout is checked by :func:`check_value_reference_layout`.
    """
    specs: list[VariableSpec] = []

    def add(**kw: Any) -> None:
        specs.append(VariableSpec(value_reference=len(specs), **kw))

    output_variability = "discrete" if model_class.kind == "controller" else "continuous"
    for port in model_class.inputs:
        for k, scalar in enumerate(port.scalar_names()):
            add(name=scalar, type="Real", causality="input", variability="continuous",
                start=port.start_of(k), unit=port.unit_of(k), description=port.description,
                role="input", owner=port.name, index=k)
    for port in model_class.outputs:
        for k, scalar in enumerate(port.scalar_names()):
            add(name=scalar, type="Real", causality="output", variability=output_variability,
                start=None, unit=port.unit_of(k), description=port.description,
                role="output", owner=port.name, index=k)
    for fmi_type in ("Real", "Integer", "Boolean", "String"):
        for scalar, param, k in model_class.scalar_parameters():
            if FMI_TYPES[param.type] != fmi_type:
                continue
            add(name=scalar, type=fmi_type, causality="parameter", variability="fixed",
                start=param.scalar_defaults()[k], unit=param.unit_of(k) if fmi_type == "Real" else "",
                description=param.description, role="parameter", owner=param.name, index=k,
                minimum=param.min, maximum=param.max)
    for text in model_class.text_outputs:
        add(name=text.name, type="String", causality="output", variability="discrete", start=None,
            unit="", description=text.description, role="text", owner=text.name, index=0)
    check_value_reference_layout(specs)
    return specs


def check_value_reference_layout(specs: list[VariableSpec]) -> None:
    """Raise ``ValueError`` unless ``specs`` has the layout the adapter's fast paths rely on.

    The invariant: the value reference of the ``i``-th variable is ``i`` (so it is also the
    variable's ModelStructure index minus one); Real variables form a prefix (so a Real's
    value reference indexes one float buffer); within it the inputs come first, then the
    outputs (so input ``vr`` is ``model.u[vr]`` and output ``vr`` is
    ``model.y[vr - n_inputs]``).
    """
    order = {"input": 0, "output": 1, "parameter": 2}
    previous = (-1, -1)
    for position, spec in enumerate(specs):
        if spec.value_reference != position:
            raise ValueError(f"{spec.name}: value reference {spec.value_reference} at position {position}")
        real = spec.type == "Real"
        rank = (0 if real else 1, order.get(spec.role, 3) if real else 0)
        if rank < previous:
            raise ValueError(f"{spec.name}: a {spec.type} {spec.role} after the Real prefix or out of order")
        previous = rank


class LazyEvaluation:
    """When a model's outputs are recomputed: the one statement of that rule.

    DESIGN.md ("Master semantics"): outputs belong to the current communication point.
    They are computed by ``model.evaluate(t)`` only when read while stale, and they become
    stale when time advances (:meth:`step`) and, for a model with direct feedthrough, when
    its inputs change (:meth:`inputs_changed`). Inputs of a model without feedthrough do
    not make its outputs stale: they act during the next step only. :meth:`step` first
    brings the outputs to ``t`` (the model protocol calls ``advance(t, h)`` after
    ``evaluate(t)`` with the same inputs), then advances. A step that starts where the
    previous one ended continues from the current outputs even when the master computes
    its ``t`` differently (``t0 + k h`` against ``t_prev + h``: they differ by rounding).

    Used by the FMU adapter (:class:`ModelSlave`) and by the native backend, so both
    evaluate exactly as often and give identical numbers.

    Parameters
    ----------
    model : plant_models.base.Model
        A model that has been reset.
    time : float
        The model's current time.
    """

    __slots__ = ("model", "time", "stale", "feedthrough")

    def __init__(self, model: Any, time: float) -> None:
        self.model = model
        self.time = time
        self.stale = True
        self.feedthrough = bool(model.feedthrough)

    def inputs_changed(self) -> None:
        """The model's inputs ``model.u`` were written."""
        if self.feedthrough:
            self.stale = True

    def outputs(self) -> np.ndarray:
        """``model.y`` at the current time, evaluated if stale (the array itself, not a copy)."""
        if self.stale:
            self.model.evaluate(self.time)
            self.stale = False
        return self.model.y

    def step(self, t: float, h: float) -> None:
        """Advance the model from ``t`` to ``t + h``."""
        model = self.model
        if self.stale or abs(t - self.time) > 1e-12 * (abs(t) + h):
            self.time = t
            model.evaluate(t)
        model.advance(t, h)
        self.time = t + h
        self.stale = True


class _Signal(int):
    """A signal number whose attribute ``raise_again`` re-raises that signal for the host.

    Reading the attribute calls ``_thread.interrupt_main(signum)`` directly from C (a
    property whose getter is a builtin), so no Python bytecode runs between raising the
    signal and the entry point's ``return``: CPython only looks at pending signals when
    bytecode runs, so the host's signal handler (by default: ``KeyboardInterrupt``) runs in
    the host's own code right after the FMI call returns, never inside this adapter.
    """

    __slots__ = ()
    raise_again = property(_thread.interrupt_main)


_SIGINT = _Signal(signal.SIGINT)

_incref = ctypes.pythonapi.Py_IncRef
_incref.argtypes = [ctypes.py_object]
_incref.restype = None
_decref = ctypes.pythonapi.Py_DecRef
_decref.argtypes = [ctypes.py_object]
_decref.restype = None


def _loaded_library(resources: str, identifier: str, platform: str = "linux64") -> ctypes.CDLL | None:
    """The FMU's own shared library (Linux; ``platform`` is the FMI 2.0 folder name,
    ``x86_64-linux`` in FMI 3.0), if it is loaded; a new reference to it."""
    import os
    from pathlib import Path

    library = Path(resources).parent / "binaries" / platform / f"{identifier}.so"
    try:
        return ctypes.CDLL(str(library), mode=os.RTLD_NOLOAD | os.RTLD_NOW)
    except OSError:
        return None


def _resources_entries(resources: str | None) -> list[str]:
    """The ``sys.path`` entries that are this FMU's resources folder."""
    import os

    if not resources:
        return []
    target = os.path.realpath(resources)
    return [p for p in sys.path if p and os.path.realpath(p) == target]


def _demote_resources_path(resources: str | None) -> None:
    """Move this FMU's resources folder from the front of ``sys.path`` to its end.

    pythonfmu (and pythonfmu3) put it first, so that the FMU's script and packages import.
    Once they have, first place is harmful: the folder holds a partial copy of ``cosim``
    (the adapter only), and every process this one starts with ``multiprocessing``'s spawn
    (Dask's workers among them) inherits ``sys.path`` and would import that copy instead of
    the installed robocosim ("No module named 'cosim.parallel'": the workers died at once).
    At the end it still serves the FMU's own later imports where nothing else provides them.
    (Moved, not removed, here: pythonfmu's builder constructs the slave too, between putting
    the folder on ``sys.path`` and removing it again; see :func:`_forget_resources_path`.)
    """
    entries = _resources_entries(resources)
    for entry in entries:
        sys.path.remove(entry)
    if entries:
        sys.path.append(entries[0])


def _forget_resources_path(resources: str | None) -> None:
    """Take this FMU's resources folder off ``sys.path`` where the host runs robocosim itself.

    Called when the host starts using the instance (FMI 2.0 ``setupExperiment``, FMI 3.0
    ``enterInitializationMode``). In a process whose ``cosim`` is the whole package, not an
    FMU's adapter-only copy (robocosim's own master, a script that imported robocosim), the
    host provides ``cosim``, ``plant_models`` and ``controller_models``, and the folder, even
    at the end of ``sys.path``, would still shadow a robocosim that only an import hook finds
    (an editable install) for every process spawned later. Elsewhere (a tool that knows nothing of
    robocosim) it stays at the end, where :func:`_demote_resources_path` put it.
    """
    import os

    entries = _resources_entries(resources)
    if not entries:
        return
    # the whole package (it has the master), not the adapter-only copy of this FMU or of
    # another one loaded first
    folders = getattr(sys.modules.get("cosim"), "__path__", None) or []
    if any(os.path.isfile(os.path.join(folder, "master.py")) for folder in folders):
        for entry in entries:
            sys.path.remove(entry)


def _python_started_by_pythonfmu() -> bool:
    """Whether this interpreter was started by pythonfmu's library for a non-Python host.

    pythonfmu 0.7's ``PyState`` calls ``Py_Initialize()`` itself when the host has not
    started Python (a C or C++ host such as the ecos command-line tool); its destructor then
    ends with ``Py_Finalize``, so destroying it while a slave is being built finalizes the
    running interpreter under us (the host's main thread exits inside the FMU and the process
    hangs as a zombie). Such an interpreter has no command line: ``sys.orig_argv`` is empty,
    where a Python process (``python``, ``python -c``, the REPL, a Jupyter kernel) has at
    least the interpreter's own name in it.
    """
    return not getattr(sys, "orig_argv", None)


_EXIT_HANDLERS: dict[str, Any] = {}  # FMI entry point -> the pinned library registered (once per process)


def _first_pythonfmu_library(entry_point: str = "fmi2Instantiate") -> ctypes.CDLL | None:
    """The first library of a pythonfmu family the process loaded (the one glibc pins).

    ``dl_iterate_phdr`` lists the loaded objects in load order; the first that exports
    ``finalizePythonInterpreter`` and ``entry_point`` (``fmi2Instantiate``: pythonfmu 0.7;
    ``fmi3InstantiateCoSimulation``: pythonfmu3, whose library has the same design) is the
    one whose ``STB_GNU_UNIQUE`` symbols the others of its family bind to, so it is never
    unmapped.
    """
    import os

    class _Info(ctypes.Structure):
        _fields_ = [("address", ctypes.c_void_p), ("name", ctypes.c_char_p)]

    names: list[bytes] = []
    visit = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(_Info), ctypes.c_size_t, ctypes.c_void_p)(
        lambda info, size, data: names.append(info.contents.name or b"") or 0)
    ctypes.CDLL(None).dl_iterate_phdr(visit, None)
    for name in names:
        if not name.endswith(b".so"):
            continue
        try:
            library = ctypes.CDLL(name.decode(errors="replace"), mode=os.RTLD_NOLOAD | os.RTLD_NOW)
        except OSError:
            continue
        if hasattr(library, "finalizePythonInterpreter") and hasattr(library, entry_point):
            return library
    return None


def _finalize_python_first_at_exit(entry_point: str = "fmi2Instantiate") -> None:
    """In a non-Python host, empty the pinned library's ``PyState`` first thing at ``exit()``.

    There the same exit-time use after free happens (docs/architecture.md, pythonfmu defect
    3), and the ``PyState`` cannot be destroyed early because it owns the interpreter. glibc
    runs ``atexit``/``__cxa_atexit`` handlers in reverse order of registration, so a handler
    registered now (after the library's static destructor was registered, at its load)
    runs before it: it calls ``finalizePythonInterpreter``, which destroys the ``PyState``
    (``Py_Finalize``, as the static destructor would have, from the exiting thread) and
    empties the pointer, so that neither destructor touches freed memory afterwards. The
    function is the pinned library's own C function, registered directly (no Python
    callback runs at exit); the library is never unmapped, so its address stays valid.
    """
    if entry_point in _EXIT_HANDLERS:
        return
    library = _first_pythonfmu_library(entry_point)
    if library is None:
        return
    libc = ctypes.CDLL(None)
    libc.__cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    libc.__cxa_atexit.restype = ctypes.c_int
    if libc.__cxa_atexit(ctypes.cast(library.finalizePythonInterpreter, ctypes.c_void_p), None, None) == 0:
        _EXIT_HANDLERS[entry_point] = library


def _release_pythonfmu_state(resources: str | None, identifier: str, platform: str = "linux64",
                             entry_point: str = "fmi2Instantiate") -> None:
    """Empty pythonfmu 0.7's per-library ``PyState`` pointer now, so that exit cannot crash.

    pythonfmu 0.7's library keeps a global ``std::shared_ptr<PyState>``, released by two
    destructors: its C++ static destructor and an ELF destructor that calls the exported
    ``finalizePythonInterpreter``. glibc pins the first such library a process loads (its
    ``STB_GNU_UNIQUE`` symbols), so those run at ``exit()``, static destructor first, and
    the second then writes into the freed block: now and then glibc aborts with "corrupted
    double-linked list" after the host's work is done (docs/architecture.md). The object is
    idle in a Python host and no instance holds it, so this instance, while the wrapper
    constructs it, calls ``finalizePythonInterpreter`` of the library it runs in: both
    destructors then find nothing. Only on Linux (the defect is glibc's exit order), only
    for the library already loaded from this FMU (``RTLD_NOLOAD``), so a build, which
    instantiates the class without any library, does nothing, and never when the
    ``PyState`` started this interpreter (a non-Python host, :func:`_python_started_by_pythonfmu`):
    there its destructor is ``Py_Finalize``, which must wait for the host's exit.
    """
    if not resources or not sys.platform.startswith("linux"):
        return
    if _python_started_by_pythonfmu():
        _finalize_python_first_at_exit(entry_point)  # the PyState owns this interpreter: not now, but first at exit
        return
    handle = _loaded_library(resources, identifier, platform)
    if handle is None:  # not running in an FMU (a build), or another layout
        return
    try:
        finalize = handle.finalizePythonInterpreter
    except AttributeError:  # not pythonfmu 0.7's wrapper
        finalize = None
    if finalize is not None:
        finalize.argtypes = []
        finalize.restype = None
        finalize()
    import _ctypes

    _ctypes.dlclose(handle._handle)  # give back the reference RTLD_NOLOAD took


def _contained(fallback: Callable[..., Any]) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Make a (rarely called) FMI entry point contain every exception (see the module docstring).

    On an exception the slave records it (:meth:`ModelSlave._contain`) and the call returns
    ``fallback(*args)``. The hot entry points (``set_real``, ``get_real``, ``do_step``)
    spell the same pattern out inline, to save the extra call.
    """

    def decorate(method: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(method)
        def entry(self: "ModelSlave", *args: Any) -> Any:
            try:
                return method(self, *args)
            except BaseException as error:  # noqa: BLE001 -- see the module docstring
                result = self._contain(error, fallback(*args))
            if self._interrupted_now:
                self._interrupted_now = False
                _SIGINT.raise_again  # noqa: B018 -- the attribute read raises the signal
            return result

        return entry

    return decorate


def _nothing(*args: Any) -> None:
    return None


def _nan_values(vrs: list[int]) -> list[float]:
    return [math.nan] * len(vrs)


def _zeros(vrs: list[int]) -> list[int]:
    return [0] * len(vrs)


def _falses(vrs: list[int]) -> list[bool]:
    return [False] * len(vrs)


def _empty_strings(vrs: list[int]) -> list[str]:
    return [""] * len(vrs)


def _empty_state(*args: Any) -> dict[str, Any]:
    return {}


class ModelSlave(Fmi2Slave):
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
        _release_pythonfmu_state(self.resources, type(self).__name__)
        _demote_resources_path(self.resources)

    def to_xml(self, model_options: dict[str, str] = dict()) -> Any:  # noqa: B006 -- pythonfmu's signature
        """pythonfmu's modelDescription (only used while building; ``cosim.export`` writes the real one)."""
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
            _incref(self)
            _incref(type(self))
            _incref(self.log_queue)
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
                _decref(obj)
        else:
            for _ in range(escaped - 1):
                for obj in objects:
                    _incref(obj)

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

    @_contained(_nothing)
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self._time = float(start_time)
        _forget_resources_path(self.resources)

    @_contained(_nothing)
    def enter_initialization_mode(self) -> None:
        pass

    @_contained(_nothing)
    def exit_initialization_mode(self) -> None:
        self._ensure_model()
        self._initialized = True

    @_contained(_nothing)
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
            _SIGINT.raise_again  # noqa: B018 -- the attribute read raises the signal
        return None

    def get_real(self, vrs: list[int]) -> list[float]:
        try:
            if vrs == self._all_outputs and self._failure is None:
                return self._lazy.outputs().tolist()
            return [float(self._read(vr)) for vr in vrs]
        except BaseException as error:  # noqa: BLE001 -- see the module docstring
            result = self._contain(error, _nan_values(vrs))
        if self._interrupted_now:
            self._interrupted_now = False
            _SIGINT.raise_again  # noqa: B018 -- the attribute read raises the signal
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
            _SIGINT.raise_again  # noqa: B018 -- the attribute read raises the signal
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

    @_contained(_nothing)
    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        self._write(vrs, values)

    @_contained(_nothing)
    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        self._write(vrs, values)

    @_contained(_nothing)
    def set_string(self, vrs: list[int], values: list[str]) -> None:
        self._write(vrs, values)

    @_contained(_zeros)
    def get_integer(self, vrs: list[int]) -> list[int]:
        return [int(self._read(vr)) for vr in vrs]

    @_contained(_falses)
    def get_boolean(self, vrs: list[int]) -> list[bool]:
        return [bool(self._read(vr)) for vr in vrs]

    @_contained(_empty_strings)
    def get_string(self, vrs: list[int]) -> list[str]:
        return [str(self._read(vr)) for vr in vrs]

    # -- FMU state: the buffers plus the model's own state ---------------------------------------

    @_contained(_empty_state)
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

    @_contained(_nothing)
    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self._bind(None)
        self._time = float(state["time"])
        self._real[:] = state["real"]
        self._others = {int(vr): value for vr, value in state["others"].items()}
        self._initialized = bool(state["initialized"])
        self._ensure_model().model.set_state(state["model"])
