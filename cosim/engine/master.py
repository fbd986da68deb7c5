"""The co-simulation master: a fixed-step algorithm over components, with observers.

Semantics (DESIGN.md, "Master semantics", made precise here):

* Communication points ``t_k = t0 + k h``, ``k = 0 .. N``.
* **Gauss-Seidel** (default). At each ``t_k``: components whose outputs do not depend on
  their inputs (sources, plants) report their outputs; components with direct
  feedthrough (controllers) then get their inputs and report their outputs, in the order
  of the connection graph; finally the remaining inputs are set. Every signal of the
  recorded row is thus the value *at* ``t_k``, and the command a controller computes from
  ``q(t_k)`` is held by the plant over ``[t_k, t_k + h)`` -- a sampled controller with no
  artificial delay. Then every component steps from ``t_k`` to ``t_k + h``.
* **Jacobi**. At each ``t_k`` all outputs are read first (a controller's with the inputs
  it received at ``t_{k-1}``), then all inputs are set, then all components step: every
  path through a controller carries one step of delay. At ``t0`` the exchange is iterated
  until it is consistent (connected inputs equal connected outputs at ``t0``), as libcosim
  and ecos do, so that the same SSP gives the same numbers in all three. Its first pass
  reads every component before setting its inputs, at their start values; an error there
  says so.
* Under Gauss-Seidel the order and the treatment of loops are :mod:`cosim.engine.ordering`'s.
* SIGINT/SIGTERM stop the loop between steps (:mod:`cosim.engine.interrupts`).
* Rows are recorded by observers (:class:`TimeSeriesObserver` keeps them in a
  preallocated array). A non-finite value stops the run, naming the variable and time;
  what was recorded before stays. Every component is closed (terminated and freed) on
  success and on error.

Call order of :class:`FixedStepAlgorithm`: ``initialize`` -> (``exchange`` -> ``step``)
for ``k = 0 .. N-1`` -> ``exchange`` at ``t_N`` -> ``finish``; :func:`simulate` drives it.
"""
from __future__ import annotations

import contextlib
import functools
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, NamedTuple, Protocol, Sequence

import numpy as np

from cosim.adapter.layout import VariableSpec
from cosim.core.catalog import get_model
from cosim.core.errors import ConfigurationError, SimulationError
from cosim.engine import interrupts
from cosim.engine.components import Component, FmuCache, NativeComponent
from cosim.engine.fmi2 import Fmi2CoSimulationComponent
from cosim.engine.fmi2_me import Fmi2ModelExchangeComponent
from cosim.engine.fmi3 import fmi3_component
from cosim.engine.fmu_info import check_interface, read_fmu
from cosim.engine.ordering import Feedthrough, Schedule
from cosim.engine.ordering import schedule as make_schedule
from cosim.engine.settings import SolverSettings
from cosim.engine.system import SystemDescription

__all__ = ["Recording", "Observer", "TimeSeriesObserver", "FixedStepAlgorithm", "simulate", "fmi_versions", "BACKENDS"]

BACKENDS = ("fmu", "native")

START_VALUE_HINT = (" (in Jacobi's first exchange at t0, which reads every component at its inputs' "
                    "start values, before it sets them; see docs/ssp.md)")
"""Added to an error that a component raised, or reported, in that exchange."""


@dataclass
class Recording:
    """What a run recorded: one row per communication point reached.

    Attributes
    ----------
    time : numpy.ndarray
        Communication points (s).
    columns : list of str
        ``"<instance>.<variable>"`` of every Real output.
    values : numpy.ndarray
        ``(len(time), len(columns))``.
    units : dict
        Unit of each column.
    text_outputs : dict
        Final value of every String output, ``"<instance>.<variable>"`` -> text.
    wall_time : float
        Seconds of wall-clock time for the run (set-up included).
    error : str or None
        Why the run stopped early, or None if it reached the stop time.
    status : str
        ``completed``, ``failed`` or ``interrupted`` (SIGINT/SIGTERM, see
        :mod:`cosim.engine.interrupts`).
    warnings : list of str
        What the user should know about how the run was done (a loop broken at a
        component of unknown feedthrough, say).
    events : dict
        Events each model-exchange component handled, by kind:
        ``{"ball": {"time": 0, "state": 11, "step": 0, "input": 0}}``.
    types : dict
        Variable type of each column that is not Real (``"Integer"``, ``"Enumeration"``,
        ``"Boolean"``, ``"Float32"``): :meth:`frame` gives those columns their dtype.
    """

    time: np.ndarray
    columns: list[str]
    values: np.ndarray
    units: dict[str, str]
    text_outputs: dict[str, str] = field(default_factory=dict)
    wall_time: float = 0.0
    error: str | None = None
    status: str = "completed"
    warnings: list[str] = field(default_factory=list)
    events: dict[str, dict[str, int]] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    def frame(self) -> Any:
        """The recording as a pandas DataFrame indexed by ``time``."""
        import pandas as pd

        frame = pd.DataFrame(self.values, columns=self.columns, index=pd.Index(self.time, name="time"))
        if self.types:
            from cosim.engine.typed import typed_frame

            frame = typed_frame(frame, self.types)
        return frame


class Observer(Protocol):
    """Receives every recorded row (libcosim's observer role)."""

    def start(self, columns: Sequence[str], points: int) -> None: ...

    def observe(self, k: int, t: float, row: np.ndarray) -> None: ...


class TimeSeriesObserver:
    """Keeps every row in a preallocated array."""

    def start(self, columns: Sequence[str], points: int) -> None:
        self.columns = list(columns)
        self.time = np.full(points, np.nan)
        self.values = np.full((points, len(columns)), np.nan)
        self.count = 0

    def observe(self, k: int, t: float, row: np.ndarray) -> None:
        self.time[k] = t
        self.values[k] = row
        self.count = k + 1


@dataclass
class _Wiring:
    component: Component
    offset: int  # of its outputs in the row vector
    size: int
    sources: np.ndarray  # row indices feeding its connected inputs
    factor: np.ndarray | None = None  # input = factor * output + shift, where any connection transforms
    shift: np.ndarray | None = None

    def selector(self) -> slice | np.ndarray:
        """What picks its (connected, so at least one) inputs out of the row: a slice where
        the sources are consecutive (indexing with it makes a view, half the cost of
        indexing with the array)."""
        first = int(self.sources[0])
        if np.array_equal(self.sources, np.arange(first, first + len(self.sources))):
            return slice(first, first + len(self.sources))
        return self.sources


def _transformed(set_inputs: Any, factor: np.ndarray, shift: np.ndarray, values: np.ndarray) -> None:
    set_inputs(values * factor + shift)


class _Transfer(NamedTuple):
    """One read or write of an exchange; see :meth:`FixedStepAlgorithm._plan_transfers`."""

    component: Component
    is_read: bool
    where: Any  # a read: its outputs' view of the row, or None; a write: the selector of its sources
    call: Any  # a read: get_outputs; a write: set_inputs (scaling and shifting first where asked)


class FixedStepAlgorithm:
    """Transfers outputs to inputs and steps the components at a fixed step.

    Parameters
    ----------
    components : list of Component
        In system order (that order only breaks ties).
    kinds : dict
        Component name -> kind (``"reference"``, ``"controller"``, ...), for ordering.
    connections : list
        ``((src_instance, src_var), (dst_instance, dst_var))`` pairs, optionally followed by
        ``factor, offset`` (``input = factor * output + offset``).
    algorithm : {"gauss-seidel", "jacobi"}
    schedule : Schedule, optional
        The evaluation order (:mod:`cosim.engine.ordering`); by default derived from each
        component's ``feedthrough``.
    """

    def __init__(self, components: list[Component], kinds: dict[str, str],
                 connections: list[tuple[tuple[str, str], tuple[str, str]]], algorithm: str,
                 schedule: Schedule | None = None) -> None:
        self.components = components
        self.algorithm = algorithm
        by_name = {c.name: c for c in components}
        self.columns: list[str] = []
        offsets: dict[str, int] = {}
        for c in components:
            offsets[c.name] = len(self.columns)
            self.columns.extend(f"{c.name}.{n}" for n in c.output_names)
        column_index = {name: i for i, name in enumerate(self.columns)}
        inputs: dict[str, list[tuple[str, int, float, float]]] = {c.name: [] for c in components}
        for connection in connections:
            (src, src_var), (dst, dst_var) = connection[0], connection[1]
            factor, shift = (connection[2], connection[3]) if len(connection) > 2 else (1.0, 0.0)
            inputs[dst].append((dst_var, column_index[f"{src}.{src_var}"], factor, shift))
        self.wiring: dict[str, _Wiring] = {}
        for c in components:
            pairs = inputs[c.name]
            c.connect_inputs([name for name, *_ in pairs])
            wiring = _Wiring(c, offsets[c.name], len(c.output_names), np.array([i for _, i, *_ in pairs], dtype=int))
            if any((f, o) != (1.0, 0.0) for *_, f, o in pairs):
                wiring.factor = np.array([f for *_, f, _ in pairs])
                wiring.shift = np.array([o for *_, o in pairs])
            self.wiring[c.name] = wiring
        connections = [(c[0], c[1]) for c in connections]
        if schedule is None:
            kinds_of = {c.name: kinds.get(c.name, "") for c in components}
            declared = {c.name: Feedthrough(bool(c.feedthrough), "declared") for c in components}
            schedule = make_schedule([c.name for c in components], kinds_of, declared, connections, algorithm)
        self.schedule = schedule
        self.state_driven = [by_name[n] for n in schedule.state_driven]
        self.feedthrough = [by_name[n] for n in schedule.feedthrough]
        self.failed_at_start_values: set[str] = set()
        """The components that failed in Jacobi's first exchange at t0 (for error messages)."""

    # -- call order: setup -> initialize -> step ... -> finish -------------------------------------

    def initialize(self, start_time: float, stop_time: float) -> None:
        """Start every component at ``start_time``."""
        self.row = np.zeros(len(self.columns))
        for c in self.components:
            self.current = c
            c.start(start_time, stop_time)
        self._plan_transfers()

    def _plan_transfers(self) -> None:
        """Each algorithm's exchange as the list of its transfers, in order, resolved once.

        A read copies ``call()`` (the component's ``get_outputs``) into ``where``, its
        outputs' view of the row, or only calls it where the component writes into that view
        itself (``where`` is None: an FMU's get call fills the row, see
        ``Component.write_outputs_into``); a write calls ``call(row[where])`` (its
        ``set_inputs``, scaling and shifting first where a connection says so).
        Gauss-Seidel: the state-driven components' reads, then each feedthrough component's
        write and read in schedule order, then the state-driven components' writes. Jacobi:
        every read, then every write. Each component's read is decided once, for both.
        """
        row = self.row
        reads: dict[str, _Transfer] = {}
        writes: dict[str, _Transfer] = {}
        for c in self.components:
            w = self.wiring[c.name]
            view = row[w.offset : w.offset + w.size]
            fills_the_row = c.write_outputs_into(view)
            reads[c.name] = _Transfer(c, True, None if fills_the_row else view, c.get_outputs)
            if len(w.sources):
                call = c.set_inputs if w.factor is None else functools.partial(
                    _transformed, c.set_inputs, w.factor, w.shift)
                writes[c.name] = _Transfer(c, False, w.selector(), call)

        gauss_seidel = [reads[c.name] for c in self.state_driven]
        for c in self.feedthrough:
            gauss_seidel += [writes.get(c.name), reads[c.name]]
        gauss_seidel += [writes.get(c.name) for c in self.state_driven]
        jacobi = [reads[c.name] for c in self.components] + [writes.get(c.name) for c in self.components]
        self._gauss_seidel = [t for t in gauss_seidel if t is not None]
        self._jacobi = [t for t in jacobi if t is not None]

    def _transfer(self, transfers: list[_Transfer]) -> None:
        row = self.row
        for c, is_read, where, call in transfers:
            self.current = c
            if not is_read:
                call(row[where])
            elif where is None:  # the component writes into the row itself
                call()
            else:
                where[:] = call()

    def exchange(self, initial: bool = False) -> np.ndarray:
        """Bring every output and input to the current communication point; return the row.

        Under Jacobi the ``initial`` exchange (at the start time) is iterated until the row
        no longer changes, at most once per component, so that the connected inputs at t0
        are the connected outputs at t0 -- as libcosim and ecos do; after that every
        connection carries one step of delay.
        """
        if self.algorithm == "jacobi":
            passes = len(self.components) if initial else 1
            for k in range(passes):
                before = self.row.copy() if initial else None
                if initial and k == 0:
                    self._first_transfer()
                else:
                    self._transfer(self._jacobi)
                if initial and np.array_equal(before, self.row):
                    break
            return self.row
        self._transfer(self._gauss_seidel)
        return self.row

    def _first_transfer(self) -> None:
        """Jacobi's first pass at t0, which reads every component at its inputs' start values,
        noting who fails in it: by raising, or as an FMU does, returning NaN (or refusing its
        next step) and saying why."""
        try:
            self._transfer(self._jacobi)
        except Exception:
            self.failed_at_start_values = {self.current.name}
            raise
        self.failed_at_start_values = {c.name for c in self.components if c.diagnostic()}

    def step(self, t: float, h: float) -> None:
        """Advance every component from ``t`` to ``t + h``."""
        for c in self.components:
            self.current = c
            c.do_step(t, h)

    def finish(self) -> dict[str, str]:
        """Final String outputs, ``"<instance>.<variable>"`` -> value."""
        texts = {}
        for c in self.components:
            self.current = c
            for name, value in c.text_outputs().items():
                texts[f"{c.name}.{name}"] = value
        return texts


def fmi_versions(system: SystemDescription, fmi_version: int = 2) -> dict[str, int]:
    """The FMI version each catalogue component of ``system`` runs as on the FMU backend:
    ``fmi_version``, except that model exchange (``interface = "me"``) is always FMI 3.0."""
    if fmi_version not in (2, 3):
        raise ConfigurationError(f"unknown FMI version {fmi_version!r}; valid: 2, 3")
    return {name: 3 if (fmi_version == 3 or spec.interface == "me") else 2
            for name, spec in system.components.items() if spec.model}


def _make_components(system: SystemDescription, backend: str, fmus: Mapping[str, Path], cache: FmuCache,
                     schedule: Schedule, fmi_version: int = 2) -> tuple[list[Component], dict[str, str]]:
    """One component per instance: a catalogue model as its FMU (``fmus[name]``, of the FMI
    version :func:`fmi_versions` says) or natively; an external FMU as what it is."""

    if backend not in BACKENDS:
        raise ConfigurationError(f"unknown backend {backend!r}; valid: {', '.join(BACKENDS)}")
    versions = fmi_versions(system, fmi_version)
    kinds: dict[str, str] = {}
    if backend == "native" and any(s.interface == "me" for s in system.components.values()):
        me = next(n for n, s in system.components.items() if s.interface == "me")
        raise ConfigurationError(f"{me}: interface = \"me\" runs the plant's FMI 3.0 FMU; "
                                 "the native backend runs models in Python only (use --backend fmu)")
    solver = system.solver_settings()
    direct = set(schedule.feedthrough)
    components: list[Component] = []
    for name, spec in system.components.items():
        variables = system.variables(name)
        parameters = dict(spec.parameters)
        if spec.model is not None:
            model_class = get_model(spec.model)
            kinds[name] = model_class.kind
            if backend == "native":
                component: Component = NativeComponent(name, variables, model_class, parameters)
            elif name not in fmus:
                raise ConfigurationError(f"{name}: no FMU of {spec.model} was given to the engine "
                                         "(cosim.study.runner.simulate builds them)")
            elif versions[name] == 3:
                component = fmi3_component(name, variables, fmus[name], parameters, cache,
                                           spec.interface, solver, feedthrough=name in direct)
            else:
                component = Fmi2CoSimulationComponent(name, variables, fmus[name], parameters, cache)
        else:
            if backend == "native":
                raise ConfigurationError(
                    f"{name} is an external FMU ({spec.fmu}); the native backend runs catalogue models only")
            component = fmu_component(name, variables, spec.fmu, parameters, cache, spec.interface, solver,
                                      feedthrough=name in direct)
            component.record_strings()
        component.feedthrough = name in direct
        components.append(component)
    return components, kinds


def fmu_component(name: str, variables: dict[str, VariableSpec], path: Path, parameters: dict[str, Any],
                  cache: FmuCache, interface: str = "cs", solver: SolverSettings | None = None,
                  feedthrough: bool | None = None) -> Component:
    """The component for an FMU of either version (an external one) and interface: FMI 2.0
    co-simulation (:class:`cosim.engine.fmi2.Fmi2CoSimulationComponent`), FMI 2.0 model
    exchange (:class:`cosim.engine.fmi2_me.Fmi2ModelExchangeComponent`), FMI 3.0 either
    (:func:`cosim.engine.fmi3.fmi3_component`)."""
    info = read_fmu(path)
    if info.fmi_version != "2.0":
        return fmi3_component(name, variables, path, parameters, cache, interface, solver, feedthrough)
    check_interface(interface, info.interfaces, f"{name} ({Path(path).name})")
    if interface == "me":
        return Fmi2ModelExchangeComponent(name, variables, path, parameters, cache, feedthrough, solver)
    return Fmi2CoSimulationComponent(name, variables, path, parameters, cache,
                                     feedthrough=True if feedthrough is None else feedthrough)


def simulate(system: SystemDescription, backend: str = "fmu", fmus: Mapping[str, Path] | None = None,
             progress: bool = False, observers: Sequence[Observer] = (), fmi_version: int = 2,
             cache: FmuCache | None = None) -> Recording:
    """Run ``system`` from its start to its stop time.

    Parameters
    ----------
    system : SystemDescription
        A validated system description.
    backend : {"fmu", "native"}
        Run the FMUs through fmpy, or the same model classes directly in Python.
    fmus : mapping of str to path, optional
        The FMU of each catalogue component (instance name -> path), of the FMI version
        :func:`fmi_versions` gives it; needed on the FMU backend. The engine takes FMUs and
        never builds them: :func:`cosim.study.runner.simulate` builds what is missing.
    progress : bool
        Show a progress bar (after two seconds, on a terminal).
    observers : sequence of Observer
        Extra observers, called with every recorded row.
    fmi_version : {2, 3}
        Run catalogue models as their FMI 2.0 (default) or FMI 3.0 FMUs (``fmus`` holds those). A component whose
        ``interface`` is ``"me"`` always runs as its FMI 3.0 model-exchange FMU, integrated
        by the master (``system.solver``: RK4 with the plant's substeps, or CVODE).
    cache : FmuCache, optional
        Extracted FMUs to reuse (and keep) across runs; by default a new one, removed at the end.

    Returns
    -------
    Recording
        Always returned, also when the run stopped early (``error`` says why); raising is
        left to the caller, which can then keep the partial result.
    """
    with interrupts.deferred():
        return _simulate(system, backend, dict(fmus or {}), progress, observers, fmi_version, cache)


def _simulate(system: SystemDescription, backend: str, fmus: dict[str, Path], progress: bool,
              observers: Sequence[Observer], fmi_version: int, shared: FmuCache | None) -> Recording:
    started = time.perf_counter()
    n = system.steps
    h, t0 = float(system.step), float(system.start_time)
    t = t0
    recorder = TimeSeriesObserver()
    cache = shared if shared is not None else FmuCache()
    components: list[Component] = []
    error: str | None = None
    status = "failed"
    warnings: list[str] = []
    texts: dict[str, str] = {}
    algorithm: FixedStepAlgorithm | None = None
    stack = contextlib.ExitStack()
    try:
        schedule = system.schedule()
        warnings = list(schedule.warnings)
        components, kinds = _make_components(system, backend, fmus, cache, schedule, fmi_version)
        connections = [(c.source, c.target, c.factor, c.offset) for c in system.connections]
        algorithm = FixedStepAlgorithm(components, kinds, connections, system.algorithm, schedule)
        observers = [recorder, *observers]
        for observer in observers:
            observer.start(algorithm.columns, n + 1)
        t = t0
        try:
            # non-finite values are detected below and reported with variable and time;
            # numpy's own overflow warnings would only clutter that message
            stack.enter_context(np.errstate(over="ignore", invalid="ignore", divide="ignore"))
            algorithm.initialize(t0, system.stop_time)
            bar = _progress_bar(n, progress)
            chunk = max(1, n // 200)
            for k in range(n + 1):
                t = t0 + k * h
                if interrupts.pending():
                    status = "interrupted"
                    error = f"interrupted by {interrupts.SIGNAL_NAMES[interrupts.pending()]} at t = {t:.6g} s"
                    break
                row = algorithm.exchange(initial=k == 0)
                # row . row is finite exactly when every value is, or overflows (then look)
                if not math.isfinite(row.dot(row)) and not np.isfinite(row).all():
                    bad = int(np.flatnonzero(~np.isfinite(row))[0])
                    owner = algorithm.columns[bad].split(".", 1)[0]
                    reason = next((c.diagnostic() for c in components if c.name == owner), "")
                    if reason:  # the FMU failed and said why; its NaN outputs are the symptom
                        error = f"{owner} at t = {t:.6g} s: {reason}" + _start_value_hint(algorithm, owner)
                    else:
                        error = f"non-finite value ({row[bad]}) in {algorithm.columns[bad]} at t = {t:.6g} s"
                    break
                for observer in observers:
                    observer.observe(k, t, row)
                if k == n:
                    break
                algorithm.step(t, h)
                if bar is not None and k % chunk == 0:
                    bar.update(min(chunk, n - bar.n))
            if bar is not None:
                bar.close()
            if error is None:
                texts = algorithm.finish()
                status = "completed"
        except Exception as failure:  # a SimulationError says where; for a model's own, name it and the time
            where = algorithm.current.name if algorithm is not None and hasattr(algorithm, "current") else "?"
            error = (str(failure) if isinstance(failure, SimulationError)
                     else f"{where} at t = {t:.6g} s: {type(failure).__name__}: {failure}")
            error += _start_value_hint(algorithm, where)
    finally:
        stack.close()
        events = {c.name: dict(c.events) for c in components if isinstance(getattr(c, "events", None), dict)}
        for c in components:
            try:
                c.close()
            except Exception:  # keep closing the others; the run's own error matters more
                pass
        if shared is None:
            cache.cleanup()
    if algorithm is None:
        raise SimulationError("no component could be set up")
    count = recorder.count
    units, types = {}, {}
    for c in components:
        for name in c.output_names:
            units[f"{c.name}.{name}"] = c.variables[name].unit
            if c.variables[name].type != "Real":
                types[f"{c.name}.{name}"] = c.variables[name].type
    if interrupts.pending() and status == "failed":  # the signal made an FMU call fail
        status = "interrupted"
        error = f"interrupted by {interrupts.SIGNAL_NAMES[interrupts.pending()]} at t = {t:.6g} s"
    return Recording(time=recorder.time[:count].copy(), columns=algorithm.columns,
                     values=recorder.values[:count].copy(), units=units, text_outputs=texts,
                     wall_time=time.perf_counter() - started, error=error, status=status,
                     warnings=warnings, events=events, types=types)


def _start_value_hint(algorithm: FixedStepAlgorithm | None, name: str) -> str:
    """START_VALUE_HINT where component ``name`` failed in Jacobi's first exchange, else nothing."""
    return START_VALUE_HINT if algorithm is not None and name in algorithm.failed_at_start_values else ""


def _progress_bar(total: int, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", desc="simulating", delay=2.0, leave=False,
                mininterval=0.5, dynamic_ncols=True)
