"""Per-step cost of each model family, before (the main branch) and after (this tree), side by side.

Rerun (from the root of a robocosim checkout, with its virtual environment)::

    python benchmarks/bench_models.py                    # before = merge base of HEAD and main
    python benchmarks/bench_models.py --before-rev f59432c --reps 5
    python benchmarks/bench_models.py --before /tmp/perf-before   # an existing copy of the old tree
    python benchmarks/bench_models.py --breakdown        # per-call time of each model, this tree only
    python benchmarks/bench_models.py --before-rev f59432c --fmu   # the FMU backend too
    python benchmarks/bench_models.py --before-rev 89c8dd8 --fmu --reps 7 --cases "seed004 sim1"

The "before" tree is extracted with ``git archive <rev>`` into a temporary directory. Each
measurement runs in a child process that imports either that tree (first on ``PYTHONPATH``)
or this one; the children alternate ``reps`` times, so both see the same machine load, and
every figure is the best over the repetitions (each child also takes the best of a few
internal repeats), with the slowest repetition in brackets: a goal within that spread of
the best is not decided by one run. Times are CPU seconds of the child
(``time.process_time``), so a machine shared with other jobs inflates them less than wall
time would.

Cases (µs per communication step, or per call for the fuzzy engine):

* ``seed004 sim1``: reference + computed torque + SCARA, 1 ms, RK4 (seed004_scara/sim1);
* ``seed003 basic``: Cartesian reference + basic FLC + torque-driven arm at 0.1 ms,
  trapezoidal (seed003_table5_3/basic_T1);
* ``seed001 bsc`` / ``seed001 fbsc``: step of the continuum robot with backstepping / fuzzy
  backstepping, 1 ms, RK4 (seed001_continuum/bsc, fbsc);

each as ``native`` (``simulate(system, backend="native")``, recording included)
and as ``models`` (the same model objects in a bare Gauss-Seidel loop: evaluate, copy the
connected outputs into the inputs, advance -- no master, no recording). And the Mamdani
engine on the 13 x 13 table of ``bench_fuzzy.py`` (random labels): one input pair, a batch
of 3, a batch of 3 with one shared numeric consequent table, a batch of 3 with one table per
pair and the activations returned (the self-learning FLC's call). With ``--fmu``, also
each case on the FMU backend (``simulate(system, backend="fmu")``, the FMUs built by the
measured tree's own code), as the CPU time per step from a quarter of the run to its end,
noted by an observer, so that loading and instantiating the FMUs are left out.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
from revisions import cosim_name, unpack_revision

SIMULATION_CASES = {
    # label: (scenario, case, simulated seconds)
    "seed004 sim1": ("seed004_scara", "sim1", 2.0),
    "seed003 basic": ("seed003_table5_3", "basic_T1", 0.3),
    "seed001 bsc": ("seed001_continuum", "bsc", 2.0),
    "seed001 fbsc": ("seed001_continuum", "fbsc", 2.0),
}
INTERNAL_REPEATS = 3


def best_cpu_time(function, count: int, repeats: int = INTERNAL_REPEATS) -> float:
    """Best CPU seconds per unit over ``repeats`` calls of ``function`` (which does ``count`` units)."""
    best = float("inf")
    for _ in range(repeats):
        started = time.process_time()
        function()
        best = min(best, (time.process_time() - started) / count)
    return best


def _system(scenario: str, case: str, stop_time: float):
    system_from_dict = cosim_name("system_from_dict")
    load_scenario = cosim_name("load_scenario")

    loaded = load_scenario(scenario).cases[case]
    data = loaded.data if hasattr(loaded, "data") else loaded.system  # a dict before the loader (f59432c)
    data["experiment"]["stop_time"] = stop_time
    return system_from_dict(data)


def bare_loop(system):
    """A function running ``system``'s models in a bare Gauss-Seidel loop (no master)."""
    get_model = cosim_name("get_model")

    models = {name: get_model(spec.model).from_scalars(spec.parameters)
              for name, spec in system.components.items()}
    outputs = {name: {s: k for k, s in enumerate(n for port in m.outputs for n in port.scalar_names())}
               for name, m in models.items()}
    inputs = {name: {s: k for k, s in enumerate(n for port in m.inputs for n in port.scalar_names())}
              for name, m in models.items()}
    pairs: dict[tuple[str, str], tuple[list[int], list[int]]] = {}
    for connection in system.connections:
        (src, out), (dst, inp) = connection.source, connection.target
        source_index, target_index = pairs.setdefault((src, dst), ([], []))
        source_index.append(outputs[src][out])
        target_index.append(inputs[dst][inp])
    links = {name: [(models[src].y, np.array(si), models[dst].u, np.array(ti))
                    for (src, dst), (si, ti) in pairs.items() if dst == name] for name in models}
    state_driven = [m for m in models.values() if not m.feedthrough]
    feedthrough = [name for name, m in models.items() if m.feedthrough]
    last = [name for name, m in models.items() if not m.feedthrough]
    everything = list(models.values())
    h, t0, n = float(system.step), float(system.start_time), system.steps

    def run() -> None:
        for m in everything:
            m.reset(t0)
        for k in range(n):
            t = t0 + k * h
            for m in state_driven:
                m.evaluate(t)
            for name in feedthrough:
                for y, si, u, ti in links[name]:
                    u[ti] = y[si]
                models[name].evaluate(t)
            for name in last:
                for y, si, u, ti in links[name]:
                    u[ti] = y[si]
            for m in everything:
                m.advance(t, h)

    run.models = models
    return run, n


def _per_call(function, number: int = 20_000, repeats: int = 5) -> float:
    """Best CPU seconds per call of ``function()`` over ``repeats`` rounds of ``number`` calls."""
    return min(timeit.repeat(function, number=number, repeat=repeats, timer=time.process_time)) / number


def breakdown() -> None:
    """Where a bare-loop step of each case goes, this tree only: each model's ``evaluate`` and
    ``advance`` timed per call (``timeit``, one process) after the case has run, so that
    inputs and states are the closed loop's; for a plant also one derivative evaluation and
    its stepper with a derivative that returns zeros: the integrator's own arithmetic (all
    four stages of RK4; the trapezoidal rule then stops after one iteration, where the
    plants take two to four). The rest of the bare step is the loop and the copies between
    models."""
    from plant_models.base import Plant

    for label, (scenario, case, stop_time) in SIMULATION_CASES.items():
        system = _system(scenario, case, stop_time)
        run, steps = bare_loop(system)
        started = time.process_time()
        run()
        total = time.process_time() - started
        print(f"{label}: {total / steps * 1e6:.1f} us/step in the bare loop; per call:")
        h = float(system.step)
        t = float(system.start_time) + (steps - 1) * h
        for name, model in run.models.items():
            state = model.get_state()

            def advance(model=model, state=state) -> None:
                model.advance(t, h)
                model.set_state(state)

            restore = _per_call(lambda model=model, state=state: model.set_state(state))
            print(f"  {name + '.evaluate':30s} {_per_call(lambda model=model: model.evaluate(t)) * 1e6:7.2f} us")
            # the restore is timed apart, so an advance that does almost nothing can come out
            # slightly negative: shown as 0
            print(f"  {name + '.advance':30s} {max(0.0, _per_call(advance) - restore) * 1e6:7.2f} us")
            if isinstance(model, Plant):
                x, substeps = model.x.tolist(), model.p.substeps
                zeros = [0.0] * len(x)
                integrator = _per_call(lambda: model._step(lambda t, x: zeros, t, x, h / substeps))
                print(f"    {'one derivative':28s} {_per_call(lambda: model.derivatives(t, x)) * 1e6:7.2f} us")
                print(f"    {model.p.integrator + ', zero derivative':28s} {integrator * 1e6:7.2f} us"
                      f" per substep, {substeps} substep(s)")


class _StepClock:
    """An observer that notes the CPU time at two communication points of a run, so that
    the steps between them are timed without the loading and instantiation before them."""

    def __init__(self, first: int) -> None:
        self.first = first
        self.times: dict[int, float] = {}

    def start(self, columns, points: int) -> None:
        self.last = points - 1

    def observe(self, k: int, t: float, row) -> None:
        if k == self.first or k == self.last:
            self.times[k] = time.process_time()

    def per_step(self) -> float:
        return (self.times[self.last] - self.times[self.first]) / (self.last - self.first)


def fmu_step_cost(scenario: str, case: str, stop_time: float, fmu_dir: Path) -> float:
    """CPU seconds per step of the FMU backend, FMU loading excluded: the CPU time between
    the communication points at a quarter of the run and at its end, taken by an observer
    (best of the internal repeats; the observer's own call, about 0.2 us per step, is in
    both trees' figures), after a first run that builds the FMUs if they are missing or stale."""
    simulate = cosim_name("simulate")

    system = _system(scenario, case, stop_time)
    best = float("inf")
    for repeat in range(INTERNAL_REPEATS + 1):
        clock = _StepClock(system.steps // 4)
        recording = simulate(system, backend="fmu", fmu_dir=fmu_dir, observers=[clock])
        assert recording.completed, recording.error
        if repeat:  # the first run may have built the FMUs
            best = min(best, clock.per_step())
    return best


def measure_simulations(fmu: bool = False, cases: list[str] | None = None) -> dict[str, float]:
    simulate = cosim_name("simulate")

    results = {}
    for label, (scenario, case, stop_time) in SIMULATION_CASES.items():
        if cases is not None and label not in cases:
            continue
        system = _system(scenario, case, stop_time)

        def native() -> None:
            recording = simulate(system, backend="native")
            assert recording.completed, recording.error

        results[f"{label} native"] = best_cpu_time(native, system.steps)
        run, steps = bare_loop(system)
        results[f"{label} models"] = best_cpu_time(run, steps)
        if fmu:
            results[f"{label} FMU backend"] = fmu_step_cost(scenario, case, stop_time, Path.cwd() / "fmus-bench")
    return results


def measure_mamdani(count: int = 2000) -> dict[str, float]:
    from controller_models.fuzzy import LABELS_13, Mamdani, thirteen_levels

    rng = np.random.default_rng(0)
    table = [[LABELS_13[k] for k in rng.integers(13, size=13)] for _ in range(13)]
    engine = Mamdani(thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U"), table)
    shared = engine.rule_centres()
    per_pair = rng.uniform(-6.0, 6.0, size=(3, 13, 13))
    pairs = [(float(a), float(b)) for a, b in rng.uniform(-7.0, 7.0, size=(count, 2))]
    batches = [(a, b) for a, b in rng.uniform(-7.0, 7.0, size=(count, 2, 3))]

    def one_pair() -> None:
        for a, b in pairs:
            engine.infer(a, b)

    def batch() -> None:
        for a, b in batches:
            engine.infer(a, b)

    def batch_shared_centres() -> None:
        for a, b in batches:
            engine.infer(a, b, shared)

    def batch_own_centres() -> None:
        for a, b in batches:
            engine.infer(a, b, per_pair, return_activation=True)

    return {
        "Mamdani 13x13 one pair": best_cpu_time(one_pair, count),
        "Mamdani 13x13 batch of 3": best_cpu_time(batch, count),
        "Mamdani 13x13 batch of 3, shared centres": best_cpu_time(batch_shared_centres, count),
        "Mamdani 13x13 batch of 3, own centres + activation": best_cpu_time(batch_own_centres, count),
    }


def child(fmu: bool, cases: list[str] | None = None) -> None:
    results = measure_simulations(fmu, cases)
    if cases is None or "mamdani" in cases:
        results.update(measure_mamdani())
    print(json.dumps(results))


def run_child(tree: Path | None, fmu: bool = False, cases: list[str] | None = None) -> dict[str, float]:
    """Measurements of a child process importing ``tree`` (None: this checkout); with ``fmu``
    also the FMU backend, its FMUs built by that tree's own code into ``fmus-bench/`` of it."""
    env = dict(os.environ)
    env.pop("ROBOCOSIM_FMU_DIR", None)
    if tree is not None:
        env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    cwd = tree if tree is not None else Path(__file__).resolve().parent.parent
    command = [sys.executable, str(Path(__file__).resolve()), "--child"] + (["--fmu"] if fmu else [])
    if cases is not None:
        command += ["--cases", *cases]
    out = subprocess.run(command, env=env, cwd=cwd,
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def default_before_rev(repo: Path) -> str:
    return subprocess.run(["git", "-C", str(repo), "merge-base", "HEAD", "main"], check=True,
                          capture_output=True, text=True).stdout.strip()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reps", type=int, default=3, help="alternating before/after child runs")
    parser.add_argument("--before-rev", help="git revision of the 'before' tree (default: merge base with main)")
    parser.add_argument("--before", type=Path, help="an existing copy of the 'before' tree")
    parser.add_argument("--breakdown", action="store_true",
                        help="only: time per call of each model's evaluate and advance (this tree)")
    parser.add_argument("--fmu", action="store_true",
                        help="also the FMU backend (CPU time per step, FMU loading excluded)")
    parser.add_argument("--cases", nargs="+", metavar="CASE",
                        help=f"only these: {', '.join(repr(c) for c in SIMULATION_CASES)} or 'mamdani'")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    unknown = set(args.cases or ()) - set(SIMULATION_CASES) - {"mamdani"}
    if unknown:
        parser.error(f"unknown case(s) {', '.join(sorted(unknown))}; valid: "
                     f"{', '.join(repr(c) for c in SIMULATION_CASES)}, 'mamdani'")
    if args.child:
        child(args.fmu, args.cases)
        return 0
    if args.breakdown:
        breakdown()
        return 0
    repo = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory(prefix="robocosim_before_") as tmp:
        before_tree = args.before
        label = str(args.before) if args.before else None
        if before_tree is None:
            rev = args.before_rev or default_before_rev(repo)
            label = rev[:12]
            before_tree = unpack_revision(rev, Path(tmp), repo)
        runs: dict[str, dict[str, list[float]]] = {"before": {}, "after": {}}
        for _ in range(args.reps):
            for which, tree in (("before", before_tree), ("after", None)):
                for case, value in run_child(tree, args.fmu, args.cases).items():
                    runs[which].setdefault(case, []).append(value)
    print(f"before: {label}   after: {repo} (working tree)   best of {args.reps} alternating runs, "
          f"CPU time; in brackets the slowest run, for the spread")
    print(f"{'case':52s} {'before':>18s} {'after':>18s} {'speed-up':>9s}")
    for case, before in runs["before"].items():
        after = runs["after"][case]
        unit = "us/call" if case.startswith("Mamdani") else "us/step"
        print(f"{case:52s} {min(before) * 1e6:8.1f} ({max(before) * 1e6:6.1f}) "
              f"{min(after) * 1e6:8.1f} ({max(after) * 1e6:6.1f}) {min(before) / min(after):8.1f}x  {unit}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
