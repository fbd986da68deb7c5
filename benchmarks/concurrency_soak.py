"""Two runs into the same --out, many times: never a mixed or truncated result.

Rerun with::

    python benchmarks/concurrency_soak.py                # 50 tries
    python benchmarks/concurrency_soak.py --tries 200 --backend fmu

Each try starts run A and, 0 to 0.4 s later, run B (different ``--set ctl.Kp``) into one
``--out``. Acceptable outcomes: B refused at its start with the one-line "being written by
another robocosim run" (exit 2) while A completes, or (when A finished first) both complete
one after the other. In every try the result on disk must load (``load_result`` checks
files, row counts and statuses) and be wholly one run's: every case's Kp the same, and equal
to that of a run that exited 0. The issue measured 8 mixed or truncated results in 46 tries
before results were written aside and locked.
"""
from __future__ import annotations

import argparse
import collections
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCENARIO = """
[experiment]
step = 0.001
stop_time = 2.0

[components.ref]
model = "joint_reference_3"
parameters = { profile = "step", q1 = [0.1, 0.1, 0.01] }

[components.ctl]
model = "scara_computed_torque"

[components.plant]
model = "scara"

[connections]
"ref.q_ref" = "ctl.q_ref"
"ref.qd_ref" = "ctl.qd_ref"
"ref.qdd_ref" = "ctl.qdd_ref"
"plant.q" = "ctl.q"
"plant.qd" = "ctl.qd"
"ctl.tau" = "plant.tau"

[[tracking]]
signal = "plant.q"
reference = "ref.q_ref"

[cases.a]
[cases.b]
[cases.c]
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tries", type=int, default=50)
    parser.add_argument("--backend", default="native", choices=("native", "fmu"))
    args = parser.parse_args(argv)
    import robocosim

    counts: collections.Counter[str] = collections.Counter()
    rng = random.Random(1)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        scenario = root / "s.toml"
        scenario.write_text(SCENARIO)
        for i in range(args.tries):
            out = root / "out"
            cli = [sys.executable, "-m", "cosim.cli", "run", str(scenario), "--out", str(out), "--quiet",
                   "--backend", args.backend]
            a = subprocess.Popen(cli + ["--set", "ctl.Kp=200"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                 text=True)
            time.sleep(rng.uniform(0.0, 0.4))
            b = subprocess.Popen(cli + ["--set", "ctl.Kp=210"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                 text=True)
            (_, err_a), (_, err_b) = a.communicate(), b.communicate()
            codes = (a.returncode, b.returncode)
            refused = [err for code, err in zip(codes, (err_a, err_b)) if code == 2]
            if sorted(codes) == [0, 2] and len(refused) == 1 and "being written by another robocosim run" in refused[0]:
                outcome = "one ran, the other refused at start"
            elif codes == (0, 0):
                outcome = "both ran, one after the other"
            else:
                outcome = f"UNEXPECTED exit codes {codes}: {err_a.strip()[-200:]} | {err_b.strip()[-200:]}"
            try:
                loaded = robocosim.load_result(out)
                gains = {float(r.metadata["components"]["ctl"]["parameters"]["Kp[1]"]) for r in loaded.results.values()}
                winners = {gain for gain, code in zip((200.0, 210.0), codes) if code == 0}
                if len(gains) != 1 or len(loaded) != 3:
                    outcome = f"MIXED result: gains {gains}, {len(loaded)} cases"
                elif gains - winners:
                    outcome = f"UNEXPECTED winner {gains} (exit codes {codes})"
            except robocosim.RobocosimError as error:
                outcome = f"UNREADABLE result: {error}"
            counts[outcome] += 1
            print(f"{i + 1:>4}: {outcome}", flush=True)
    print()
    for outcome, n in counts.most_common():
        print(f"{n:>5}  {outcome}")
    bad = sum(n for o, n in counts.items() if o.startswith(("UNEXPECTED", "MIXED", "UNREADABLE")))
    print(f"\n{args.tries} tries, {bad} mixed, unreadable or unexpected")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
