"""The report's figures (matplotlib, embedded as PNG): tracking errors and step responses in the
style of the papers' figures, with the paper's bounds drawn where it states one."""
from __future__ import annotations

import base64
import io
import math
from typing import Any, Sequence

import numpy as np

from cosim.analysis.metrics import RISE_LIMITS, TrackedSignal
from cosim.io.results import PaperFigure, ResultSet
from cosim.study.scenario import tracked_signals

__all__ = ["case_signals", "error_figure", "step_figure", "png_data_uri"]

#: line colours, one per case of a figure (matplotlib's tab10)
COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
#: signals per row of a figure's panels
PANELS_PER_ROW = 3
#: the ``gid`` of a line that is a level the paper states (repeated in a step response's inset)
PAPER_LEVEL = "paper-level"


def case_signals(results: ResultSet, case: str) -> list[TrackedSignal]:
    """The tracked signals of ``case`` in their display units (as the metrics see them)."""

    result = results[case]
    if len(result.timeseries) == 0:
        return []
    return tracked_signals(results.metadata.get("tracking", []), result.timeseries,
                           result.metadata.get("units", {}), f"{results.scenario} (case {case})")


def _figure_for(label: str, results: ResultSet, case: str, metric: str) -> PaperFigure | None:
    figures = results.metadata.get("paper", {}).get(case, {})
    raw = figures.get(label, {}).get(metric, figures.get("*", {}).get(metric))
    return None if raw is None else PaperFigure.parse(raw)


def _axes(n_signals: int, height: float) -> tuple[Any, list[Any]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = min(n_signals, PANELS_PER_ROW)
    rows = math.ceil(n_signals / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.4 * columns, height * rows), squeeze=False,
                             constrained_layout=True)
    panels = list(axes.flat)
    for ax in panels[n_signals:]:
        ax.set_visible(False)
    return fig, panels


def _legend(fig: Any, axes: Sequence[Any]) -> None:
    handles, labels = [], []
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            if label not in labels and not label.startswith("_"):
                handles.append(handle)
                labels.append(label)
    # our cases first, then the paper's levels
    order = sorted(range(len(labels)), key=lambda i: labels[i].startswith("paper:"))
    handles, labels = [handles[i] for i in order], [labels[i] for i in order]
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 3), fontsize=8, frameon=False)


def _same_as_earlier(drawn: list[tuple[str, list[TrackedSignal]]], labels: dict[str, str]) -> dict[str, str]:
    """Legend labels, a case whose every trace equals an earlier case's saying so (the later
    line hides the earlier one exactly: seed 003's learning runs that stopped changing)."""
    out = {}
    for index, (case, signals) in enumerate(drawn):
        label = labels.get(case, case)
        for earlier, earlier_signals in drawn[:index]:
            if len(earlier_signals) == len(signals) and all(
                    np.array_equal(a.time, b.time) and np.array_equal(a.signal, b.signal)
                    for a, b in zip(signals, earlier_signals)):
                label += f" (the same traces as {labels.get(earlier, earlier)})"
                break
        out[case] = label
    return out


def _cases_to_draw(results: ResultSet, cases: Sequence[str], labels: dict[str, str]
                   ) -> tuple[list[tuple[str, Any]], dict[str, str]]:
    """The cases of ``cases`` that have a time series, with their signals, and their legend
    labels (a case whose traces equal an earlier one's says so)."""
    drawn = [(case, case_signals(results, case)) for case in cases if case in results.results]
    drawn = [(case, signals) for case, signals in drawn if signals]
    return drawn, (_same_as_earlier(drawn, labels) if drawn else labels)


def error_figure(results: ResultSet, cases: Sequence[str], labels: dict[str, str]) -> str | None:
    """Tracking error ``r - y`` of each signal, one panel per signal, one line per case; the
    paper's bounds on ``max |e|`` dashed black (``< x``: the band ``±x``; ``> x``: the level ``x``).

    Returns a PNG data URI, or None when no case has a time series."""
    drawn, labels = _cases_to_draw(results, cases, labels)
    if not drawn:
        return None
    n_signals = max(len(s) for _, s in drawn)
    fig, axes = _axes(n_signals, 2.6)
    bounds: set[tuple[int, float]] = set()
    for index, (case, signals) in enumerate(drawn):
        colour = COLOURS[index % len(COLOURS)]
        for panel, (ax, signal) in enumerate(zip(axes, signals)):
            ax.plot(signal.time, signal.reference - signal.signal, color=colour, lw=1.0, label=labels.get(case, case))
            bound = _figure_for(signal.label, results, case, "max_abs_error")
            if bound is not None and bound.is_bound:
                levels = (-bound.value, bound.value) if bound.op in ("<", "<=") else (bound.value,)
                for level in levels:
                    if (panel, level) not in bounds:  # the same bound of several cases: drawn once
                        bounds.add((panel, level))
                        ax.axhline(level, color="0.15", lw=0.9, ls="--", label=f"paper: max |e| {bound.text}")
    for ax, signal in zip(axes, drawn[0][1]):
        ax.set_title(signal.label, fontsize=9)
        ax.set_xlabel("time [s]", fontsize=8)
        ax.set_ylabel(f"error [{signal.unit}]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3, alpha=0.6)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
    _legend(fig, axes)
    return _png(fig)


def step_figure(results: ResultSet, cases: Sequence[str], labels: dict[str, str]) -> str | None:
    """Step responses in % of the step, one panel per signal, one line per case, with the
    paper's overshoot (dashed level ``100 + x``), rise time (dotted, from our 10 % crossing)
    and steady-state error (dotted ``100 ± x`` band, in % of the step) where it states them."""
    drawn, labels = _cases_to_draw(results, cases, labels)
    if not drawn:
        return None
    n_signals = max(len(s) for _, s in drawn)
    fig, axes = _axes(n_signals, 2.5)
    settled: dict[int, list[tuple[np.ndarray, np.ndarray, str]]] = {}
    for index, (case, signals) in enumerate(drawn):
        colour = COLOURS[index % len(COLOURS)]
        for panel, (ax, signal) in enumerate(zip(axes, signals)):
            start, final = float(signal.signal[0]), float(signal.reference[-1])
            size = final - start
            if size == 0:
                continue
            progress = 100.0 * (signal.signal - start) / size
            ax.plot(signal.time, progress, color=colour, lw=1.0, label=labels.get(case, case))
            late = signal.time >= signal.time[0] + INSET_FROM * (signal.time[-1] - signal.time[0])
            settled.setdefault(panel, []).append((signal.time[late], progress[late], colour))
            overshoot = _figure_for(signal.label, results, case, "overshoot_pct")
            if overshoot is not None:
                ax.axhline(100.0 + overshoot.value, color=colour, lw=0.8, ls="--", gid=PAPER_LEVEL,
                           label=f"paper: overshoot {overshoot.text} %")
            rise = _figure_for(signal.label, results, case, "rise_time_s")
            crossed = np.flatnonzero(progress >= 100.0 * RISE_LIMITS[0])
            if rise is not None and len(crossed):
                t10 = float(signal.time[crossed[0]])
                ax.plot([t10, t10 + rise.value], [100.0 * RISE_LIMITS[1]] * 2, color=colour, lw=1.6, ls=":",
                        label=f"paper: rise time {rise.text} s (10-90 %)")
            steady = _figure_for(signal.label, results, case, "steady_state_error")
            if steady is not None:
                band = 100.0 * steady.value / abs(size)
                for level in (100.0 - band, 100.0 + band):
                    ax.axhline(level, color=colour, lw=0.8, ls=":", gid=PAPER_LEVEL,
                               label=f"paper: steady-state error {steady.text} {signal.unit} (±{band:.2g} % of the step)")
    for panel, (ax, signal) in enumerate(zip(axes, drawn[0][1])):
        ax.set_title(signal.label, fontsize=9)
        ax.set_xlabel("time [s]", fontsize=8)
        ax.set_ylabel("% of the step", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3, alpha=0.6)
        ax.axhline(100.0, color="0.4", lw=0.5)
        _zoom_on_the_final_value(ax, settled.get(panel, []))
    _legend(fig, axes)
    return _png(fig)


#: the inset of a step response shows the run from this fraction of its length on
INSET_FROM = 0.15
#: ... when every response stays within this many % of the setpoint there (else no inset)
INSET_RANGE = 12.0


def _zoom_on_the_final_value(ax: Any, lines: list[tuple[np.ndarray, np.ndarray, str]]) -> None:
    """An inset around 100 % for settled responses: overshoots of a few % and steady-state
    errors are invisible on the 0-100 % scale. The paper's levels are repeated in it."""
    if not lines or any(len(p) == 0 or np.max(np.abs(p - 100.0)) > INSET_RANGE for _, p, _ in lines):
        return
    low = min(float(np.min(p)) for _, p, _ in lines)
    high = max(float(np.max(p)) for _, p, _ in lines)
    paper_levels = [line for line in ax.get_lines() if line.get_gid() == PAPER_LEVEL]
    levels = [line.get_ydata()[0] for line in paper_levels]
    near = [y for y in levels if abs(y - 100.0) <= INSET_RANGE]
    low, high = min([low, 99.0, *near]), max([high, 101.0, *near])
    pad = 0.1 * (high - low)
    # above the main axis' tick labels, below its 100 % line (at about 0.95 of its height)
    inset = ax.inset_axes([0.42, 0.2, 0.55, 0.45])
    for time, progress, colour in lines:
        inset.plot(time, progress, color=colour, lw=0.9)
    for line in paper_levels:
        inset.axhline(line.get_ydata()[0], color=line.get_color(), lw=0.8, ls=line.get_linestyle())
    inset.axhline(100.0, color="0.4", lw=0.5)
    inset.set_ylim(low - pad, high + pad)
    inset.tick_params(labelsize=6)
    inset.set_facecolor("#fbfbfb")


def _png(fig: Any) -> str:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    plt.close(fig)
    return png_data_uri(buffer.getvalue())


def png_data_uri(data: bytes) -> str:
    """``data:image/png;base64,...``: a PNG embedded in the page (no file, no network)."""
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")
