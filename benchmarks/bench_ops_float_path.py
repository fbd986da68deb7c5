"""The float path before and after the models were written against ``plant_models.ops`` (issue 24).

Rerun with::

    python benchmarks/bench_ops_float_path.py                  # ed9b804 (before ops) vs the working tree
    python benchmarks/bench_ops_float_path.py --before HEAD~5 --rounds 9

Each code version runs in its own worker process (``git archive`` of the older revision
unpacked into a temporary directory; the working tree for the other). The workers time
the same calls in alternating rounds and the table shows each one's best round, in
microseconds per call:

* ``Scara.derivatives`` (what RK4 calls four times per step);
* ``Scara.advance`` over one 1 ms step (RK4);
* ``JointReference3.evaluate`` with seed 004's sinusoids, and with quintics;
* ``ScaraComputedTorque.evaluate``;
* ``ScaraPID`` ``evaluate`` then ``advance``, without and with saturation.

Each worker also prints a digest of the outputs of the same calls, so the table shows that
the numbers are the same bits.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from revisions import ROOT, unpack_revision

BEFORE = "ed9b804"  # main before issue 24 (the last commit without plant_models/ops.py)

WORKER = r'''
import hashlib, json, sys, timeit
import numpy as np
from plant_models.scara import Scara
from controller_models.references import JointReference3
from controller_models.computed_torque import ScaraComputedTorque
from controller_models.pid import ScaraPID

plant = Scara()
plant.u[:] = [3.0, -1.0, 2.0, 0.1, 0.2, -0.3]
x = [0.1, 0.2, 0.03, 0.5, -0.4, 0.1]
sinusoid = JointReference3(profile="sinusoid", A=[0.5, 0.5, 0.05], q0=[0.5, 0.5, 0.05],
                           omega=1.2566370614359172, phi=-1.5707963267948966)
quintic = JointReference3(profile="quintic", q1=[1.0, 2.0, 0.1], T=[2.0, 2.0, 2.0])
controller = ScaraComputedTorque()
controller.u[:] = np.linspace(-1.0, 1.0, 15)
pid = ScaraPID(Ki=[50.0, 20.0, 100.0])
pid.u[:] = np.linspace(-1.0, 1.0, 15)
limited = ScaraPID(Ki=[50.0, 20.0, 100.0], saturate=True, u_max=[100.0, 10.0, 1000.0])
limited.u[:] = np.linspace(-1.0, 1.0, 15)
calls = {
    "Scara.derivatives": lambda: plant.derivatives(0.0, x),
    "Scara.advance (RK4, 1 ms)": lambda: plant.advance(0.0, 1e-3),
    "JointReference3.evaluate (sinusoid)": lambda: sinusoid.evaluate(1.234),
    "JointReference3.evaluate (quintic)": lambda: quintic.evaluate(1.234),
    "ScaraComputedTorque.evaluate": lambda: controller.evaluate(0.0),
    "ScaraPID.evaluate + advance": lambda: (pid.evaluate(0.0), pid.advance(0.0, 1e-3)),
    "ScaraPID (saturate) evaluate + advance": lambda: (limited.evaluate(0.0), limited.advance(0.0, 1e-3)),
}
digest = hashlib.sha256()
digest.update(np.array(plant.derivatives(0.0, x)).tobytes())
for t in np.linspace(0.0, 3.0, 301):
    sinusoid.evaluate(float(t)); quintic.evaluate(float(t))
    digest.update(sinusoid.y.tobytes() + quintic.y.tobytes())
controller.evaluate(0.0)
digest.update(controller.y.tobytes())
for k in range(200):
    for c in (pid, limited):
        c.evaluate(0.0); c.advance(0.0, 1e-3)
        digest.update(c.y.tobytes() + c.integral.tobytes())
pid.reset(0.0); limited.reset(0.0)
print(json.dumps({"digest": digest.hexdigest()[:16]}), flush=True)
for line in sys.stdin:
    number = int(line)
    print(json.dumps({name: min(timeit.repeat(call, number=number, repeat=3)) / number * 1e6
                      for name, call in calls.items()}), flush=True)
'''


def _start(code: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", WORKER], cwd=code, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            env={"PYTHONPATH": str(code), "PATH": "/usr/bin:/bin"})


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default=BEFORE, help=f"the older revision (default {BEFORE})")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--number", type=int, default=20000, help="calls per timing")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        old = unpack_revision(args.before, Path(tmp))
        workers = {args.before: _start(old), "working tree": _start(ROOT)}
        digests = {label: json.loads(w.stdout.readline())["digest"] for label, w in workers.items()}
        best: dict[str, dict[str, float]] = {label: {} for label in workers}
        for _ in range(args.rounds):
            for label, worker in workers.items():  # one at a time, alternating: the same load
                worker.stdin.write(f"{args.number}\n")
                worker.stdin.flush()
                for name, value in json.loads(worker.stdout.readline()).items():
                    best[label][name] = min(value, best[label].get(name, float("inf")))
        for worker in workers.values():
            worker.stdin.close()
            worker.wait()
    labels = list(workers)
    print(f"{'call (us per call, best of ' + str(args.rounds) + ')':44s} " + " ".join(f"{l:>14s}" for l in labels) + "   ratio")
    for name in best[labels[0]]:
        before, after = best[labels[0]][name], best[labels[1]][name]
        print(f"{name:44s} {before:14.3f} {after:14.3f}   {after / before:5.2f}")
    same = "the same bits" if len(set(digests.values())) == 1 else "DIFFERENT numbers"
    print(f"outputs digest: {digests} -> {same}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
