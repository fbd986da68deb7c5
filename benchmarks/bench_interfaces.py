"""The plant of seed 004's simulation 1 as FMI 2.0 CS, FMI 3.0 CS and FMI 3.0 ME (RK4, CVODE).

Rerun with::

    python benchmarks/bench_interfaces.py                # 3 interleaved repetitions of 2 s simulated
    python benchmarks/bench_interfaces.py --reps 5 --stop-time 5 --profile

One process, one system (reference and computed-torque controller as FMI 2.0 CS FMUs, 1 ms
communication step); only the plant's FMU and interface change between the variants (the
native plant, the model class called directly, is the floor), and
the repetitions alternate between them so that all see the same machine load. Reported per
communication step (median over repetitions): the whole step, and the plant's own share
(its ``set_inputs`` + ``get_outputs`` + ``do_step``, timed around the calls), with the
plant's FMI calls per step and the ratio to the FMI 2.0 CS plant. ``--profile`` adds a
cProfile of the FMI 3.0 ME (RK4) plant: where its time goes.

CVODE restarts at every communication point (the held inputs jump there), so its cost is
that of a fresh start per millisecond; it is shown at rtol = atol = 1e-6 and 1e-10.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np

from cosim.core.catalog import get_model
from cosim.engine.components import Component, FmuCache, NativeComponent
from cosim.engine.fmi2 import Fmi2CoSimulationComponent
from cosim.engine.fmi3 import Fmi3CoSimulationComponent, Fmi3ModelExchangeComponent
from cosim.engine.master import FixedStepAlgorithm
from cosim.engine.settings import SolverSettings
from cosim.engine.system import SystemDescription
from cosim.fmu.build import ensure_fmus, fmu_path
from cosim.io.system_file import system_from_dict
from cosim.study.scenario import load_scenario


class TimedComponent(Component):
    """Forwards to ``inner`` and adds up the time spent in its per-step calls."""

    def __init__(self, inner: Component) -> None:
        super().__init__(inner.name, inner.variables)
        self.inner = inner
        self.feedthrough = inner.feedthrough
        self.seconds = 0.0

    def connect_inputs(self, names: list[str]) -> None:
        super().connect_inputs(names)
        self.inner.connect_inputs(names)

    def start(self, start_time: float, stop_time: float) -> None:
        self.inner.start(start_time, stop_time)

    def set_inputs(self, values: np.ndarray) -> None:
        started = time.perf_counter()
        self.inner.set_inputs(values)
        self.seconds += time.perf_counter() - started

    def get_outputs(self) -> np.ndarray:
        started = time.perf_counter()
        values = self.inner.get_outputs()
        self.seconds += time.perf_counter() - started
        return values

    def do_step(self, t: float, h: float) -> None:
        started = time.perf_counter()
        self.inner.do_step(t, h)
        self.seconds += time.perf_counter() - started

    def write_outputs_into(self, view: np.ndarray) -> bool:
        return self.inner.write_outputs_into(view)  # the path the master takes without the timer

    def text_outputs(self) -> dict[str, str]:
        return self.inner.text_outputs()

    def close(self) -> None:
        self.inner.close()


def run(system: SystemDescription, plant: Component, others: list[Component]) -> None:
    """Run ``system`` with ``plant`` and ``others`` through the master's algorithm."""
    kinds = {"ref": "reference", "ctl": "controller", "plant": "plant"}
    connections = [(c.source, c.target) for c in system.connections]
    algorithm = FixedStepAlgorithm([*others, plant], kinds, connections, system.algorithm)
    h = system.step
    try:
        algorithm.initialize(system.start_time, system.stop_time)
        for k in range(system.steps + 1):
            row = algorithm.exchange()
            if k == system.steps:
                break
            algorithm.step(system.start_time + k * h, h)
        assert np.isfinite(row).all()
    finally:
        for c in [*others, plant]:
            c.close()


def variants(system: SystemDescription, fmu_dir: Path, cache: FmuCache) -> dict[str, Callable[[], Component]]:
    """Factories of the plant component, one per variant."""
    spec = system.components["plant"]
    variables = system.variables("plant")
    fmi2 = fmu_path(spec.model, fmu_dir)
    fmi3 = fmu_path(spec.model, fmu_dir, 3)
    p = spec.parameters
    return {
        "native (no FMU)": lambda: NativeComponent("plant", variables, get_model(spec.model), p),
        "FMI 2.0 CS": lambda: Fmi2CoSimulationComponent("plant", variables, fmi2, p, cache, feedthrough=False),
        "FMI 3.0 CS": lambda: Fmi3CoSimulationComponent("plant", variables, fmi3, p, cache, feedthrough=False),
        "FMI 3.0 ME, RK4": lambda: Fmi3ModelExchangeComponent("plant", variables, fmi3, p, cache, False,
                                                              SolverSettings("rk4")),
        "FMI 3.0 ME, CVODE 1e-6": lambda: Fmi3ModelExchangeComponent(
            "plant", variables, fmi3, p, cache, False, SolverSettings("cvode", rtol=1e-6, atol=1e-6)),
        "FMI 3.0 ME, CVODE 1e-10": lambda: Fmi3ModelExchangeComponent(
            "plant", variables, fmi3, p, cache, False, SolverSettings("cvode", rtol=1e-10, atol=1e-10)),
    }


def others(system: SystemDescription, fmu_dir: Path, cache: FmuCache) -> list[Component]:
    return [Fmi2CoSimulationComponent(name, system.variables(name), fmu_path(system.components[name].model, fmu_dir),
                         system.components[name].parameters, cache,
                         feedthrough=name == "ctl") for name in ("ref", "ctl")]


def calls_per_step(plant: Component, steps: int) -> str:
    inner = plant.inner if isinstance(plant, TimedComponent) else plant
    if isinstance(inner, Fmi3ModelExchangeComponent):
        return f"{inner.derivative_calls / steps:.1f} derivative calls"
    if isinstance(inner, NativeComponent):
        return "none (the model class in Python)"
    return "1 doStep"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--stop-time", type=float, default=2.0)
    parser.add_argument("--profile", action="store_true", help="profile the FMI 3.0 ME (RK4) plant")
    args = parser.parse_args(argv)

    data = load_scenario("seed004_scara").cases["sim1"].data
    data["experiment"]["stop_time"] = args.stop_time
    system = system_from_dict(data)
    steps = system.steps
    totals: dict[str, list[float]] = {}
    plant_share: dict[str, list[float]] = {}
    notes: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = Path(tmp)
        models = {s.model for s in system.components.values()}
        ensure_fmus(models, fmu_dir)
        ensure_fmus(["scara"], fmu_dir, fmi_version=3)
        cache = FmuCache()
        try:
            factories = variants(system, fmu_dir, cache)
            for _ in range(args.reps):
                for label, make in factories.items():
                    plant = TimedComponent(make())
                    started = time.perf_counter()
                    run(system, plant, others(system, fmu_dir, cache))
                    totals.setdefault(label, []).append((time.perf_counter() - started) / steps)
                    plant_share.setdefault(label, []).append(plant.seconds / steps)
                    notes[label] = calls_per_step(plant, steps)
            if args.profile:
                profile = cProfile.Profile()
                plant = factories["FMI 3.0 ME, RK4"]()
                profile.enable()
                run(system, plant, others(system, fmu_dir, cache))
                profile.disable()
        finally:
            cache.cleanup()
    base = statistics.median(plant_share["FMI 2.0 CS"])
    print(f"seed004_scara/sim1, plant varied: {steps} steps of {system.step:g} s, median of {args.reps}")
    print(f"{'plant':<26}{'whole step':>12}{'plant':>11}{'plant / FMI 2.0 CS':>20}   plant calls per step")
    for label in totals:
        total, share = statistics.median(totals[label]), statistics.median(plant_share[label])
        print(f"{label:<26}{total * 1e6:>9.1f} us{share * 1e6:>8.1f} us{share / base:>20.2f}   {notes[label]}")
    if args.profile:
        text = io.StringIO()
        pstats.Stats(profile, stream=text).sort_stats("tottime").print_stats(15)
        print(text.getvalue())
    return 0


if __name__ == "__main__":
    sys.exit(main())
