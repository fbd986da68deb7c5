"""Seed 003 on the FMU and native backends side by side, and the batched self-learning inference.

Rerun with::

    python benchmarks/bench_seed003.py                 # 3 interleaved repetitions, full runs (1.5 s simulated)
    python benchmarks/bench_seed003.py --reps 5 --stop-time 0.5

Part 1: a table-5-3 run (trajectory V, T = 1 s, held 0.5 s; reference, fuzzy controller and
torque-driven arm at a 0.1 ms communication step) with the basic FLC (case ``basic_T1``) and
the self-learning FLC (case ``sl_T1``), each on both backends, repetitions interleaved. The
FMUs are built before timing; loading and instantiating them is part of the FMU run.
Reported: wall-clock time per simulated second (median) and the FMU/native ratio.

Part 2: the self-learning FLC's fuzzy inference for its three joints, each with its own
13 x 13 numeric rule base, as one batched ``Mamdani.infer`` call (centres with a leading
batch dimension) against one call per joint (what the controller did before), and the
whole controller step (evaluate + advance) with either, same process, best of the
repetitions.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from timing import report, time_backends

from controller_models.fuzzy import Mamdani, thirteen_levels
from controller_models.self_learning import JOINTS, RevoluteSelfLearningFLC
from cosim.io.system_file import system_from_dict
from cosim.study.scenario import load_scenario


class PerJointSelfLearningFLC(RevoluteSelfLearningFLC):
    """The self-learning FLC inferring joint by joint (the former implementation)."""

    name = ""  # not a catalogue model

    def fuzzy_output(self, e: np.ndarray, ec: np.ndarray) -> np.ndarray:
        u = np.empty(JOINTS)
        for j in range(JOINTS):
            u[j], self._activation[j] = self.engine.infer(e[j], ec[j], self.R[j], return_activation=True)
        return u


def backends(reps: int, stop_time: float) -> None:
    scenario = load_scenario("seed003_table5_3")
    for case in ("basic_T1", "sl_T1"):
        data = scenario.cases[case].data
        data["experiment"]["stop_time"] = stop_time
        system = system_from_dict(data)
        report(f"seed003_table5_3/{case}", system, time_backends(system, reps), reps)


def best_time(function, count: int, reps: int) -> float:
    best = float("inf")
    for _ in range(reps):
        started = time.perf_counter()
        function()
        best = min(best, (time.perf_counter() - started) / count)
    return best


def inference(reps: int, count: int = 2000) -> None:
    rng = np.random.default_rng(1)
    engine = Mamdani(thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U"))
    rules = rng.uniform(-6.0, 6.0, size=(JOINTS, 13, 13))
    e = rng.uniform(-6.0, 6.0, size=(count, JOINTS))
    ec = rng.uniform(-6.0, 6.0, size=(count, JOINTS))

    def per_joint() -> None:
        for k in range(count):
            for j in range(JOINTS):
                engine.infer(e[k, j], ec[k, j], rules[j], return_activation=True)

    def batched() -> None:
        for k in range(count):
            engine.infer(e[k], ec[k], rules, return_activation=True)

    loop, batch = best_time(per_joint, count, reps), best_time(batched, count, reps)
    print(f"Mamdani 13x13, 3 joints, one numeric rule base per joint (best of {reps} x {count} calls)")
    print(f"  one call per joint : {loop * 1e6:7.1f} us")
    print(f"  one batched call   : {batch * 1e6:7.1f} us")
    print(f"  speed-up           : {loop / batch:.2f}")

    def controller_step(cls: type) -> float:
        ctl = cls()
        ctl.reset(0.0)
        ctl.input["q_ref"][:] = (0.03, -0.05, 0.02)  # errors of 1.5-2.5 levels: learning active
        ctl.input["qd_ref"][:] = (0.2, 0.1, -0.3)

        def run() -> None:
            for k in range(count):
                ctl.evaluate(k * 1e-4)
                ctl.advance(k * 1e-4, 1e-4)

        return best_time(run, count, reps)

    old, new = controller_step(PerJointSelfLearningFLC), controller_step(RevoluteSelfLearningFLC)
    print(f"revolute_self_learning_flc step (evaluate + advance, learning active, best of {reps} x {count} steps)")
    print(f"  per-joint inference: {old * 1e6:7.1f} us")
    print(f"  batched inference  : {new * 1e6:7.1f} us")
    print(f"  speed-up           : {old / new:.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--stop-time", type=float, default=1.5)
    parser.add_argument("--part", choices=("all", "backends", "inference"), default="all")
    args = parser.parse_args(argv)
    if args.part in ("all", "inference"):
        inference(max(args.reps, 5))
    if args.part in ("all", "backends"):
        backends(args.reps, args.stop_time)
    return 0


if __name__ == "__main__":
    sys.exit(main())
