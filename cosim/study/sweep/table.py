"""The sweep's table: one row per run, its swept values, status and metrics; load_sweep reads a saved one."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from cosim.analysis.metrics import METRIC_COLUMNS
from cosim.core.errors import ConfigurationError, ResultError
from cosim.io.storage import reading
from cosim.study.parallel import RunOutcome
from cosim.study.sweep.plan import PlannedRun, SweepPlan
from cosim.study.sweep_spec import plain

SWEEP_FILE = "sweep.json"

__all__ = ['sweep_row', 'sweep_frame', 'signal_values', 'load_sweep', 'metric_columns', 'columns_of']


# -- the table -------------------------------------------------------------------------------

def _cell(value: Any) -> Any:
    """A swept value as a table cell: vectors as their JSON text (one type per column)."""
    value = plain(value)
    return json.dumps(value) if isinstance(value, list) else value


def metric_columns(labels: Sequence[str]) -> list[str]:
    """``"<signal>.<metric>"`` for every tracked signal and figure."""
    return [f"{label}.{metric}" for label in labels for metric in METRIC_COLUMNS]


def columns_of(plan: SweepPlan) -> list[str]:
    """The table's columns, in order."""
    sample = ["sample"] if plan.spec.random else []
    return ["key", "case", *plan.spec.targets, *sample, "status", "error", "wall_time_s",
            *metric_columns(plan.labels)]


def sweep_row(run: PlannedRun, outcome: "RunOutcome | None", labels: Sequence[str]) -> dict[str, Any]:
    """One row: the run's case and swept values, how it ended, and its metrics (NaN unless
    it completed). ``outcome`` None: not run (the sweep was interrupted first)."""
    row: dict[str, Any] = {"key": run.key, "case": run.case}
    row.update((target, _cell(value)) for target, value in run.values)
    if run.sample is not None:
        row["sample"] = run.sample
    if outcome is None:
        row.update(status="interrupted", error="not run: the sweep was interrupted", wall_time_s=math.nan)
    else:
        row.update(status=outcome.status, error=outcome.error, wall_time_s=float(outcome.wall_time))
    result = outcome.result if outcome is not None else None
    if outcome is not None and outcome.status == "completed" and result is not None:
        # one conversion of the whole metrics table (per-cell pandas look-ups cost milliseconds a row)
        metrics = result.metrics
        values = metrics[list(METRIC_COLUMNS)].to_numpy(dtype=float)
        if list(metrics.index) != list(labels):
            values = metrics.reindex(index=list(labels), columns=list(METRIC_COLUMNS)).to_numpy(dtype=float)
    else:
        values = np.full((len(labels), len(METRIC_COLUMNS)), np.nan)
    row.update(zip(metric_columns(labels), values.ravel().tolist()))
    return row


def sweep_frame(plan: SweepPlan, rows: Mapping[str, Mapping[str, Any]]) -> pd.DataFrame:
    """The sweep's table: one row per planned run, in plan order; runs without a row are
    ``interrupted`` ("not run")."""
    records = []
    for run in plan.runs:
        row = rows.get(run.key)
        records.append(dict(row) if row is not None else sweep_row(run, None, plan.labels))
    frame = pd.DataFrame.from_records(records, columns=columns_of(plan))
    for column in metric_columns(plan.labels) + ["wall_time_s"]:
        frame[column] = frame[column].astype(float)
    for column in ("key", "case", "status", "error"):  # the same dtypes whatever the rows hold
        frame[column] = frame[column].astype("str")
    return frame


def signal_values(frame: pd.DataFrame, metric: str, signal: str, labels: Sequence[str]) -> pd.Series:
    """``metric`` per row for ``signal``: a tracked signal's label, or ``"max"``/``"mean"``
    over all of them (as the scenario's claims aggregate)."""
    if signal in ("max", "mean"):
        block = frame[[f"{label}.{metric}" for label in labels]]
        return block.max(axis=1) if signal == "max" else block.mean(axis=1)
    if signal not in labels:
        raise ConfigurationError(f"no tracked signal {signal!r}; signals: {', '.join(labels)}, max, mean")
    return frame[f"{signal}.{metric}"]


def load_sweep(path: str | Path) -> pd.DataFrame:
    """Read a saved sweep's table back (checked: sweep.json, sweep.parquet and sweep.csv agree);
    its ``attrs["sweep"]`` is sweep.json."""

    directory = Path(path)
    with reading(directory):
        try:
            metadata = json.loads((directory / SWEEP_FILE).read_text())
        except FileNotFoundError:
            raise ResultError(f"{directory} is not a robocosim sweep ({SWEEP_FILE} missing)") from None
        except (OSError, ValueError) as error:
            raise ResultError(f"{directory / SWEEP_FILE} cannot be read: {error}") from None
        try:
            frame = pd.read_parquet(directory / "sweep.parquet")
        except Exception as error:  # pyarrow has its own error types
            raise ResultError(f"{directory / 'sweep.parquet'} cannot be read: {str(error).splitlines()[0]}") from None
        try:
            csv_rows = len(pd.read_csv(directory / "sweep.csv", usecols=["key"]))
        except (OSError, ValueError) as error:
            raise ResultError(f"{directory / 'sweep.csv'} cannot be read: {str(error).splitlines()[0]}") from None
    counts = {len(frame), csv_rows, metadata.get("runs")}
    if len(counts) != 1:
        raise ResultError(f"{directory} is inconsistent: sweep.parquet has {len(frame)} rows, sweep.csv "
                          f"{csv_rows}, sweep.json says {metadata.get('runs')}")
    frame.attrs["sweep"] = metadata
    return frame


def column_units(plan: SweepPlan) -> dict[str, str]:
    if not plan.scenario.tracking:
        return {}
    case = next(iter(plan.scenario.cases.values()))
    columns = case.system.recorded_columns()
    return {row[0]: row[1] for t in plan.scenario.tracking for row in t.rows(columns, str(plan.scenario.path))}
