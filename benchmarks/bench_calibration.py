"""Calibration throughput: evaluations per second of seed 003's calibration on 1 and 2 workers.

Rerun with::

    python benchmarks/bench_calibration.py                 # budget 6, runs stopped at 0.3 s
    python benchmarks/bench_calibration.py --budget 9 --stop-time 1.5 --reps 1

The calibration is the shipped ``flc_scales`` of seed003_table5_1 (three unknowns, every
evaluation runs the four fitted cases r00 ... r08 at the thesis' 0.1 ms), without its
held-out cases, with every run stopped at ``--stop-time`` (default 0.3 s of the 1.5 s: a fifth
of each run, to keep the benchmark modest on a shared machine; the runs' cost is linear in it).
Differential evolution's first population (9 points) is larger than the budget, so the
evaluations measured are one batch of ``budget`` points sent to Dask together, as a
generation is. Measured per variant (a fresh local cluster of K worker processes each, as
``robocosim calibrate`` starts one): evaluations per second between the first evaluation (the
scenario as it is, alone) and the last, from the journal's timestamps, so cluster start and
FMU preparation are left out; and the whole call's wall time. Variants alternate; best of the
repetitions. The 1-minute load is printed beside each.
"""
from __future__ import annotations

import argparse
import json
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
        times = sorted(e["finished"] for e in entries if e.get("kind") == "evaluation")
    searched = len(times) - 1
    return {"workers": workers, "evaluations": searched, "search_s": times[-1] - times[0],
            "per_second": searched / (times[-1] - times[0]), "wall_s": wall, "load": load}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=6)
    parser.add_argument("--stop-time", type=float, default=0.3)
    parser.add_argument("--reps", type=int, default=1)
    parser.add_argument("--backend", default="fmu", choices=("fmu", "native"))
    args = parser.parse_args(argv)
    best: dict[int, dict[str, float]] = {}
    for rep in range(args.reps):
        for workers in (1, 2):
            found = measure(workers, args.budget, args.stop_time, args.backend)
            print(f"rep {rep + 1}, {workers} worker(s): {found['evaluations']} evaluations in {found['search_s']:.1f} s "
                  f"= {found['per_second']:.3f} evaluations/s (whole call {found['wall_s']:.1f} s, "
                  f"load {found['load']:.1f})", flush=True)
            if workers not in best or found["per_second"] > best[workers]["per_second"]:
                best[workers] = found
    print(f"2 workers over 1: {best[2]['per_second'] / best[1]['per_second']:.2f}x "
          f"({best[1]['per_second']:.3f} vs {best[2]['per_second']:.3f} evaluations/s, best of {args.reps})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
