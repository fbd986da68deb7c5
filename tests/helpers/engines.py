"""One SSP, several engines: run an .ssp in libcosim, ecos, fmpy or our master and get its trajectories.

Each runner takes an ``.ssp`` file, the experiment (step, number of steps) and the signals to
record (``"instance.variable"``) and returns a :class:`Trajectories`: times ``t_k = k h``,
``k = 0 .. n``, and one column per signal, so that engines compare row by row. Runners
import their engine lazily; ``available(name)`` says whether an engine can run here.

Used by ``tests/end_to_end/test_engines.py`` and ``benchmarks/bench_ssp_engines.py``. The pythonfmu
FMUs these engines load run in this process and import this process's ``plant_models`` /
``controller_models`` (docs/ssp.md).
"""
from __future__ import annotations

import contextlib
import os
import subprocess
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from cosim.core import ecos

ENGINES = ("robocosim", "libcosim", "ecos", "ecos-cli", "fmpy")


@dataclass
class Trajectories:
    """Recorded signals of one run: ``values[k, j]`` is ``signals[j]`` at ``time[k]``."""

    time: np.ndarray
    signals: list[str]
    values: np.ndarray
    wall_time: float  # seconds for set-up, initialisation and the steps

    def __getitem__(self, signal: str) -> np.ndarray:
        return self.values[:, self.signals.index(signal)]


def available(engine: str) -> str | None:
    """None if ``engine`` can run here, else why not."""
    try:
        if engine == "libcosim":
            import libcosimpy.CosimExecution  # noqa: F401
        elif engine in ("ecos", "ecos-cli"):
            reason = ecos.unavailable()
            if reason:
                return reason
            if engine == "ecos-cli" and not ecos.libpython().is_file():
                return f"no shared libpython at {ecos.libpython()}"
        elif engine == "fmpy":
            import fmpy.ssp.simulation  # noqa: F401
    except (ImportError, OSError) as error:
        return f"{engine} not usable here: {error}"
    return None


# -- our master --------------------------------------------------------------------------------

def run_robocosim(ssp: Path, step: float, steps: int, signals: list[str], algorithm: str = "jacobi",
                  extract_dir: Path | None = None) -> Trajectories:
    """Our master on the SSP as :func:`cosim.io.ssp.read_ssp` reads it."""
    from cosim.io.ssp import read_ssp
    from cosim.study.runner import simulate

    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="robocosim_ssp_") as tmp:
        system = read_ssp(ssp, Path(extract_dir or tmp) / "ssp").description(
            step=step, stop_time=steps * step, start_time=0.0, algorithm=algorithm)
        recording = simulate(system)
    if recording.error:
        raise RuntimeError(recording.error)
    columns = [recording.columns.index(s) for s in signals]
    return Trajectories(recording.time, signals, recording.values[:, columns], time.perf_counter() - started)


# -- libcosim (libcosimpy) ----------------------------------------------------------------------

def run_libcosim(ssp: Path, step: float, steps: int, signals: list[str], use_ssp_step: bool = True) -> Trajectories:
    """libcosim's fixed-step algorithm via libcosimpy ``CosimExecution.from_ssp_file``.

    With ``use_ssp_step`` the step comes from the SSP's ``osp:FixedStepAlgorithm``
    annotation (and is checked against ``step``), else it is passed in nanoseconds.
    """
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="libcosim_ssp_") as tmp:
        with zipfile.ZipFile(ssp) as archive:
            archive.extractall(tmp)  # libcosimpy takes the unpacked SSP's directory
        step_ns = round(step * 1e9)
        execution = (CosimExecution.from_ssp_file(tmp) if use_ssp_step
                     else CosimExecution.from_ssp_file(tmp, step_ns))
        index = {_text(i.name): i.index for i in execution.slave_infos()}
        observer = CosimObserver.create_time_series(buffer_size=steps + 10)
        execution.add_observer(observer)
        references = {}
        for signal in signals:
            instance, variable = signal.split(".", 1)
            by_name = {_text(v.name): v.reference for v in execution.slave_variables(index[instance])}
            references[signal] = (index[instance], by_name[variable])
            observer.start_time_series(index[instance], by_name[variable], CosimVariableType.REAL)
        execution.step(steps)
        wall = time.perf_counter() - started
        values = np.full((steps + 1, len(signals)), np.nan)
        times = np.full(steps + 1, np.nan)
        for j, signal in enumerate(signals):
            # libcosimpy 0.0.6 trims the samples it returns by the number of zero step numbers,
            # so a request that includes step 0 loses its last sample: ask for step 0 alone
            # (with one spare slot) and for steps 1..n apart
            for first, count in ((0, 2), (1, steps)):
                sample_times, sample_steps, samples = observer.time_series_real_samples(
                    *references[signal], first, count)
                at = np.asarray(sample_steps, dtype=int)
                values[at, j] = samples
                times[at] = np.asarray(sample_times, dtype=float) * 1e-9
        if np.isnan(values).any() or not np.allclose(times, np.arange(steps + 1) * step, rtol=0, atol=1e-12):
            raise RuntimeError(f"libcosim did not record t_0 .. t_n at h = {step}")
        execution.stop()
        del execution
    return Trajectories(times, signals, values, wall)


def _text(value: bytes | str) -> str:
    return value.decode() if isinstance(value, bytes) else value


# -- ecos (ecospy, and its command-line tool) ----------------------------------------------------

def run_ecos(ssp: Path, step: float, steps: int, signals: list[str], parameter_set: str = "robocosim") -> Trajectories:
    """ecos via ecospy ``EcosSimulation(ssp_path=..., step_size=h)``, parameter set applied by name."""
    ecospy = ecos.binding()

    started = time.perf_counter()
    values = np.zeros((steps + 1, len(signals)))
    names = [s.replace(".", "::", 1) for s in signals]
    # ecos 0.7 unpacks the archive into $TMPDIR/ecos_ssp_* and leaves it there: give it a folder of ours
    with tempfile.TemporaryDirectory(prefix="ecos_") as tmp, _environment(TMPDIR=tmp):
        with ecospy.EcosSimulation(ssp_path=str(ssp), step_size=step) as sim:
            sim.init(parameter_set=parameter_set)
            for k in range(steps + 1):
                values[k] = [sim.get_real(n) for n in names]
                if k < steps:
                    sim.step()
            sim.terminate()
    return Trajectories(np.arange(steps + 1) * step, signals, values, time.perf_counter() - started)


@contextlib.contextmanager
def _environment(**values: str):
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def ecos_cli_command(ssp: Path, step: float, steps: int, parameter_set: str = "robocosim") -> tuple[list[str], dict[str, str]]:
    """The ``ecos simulate`` command line (and environment) that runs ``ssp`` outside Python."""
    return ecos.cli_command(ssp, step, steps, parameter_set)


def run_ecos_cli(ssp: Path, step: float, steps: int, signals: list[str], parameter_set: str = "robocosim") -> Trajectories:
    """The ecos command-line tool (a C++ host; libpython preloaded), its CSV output read back."""
    import pandas as pd

    with tempfile.TemporaryDirectory(prefix="ecos_cli_") as tmp:
        command, environment = ecos_cli_command(ssp.resolve(), step, steps, parameter_set)
        environment["TMPDIR"] = tmp  # where ecos unpacks the archive (and leaves it)
        started = time.perf_counter()
        done = subprocess.run(command, cwd=tmp, env=environment, capture_output=True, text=True, timeout=600)
        wall = time.perf_counter() - started
        if done.returncode != 0:
            raise RuntimeError(f"ecos failed ({done.returncode}): {(done.stderr or done.stdout)[-2000:]}")
        csv = next(Path(tmp).glob("*.csv"))
        frame = pd.read_csv(csv)
    frame.columns = [c.strip() for c in frame.columns]
    time_column = next(c for c in frame.columns if c.lower() in ("time", "time[s]", "t"))
    columns = [_ecos_column(frame.columns, s) for s in signals]
    return Trajectories(frame[time_column].to_numpy(float), signals, frame[columns].to_numpy(float), wall)


def _ecos_column(columns: list[str], signal: str) -> str:
    instance, variable = signal.split(".", 1)
    for candidate in (f"{instance}::{variable}[REAL]", f"{instance}::{variable}", signal):
        if candidate in columns:
            return candidate
    raise KeyError(f"ecos CSV has no column for {signal}: {list(columns)[:8]} ...")


# -- fmpy ----------------------------------------------------------------------------------------

def fmpy_parameter_set(ssp: Path, strings: bool = False) -> tuple[object, list[str]]:
    """The SSD's parameter bindings as the ParameterSet that ``simulate_ssp`` takes, and the
    String ones left out unless ``strings`` (fmpy 0.3's ``set_value`` has no String case:
    see :func:`fmpy_sets_strings`)."""
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    ssd = read_ssd(str(ssp))
    combined = ParameterSet(name="robocosim")
    dropped = []
    for component in ssd.system.elements:
        for binding in getattr(component, "parameterBindings", []):
            for values in binding.parameterValues:
                for p in values.parameters:
                    if p.type == "String" and not strings:
                        dropped.append(f"{component.name}.{p.name}")
                        continue
                    combined.parameters.append(Parameter(name=f"{component.name}.{p.name}", type=p.type,
                                                         value=p.value, unit=p.unit))
    return combined, dropped


def run_fmpy(ssp: Path, step: float, steps: int, signals: list[str], strings: bool = False) -> Trajectories:
    """fmpy's ``simulate_ssp``, with the SSD's (non-String) bindings passed as its ``parameter_set``.

    fmpy records each row after the step it starts at: its row ``k`` holds the outputs at
    ``t_{k+1}``. Returned here on our grid ``t_1 .. t_n`` (the value at ``t_0`` is not recorded).
    """
    from fmpy.ssp.simulation import simulate_ssp

    parameters, _ = fmpy_parameter_set(ssp, strings)
    started = time.perf_counter()
    # stop a half step early: fmpy's `while time < stop_time` accumulates time by addition
    rows = simulate_ssp(str(ssp), start_time=0.0, stop_time=(steps - 0.5) * step, step_size=step,
                        parameter_set=parameters)
    wall = time.perf_counter() - started
    if len(rows) != steps:
        raise RuntimeError(f"fmpy made {len(rows)} steps, expected {steps}")
    values = np.column_stack([rows[s] for s in signals])
    return Trajectories(np.asarray(rows["time"]) + step, signals, values, wall)


RUNNERS: dict[str, Callable[..., Trajectories]] = {
    "robocosim": run_robocosim, "libcosim": run_libcosim, "ecos": run_ecos, "ecos-cli": run_ecos_cli,
    "fmpy": run_fmpy,
}


# -- fmpy's start, for comparing with fmpy only ------------------------------------------------

def jacobi_from_zero_inputs(monkeypatch) -> None:
    """Patch cosim.engine.master so that Jacobi starts as fmpy's ``simulate_ssp`` does: every connected
    input is 0.0 during the first step (fmpy sets every connector to 0.0 and exchanges nothing
    before it). From then on it is plain Jacobi. For comparing with fmpy only."""
    from cosim.engine.master import FixedStepAlgorithm

    original_initialize = FixedStepAlgorithm.initialize
    original_exchange = FixedStepAlgorithm.exchange

    def initialize(self, start_time, stop_time):
        original_initialize(self, start_time, stop_time)
        self._zero_inputs_pending = self.algorithm == "jacobi"

    def exchange(self, initial=False):
        if not getattr(self, "_zero_inputs_pending", False):
            return original_exchange(self, initial)
        self._zero_inputs_pending = False
        self._transfer([t for t in self._jacobi if t.is_read])  # the Jacobi exchange's reads only
        for c in self.components:
            if len(self.wiring[c.name].sources):
                c.set_inputs(np.zeros(len(self.wiring[c.name].sources)))
        return self.row

    monkeypatch.setattr(FixedStepAlgorithm, "initialize", initialize)
    monkeypatch.setattr(FixedStepAlgorithm, "exchange", exchange)


def fmpy_sets_strings(monkeypatch) -> None:
    """Give fmpy 0.3's ``simulate_ssp`` the String case its ``set_value`` lacks (it raises
    "Unsupported type: String"), so that a String parameter binding can be passed to it."""
    import fmpy.ssp.simulation as simulation

    original = simulation.set_value

    def set_value(component, name, value):
        variable = component.variables[name]
        if variable.type == "String":
            component.fmu.setString([variable.valueReference], [str(value)])
        else:
            original(component, name, value)

    monkeypatch.setattr(simulation, "set_value", set_value)
