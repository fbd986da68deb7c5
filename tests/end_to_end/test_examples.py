"""The analysis example of examples/ runs on a saved result set and tells the truth about it."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

import robocosim

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "compare_cases.py"


def test_compare_cases_prints_writes_and_plots_what_the_results_hold(tmp_path):
    out = tmp_path / "seed004"
    robocosim.run("seed004_scara", cases=["sim3_fl", "sim3"], stop_time=1.0, backend="native", out=out)
    ran = subprocess.run([sys.executable, str(EXAMPLE), str(out), "sim3_fl", "sim3", "--signal", "joint 2",
                          "--csv", str(tmp_path / "c.csv"), "--png", str(tmp_path / "c.png")],
                         capture_output=True, text=True, timeout=300)
    assert ran.returncode == 0, ran.stderr
    results = robocosim.load_result(out)
    table = pd.read_csv(tmp_path / "c.csv", header=[0, 1], index_col=0)
    for case in ("sim3_fl", "sim3"):
        np.testing.assert_allclose(table[case]["max_abs_error"], results[case].metrics["max_abs_error"], rtol=1e-12)
    ratio = table["sim3 / sim3_fl"]["max_abs_error"]["joint 2"]
    assert math.isclose(ratio, results["sim3"].metrics.at["joint 2", "max_abs_error"]
                        / results["sim3_fl"].metrics.at["joint 2", "max_abs_error"], rel_tol=1e-12)
    assert "sim3 / sim3_fl" in ran.stdout and "joint 2" in ran.stdout
    # the plotted error is the metric's error: its largest |value| is max_abs_error (deg)
    sys.path.insert(0, str(EXAMPLE.parent))
    try:
        import compare_cases
    finally:
        sys.path.remove(str(EXAMPLE.parent))
    error = compare_cases.tracking_error(results, "sim3", "joint 2")
    assert math.isclose(error.abs().max(), results["sim3"].metrics.at["joint 2", "max_abs_error"], rel_tol=1e-12)
    image = __import__("matplotlib.pyplot").pyplot.imread(tmp_path / "c.png")
    assert image.shape[0] > 200 and image.shape[1] > 500
