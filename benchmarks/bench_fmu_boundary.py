"""FMU-boundary overhead per FMU per step (set + get + doStep), main's code against this checkout's.

Rerun with::

    python benchmarks/bench_fmu_boundary.py                 # main vs the working tree, 5 rounds
    python benchmarks/bench_fmu_boundary.py --before HEAD~3 --rounds 7 --steps 4000

Each code version runs in its own worker process (two ``cosim`` packages cannot share one
interpreter): main's from ``git archive <rev>`` unpacked into a temporary directory, this
checkout's from the working tree, each with FMUs built by its own code. The workers
measure in alternating rounds, one at a time, so that both see the same machine load; the
table shows the best round of each (the machine is shared, the minimum is the least
disturbed measurement).

Measured per FMU, driving one ``cosim.engine.fmi2.Fmi2CoSimulationComponent`` as the master does
(``set_inputs``, ``get_outputs``, ``do_step`` per step):

(a) a trivial model: ``mass_spring_damper_3`` (6 inputs, 6 outputs, all connected);
(b) the three FMUs of seed 004's simulation 1 (reference, computed-torque controller,
    SCARA plant), each replayed with the inputs it receives in the closed loop (recorded
    from a native run of the same system), so every call has the closed loop's shape.

The *boundary* is timed with the model's ``evaluate`` and ``advance`` replaced by functions
that do nothing (the FMU, loaded in this process, runs the host's model classes), so it is
what the FMU path adds: ctypes, pythonfmu's C++ wrapper and the adapter. For (b) the table
also shows the whole FMU path with the real model, and the bare model's own time for the
same replay (``u[index] = inputs``, ``evaluate``, ``advance``).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from revisions import ROOT, cosim_name, unpack_revision

SEED004 = ("seed004_scara", "sim1")


# -- worker: runs inside a process whose sys.path starts with one code version ------------------

def _replay_inputs(system: Any, steps: int) -> tuple[dict[str, Any], dict[str, list[str]]]:
    """Per component: the rows of values its connected inputs receive, from a native run."""
    import numpy as np

    simulate = cosim_name("simulate")

    recording = simulate(system, backend="native")
    assert recording.completed, recording.error
    column = {name: i for i, name in enumerate(recording.columns)}
    names: dict[str, list[str]] = {name: [] for name in system.components}
    sources: dict[str, list[int]] = {name: [] for name in system.components}
    for connection in system.connections:
        (src, src_var), (dst, dst_var) = connection.source, connection.target
        names[dst].append(dst_var)
        sources[dst].append(column[f"{src}.{src_var}"])
    rows = {name: np.ascontiguousarray(recording.values[:steps, idx]) for name, idx in sources.items()}
    return rows, names


def _time_fmu(component: Any, inputs: Any, h: float) -> float:
    steps = len(inputs)
    set_inputs, get_outputs, do_step = component.set_inputs, component.get_outputs, component.do_step
    started = time.perf_counter()
    t = 0.0
    for k in range(steps):
        set_inputs(inputs[k])
        get_outputs()
        do_step(t, h)
        t += h
    return (time.perf_counter() - started) / steps


def _time_bare_model(model: Any, index: Any, inputs: Any, h: float) -> float:
    steps = len(inputs)
    u, evaluate, advance = model.u, model.evaluate, model.advance
    started = time.perf_counter()
    t = 0.0
    for k in range(steps):
        u[index] = inputs[k]
        evaluate(t)
        advance(t, h)
        t += h
    return (time.perf_counter() - started) / steps


def _fmu_time(name: str, spec: Any, variables: dict, fmu: Path, inputs: Any, input_names: list[str],
              h: float) -> float:
    FmuCache = cosim_name("FmuCache")
    Fmi2CoSimulationComponent = cosim_name("Fmi2CoSimulationComponent")

    cache = FmuCache()
    component = Fmi2CoSimulationComponent(name, variables, fmu, dict(spec.parameters), cache)
    component.connect_inputs(input_names)
    try:
        component.start(0.0, 1e9)
        return _time_fmu(component, inputs, h)
    finally:
        component.close()
        cache.cleanup()


def _bare_model_time(spec: Any, variables: dict, model_class: type, inputs: Any, input_names: list[str],
                     h: float) -> float:
    import numpy as np

    model = model_class.from_scalars(dict(spec.parameters))
    model.reset(0.0)
    index = np.array([variables[n].value_reference for n in input_names], dtype=int)
    return _time_bare_model(model, index, inputs, h)


def _doing_nothing(model_class: type) -> dict[str, Any]:
    """Replace ``evaluate`` and ``advance`` by functions that do nothing; return what to restore."""
    saved = {name: model_class.__dict__.get(name) for name in ("evaluate", "advance")}
    model_class.evaluate = lambda self, t: None
    model_class.advance = lambda self, t, dt: None
    return saved


def _restore(model_class: type, saved: dict[str, Any]) -> None:
    for name, method in saved.items():
        if method is None:
            delattr(model_class, name)
        else:
            setattr(model_class, name, method)


def _worker(fmu_dir: Path, steps: int) -> None:
    """Serve measurement rounds: one JSON line (microseconds per step) per line read from stdin."""
    import numpy as np

    get_model = cosim_name("get_model")
    ComponentSpec = cosim_name("ComponentSpec")
    component_variables = cosim_name("component_variables")
    ensure_fmus = cosim_name("ensure_fmus")
    system_from_dict = cosim_name("system_from_dict")
    load_scenario = cosim_name("load_scenario")

    scenario, case = SEED004
    loaded = load_scenario(scenario).cases[case]
    data = loaded.data if hasattr(loaded, "data") else loaded.system  # a dict before the loader (f59432c)
    first = system_from_dict(data)
    data["experiment"]["stop_time"] = first.start_time + steps * first.step
    system = system_from_dict(data)
    h = float(system.step)
    rows, input_names = _replay_inputs(system, steps)
    paths = ensure_fmus([*(s.model for s in system.components.values()), "mass_spring_damper_3"], fmu_dir)

    trivial_class = get_model("mass_spring_damper_3")  # the FMU in this process imports this class
    _doing_nothing(trivial_class)
    trivial = ComponentSpec("trivial", model="mass_spring_damper_3")
    trivial_vars = component_variables(trivial)
    trivial_inputs = [n for n, v in trivial_vars.items() if v.causality == "input"]
    trivial_rows = np.linspace(0.0, 1.0, steps * len(trivial_inputs)).reshape(steps, -1)
    print(json.dumps({"ready": True}), flush=True)
    for _ in sys.stdin:
        result = {"trivial (6 in, 6 out)": {
            "boundary": 1e6 * _fmu_time("trivial", trivial, trivial_vars, paths["mass_spring_damper_3"],
                                        trivial_rows, trivial_inputs, h)}}
        for name, spec in system.components.items():
            model_class = get_model(spec.model)
            variables = system.variables(name)
            n_out = sum(1 for v in variables.values() if v.causality == "output" and v.type == "Real")
            row = f"{name} ({len(input_names[name])} in, {n_out} out)"
            args = (variables, paths[spec.model], rows[name], input_names[name], h)
            real = _fmu_time(name, spec, *args)
            model = _bare_model_time(spec, variables, model_class, rows[name], input_names[name], h)
            saved = _doing_nothing(model_class)
            try:
                boundary = _fmu_time(name, spec, *args)
            finally:
                _restore(model_class, saved)
            result[row] = {"boundary": 1e6 * boundary, "fmu": 1e6 * real, "model": 1e6 * model}
        print(json.dumps(result), flush=True)


# -- orchestration ----------------------------------------------------------------------------

def _start_worker(code: Path, fmu_dir: Path, steps: int) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(code), ROBOCOSIM_FMU_DIR=str(fmu_dir))
    worker = subprocess.Popen([sys.executable, "-c",
                               "import sys; sys.path.insert(0, sys.argv[1]); sys.path.insert(0, sys.argv[2]);"
                               "import bench_fmu_boundary as b; b._worker(b.Path(sys.argv[3]), int(sys.argv[4]))",
                               str(code), str(Path(__file__).parent), str(fmu_dir), str(steps)],
                              env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                              cwd=str(fmu_dir))
    line = worker.stdout.readline()
    if not line or not json.loads(line).get("ready"):
        raise RuntimeError(f"worker for {code} did not start")
    return worker


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", default="main", help="git revision to compare against (default: main)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=3000, help="steps per measurement")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="bench_fmu_boundary_") as tmp:
        tmp_path = Path(tmp)
        versions = {args.before: unpack_revision(args.before, tmp_path / "before"), "this checkout": ROOT}
        workers = {}
        for label, code in versions.items():
            fmu_dir = tmp_path / f"fmus_{len(workers)}"
            fmu_dir.mkdir()
            workers[label] = _start_worker(code, fmu_dir, args.steps)
        best: dict[str, dict[str, dict[str, float]]] = {label: {} for label in workers}
        try:
            for _ in range(args.rounds):
                for label, worker in workers.items():
                    worker.stdin.write("go\n")
                    worker.stdin.flush()
                    for row, values in json.loads(worker.stdout.readline()).items():
                        kept = best[label].setdefault(row, dict(values))
                        for key, value in values.items():
                            kept[key] = min(kept[key], value)
        finally:
            for worker in workers.values():
                worker.stdin.close()
                worker.wait()

    before, after = best[args.before], best["this checkout"]
    print(f"FMU boundary per FMU per step (set + get + doStep), microseconds, best of {args.rounds} "
          f"rounds of {args.steps} steps")
    print("boundary: the FMU path with the model's evaluate/advance doing nothing; seed 004 sim 1's "
          "FMUs replayed with their closed-loop inputs")
    header = f"{'FMU':<36} {args.before:>9} {'this':>9} {'ratio':>7} | {'model':>7} {args.before:>9} {'this':>9}"
    print(f"{'':<36} {'boundary':^27} | {'real model, whole FMU path':^27}")
    print(header)
    print("-" * len(header))
    for row, a in after.items():
        b = before[row]
        line = f"{row:<36} {b['boundary']:9.2f} {a['boundary']:9.2f} {b['boundary'] / a['boundary']:6.2f}x |"
        if "model" in a:
            line += f" {min(a['model'], b['model']):7.2f} {b['fmu']:9.2f} {a['fmu']:9.2f}"
        print(line)
    seed_rows = [row for row in after if "model" in after[row]]
    mean_b = sum(before[r]["boundary"] for r in seed_rows) / len(seed_rows)
    mean_a = sum(after[r]["boundary"] for r in seed_rows) / len(seed_rows)
    print(f"{'seed 004 sim 1, mean of its 3 FMUs':<36} {mean_b:9.2f} {mean_a:9.2f} {mean_b / mean_a:6.2f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
