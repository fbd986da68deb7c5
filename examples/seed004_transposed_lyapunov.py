"""Seed 004, simulation 3 under the ``lyap(A, Q)`` reading of eq. 17 (docs/fidelity.md, seed 004,
"Readings of simulation 3 tested").

MATLAB's ``lyap(A, Q)`` solves ``A P + P A^T + Q = 0``; eq. 17 is ``A^T P + P A = -Q``. This
script swaps our ``lyapunov_matrix`` for the transposed one (native backend, so the swap
reaches the controller), prints both ``P B`` columns of joint 1 and the roots of the linear
error loop, runs simulation 3 and prints each joint's largest error per 10 s window::

    python examples/seed004_transposed_lyapunov.py --step 1e-4 --stop-time 80
"""
from __future__ import annotations

import argparse

import numpy as np
import scipy.linalg

import controller_models.adaptive_fuzzy as adaptive_fuzzy
import robocosim
from cosim.core.errors import SimulationError


def transposed_lyapunov_matrix(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``P`` of ``A P + P A^T = -Q`` (what ``lyap(A, Q)`` returns), symmetrised."""
    p = scipy.linalg.solve_continuous_lyapunov(a, -q)
    return 0.5 * (p + p.T)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=1e-4)
    parser.add_argument("--stop-time", type=float, default=80.0)
    args = parser.parse_args()

    a, b = adaptive_fuzzy.error_dynamics(np.full(3, 200.0), np.full(3, 20.0))
    paper = adaptive_fuzzy.lyapunov_matrix(a, np.eye(6)) @ b
    swapped = transposed_lyapunov_matrix(a, np.eye(6)) @ b
    print("P B, joint 1 (rows e, e'): eq. 17", paper[[0, 3], 0], " lyap(A, Q)", swapped[[0, 3], 0])
    gamma = 8000.0
    print("roots of s^3 + kd s^2 + (kp + gamma p22) s + gamma p12:",
          np.roots([1.0, 20.0, 200.0 + gamma * swapped[3, 0], gamma * swapped[0, 0]]))

    adaptive_fuzzy.lyapunov_matrix = transposed_lyapunov_matrix
    try:
        results = robocosim.run("seed004_scara", cases=["sim3"], backend="native", stop_time=args.stop_time,
                                step=args.step)
    except SimulationError as error:
        print(f"stopped: {error}")
        results = error.result
    frame = results["sim3"].timeseries
    for joint, scale, unit in ((1, 180 / np.pi, "deg"), (2, 180 / np.pi, "deg"), (3, 1000.0, "mm")):
        error = scale * (frame[f"ref.q_ref[{joint}]"] - frame[f"plant.q[{joint}]"])
        windows = error.abs().groupby((error.index // 10.0).astype(int)).max()
        print(f"joint {joint}, max |e| per 10 s window ({unit}):", " ".join(f"{v:.3g}" for v in windows))


if __name__ == "__main__":
    main()
