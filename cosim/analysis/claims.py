"""The papers' claims: orderings between cases (``sim3 < sim2`` on max error), checked on our numbers.

A claim compares a metric of one case with a metric of another case, or with a number::

    lhs op factor * rhs

A side's ``signal`` is a tracked signal's label (``"joint 2"``), ``"max"`` or ``"mean"``
over the signals, or ``"all"`` (every signal must satisfy it, compared label by label).
Claims are validated when a scenario is loaded (:mod:`cosim.study.scenario`), so a claim about a
case or signal that does not exist fails before anything runs.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Union

import numpy as np
import pandas as pd

__all__ = ["ClaimSide", "Claim", "evaluate_claims", "CLAIM_OPS", "AGGREGATES"]

CLAIM_OPS = {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal}
AGGREGATES = ("max", "mean", "all")


@dataclass(frozen=True)
class ClaimSide:
    """A metric of a case: over one signal (its label) or aggregated (max, mean, all)."""

    case: str
    metric: str
    signal: str = "max"

    def values(self, metrics: Mapping[str, pd.DataFrame], labels: list[str]) -> np.ndarray | float:
        table = metrics[self.case][self.metric]
        if self.signal == "max":
            return float(table.max())
        if self.signal == "mean":
            return float(table.mean())
        if self.signal == "all":
            return table.reindex(labels).to_numpy(dtype=float)
        return float(table.loc[self.signal])

    def __str__(self) -> str:
        return f"{self.case}[{self.signal}].{self.metric}"

    def as_dict(self) -> dict[str, str]:
        return {"case": self.case, "signal": self.signal, "metric": self.metric}


Side = Union[ClaimSide, float]


def _side_values(side: Side, metrics: Mapping[str, pd.DataFrame], labels: list[str]) -> np.ndarray | float:
    return float(side) if isinstance(side, (int, float)) else side.values(metrics, labels)


def _side_text(side: Side) -> str:
    return f"{side:g}" if isinstance(side, (int, float)) else str(side)


@dataclass(frozen=True)
class Claim:
    """``lhs op factor * rhs``: an ordering the paper states.

    ``where`` (section, table, figure of the paper), ``reason`` (one line on why it fails,
    if it does) and ``fidelity`` (an anchor of docs/fidelity.md) are for the report.
    """

    text: str
    lhs: Side
    op: str
    rhs: Side
    factor: float = 1.0
    where: str | None = None
    reason: str | None = None
    fidelity: str | None = None

    @property
    def cases(self) -> list[str]:
        return [s.case for s in (self.lhs, self.rhs) if isinstance(s, ClaimSide)]

    def test_text(self) -> str:
        scale = f"{self.factor:g} * " if self.factor != 1.0 else ""
        return f"{_side_text(self.lhs)} {self.op} {scale}{_side_text(self.rhs)}"

    def as_dict(self) -> dict[str, Any]:
        """Plain data (for result files); :meth:`from_dict` reads it back."""
        def side(s: Side) -> Any:
            return float(s) if isinstance(s, (int, float)) else s.as_dict()
        data = {"text": self.text, "lhs": side(self.lhs), "op": self.op, "rhs": side(self.rhs),
                "factor": self.factor}
        data.update({k: getattr(self, k) for k in _NOTES if getattr(self, k) is not None})
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Claim":
        def side(s: Any) -> Side:
            return float(s) if isinstance(s, (int, float)) else ClaimSide(
                case=s["case"], metric=s["metric"], signal=s.get("signal", "max"))
        return cls(text=data.get("text", ""), lhs=side(data["lhs"]), op=data["op"], rhs=side(data["rhs"]),
                   factor=float(data.get("factor", 1.0)), **{k: data.get(k) for k in _NOTES})


#: the report's notes on a claim (or a paper's figure): where the paper states it, why it fails
_NOTES = ("where", "reason", "fidelity")


def evaluate_claims(claims: list[Claim], metrics: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Each claim whose cases were run, with our left and right values and whether it holds.

    ``metrics`` maps a case to its metrics table (one row per tracked signal, one column per
    figure, as :func:`cosim.analysis.metrics.metrics_frame` makes it); a claim about a case
    not in it is left out. Columns: claim, test, lhs, rhs, ratio, verdict (``holds`` / ``fails``).
    """
    rows = []
    for claim in claims:
        if any(case not in metrics for case in claim.cases):
            continue  # a case of the claim was not run
        first = claim.cases[0] if claim.cases else None
        labels = list(metrics[first].index) if first else []
        lhs = _side_values(claim.lhs, metrics, labels)
        rhs = _side_values(claim.rhs, metrics, labels)
        ok = CLAIM_OPS[claim.op](lhs, claim.factor * np.asarray(rhs))
        holds = bool(np.all(ok)) if np.size(ok) else False
        fmt = lambda v: (", ".join(f"{x:.4g}" for x in np.atleast_1d(v)))  # noqa: E731
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.asarray(lhs, dtype=float) / np.asarray(rhs, dtype=float)
        rows.append({"claim": claim.text, "test": claim.test_text(), "lhs": fmt(lhs), "rhs": fmt(rhs),
                     "ratio": fmt(ratio), "verdict": "holds" if holds else "fails"})
    return pd.DataFrame(rows, columns=["claim", "test", "lhs", "rhs", "ratio", "verdict"])
