"""A small version of the CLI soak (benchmarks/soak_cli.py, 300 runs there): every kind of run
twice -- plain, --plot, a failing run, an interrupted run, a plain fmpy host and, where
ecospy is installed, the ecos command-line tool (a host without Python) -- with no crash and
every exit code the one its kind should give (0, 0, 1, 130 or 0, 0, 0)."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

SOAK = Path(__file__).resolve().parents[2] / "benchmarks" / "soak_cli.py"


def test_a_small_soak_of_the_cli_has_no_crash_and_no_unexpected_exit():
    done = subprocess.run([sys.executable, str(SOAK), "--runs", "12", "--seed", "0", "--interrupt-after", "0.4,1.3"],
                          capture_output=True, text=True, timeout=900)
    report = done.stdout[-3000:] + done.stderr[-2000:]
    assert done.returncode == 0, report
    summary = re.search(r"crashes: (\d+) of (\d+); unexpected exits: (\d+)", done.stdout)
    assert summary is not None, report
    assert summary.groups() == ("0", "12", "0"), report
    assert re.search(r"^  fail +1: 2 ", done.stdout, re.M), report  # the failing runs did fail
