"""How fast a run stops on SIGINT/SIGTERM, on both backends, and how it ends.

Rerun with::

    python benchmarks/interrupt_latency.py               # 5 tries of each signal x backend
    python benchmarks/interrupt_latency.py --tries 10

Each try runs ``robocosim run`` on a two-case scenario (tools/bad_inputs.py's base system:
case a 0.2 s, case b 300 s at a 1 ms step), waits until case b has started, waits a random
0.5-2 s, sends the signal and measures the time from the signal to the process's exit.
Reported per signal and backend: the exit codes, the message, the statuses saved
(``load_result``) and the median / largest stop time. The issue's promise is "within a
second"; tests/end_to_end/test_reliability.py checks the outcome, this script the time.
"""
from __future__ import annotations

import argparse
import collections
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import bad_inputs  # noqa: E402

LONG = bad_inputs.BASE.replace("step = 0.01\nstop_time = 0.5", "step = 0.001\nstop_time = 300.0").replace(
    'title = "case a"', 'title = "case a"\nexperiment.stop_time = 0.2')


def one_try(tmp: Path, backend: str, signum: int, delay: float, env: dict[str, str]) -> tuple[int, float, str, str]:
    import robocosim

    scenario = tmp / "long.toml"
    scenario.write_text(LONG)
    out = tmp / "out"
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", str(scenario), "--out", str(out),
                             "--backend", backend], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = ""
    while "running long / b" not in seen:
        line = proc.stderr.readline()
        if not line and proc.poll() is not None:
            raise RuntimeError(f"child ended before case b: {seen}")
        seen += line
    time.sleep(delay)
    sent = time.monotonic()
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    stopped = time.monotonic() - sent
    message = next((line for line in err.splitlines() if "interrupted at" in line), err.strip()[-120:])
    saved = robocosim.load_result(out)
    statuses = f"a {saved['a'].status}, b {saved['b'].status}"
    return proc.returncode, stopped, message.strip(), statuses


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tries", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)
    print("| signal | backend | exit codes | statuses saved | stop time median / max | message (last try) |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="interrupt_latency_") as tmp:
        env = dict(os.environ, ROBOCOSIM_FMU_DIR=str(Path(tmp) / "fmus"))
        for signum in (signal.SIGINT, signal.SIGTERM):
            for backend in ("native", "fmu"):
                codes, times, statuses = collections.Counter(), [], collections.Counter()
                message = ""
                for k in range(args.tries):
                    work = Path(tmp) / f"{signum}-{backend}-{k}"
                    work.mkdir()
                    code, stopped, message, saved = one_try(work, backend, signum, rng.uniform(0.5, 2.0), env)
                    codes[code] += 1
                    times.append(stopped)
                    statuses[saved] += 1
                print(f"| {signal.Signals(signum).name} | {backend} | {dict(codes)} | {dict(statuses)} | "
                      f"{statistics.median(times):.2f} / {max(times):.2f} s | {message} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
