"""FMU path versus native path on seed 004's simulation 1, side by side in one process.

Rerun with::

    python benchmarks/bench_master.py            # 3 interleaved repetitions of 10 s simulated
    python benchmarks/bench_master.py --reps 5 --stop-time 20

Both backends run the same system description (3 components: reference, computed-torque
controller, SCARA plant; 1 ms communication step, RK4). The FMUs are built before timing;
loading and instantiating them is part of the FMU run, as it is for a user. Reported:
wall-clock seconds per simulated second (median over repetitions) and the FMU/native ratio.
"""
from __future__ import annotations

import argparse
import sys

from timing import report, time_backends

from cosim.io.system_file import system_from_dict
from cosim.study.scenario import load_scenario


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--stop-time", type=float, default=10.0)
    parser.add_argument("--scenario", default="seed004_scara")
    parser.add_argument("--case", default="sim1")
    args = parser.parse_args(argv)

    data = load_scenario(args.scenario).cases[args.case].data
    data["experiment"]["stop_time"] = args.stop_time
    system = system_from_dict(data)
    report(f"{args.scenario}/{args.case}", system, time_backends(system, args.reps), args.reps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
