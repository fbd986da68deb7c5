"""What compiling the one implementation of seed 004's models would give: the same source
interpreted, compiled by Cython, and compiled by mypyc, side by side.

Issue 11's goals for seed 004 (<= 12 us per native step, <= 30 on the FMU backend) are
missed by the models' own Python (about 15 us of a 20 us native step). The issue rules out
a second, faster copy of the physics; this measures the other way, compiling the unchanged
modules, before anyone builds FMUs around it.

Rerun (from the root of a checkout; Cython and mypy are not robocosim's dependencies)::

    pip install cython mypy
    python benchmarks/bench_compiled.py                # this tree's HEAD
    python benchmarks/bench_compiled.py --rev a4f7720 --reps 5

Each variant is ``git archive`` of ``--rev`` in a temporary folder:

* ``interpreted``: as it is;
* ``cython``: ``cythonize -i -3`` of the six modules of seed 004's three models
  (``plant_models/{base,integrators,scara}.py``, ``controller_models/{base,references,
  computed_torque}.py``), unchanged;
* ``mypyc``: ``mypyc`` of the same and ``plant_models/errors.py``. mypyc needs two edits,
  applied to the copy: the model classes allow interpreted subclasses
  (``@mypyc_attr(allow_interpreted_subclasses=True)``: ``JointReference3`` is made with
  ``type()``, and users subclass models), and two of mypy's complaints are switched off per
  module (``arg-type``, ``attr-defined``: a numpy array passed where a ``Sequence[float]`` is
  declared, a nominal model typed as ``Plant``).

Child processes import one variant each (first on ``PYTHONPATH``), in turn, ``--reps``
times; every figure is the best per-call CPU time (``timeit`` with ``time.process_time``).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from revisions import unpack_revision

MODULES = ["plant_models/base.py", "plant_models/integrators.py", "plant_models/scara.py",
           "controller_models/base.py", "controller_models/references.py",
           "controller_models/computed_torque.py"]
MYPYC_CLASSES = {"plant_models/base.py": ["Model", "Plant", "Source"], "controller_models/base.py": ["Controller"],
                 "controller_models/references.py": ["JointReference"],
                 "controller_models/computed_torque.py": ["ComputedTorque"], "plant_models/scara.py": ["Scara"]}

CHILD = r'''
import json, time, timeit
import numpy as np
import plant_models.scara
from controller_models.references import JointReference3
from controller_models.computed_torque import ScaraComputedTorque
from plant_models.scara import Scara
ref = JointReference3(profile=("quintic",) * 3, q0=(0, 0, 0), q1=(1, 1, 0.1), T=(1, 1, 1))
ctl = ScaraComputedTorque()
ctl.u[:] = np.linspace(0.1, 1, 15)
plant = Scara()
plant.u[:] = [1, 2, 3, 0.1, 0.2, 0.3]
plant.x[:] = [0.1, 0.2, 0.01, 0.3, 0.2, 0.1]
x = plant.x.tolist()
calls = {"reference evaluate": lambda: ref.evaluate(0.5), "computed torque evaluate": lambda: ctl.evaluate(0.5),
         "SCARA derivatives (one of four)": lambda: plant.derivatives(0.5, x), "SCARA advance (RK4)": lambda: plant.advance(0.5, 0.001)}
n = 20000
out = {name: min(timeit.Timer(f, timer=time.process_time).repeat(5, n)) / n * 1e6 for name, f in calls.items()}
out["compiled"] = plant_models.scara.__file__.endswith(".so")
print(json.dumps(out))
'''


def _run(command: list[str], cwd: Path) -> None:
    done = subprocess.run(command, cwd=cwd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command[:3])} ... failed in {cwd}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")


def _prepare_mypyc(tree: Path) -> None:
    for module in MODULES + ["plant_models/errors.py"]:
        path = tree / module
        text = path.read_text()
        text = '# mypy: disable-error-code="arg-type, attr-defined"\n' + text
        if module in MYPYC_CLASSES:
            text = text.replace("from __future__ import annotations\n",
                                "from __future__ import annotations\nfrom mypy_extensions import mypyc_attr\n", 1)
            for name in MYPYC_CLASSES[module]:
                text, count = re.subn(rf"^class {name}\b", f"@mypyc_attr(allow_interpreted_subclasses=True)\nclass {name}",
                                      text, count=1, flags=re.M)
                if count != 1:
                    raise SystemExit(f"mypyc variant: class {name} not found in {module}")
        path.write_text(text)


def build(rev: str, root: Path) -> dict[str, Path]:
    trees = {}
    for variant in ("interpreted", "cython", "mypyc"):
        trees[variant] = unpack_revision(rev, root / variant)
    print("compiling with Cython ...", file=sys.stderr)
    _run([sys.executable, "-m", "Cython.Build.Cythonize", "-i", "-3", "-q", *MODULES], trees["cython"])
    print("compiling with mypyc ...", file=sys.stderr)
    _prepare_mypyc(trees["mypyc"])
    _run([sys.executable, "-m", "mypyc", *MODULES, "plant_models/errors.py"], trees["mypyc"])
    return trees


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rev", default="HEAD", help="git revision to measure (default HEAD)")
    parser.add_argument("--reps", type=int, default=3, help="alternating rounds (default 3)")
    args = parser.parse_args()
    for needed in ("Cython", "mypy", "mypy_extensions"):
        try:
            __import__(needed)
        except ImportError:
            raise SystemExit(f"this benchmark needs {needed}: pip install cython mypy") from None
    with tempfile.TemporaryDirectory(prefix="robocosim_compiled_") as tmp:
        trees = build(args.rev, Path(tmp))
        best: dict[str, dict[str, float]] = {}
        for _ in range(args.reps):
            for variant, tree in trees.items():
                env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")]))
                done = subprocess.run([sys.executable, "-c", CHILD], env=env, cwd=tree, capture_output=True,
                                      text=True, check=True)
                figures = json.loads(done.stdout)
                if figures.pop("compiled") != (variant != "interpreted"):
                    raise SystemExit(f"{variant}: the child imported the wrong modules")
                slot = best.setdefault(variant, {})
                for name, value in figures.items():
                    slot[name] = min(value, slot.get(name, float("inf")))
    print(f"revision {args.rev}, best of {args.reps} alternating rounds, CPU us per call")
    print(f"{'call':44s}" + "".join(f"{v:>14s}" for v in best) + "   cython/interp  mypyc/interp")
    step = ("reference evaluate", "computed torque evaluate", "SCARA advance (RK4)")  # derivatives: inside advance
    for figures in best.values():
        figures["one step: reference + controller + advance"] = sum(figures[k] for k in step)
    for name in best["interpreted"]:
        row = {v: best[v][name] for v in best}
        print(f"{name:44s}" + "".join(f"{row[v]:14.2f}" for v in best)
              + f"{row['cython'] / row['interpreted']:15.2f}{row['mypyc'] / row['interpreted']:14.2f}")


if __name__ == "__main__":
    main()
