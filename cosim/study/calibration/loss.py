"""The calibration loss: how far a run's figures are from the ``[paper]`` figures of its cases.

One *term* per paper figure (a case, a signal or ``*``, a metric, the paper's value or bound).
Each term has a *residual* ``r`` (0 when ours equals the paper's, or lies inside its bound), a
weight ``w``, and the loss of a set of runs is the weighted mean of squares::

    loss = sum_i w_i r_i**2 / sum_i w_i

The residual of a figure, by the figure's kind (``p`` the paper's number, ``o`` ours):

positive quantities (every metric but ``mean_error`` and ``steady_state_error``), ``p > 0``
    ``r = ln((o + f p) / (p + f p))`` with ``f = LOG_FLOOR = 0.01``: the log ratio ``ln(o / p)``
    wherever ``o`` is more than a few percent of ``p``; an ``o`` of (nearly) zero -- an
    overshoot of 4e-6 % against the paper's 1.6 % -- costs ``ln(0.0099) = -4.6``, finite and
    still smooth in ``o`` (``o`` below zero is taken as zero).
signed quantities (``mean_error``, ``steady_state_error``), and positive ones whose ``p <= 0``
    ``r = (o - p) / s`` with ``s`` the *table's magnitude*: the mean of ``|number|`` over every
    figure of that metric in the scenario file's ``[paper]`` tables (all cases; zeros left out;
    1 if there are none), so that a mean error of 0.07 deg in a table whose mean errors are
    about 1 deg is not a division by 0.07.
``~`` figures ("about") are values like any other.
bounds (``< b``, ``<= b``, ``> b``, ``>= b``)
    0 inside; outside, the distance to the bound in the same scale as a value of that kind:
    ``ln((o + f b) / (b + f b))`` (upper bound; its negative for a lower one) for a positive
    quantity with ``b > 0``, ``(o - b) / s`` (``(b - o) / s``) otherwise. At the bound both sides
    give 0, so the residual is continuous.
``*`` (one figure the paper gives for every coordinate)
    compared with an aggregate over the case's tracked signals: ``max`` for a peak figure
    (``overshoot_pct``, ``max_abs_error``, ``control_peak``, ``settling_time_s``,
    ``saturation_pct``) and for an upper bound (every coordinate under it), ``min`` for a lower
    bound, ``mean`` for the others (``rise_time_s``, ``rms_error``, ...) -- the convention of
    the scenarios' claims. ``each`` (chosen per metric) makes one term per coordinate, each
    with weight ``1/n``, so the figure still counts once.
a missing figure (ours NaN: a failed run, a rise never reached)
    ``r = MISSING_RESIDUAL = 10`` (worse than any figure off by a factor ``e^4``).

Weights: 1 per figure, times the case's weight and the metric's weight when a calibration
gives them (``case_weights``, ``metric_weights``).
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from cosim.analysis.metrics import METRIC_COLUMNS
from cosim.core.errors import ConfigurationError
from cosim.io.results import PaperFigure

__all__ = [
    "LOG_FLOOR",
    "MISSING_RESIDUAL",
    "PEAK_METRICS",
    "SIGNED_METRICS",
    "STAR_AGGREGATES",
    "LossTerm",
    "case_terms",
    "loss_of",
    "loss_table",
    "metrics_of",
    "residual",
    "table_scales",
    "term_value",
]

#: ours is compared as at least this fraction of the paper's figure (a log ratio that stays finite at 0)
LOG_FLOOR = 0.01
#: the residual of a figure that is NaN in our run
MISSING_RESIDUAL = 10.0
#: figures that may be negative: compared as a difference scaled by the table's magnitude
SIGNED_METRICS = ("mean_error", "steady_state_error")
#: figures of the worst moment: a ``*`` figure of these is compared with the largest coordinate
PEAK_METRICS = ("overshoot_pct", "max_abs_error", "control_peak", "settling_time_s", "saturation_pct")
#: how a ``*`` figure meets the coordinates
STAR_AGGREGATES = ("max", "mean", "min", "each")


@dataclass(frozen=True)
class LossTerm:
    """One paper figure as a term of the loss.

    Attributes
    ----------
    case, metric : str
        Where the figure is.
    signal : str
        A tracked signal's label, or ``"*"`` for the paper's one figure over every coordinate.
    figure : PaperFigure
        The paper's value or bound.
    aggregate : str or None
        For ``*``: ``max``, ``mean`` or ``min`` over ``signals`` (None for one signal).
    signals : tuple of str
        The coordinates the term reads (one, or every tracked signal for ``*``).
    scale : float
        The table's magnitude for this metric (used by signed figures and non-positive numbers).
    weight : float
        The term's weight in the weighted mean of squares.
    """

    case: str
    signal: str
    metric: str
    figure: PaperFigure
    aggregate: str | None
    signals: tuple[str, ...]
    scale: float
    weight: float = 1.0

    @property
    def logarithmic(self) -> bool:
        """Whether the residual is a (floored) log ratio rather than a scaled difference."""
        return self.metric not in SIGNED_METRICS and self.figure.value > 0

    @property
    def label(self) -> str:
        """``case/signal/metric`` (a column name of evaluations.parquet)."""
        signal = self.signal if self.aggregate is None else f"{self.aggregate}(*)"
        return f"{self.case}/{signal}/{self.metric}"


def _figure(raw: object) -> PaperFigure:
    return PaperFigure.parse(raw)


def table_scales(paper_tables: Iterable[Mapping[str, Mapping[str, object]]]) -> dict[str, float]:
    """The table's magnitude per metric: mean ``|number|`` of every non-zero figure of it.

    Parameters
    ----------
    paper_tables : iterable of mappings
        Each case's ``paper`` table (``{signal: {metric: figure}}``) of one scenario file.
    """
    numbers: dict[str, list[float]] = {}
    for table in paper_tables:
        for figures in table.values():
            for metric, raw in figures.items():
                value = abs(_figure(raw).value)
                if value > 0 and math.isfinite(value):
                    numbers.setdefault(metric, []).append(value)
    return {metric: float(np.mean(values)) for metric, values in numbers.items()}


def _default_aggregate(metric: str, figure: PaperFigure) -> str:
    if figure.op in ("<", "<="):
        return "max"
    if figure.op in (">", ">="):
        return "min"
    return "max" if metric in PEAK_METRICS else "mean"


def case_terms(case: str, paper: Mapping[str, Mapping[str, object]], labels: Iterable[str],
               scales: Mapping[str, float], star: Mapping[str, str] | None = None,
               case_weight: float = 1.0, metric_weights: Mapping[str, float] | None = None) -> list[LossTerm]:
    """The loss terms of one case's ``[paper]`` table.

    Parameters
    ----------
    case : str
        The case's name.
    paper : mapping
        ``{signal or "*": {metric: figure}}`` as the scenario stores it (figure: a number, a
        text such as ``"< 1e-3"`` or ``"~1.5"``, or a table with ``value``).
    labels : iterable of str
        The case's tracked signals (the rows of its metrics).
    scales : mapping
        :func:`table_scales` of the case's scenario file.
    star : mapping, optional
        ``{metric: aggregate}`` overriding the default aggregate of ``*`` figures.
    case_weight : float
        The weight of every figure of this case.
    metric_weights : mapping, optional
        ``{metric: weight}``; unnamed metrics weigh 1.

    Raises
    ------
    ConfigurationError
        An unknown aggregate, a negative weight, a paper figure of a signal the case does not track.
    """
    labels = tuple(labels)
    star = dict(star or {})
    metric_weights = dict(metric_weights or {})
    for metric, aggregate in star.items():
        if aggregate not in STAR_AGGREGATES:
            raise ConfigurationError(f"star.{metric}: {aggregate!r} is not one of {', '.join(STAR_AGGREGATES)}")
    for metric, weight in list(metric_weights.items()) + [("(case)", case_weight)]:
        if not (isinstance(weight, (int, float)) and math.isfinite(weight) and weight >= 0):
            raise ConfigurationError(f"the weight of {metric} must be a finite number >= 0, got {weight!r}")
    terms = []
    for signal, figures in paper.items():
        if signal != "*" and signal not in labels:
            raise ConfigurationError(f"case {case}: the paper figure of {signal!r} names no tracked signal "
                                     f"({', '.join(labels)})")
        for metric, raw in figures.items():
            if metric not in METRIC_COLUMNS:
                raise ConfigurationError(f"case {case}: {metric!r} is not a metric")
            figure = _figure(raw)
            weight = case_weight * float(metric_weights.get(metric, 1.0))
            scale = float(scales.get(metric) or 1.0)
            if signal != "*":
                terms.append(LossTerm(case, signal, metric, figure, None, (signal,), scale, weight))
                continue
            aggregate = star.get(metric, _default_aggregate(metric, figure))
            if aggregate == "each":
                terms.extend(LossTerm(case, label, metric, figure, None, (label,), scale, weight / len(labels))
                             for label in labels)
            else:
                terms.append(LossTerm(case, "*", metric, figure, aggregate, labels, scale, weight))
    return terms


def term_value(term: LossTerm, metrics: Mapping[str, Mapping[str, float]]) -> float:
    """Our figure for ``term``: the metric of its signal, or the aggregate over its signals.

    ``metrics`` is ``{signal: {metric: value}}`` of the term's case (:func:`metrics_of`).
    """
    found = [(metrics.get(signal) or {}).get(term.metric) for signal in term.signals]
    values = [math.nan if v is None else float(v) for v in found]  # None: NaN as JSON writes it
    if any(not math.isfinite(v) for v in values) or not values:
        return math.nan
    if term.aggregate in (None, "max"):
        return max(values) if term.aggregate else values[0]
    return min(values) if term.aggregate == "min" else float(np.mean(values))


def _log_distance(ours: float, paper: float) -> float:
    floor = LOG_FLOOR * paper
    return math.log((max(ours, 0.0) + floor) / (paper + floor))


def residual(term: LossTerm, ours: float) -> float:
    """The residual of ``term`` for our figure ``ours`` (see the module docstring)."""
    if ours is None or not math.isfinite(ours):
        return MISSING_RESIDUAL
    figure = term.figure
    paper = figure.value
    if term.logarithmic:
        distance = _log_distance(ours, paper)
    else:
        distance = (ours - paper) / term.scale
    if figure.op in ("<", "<="):
        return max(0.0, distance)
    if figure.op in (">", ">="):
        return min(0.0, distance)
    return distance


def metrics_of(frame: pd.DataFrame) -> dict[str, dict[str, float]]:
    """``{signal: {metric: value}}`` of a Result's metrics table (the numeric columns)."""
    columns = [c for c in METRIC_COLUMNS if c in frame.columns]
    return {str(signal): {c: float(row[c]) for c in columns} for signal, row in frame[columns].iterrows()}


def loss_table(terms: Iterable[LossTerm], metrics: Mapping[str, Mapping[str, Mapping[str, float]]]) -> pd.DataFrame:
    """Every term beside our figure, its residual and verdict.

    Parameters
    ----------
    terms : iterable of LossTerm
    metrics : mapping
        ``{case: {signal: {metric: value}}}``; a case missing from it counts as failed.

    Returns
    -------
    DataFrame
        Columns term, case, signal, metric, paper, ours, residual, weight, verdict.
    """
    rows = []
    for term in terms:
        ours = term_value(term, metrics.get(term.case, {}))
        rows.append({"term": term.label, "case": term.case, "signal": term.signal, "metric": term.metric,
                     "paper": term.figure.text, "ours": ours, "residual": residual(term, ours),
                     "weight": term.weight, "verdict": term.figure.verdict(ours)})
    return pd.DataFrame(rows, columns=["term", "case", "signal", "metric", "paper", "ours", "residual", "weight",
                                       "verdict"])


def loss_of(table: pd.DataFrame) -> float:
    """The weighted mean of squared residuals of a :func:`loss_table`."""
    weights = table["weight"].to_numpy(dtype=float)
    total = float(weights.sum())
    if total <= 0:
        raise ConfigurationError("every figure of the calibration has weight 0: there is nothing to fit")
    return float(np.sum(weights * table["residual"].to_numpy(dtype=float) ** 2) / total)
