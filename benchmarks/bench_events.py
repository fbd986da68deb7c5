"""The cost of state events: the bouncing ball in robocosim's master beside fmpy's simulate_fmu.

Rerun with::

    python benchmarks/bench_events.py               # 15 interleaved repetitions, FMI 2.0 and 3.0
    python benchmarks/bench_events.py --reps 30

One process, one FMU: the C bouncing ball of the tests (tests/engine/fmus/bouncing_ball.c,
h0 = 1 m, e = 0.7, at rest after 11 impacts below 0.1 m/s), model exchange, 3 s at a 10 ms
communication step (300 steps). Variants, alternated so that all see the same machine load:

* robocosim RK4 (one RK4 step per communication step, each impact located to 1e-12 s by
  re-integration from the step's start),
* robocosim CVODE at rtol = atol = 1e-6 and 1e-10 (CVODE's root finding),
* robocosim RK4 and CVODE 1e-10 on the ball dropped from 100 m (no impact within 3 s, the
  indicator still read every step): the difference to h0 = 1 m is the cost of the 11
  impacts -- location, Event Mode, restart,
* fmpy's ``simulate_fmu`` with CVODE at the same tolerances, ``output_interval = 0.01``,
  ``record_events=False`` (its default Euler would not locate the impacts).

Each run is whole: load, instantiate, initialise, simulate, terminate (robocosim through
``cosim.engine.master.simulate`` on the scenario's system; no result files). The cost per
step is the difference between a 3 s run and a one-step run, over the 299 extra steps (so
loading and set-up, which dominate a 0.1 s run, cancel); the whole 3 s run is shown too.
Timed in CPU time of this process (``time.process_time``: waiting for a core on a shared
machine does not count) and reported as the fastest of the repetitions (the wall-clock median
of such a difference went negative under a load of 6 on 2 cores): microseconds per step, the ratio to fmpy at the same tolerance,
robocosim's derivative evaluations per step, and the worst impact-time error over the first
ten impacts against the closed form.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from helpers.c_fmus import c_fmu

from cosim.engine.master import simulate
from cosim.study.scenario import load_scenario

STEP, STOP = 0.01, 3.0
G, H0, E = 9.81, 1.0, 0.7


def closed_form_impacts(n: int = 10) -> np.ndarray:
    t1 = math.sqrt(2 * H0 / G)
    times = [t1]
    for k in range(1, n):
        times.append(times[-1] + 2 * E ** k * G * t1 / G)
    return np.array(times)


def robocosim_variant(path: Path, solver: str, tolerance: float, directory: Path, stop: float = STOP,
                      h0: float = H0):
    scenario = directory / f"ball_{path.stem}_{solver}_{tolerance:g}_{stop:g}_{h0:g}.toml"
    scenario.write_text(f'[experiment]\nstep = {STEP}\nstop_time = {stop}\nsolver = "{solver}"\n'
                        f'rtol = {tolerance}\natol = {tolerance}\n'
                        f'[components.ball]\nfmu = "{path}"\ninterface = "me"\nparameters = {{ h0 = {h0} }}\n')
    system = load_scenario(scenario).cases["run"].system

    def run() -> np.ndarray:
        recording = simulate(system)
        assert recording.completed, recording.error
        impacts = recording.values[:, recording.columns.index("ball.t_impact")]
        return np.unique(impacts[impacts > 0])
    return run


def fmpy_variant(path: Path, tolerance: float, stop: float = STOP):
    from fmpy import simulate_fmu

    def run() -> np.ndarray:
        result = simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=tolerance,
                              output_interval=STEP, stop_time=stop, record_events=False)
        return np.unique(result["t_impact"][result["t_impact"] > 0])
    return run


def derivative_calls(path: Path, solver: str, tolerance: float) -> float:
    """Derivative evaluations per communication step of robocosim's component."""
    from cosim.engine.components import FmuCache
    from cosim.engine.fmu_info import read_fmu
    from cosim.engine.master import fmu_component
    from cosim.engine.settings import SolverSettings

    cache = FmuCache()
    component = fmu_component("ball", read_fmu(path).variables, path, {}, cache, "me",
                               SolverSettings(solver=solver, rtol=tolerance, atol=tolerance))
    try:
        component.start(0.0, STOP)
        steps = round(STOP / STEP)
        for k in range(steps):
            component.do_step(k * STEP, STEP)
        return component.derivative_calls / steps
    finally:
        component.close()
        cache.cleanup()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reps", type=int, default=15)
    args = parser.parse_args()
    exact = closed_form_impacts()
    steps = round(STOP / STEP)
    with tempfile.TemporaryDirectory() as tmp:
        for version in (2, 3):
            path = c_fmu("bouncing_ball", version)
            variants = {}
            for stop in (STOP, STEP):
                variants[("robocosim RK4", stop)] = robocosim_variant(path, "rk4", 1e-6, Path(tmp), stop)
                for tolerance in (1e-6, 1e-10):
                    variants[(f"robocosim CVODE {tolerance:g}", stop)] = robocosim_variant(
                        path, "cvode", tolerance, Path(tmp), stop)
                    variants[(f"fmpy CVODE {tolerance:g}", stop)] = fmpy_variant(path, tolerance, stop)
                # the same ball dropped from 100 m: no impact in 3 s, the indicator still watched
                variants[("RK4, no impact", stop)] = robocosim_variant(path, "rk4", 1e-6, Path(tmp), stop, 100.0)
                variants[("CVODE 1e-10, no impact", stop)] = robocosim_variant(path, "cvode", 1e-10, Path(tmp),
                                                                               stop, 100.0)
            settings = {"robocosim RK4": ("rk4", 1e-6), "robocosim CVODE 1e-06": ("cvode", 1e-6),
                        "robocosim CVODE 1e-10": ("cvode", 1e-10)}
            seconds: dict[tuple[str, float], list[float]] = {key: [] for key in variants}
            errors: dict[str, float] = {}
            for (name, stop), run in variants.items():  # warm-up: load the libraries once
                impacts = run()
                if stop == STOP:
                    errors[name] = float(np.max(np.abs(impacts[:10] - exact))) if len(impacts) >= 10 else math.nan
            for _ in range(args.reps):
                for key, run in variants.items():
                    started = time.process_time()
                    run()
                    seconds[key].append(time.process_time() - started)
            print(f"FMI {version}.0 bouncing ball, {steps} steps of {STEP * 1e3:g} ms, fastest of {args.reps}")
            print(f"{'variant':24s} {'us/step':>9s} {'vs fmpy':>8s} {'3 s run, ms':>12s} {'deriv/step':>11s} "
                  f"{'max |impact - exact|':>21s}")
            names = list(dict.fromkeys(name for name, _ in variants))

            def per_step(name: str) -> float:
                whole, one = (min(seconds[(name, stop)]) for stop in (STOP, STEP))
                return (whole - one) / (steps - 1) * 1e6

            for name in names:
                tolerance = "1e-06" if "CVODE 1e-06" in name else "1e-10"
                us = per_step(name)
                whole = min(seconds[(name, STOP)]) * 1e3
                calls = f"{derivative_calls(path, *settings[name]):.1f}" if name in settings else "-"
                print(f"{name:24s} {us:9.1f} {us / per_step(f'fmpy CVODE {tolerance}'):8.2f} {whole:12.1f} "
                      f"{calls:>11s} {errors[name]:21.1e}")
            print()


if __name__ == "__main__":
    main()
