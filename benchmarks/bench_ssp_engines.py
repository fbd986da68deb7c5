"""One exported SSP in five engines, side by side in one process: agreement and time per step.

Rerun with::

    python benchmarks/bench_ssp_engines.py                 # seed 004 sim1 and sim3, 1 ms step
    python benchmarks/bench_ssp_engines.py --cases sim1 --short 0.5 --long 2.5

For each case, ``robocosim export-ssp``'s archive is run unchanged by our master (Jacobi,
which starts from the consistent initial exchange that libcosim and ecos use, and
Gauss-Seidel), libcosim (libcosimpy), ecos (ecospy
and its command-line tool) and fmpy's ``simulate_ssp`` (String bindings patched in; see
docs/ssp.md). Reported: max |q - q_ours| over the three joints (rad, rad, m) against our
consistent Jacobi, and the wall time per step as the marginal cost between a short and a
long run ((w_long - w_short) / (n_long - n_short)), so FMU loading and initialisation cancel.
The engines run one after another in the same process, each on a fresh execution; with
``--reps`` the variants are interleaved and the median time per step is reported.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np
from _pytest.monkeypatch import MonkeyPatch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from helpers import engines  # noqa: E402

from cosim.study.export import export_scenario_ssp  # noqa: E402

Q = [f"plant.q[{i}]" for i in (1, 2, 3)]
VARIANTS = {
    "robocosim (Jacobi)": ("robocosim", "jacobi", None),
    "robocosim (Gauss-Seidel)": ("robocosim", "gauss-seidel", None),
    "libcosim 0.11 (libcosimpy 0.0.6)": ("libcosim", None, None),
    "ecos 0.7.2 (ecospy)": ("ecos", None, None),
    "ecos 0.7.2 (command line)": ("ecos-cli", None, None),
    "fmpy 0.3.32 simulate_ssp": ("fmpy", None, engines.fmpy_sets_strings),
}


def run(variant: str, ssp: Path, step: float, steps: int) -> engines.Trajectories:
    engine, algorithm, patch = VARIANTS[variant]
    monkeypatch = MonkeyPatch()
    try:
        if patch is not None:
            patch(monkeypatch)
        if engine == "robocosim":
            return engines.run_robocosim(ssp, step, steps, Q, algorithm=algorithm)
        if engine == "fmpy":
            return engines.run_fmpy(ssp, step, steps, Q, strings=True)
        return engines.RUNNERS[engine](ssp, step, steps, Q)
    finally:
        monkeypatch.undo()


def compare(theirs: engines.Trajectories, ours: engines.Trajectories) -> float:
    """Max |Δq| on the communication points both recorded (fmpy: t_1..t_n; ecos CLI: t_0..t_{n-1})."""
    index = np.rint(ours.time / (ours.time[1] - ours.time[0])).astype(int)
    at = np.rint(theirs.time / (ours.time[1] - ours.time[0])).astype(int)
    rows = np.searchsorted(index, at)
    return float(np.abs(theirs.values - ours.values[rows]).max())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", default=["sim1", "sim3"])
    parser.add_argument("--step", type=float, default=1e-3)
    parser.add_argument("--short", type=float, default=0.5, help="short run (s)")
    parser.add_argument("--long", type=float, default=2.5, help="long run (s)")
    parser.add_argument("--reps", type=int, default=3, help="interleaved repetitions (median time)")
    args = parser.parse_args(argv)
    n_short, n_long = round(args.short / args.step), round(args.long / args.step)
    print("| case | engine | algorithm | max abs dq vs ours (rad / m) | wall time per step |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.cases:
            ssp = {n: export_scenario_ssp("seed004_scara", case, [], Path(tmp) / f"{case}_{n}.ssp",
                                          stop_time=n * args.step) for n in (n_short, n_long)}
            runnable = [v for v in VARIANTS if VARIANTS[v][0] == "robocosim" or not engines.available(VARIANTS[v][0])]
            per_step: dict[str, list[float]] = {v: [] for v in runnable}
            difference: dict[str, float] = {}
            reference = None
            for _ in range(args.reps):
                for variant in runnable:
                    short = run(variant, ssp[n_short], args.step, n_short)
                    long = run(variant, ssp[n_long], args.step, n_long)
                    if reference is None:
                        reference = long
                    difference[variant] = compare(long, reference)
                    per_step[variant].append((long.wall_time - short.wall_time) / (n_long - n_short))
            for variant in VARIANTS:
                if variant not in runnable:
                    print(f"| {case} | {variant} | | not run: {engines.available(VARIANTS[variant][0])} | |")
                    continue
                print(f"| {case} | {variant} | {_algorithm(variant)} | {difference[variant]:.2e} | "
                      f"{statistics.median(per_step[variant]) * 1e6:.0f} µs |", flush=True)
    return 0


def _algorithm(variant: str) -> str:
    if "Gauss-Seidel" in variant:
        return "Gauss-Seidel"
    if "fmpy" in variant:
        return "Jacobi, inputs 0 at t0"
    return "Jacobi, consistent t0"


if __name__ == "__main__":
    sys.exit(main())
