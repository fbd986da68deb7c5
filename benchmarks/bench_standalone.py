"""Standalone (C) FMUs against the Python FMUs of the same models, side by side in one process.

Rerun with::

    python benchmarks/bench_standalone.py                     # 5 rounds, 4000 steps per FMU
    python benchmarks/bench_standalone.py --rounds 7 --steps 10000

Builds both kinds of FMU of seed 004 simulation 1's three models (reference, computed
torque, SCARA) into a temporary folder (the standalone ones for linux64 only), then measures,
in alternating rounds, the best round of each:

(a) per FMU per step, through our master's call path (``cosim.engine.fmi2.Fmi2CoSimulationComponent``:
    ``set_inputs``, ``get_outputs``, ``do_step``), each FMU replayed with the inputs it
    receives in the closed loop (recorded from a native run);
(b) ``do_step`` alone (inputs set once);
(c) seed 004 simulation 1 through ``cosim.engine.master.simulate``: microseconds per communication
    step, from the difference of a 10 s and a 2 s run (so set-up and extraction cancel);
(d) the same closed loop in the C host of the tests (tests/fmu/hosts/fmi2_host.c, compiled
    with Zig, no Python), rows not printed: the FMUs' compiled arithmetic and FMI calls alone.
"""
from __future__ import annotations

import argparse
import dataclasses
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from revisions import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_fmu_boundary import SEED004, _replay_inputs


def _component(name: str, system: Any, path: Path, input_names: list[str]) -> Any:
    from cosim.engine.components import FmuCache
    from cosim.engine.fmi2 import Fmi2CoSimulationComponent

    cache = FmuCache()
    component = Fmi2CoSimulationComponent(name, system.variables(name), path, dict(system.components[name].parameters), cache)
    component.connect_inputs(input_names)
    component.start(0.0, 1e9)
    return component, cache


def _per_step(component: Any, inputs: Any, h: float) -> float:
    set_inputs, get_outputs, do_step = component.set_inputs, component.get_outputs, component.do_step
    started = time.perf_counter()
    t = 0.0
    for k in range(len(inputs)):
        set_inputs(inputs[k])
        get_outputs()
        do_step(t, h)
        t += h
    return (time.perf_counter() - started) / len(inputs) * 1e6


def _do_step_alone(component: Any, inputs: Any, h: float) -> float:
    component.set_inputs(inputs[0])
    do_step = component.do_step
    started = time.perf_counter()
    t = 0.0
    for _ in range(len(inputs)):
        do_step(t, h)
        t += h
    return (time.perf_counter() - started) / len(inputs) * 1e6


def _closed_loop(system: Any, fmus: dict[str, Path], cache: Any) -> float:
    from cosim.engine.master import simulate

    times = {}
    for stop in (2.0, 10.0):
        run = simulate(dataclasses.replace(system, stop_time=stop), fmus=fmus, cache=cache)
        assert run.completed, run.error
        times[stop] = run.wall_time
    return (times[10.0] - times[2.0]) / round(8.0 / system.step) * 1e6


def _c_host(system: Any, standalone_dir: Path, work: Path) -> float:
    sys.path.insert(0, str(ROOT / "tests" / "fmu"))
    import test_standalone as t  # the test's plan writer and its unzip

    from cosim.fmu.standalone import build

    unzipped = {name: t._unzip(build.standalone_fmu_path(name, standalone_dir), work) for name in t.SLICE}
    host = work / "host"
    subprocess.run([sys.executable, "-m", "ziglang", "cc", "-target", "x86_64-linux-gnu.2.17", "-O2", "-std=c99",
                    "-I", str(ROOT / "cosim" / "fmu" / "standalone" / "runtime"), "-o", str(host),
                    str(t.HOSTS / "fmi2_host.c"), "-ldl"], check=True)
    plan, _ = t._plan(system, work, unzipped, "linux64")
    done = subprocess.run([str(host), plan, "--no-rows"], capture_output=True, text=True, check=True)
    return float(re.search(r"us_per_step ([0-9.eE+-]+)", done.stderr).group(1))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=4000, help="steps per FMU per round")
    args = parser.parse_args(argv)

    from cosim.engine.components import FmuCache
    from cosim.fmu import build as export
    from cosim.fmu.standalone import build
    from cosim.study.scenario import load_scenario

    system = load_scenario(SEED004[0]).cases[SEED004[1]].system
    models = {name: spec.model for name, spec in system.components.items()}
    with tempfile.TemporaryDirectory(prefix="bench_standalone_") as tmp:
        tmp = Path(tmp)
        export.build_fmus(sorted(set(models.values())), tmp)
        build.build_standalone_fmus(sorted(set(models.values())), tmp, platforms=["linux64"])
        paths = {"python": {n: export.fmu_path(m, tmp) for n, m in models.items()},
                 "standalone": {n: build.standalone_fmu_path(m, tmp) for n, m in models.items()}}
        rows, input_names = _replay_inputs(system, args.steps)
        h = float(system.step)
        best: dict[tuple[str, str, str], float] = {}

        def keep(key: tuple[str, str, str], value: float) -> None:
            best[key] = min(value, best.get(key, float("inf")))

        caches = {kind: FmuCache() for kind in paths}
        for _ in range(args.rounds):
            for kind in ("python", "standalone"):
                for name in models:
                    component, cache = _component(name, system, paths[kind][name], input_names[name])
                    try:
                        keep((kind, name, "step"), _per_step(component, rows[name], h))
                        keep((kind, name, "do_step"), _do_step_alone(component, rows[name], h))
                    finally:
                        component.close()
                        cache.cleanup()
                keep((kind, "seed004 sim1", "loop"), _closed_loop(system, paths[kind], caches[kind]))
        c_host = min(_c_host(system, tmp, tmp / f"host{k}") for k in range(args.rounds))
        for cache in caches.values():
            cache.cleanup()

    print(f"microseconds, best of {args.rounds} rounds ({args.steps} steps per FMU per round); "
          + ", ".join(f"{n} = {m}" for n, m in models.items()))
    print(f"{'':40s} {'Python FMU':>11s} {'standalone':>11s}  ratio")
    for name in models:
        for what, label in (("step", "set + get + doStep"), ("do_step", "doStep alone")):
            py, c = best[("python", name, what)], best[("standalone", name, what)]
            print(f"{name + ': ' + label:40s} {py:11.3f} {c:11.3f}  {c / py:5.2f}")
    for what, label in (("step", "mean per FMU: set + get + doStep"), ("do_step", "mean per FMU: doStep alone")):
        py = sum(best[("python", n, what)] for n in models) / len(models)
        c = sum(best[("standalone", n, what)] for n in models) / len(models)
        print(f"{label:40s} {py:11.3f} {c:11.3f}  {c / py:5.2f}")
    py, c = best[("python", "seed004 sim1", "loop")], best[("standalone", "seed004 sim1", "loop")]
    print(f"{'seed 004 sim 1, our master, per step':40s} {py:11.3f} {c:11.3f}  {c / py:5.2f}")
    print(f"{'seed 004 sim 1, the C host, per step':40s} {'-':>11s} {c_host:11.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
