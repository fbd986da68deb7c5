"""Text tables and plots of a ResultSet: our figures beside the paper's."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd

from cosim.core.errors import RobocosimError
from cosim.io.results import PaperFigure, ResultSet
from cosim.study.scenario import tracked_signals

__all__ = ["format_result_set", "plot_result_set"]

SHORT = {
    "overshoot_pct": "overshoot [%]", "rise_time_s": "rise [s]", "settling_time_s": "settling [s]",
    "steady_state_error": "ss error", "steady_state_std": "ss std", "rms_error": "RMS", "max_abs_error": "max |e|",
    "mean_error": "m", "mean_abs_error": "|m|", "iae": "IAE", "ise": "ISE", "itae": "ITAE",
    "control_effort": "effort", "control_peak": "peak |u|", "control_variation": "TV(u)/s",
    "saturation_pct": "saturated [%]",
}


def format_number(value: Any) -> str:
    """A metric value as the tables print it (4 significant digits, ``-`` if not finite)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    value = float(value)
    if value == 0:
        return "0"
    if 1e-3 <= abs(value) < 1e5:
        return f"{value:.4g}"
    return f"{value:.3e}"


def _case_table(results: ResultSet, case: str) -> pd.DataFrame:
    """One row per signal; a metric the paper reports reads ``ours [paper]`` (with the
    verdict where the paper gives a bound), the others just ours."""
    metrics = results[case].metrics
    paper = results.metadata.get("paper", {}).get(case, {})
    paper_metrics: list[str] = []
    for figures in paper.values():
        paper_metrics.extend(m for m in figures if m not in paper_metrics)
    reported = results.metadata.get("report_metrics", [])
    columns = paper_metrics + [m for m in reported if m not in paper_metrics]
    table = pd.DataFrame(index=metrics.index)
    table["unit"] = metrics["unit"]
    for metric in columns:
        cells = []
        for signal in metrics.index:
            ours = format_number(metrics.at[signal, metric])
            raw = paper.get(signal, {}).get(metric, paper.get("*", {}).get(metric))
            if raw is None:
                cells.append(ours)
                continue
            figure = PaperFigure.parse(raw)
            verdict = figure.verdict(float(metrics.at[signal, metric]))
            bound = verdict in ("holds", "fails")
            cells.append(f"{ours} [{figure.text}{' ' + verdict if bound else ''}]")
        name = SHORT.get(metric, metric)
        table[f"{name} [paper]" if metric in paper_metrics else name] = cells
    return table


def format_result_set(results: ResultSet) -> str:
    """The printed report of a run: one table per reported case, then the claims."""
    meta = results.metadata
    lines = [meta.get("title", results.scenario)]
    if meta.get("source"):
        lines.append(f"source: {meta['source']}")
    reported = [c for c in meta.get("reported", list(results)) if c in results.results]
    for case in reported:
        result = results[case]
        title = meta.get("case_titles", {}).get(case, case)
        status = "" if result.completed else f"  [STOPPED: {result.metadata.get('error')}]"
        wall = result.metadata.get("wall_time_s")
        timing = f"  ({wall:.1f} s wall, {result.metadata.get('backend')})" if wall is not None else ""
        lines += ["", f"[{case}] {title}{timing}{status}"]
        if len(result.metrics):
            lines.append(_case_table(results, case).to_string())
    claims = results.claims() if meta.get("claims") else pd.DataFrame()
    if len(claims):
        lines += ["", "claims of the paper, on our numbers:"]
        for _, row in claims.iterrows():
            lines.append(f"  [{row['verdict']}] {row['claim']}")
            lines.append(f"      {row['test']}: {row['lhs']} vs {row['rhs']} (ratio {row['ratio']})")
    return "\n".join(lines)


def plot_result_set(results: ResultSet, path: str | Path, cases: list[str] | None = None) -> Path:
    """Tracking plots (reference and signal, error below) of the reported cases, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    meta = results.metadata
    cases = cases or [c for c in meta.get("reported", list(results)) if c in results.results]
    tracking = meta.get("tracking", [])
    per_case = []
    for case in cases:
        result = results[case]
        units = result.metadata.get("units", {})
        per_case.append((case, tracked_signals(tracking, result.timeseries, units, case)))
    n_signals = max((len(s) for _, s in per_case), default=0)
    if n_signals == 0:
        raise RobocosimError("nothing to plot: no reported case has tracked signals")
    fig, axes = plt.subplots(2 * len(per_case), n_signals, figsize=(4.2 * n_signals, 3.2 * len(per_case)),
                             squeeze=False, sharex=True)
    for row, (case, signals) in enumerate(per_case):
        title = meta.get("case_titles", {}).get(case, case)
        for col, s in enumerate(signals):
            top, bottom = axes[2 * row, col], axes[2 * row + 1, col]
            top.plot(s.time, s.reference, "k--", lw=1, label="reference")
            top.plot(s.time, s.signal, lw=1.2, label="signal")
            top.set_title(f"[{case}] {title}\n{s.label}" if col == 0 else f"\n{s.label}",
                          fontsize=8, loc="left" if col == 0 else "center")
            top.set_ylabel(s.unit)
            bottom.plot(s.time, s.reference - s.signal, lw=1, color="tab:red")
            bottom.set_ylabel(f"error [{s.unit}]")
            if col == 0:
                top.legend(fontsize=7, loc="best")
        for ax in axes[2 * row + 1]:
            ax.set_xlabel("time [s]")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
