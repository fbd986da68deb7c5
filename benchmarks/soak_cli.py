"""Soak the CLI: many short ``robocosim run``s of four kinds, counting exit codes and crashes.

Rerun with::

    python benchmarks/soak_cli.py --runs 300                  # this checkout
    python benchmarks/soak_cli.py --runs 300 --before main    # main's code, unpacked with git archive
    python benchmarks/soak_cli.py --runs 40 --kinds interrupt --scenario seed004_scara
    python benchmarks/soak_cli.py --runs 60 --kinds ecos      # the C++ host only

Kinds, taken in turn: ``plain`` (scara_pid_step), ``plot`` (the same with ``--plot``),
``fail`` (a gain that makes the loop diverge: the run stops, exit 1) and ``interrupt``
(SIGINT after a random time, by default 0.4-1.3 s, as Ctrl-C would: start-up, loading, the run or saving; how an interrupted run ends is the
master's business, so for those only crashes are told apart from other exits); and
``fmpy``, not the CLI: a plain fmpy host (``fmpy.simulate_fmu``) running seed 004's three
FMUs in one process, as another tool would; and ``ecos``, a host without Python: the ecos
command-line tool (C++, libpython preloaded, as README's recipe) running seed 004's SSP
(skipped when ecospy is not installed). A crash
is an exit by a signal or with 134 (abort: glibc's heap checks) or 139 (SIGSEGV); its
stderr tail is printed. An exit code a kind should not give (``fail`` anything but 1,
``interrupt`` anything but 130 or 0, the others anything but 0) is counted as unexpected;
the script exits 1 if there was a crash or an unexpected exit. Every run gets its own empty directory; the FMUs are built once,
before the runs, into a directory of their own.

This is a soak, not a benchmark: it counts, it does not time. One run takes 3-5 s.
"""
from __future__ import annotations

import argparse
import collections
import os
import random
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from revisions import ROOT, unpack_revision

from cosim.core.ecos import unavailable as ecos_unavailable

KINDS = ("plain", "plot", "fail", "interrupt", "fmpy", "ecos")
# interrupt: 130 (the CLI's "interrupted" exit), 0 (the run was over first) or -SIGINT (the
# signal came while Python was still importing cosim.cli, before any robocosim code ran:
# Python's own Ctrl-C exit, not a crash)
EXPECTED = {"plain": {0}, "plot": {0}, "fail": {1}, "interrupt": {0, 130, -signal.SIGINT}, "fmpy": {0}, "ecos": {0}}
FMPY_HOST = """
import sys
from fmpy import simulate_fmu
from cosim.fmu.build import ensure_fmus
for path in ensure_fmus(["joint_reference_3", "scara_computed_torque", "scara"]).values():
    simulate_fmu(str(path), stop_time=0.05, step_size=1e-3)
"""
CRASH_CODES = {134, 139}


def _ecos_command(code: Path, tmp: Path, env: dict[str, str]) -> tuple[list[str], dict[str, str]]:
    """The ecos CLI on seed 004 sim 1's SSP (0.2 s), exported once by ``code``'s robocosim."""
    ssp = tmp / "seed004_sim1.ssp"
    subprocess.run([sys.executable, "-c", "import sys; from cosim.cli import main; sys.exit(main())", "export-ssp",
                    "seed004_scara", "--case", "sim1", "--stop-time", "0.2", "-o", str(ssp)],
                   env=env, check=True, capture_output=True)
    sys.path.insert(0, str(ROOT / "tests"))
    from helpers import engines

    command, ecos_env = engines.ecos_cli_command(ssp, 1e-3, 200)
    return command, {**ecos_env, "PYTHONPATH": os.pathsep.join([str(code), ecos_env["PYTHONPATH"]])}


def _command(kind: str, scenario: str, out: Path) -> list[str]:
    if kind == "fmpy":
        return [sys.executable, "-c", FMPY_HOST]
    cli = [sys.executable, "-c", "import sys; from cosim.cli import main; sys.exit(main())"]
    args = ["run", scenario, "--out", str(out)]
    if kind == "plot":
        args.append("--plot")
    if kind == "fail":
        args += ["--set", "ctl.Kp=1e9"]
    return cli + args


def is_crash(code: int, kind: str = "plain") -> bool:
    """An exit by a signal (negative: the process did not exit itself) or an abort/segfault;
    for an interrupted run, the SIGINT it was sent excepted."""
    if kind == "interrupt" and code == -signal.SIGINT:
        return False
    return code < 0 or code in CRASH_CODES


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=40)
    parser.add_argument("--kinds", default=",".join(KINDS), help=f"comma-separated subset of {', '.join(KINDS)}")
    parser.add_argument("--scenario", default="scara_pid_step")
    parser.add_argument("--before", help="soak this git revision's code instead of the working tree")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--interrupt-after", default="0.4,1.3", help="range of the SIGINT delay (s); a plain run takes about 1.3 s")
    args = parser.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = set(kinds) - set(KINDS)
    if unknown:
        parser.error(f"unknown kinds: {', '.join(sorted(unknown))}")
    rng = random.Random(args.seed)
    # run from a background job, SIGINT may be ignored, and the children would inherit that:
    # every run starts with Python's default SIGINT handling, as from a terminal
    signal.signal(signal.SIGINT, signal.default_int_handler)
    earliest, latest = (float(x) for x in args.interrupt_after.split(","))

    with tempfile.TemporaryDirectory(prefix="soak_cli_") as tmp:
        tmp_path = Path(tmp)
        code = unpack_revision(args.before, tmp_path / "before") if args.before else ROOT
        env = dict(os.environ, PYTHONPATH=str(code), ROBOCOSIM_FMU_DIR=str(tmp_path / "fmus"))
        subprocess.run(_command("plain", args.scenario, tmp_path / "warm-up"), env=env, check=False,
                       capture_output=True)  # builds the FMUs once
        if "ecos" in kinds:
            reason = ecos_unavailable()
            if reason:
                print(f"no ecos runs: {reason}")
                kinds.remove("ecos")
            else:
                ecos = _ecos_command(code, tmp_path, env)
        counts: dict[str, collections.Counter] = {k: collections.Counter() for k in kinds}
        crashes = unexpected = 0
        for i in range(args.runs):
            kind = kinds[i % len(kinds)]
            work = tmp_path / f"run{i}"
            work.mkdir()
            command, run_env = ecos if kind == "ecos" else (_command(kind, args.scenario, work / "r"), env)
            if kind == "ecos":
                run_env = {**run_env, "TMPDIR": str(work)}  # where ecos unpacks the archive
            process = subprocess.Popen(command, env=run_env, cwd=work,
                                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            if kind == "interrupt":
                try:
                    process.wait(timeout=rng.uniform(earliest, latest))
                except subprocess.TimeoutExpired:
                    process.send_signal(signal.SIGINT)
            _, stderr = process.communicate()
            code = process.returncode
            counts[kind][code] += 1
            if is_crash(code, kind):
                crashes += 1
                print(f"run {i} ({kind}): CRASH, exit {code}\n    " + "\n    ".join(stderr.strip().splitlines()[-4:]))
            elif code not in EXPECTED[kind]:
                unexpected += 1
                print(f"run {i} ({kind}): unexpected exit {code}\n    " + "\n    ".join(stderr.strip().splitlines()[-4:]))
            print(f"{code} ", end="", flush=True)
        print()
    label = args.before or "this checkout"
    print(f"{args.runs} runs of {args.scenario} ({label}); exit code: count")
    for kind, counter in counts.items():
        crashed = sum(n for c, n in counter.items() if is_crash(c, kind))
        print(f"  {kind:<10} " + ", ".join(f"{c}: {n}" for c, n in sorted(counter.items()))
              + f"   -> {crashed} crash(es)")
    print(f"crashes: {crashes} of {args.runs}; unexpected exits: {unexpected}")
    return 1 if crashes or unexpected else 0


if __name__ == "__main__":
    sys.exit(main())
