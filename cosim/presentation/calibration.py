"""The shipped calibrations in the report: each one's recorded full run
(:mod:`cosim.study.calibration.recorded`) as the fitted values and their ranges, the loss over
the evaluations (a PNG as a data URI), and the fitted and held-out figures before and after.
"""
from __future__ import annotations

import base64
import io
import math
from typing import Any

from cosim.study.calibration import file_calibrations
from cosim.study.calibration.recorded import load_recorded, recorded_path

__all__ = ["loss_curve", "recorded_calibrations"]


def loss_curve(losses: list[float | None], title: str) -> str:
    """The loss of every evaluation and the best so far (log scale), as a PNG data URI."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    values = np.array([math.nan if v is None else v for v in losses], dtype=float)
    positive = values[np.isfinite(values) & (values > 0)]
    floor = float(positive.min()) if positive.size else 1e-300
    shown = np.where(np.isfinite(values), np.maximum(values, floor), np.nan)
    figure, axes = plt.subplots(figsize=(6, 3))
    index = np.arange(len(shown))
    axes.semilogy(index[1:], shown[1:], ".", color="0.6", label="evaluation")
    axes.semilogy(index[1:], np.fmin.accumulate(shown[1:]), "-", color="C0", label="best so far")
    if np.isfinite(shown[0]):
        axes.axhline(shown[0], color="C3", linestyle="--", label="the scenario as it is")
    axes.set_xlabel("evaluation")
    axes.set_ylabel("loss")
    axes.set_title(title, fontsize=9)
    axes.legend(fontsize=8)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=90)
    plt.close(figure)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode()


def _number(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.4g}"


def recorded_calibrations(scenario: str) -> list[dict[str, Any]]:
    """What the report shows of each shipped calibration of ``scenario`` (its recorded run, or
    that it has none)."""
    try:
        tables = file_calibrations(scenario)
    except Exception:  # noqa: BLE001 -- a scenario the report cannot read again shows no calibration
        return []
    shown = []
    for name, (spec, _table) in tables.items():
        path = recorded_path(scenario, name)
        summary = load_recorded(scenario, name)
        entry: dict[str, Any] = {"name": name, "title": spec.title or name, "description": spec.description.strip(),
                                 "ranges": [p.text for p in spec.parameters], "recorded": summary is not None,
                                 "file": f"cosim/scenarios/calibrations/{path.name}"}
        if summary is not None:
            entry.update(
                command=summary.get("command", ""), budget=summary.get("budget"), seed=summary.get("seed"),
                method=summary.get("method"), evaluations=summary.get("evaluations"),
                wall_time_s=summary.get("wall_time_s"), workers=summary.get("workers"),
                fitted_values=[(target, _number(value)) for target, value in summary["best"]["values"].items()],
                fitted_loss={k: _number(v) for k, v in summary["fitted_loss"].items()},
                held_out_loss={k: _number(v) for k, v in summary["held_out_loss"].items()},
                fitted_change=summary.get("fitted_change"), held_out_change=summary.get("held_out_change"),
                curve=loss_curve(summary["losses"], f"{scenario}: {name}"),
                figures=[{"role": f["role"], "where": f["case"] if f["scenario"] == scenario else
                          f"{f['scenario']}:{f['case']}", "signal": f["signal"], "metric": f["metric"],
                          "paper": f["paper"], "before": _number(f["ours_before"]), "after": _number(f["ours_after"]),
                          "verdict_before": f["verdict_before"], "verdict_after": f["verdict_after"],
                          "closer": _closer(f)} for f in summary["figures"]])
        shown.append(entry)
    return shown


def _closer(figure: dict[str, Any]) -> str:
    """``closer``/``farther``/``same`` to the paper after the fit (by the residual's size)."""
    before, after = figure.get("residual_before"), figure.get("residual_after")
    if before is None or after is None:
        return ""
    if abs(abs(after) - abs(before)) <= 0.01 * max(abs(before), 1e-12):
        return "same"
    return "closer" if abs(after) < abs(before) else "farther"
