"""The sweep's plot: a line per case over one swept value, a heat map over two, box plots over random samples."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from cosim.core.errors import ConfigurationError
from cosim.study.sweep.plan import SweepPlan
from cosim.study.sweep.table import column_units, signal_values

__all__ = ['plot_sweep']


# -- plots -----------------------------------------------------------------------------------

def check_plottable(plan: SweepPlan) -> None:
    spec = plan.spec
    if len(spec.grid) > 2 or (spec.random and len(spec.grid) > 1):
        raise ConfigurationError(
            f"--plot draws a sweep over one or two grid values, or random samples (over at most one grid "
            f"value); sweep {spec.name} has {len(spec.grid)} grid and {len(spec.random)} random values")
    if not plan.labels:
        raise ConfigurationError(f"--plot: scenario {plan.scenario.name} tracks no signal")
    plot = spec.plot
    signal = plot.signal or ("all" if plot.ratio else "max")
    if signal not in ("max", "mean", "all") and signal not in plan.labels:
        raise ConfigurationError(f"--plot: no tracked signal {signal!r}; signals: {', '.join(plan.labels)}, "
                                 "max, mean, all")


def _series_by_panel(frame: pd.DataFrame, metric: str, signal: str, labels: Sequence[str]) -> dict[str, pd.Series]:
    if signal == "all":
        return {label: frame[f"{label}.{metric}"] for label in labels}
    name = signal if signal in labels else f"{signal} over signals"
    return {name: signal_values(frame, metric, signal, labels)}


def _paper_value(plan: SweepPlan, case: str, metric: str, panel: str) -> float | None:
    figures = plan.scenario.cases[case].paper
    entry = figures.get(panel, figures.get("*", {})).get(metric) if figures else None
    if entry is None and panel.endswith("over signals"):
        entry = figures.get("*", {}).get(metric)
    if isinstance(entry, (int, float)) and not isinstance(entry, bool):
        return float(entry)
    return None


def plot_sweep(frame: pd.DataFrame, plan: SweepPlan, path: str | Path) -> Path:
    """Draw what fits the sweep into ``path`` (PNG), from its completed rows:

    * random samples: box plots per case (and per value of a grid axis, if there is one),
      the paper's figure for the case dashed where it gives one;
    * one grid axis: a line per case over it;
    * two grid axes: a heat map per case.

    ``plan.spec.plot`` chooses the metric (default ``max_abs_error``), the signal (a label,
    ``max``/``mean`` over signals, or ``all``: a panel per signal) and, with ``ratio = [a, b]``,
    draws case a's value over case b's at the same swept values (and sample).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    check_plottable(plan)
    spec, labels = plan.spec, plan.labels
    metric = spec.plot.metric or "max_abs_error"
    signal = spec.plot.signal or ("all" if spec.plot.ratio else "max")
    done = frame[frame["status"] == "completed"]
    grid = [a.target for a in spec.grid]
    pairing = grid + (["sample"] if spec.random else [])
    unit = column_units(plan)
    if spec.plot.ratio:
        a, b = spec.plot.ratio
        left = done[done["case"] == a].set_index(pairing) if pairing else done[done["case"] == a]
        right = done[done["case"] == b].set_index(pairing) if pairing else done[done["case"] == b]
        panels_left = _series_by_panel(left, metric, signal, labels)
        panels_right = _series_by_panel(right, metric, signal, labels)
        series_by_case = {f"{a} / {b}": {p: (panels_left[p] / panels_right[p]).dropna() for p in panels_left}}
        quantity = f"{metric} ratio {a} / {b}"
    else:
        series_by_case = {}
        for case in spec.cases:
            rows = done[done["case"] == case]
            rows = rows.set_index(pairing) if pairing else rows
            series_by_case[case] = _series_by_panel(rows, metric, signal, labels)
        quantity = metric
    panels = list(next(iter(series_by_case.values())).keys()) if series_by_case else []

    def panel_unit(panel: str) -> str:
        if spec.plot.ratio or metric.endswith(("_pct", "_s")):
            return ""
        units = {unit.get(p) for p in (labels if panel.endswith("over signals") else [panel])}
        return f" [{units.pop()}]" if len(units) == 1 and None not in units else ""

    title = f"{plan.scenario.name}: {spec.title}" if spec.title else f"{plan.scenario.name}: {', '.join(spec.targets)}"
    if spec.random:
        figure, axes = plt.subplots(1, len(panels), figsize=(max(5.0, 1.4 * len(series_by_case) * max(1, len(grid) and
                                    len(spec.grid[0].values))) * len(panels) ** 0.5 + 2, 4.2), squeeze=False)
        for ax, panel in zip(axes[0], panels):
            data, names, papers = [], [], []
            for case, by_panel in series_by_case.items():
                values = by_panel[panel]
                groups = [(None, values)] if not grid else [
                    (v, values[values.index.get_level_values(grid[0]) == v]) for v in spec.grid[0].values]
                for value, group in groups:
                    data.append(group.dropna().to_numpy())
                    short = grid[0].partition(".")[2] if grid else ""
                    names.append(case if value is None else f"{case}\n{short}={value:g}"
                                 if isinstance(value, (int, float)) else f"{case}\n{short}={value}")
                    papers.append(None if spec.plot.ratio else _paper_value(plan, case, metric, panel))
            ax.boxplot(data, tick_labels=names, showmeans=True)
            finite = np.concatenate([d[np.isfinite(d)] for d in data]) if data else np.array([])
            if len(finite) and finite.min() > 0 and finite.max() / finite.min() > 30:
                ax.set_yscale("log")  # cases of very different size (two noise levels, say)
            for position, paper in enumerate(papers, start=1):
                if paper is not None:
                    ax.hlines(paper, position - 0.4, position + 0.4, colors="tab:red", linestyles="--",
                              label="paper" if position == next(i for i, p in enumerate(papers, 1) if p is not None)
                              else None)
            if any(p is not None for p in papers):
                ax.legend(loc="best", fontsize=8)
            ax.set_title(f"{panel} (n = {spec.samples} samples)", fontsize=10)
            ax.set_ylabel(quantity + panel_unit(panel))
            ax.tick_params(axis="x", labelsize=8)
            ax.grid(True, axis="y", alpha=0.3)
    elif len(grid) == 1:
        figure, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.0), squeeze=False)
        for ax, panel in zip(axes[0], panels):
            for case, by_panel in series_by_case.items():
                values = by_panel[panel].sort_index()
                ax.plot(values.index.to_numpy(), values.to_numpy(), marker="o", label=case)
            if spec.plot.ratio:
                ax.axhline(1.0, color="grey", linewidth=0.8, linestyle=":")
            ax.set_xlabel(grid[0])
            ax.set_ylabel(quantity + panel_unit(panel))
            ax.set_title(panel, fontsize=10)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
    else:
        cells = [(case, panel) for case in series_by_case for panel in panels]
        columns = min(3, len(cells))
        rows_n = math.ceil(len(cells) / columns)
        figure, axes = plt.subplots(rows_n, columns, figsize=(4.8 * columns, 4.0 * rows_n), squeeze=False)
        xs, ys = spec.grid[1].values, spec.grid[0].values
        for ax, (case, panel) in zip(axes.flat, cells):
            by = series_by_case[case][panel]
            table = np.full((len(ys), len(xs)), np.nan)
            for (y, x), value in by.items():
                table[ys.index(y), xs.index(x)] = value
            image = ax.imshow(table, origin="lower", aspect="auto", cmap="viridis")
            middle = np.nanmean([np.nanmin(table), np.nanmax(table)]) if np.isfinite(table).any() else 0.0
            for i in range(len(ys)):
                for j in range(len(xs)):
                    if np.isfinite(table[i, j]):
                        ax.text(j, i, f"{table[i, j]:.3g}", ha="center", va="center", fontsize=7,
                                color="black" if table[i, j] > middle else "white")
            ax.set_xticks(range(len(xs)), [f"{x:g}" if isinstance(x, (int, float)) else str(x) for x in xs])
            ax.set_yticks(range(len(ys)), [f"{y:g}" if isinstance(y, (int, float)) else str(y) for y in ys])
            ax.set_xlabel(grid[1])
            ax.set_ylabel(grid[0])
            ax.set_title(f"{case}: {panel}" if len(series_by_case) > 1 else panel, fontsize=10)
            figure.colorbar(image, ax=ax, label=quantity + panel_unit(panel))
        for ax in list(axes.flat)[len(cells):]:
            ax.set_visible(False)
    import textwrap

    figure.suptitle(textwrap.fill(title, width=max(40, int(figure.get_figwidth() * 12))), fontsize=11)
    figure.tight_layout()
    path = Path(path)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


