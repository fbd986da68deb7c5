"""Shared by the benchmark scripts: time one system on both backends, side by side."""
from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from cosim.engine.system import SystemDescription
from cosim.fmu.build import ensure_fmus
from cosim.study.runner import simulate


def time_backends(system: SystemDescription, reps: int) -> dict[str, float]:
    """Median wall-clock seconds per simulated second on the native and FMU backends.

    Repetitions alternate between the backends so that both see the same machine load.
    The FMUs are built before timing; loading and instantiating them is part of the FMU
    run, as it is for a user.
    """
    times: dict[str, list[float]] = {"native": [], "fmu": []}
    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = Path(tmp)
        ensure_fmus({s.model for s in system.components.values()}, fmu_dir)
        for _ in range(reps):
            for backend in times:
                started = time.perf_counter()
                recording = simulate(system, backend=backend, fmu_dir=fmu_dir)
                times[backend].append(time.perf_counter() - started)
                assert recording.completed, recording.error
    span = system.stop_time - system.start_time
    return {backend: statistics.median(values) / span for backend, values in times.items()}


def report(label: str, system: SystemDescription, per_second: dict[str, float], reps: int) -> None:
    """Print the wall time per simulated second and per step of both backends, and their ratio."""
    span = system.stop_time - system.start_time
    print(f"{label}: {system.steps} steps of {system.step:g} s, {len(system.components)} components, "
          f"median of {reps}")
    for backend, value in per_second.items():
        print(f"  {backend:<7}: {value:8.3f} s wall per simulated second "
              f"({value * span / system.steps * 1e6:7.1f} us/step)")
    print(f"  ratio fmu/native: {per_second['fmu'] / per_second['native']:.2f}")
