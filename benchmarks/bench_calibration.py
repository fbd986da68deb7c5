"""Calibration throughput: evaluations per second of seed 003's calibration on 1 and 2 workers.

Rerun with::

    python benchmarks/bench_calibration.py                 # budget 24, runs stopped at 0.3 s
    python benchmarks/bench_calibration.py --budget 36 --stop-time 1.5 --reps 1

The calibration is the shipped ``flc_scales`` of seed003_table5_1 (three unknowns, every
evaluation runs the four fitted cases r00 ... r08 at the thesis' 0.1 ms), without its
held-out cases, with every run stopped at ``--stop-time`` (default 0.3 s of the 1.5 s: a fifth
of each run, to keep the benchmark modest on a shared machine; the runs' cost is linear in it).
With budget 24, differential evolution runs two generations of 9 points (each sent to Dask as
one batch of 9 x 4 runs) and a least-squares polish of 6 points (one point, 4 runs, at a time).
Measured per variant (a fresh local cluster of K worker processes each, as
``robocosim calibrate`` starts one), from the journal's timestamps:

* every evaluation: evaluations per second between the first evaluation (the scenario as it
  is, alone) and the last, so cluster start is left out, but not a worker's first run (its
  scenario loaded, its FMUs extracted: the second worker's happens inside the first batch);
* second generation: its 9 evaluations over the time from the end of the first generation to
  its own end, every worker warm -- the rate of a long calibration's generations.

And the whole call's wall time. Variants alternate; best of the repetitions. The 1-minute load
is printed beside each.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path


def measure(workers: int, budget: int, stop_time: float, backend: str) -> dict[str, float]:
    from cosim.study.calibration import calibrate

    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "cal"
        load = os.getloadavg()[0]
        started = time.perf_counter()
        calibrate("seed003_table5_1", "flc_scales", budget=budget, validate=[], stop_time=stop_time,
                  workers=workers, backend=backend, out=out)
        wall = time.perf_counter() - started
        entries = [json.loads(line) for line in (out / "journal.jsonl").read_text().splitlines()]
        evaluations = [e for e in entries if e.get("kind") == "evaluation"]
        summary = json.loads((out / "calibration.json").read_text())
    times = sorted(e["finished"] for e in evaluations)
    searched = len(times) - 1
    found = {"workers": workers, "evaluations": searched, "search_s": times[-1] - times[0],
             "per_second": searched / (times[-1] - times[0]), "wall_s": wall, "load": load,
             "warm_per_second": math.nan, "warm_evaluations": 0}
    # the second generation of differential evolution: every worker has run a batch before (its
    # scenario loaded, its FMUs extracted), and the generation starts when the first one ends
    members = _members(summary["popsize"], len(summary["parameters"]), budget)
    first = [e["finished"] for e in evaluations if e["phase"] == "search" and 1 <= e["index"] <= members]
    second = [e["finished"] for e in evaluations if e["phase"] == "search" and members < e["index"] <= 2 * members]
    if len(first) == members and len(second) == members:
        found.update(warm_per_second=members / (max(second) - max(first)), warm_evaluations=members)
    return found


def _members(popsize: int, dimension: int, budget: int) -> int:
    from cosim.study.calibration.driver import _population

    return _population(popsize, dimension, budget)[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=24)
    parser.add_argument("--stop-time", type=float, default=0.3)
    parser.add_argument("--reps", type=int, default=1)
    parser.add_argument("--backend", default="fmu", choices=("fmu", "native"))
    args = parser.parse_args(argv)
    best: dict[str, dict[int, float]] = {}
    for rep in range(args.reps):
        for workers in (1, 2):
            found = measure(workers, args.budget, args.stop_time, args.backend)
            print(f"rep {rep + 1}, {workers} worker(s): {found['evaluations']} evaluations in {found['search_s']:.1f} s "
                  f"= {found['per_second']:.3f} evaluations/s; second generation ({found['warm_evaluations']}, "
                  f"warm workers) {found['warm_per_second']:.3f} evaluations/s (whole call {found['wall_s']:.1f} s, "
                  f"load {found['load']:.1f})", flush=True)
            for key in ("per_second", "warm_per_second"):
                best.setdefault(key, {})
                if workers not in best[key] or found[key] > best[key][workers]:
                    best[key][workers] = found[key]
    for key, what in (("per_second", "every evaluation"), ("warm_per_second", "second generation")):
        one, two = best[key][1], best[key][2]
        print(f"2 workers over 1, {what}: {two / one:.2f}x ({one:.3f} vs {two:.3f} evaluations/s, best of {args.reps})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
