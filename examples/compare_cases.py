"""Compare two cases of a saved result set, and plot one signal's tracking error of both.

An analysis in a few lines of pandas and matplotlib on what ``robocosim run`` (or
``robocosim reproduce``) saved::

    robocosim run seed004_scara
    python examples/compare_cases.py results/seed004_scara sim3_fl sim3 --signal "joint 2"

prints the two cases' metrics side by side with their ratio, writes them to ``--csv``
(default ``comparison.csv``) and the error plot to ``--png`` (default ``comparison.png``).
"""
from __future__ import annotations

import argparse
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

import robocosim

METRICS = ["max_abs_error", "rms_error", "mean_abs_error"]
TO_DISPLAY = {("rad", "deg"): 180.0 / math.pi, ("m", "mm"): 1000.0}  # the units the papers report


def compare(results: robocosim.ResultSet, first: str, second: str) -> pd.DataFrame:
    """Metrics of both cases per signal, and ``second / first``."""
    a, b = results[first].metrics[METRICS], results[second].metrics[METRICS]
    return pd.concat({first: a, second: b, f"{second} / {first}": b / a}, axis=1)


def tracking_error(results: robocosim.ResultSet, case: str, label: str) -> pd.Series:
    """Reference minus signal of the tracked signal ``label`` over time, in its display unit."""
    tracking = results.metadata["tracking"][0]
    index = tracking["labels"].index(label) + 1
    signal, reference = f"{tracking['signal']}[{index}]", f"{tracking['reference']}[{index}]"
    frame = results[case].timeseries
    unit = results[case].metadata["units"][signal]
    display = results[case].metrics.at[label, "unit"]
    return (frame[reference] - frame[signal]) * TO_DISPLAY.get((unit, display), 1.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", help="a result-set directory, e.g. results/seed004_scara")
    parser.add_argument("first")
    parser.add_argument("second")
    parser.add_argument("--signal", default=None, help="tracked signal to plot (default: the first)")
    parser.add_argument("--csv", default="comparison.csv")
    parser.add_argument("--png", default="comparison.png")
    args = parser.parse_args()

    results = robocosim.load_result(args.results)
    table = compare(results, args.first, args.second)
    print(table.to_string(float_format=lambda v: f"{v:.4g}"))
    table.to_csv(args.csv)

    label = args.signal or results[args.first].metrics.index[0]
    unit = results[args.first].metrics.at[label, "unit"]
    fig, ax = plt.subplots(figsize=(7, 3.2), constrained_layout=True)
    for case in (args.first, args.second):
        tracking_error(results, case, label).plot(ax=ax, lw=1, label=case)
    ax.set(xlabel="time [s]", ylabel=f"error [{unit}]", title=f"{results.scenario}: {label}")
    ax.legend()
    fig.savefig(args.png, dpi=100)
    print(f"wrote {args.csv} and {args.png}")


if __name__ == "__main__":
    main()
