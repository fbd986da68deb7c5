"""Results of runs: time series, metrics and metadata, saved as Parquet + CSV + JSON.

A :class:`Result` is one simulation (one case of a scenario); a :class:`ResultSet` is
what ``robocosim run`` produces: the cases of one scenario, the paper's figures and the
claims checked against them. :func:`load_result` reads either back as an equal object::

    import robocosim
    results = robocosim.load_result("results/scara_fl")
    results["sim2"].timeseries["plant.q[2]"]      # pandas Series indexed by time
    results.metrics                                 # one row per (case, signal)

Files of a Result directory: ``timeseries.parquet``/``.csv`` (index ``time``, columns
``"<instance>.<variable>"``), ``metrics.parquet``/``.csv`` (index ``signal``),
``result.json`` (metadata: scenario, case, parameters, versions, step, wall time, status).
A ResultSet directory has one sub-directory per case plus ``resultset.json``,
``metrics.csv`` and ``comparison.csv`` (ours beside the paper's figures).

A result directory is written whole or not at all (:mod:`cosim.io.storage`): a run writes
aside and swaps the finished (or failed, or interrupted: ``status`` says which) result into
place. :func:`load_result` checks what it reads -- every file present and readable, row
counts of Parquet, CSV and ``result.json`` agreeing, statuses consistent -- and says in
one line what is wrong.
"""
from __future__ import annotations

import dataclasses
import html
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import pandas as pd

from cosim.analysis.claims import Claim, evaluate_claims
from cosim.core.errors import ResultError
from cosim.io import schema
from cosim.io.storage import ResultWriter, reading

__all__ = ["Result", "ResultSet", "load_result", "PaperFigure", "STATUSES", "valid_case_name"]

RESULT_FILE = "result.json"
SET_FILE = "resultset.json"
CASE_FILES = ("timeseries.parquet", "timeseries.csv", "metrics.parquet", "metrics.csv", RESULT_FILE)
#: completed: reached the stop time; failed: stopped by an error; interrupted: by SIGINT/SIGTERM
STATUSES = ("completed", "failed", "interrupted")
_CASE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+-]*$")


def valid_case_name(name: str) -> bool:
    """Whether ``name`` can be a case (and so a directory) name: no path separators, no
    ``..``, not hidden, letters, digits and ``_.+-`` only."""
    return bool(_CASE_NAME.match(name)) and ".." not in name


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_bytes())
    except FileNotFoundError:
        raise ResultError(f"{path.parent} is not a complete robocosim result ({path.name} missing)") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ResultError(f"{path} is corrupt: {error}") from None
    except OSError as error:
        raise ResultError(f"cannot read {path}: {error.strerror}") from None
    if not isinstance(data, dict):
        raise ResultError(f"{path} is corrupt: expected a JSON object, got {type(data).__name__}")
    return data


#: fields of result.json that robocosim reads back, and their types (None is allowed for all)
_FIELDS = {"rows": int, "metric_rows": int, "status": str, "error": str, "wall_time_s": (int, float),
           "recorded_until": (int, float), "step": (int, float), "start_time": (int, float),
           "stop_time": (int, float), "backend": str, "case": str, "scenario": str, "title": str,
           "text_outputs": dict, "units": dict, "warnings": list, "components": dict, "events": dict,
           "types": dict}


def _check_fields(path: Path, metadata: dict[str, Any]) -> None:
    for key, kind in _FIELDS.items():
        value = metadata.get(key)
        if value is not None and (not isinstance(value, kind) or isinstance(value, bool)):
            raise ResultError(f"{path} is corrupt: {key!r} should be {getattr(kind, '__name__', 'a number')}, "
                              f"got {type(value).__name__}")
    for key in ("text_outputs", "units"):
        if not all(isinstance(v, str) for v in (metadata.get(key) or {}).values()):
            raise ResultError(f"{path} is corrupt: every value of {key!r} should be text")


def _check_set_fields(path: Path, meta: dict[str, Any]) -> None:
    """The fields of resultset.json that tables, plots and claims read back."""
    from pydantic import BaseModel, ConfigDict, ValidationError


    class SetFields(BaseModel):
        model_config = ConfigDict(extra="allow", strict=True)
        title: str = ""
        source: str = ""
        description: str = ""
        backend: str = ""
        paper: dict[str, schema.PaperTable] = {}
        case_titles: dict[str, str] = {}
        case_where: dict[str, str] = {}
        reported: list[str] = []
        report_metrics: list[schema.Metric] = []  # type: ignore[valid-type]
        claims: list[schema.ClaimTable] = []
        tracking: list[schema.TrackingTable] = []

    try:
        SetFields.model_validate(meta)
    except ValidationError as error:
        first = error.errors(include_url=False)[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ResultError(f"{path} is corrupt: {where}: {first['msg']}") from None


def _read_parquet(path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise ResultError(f"{path.parent} is not a complete robocosim result ({path.name} missing)")
    try:
        return pd.read_parquet(path)
    except Exception as error:  # pyarrow raises its own error types for corrupt files
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ResultError(f"{path} is corrupt: {first}") from None


def _csv_rows(path: Path) -> int:
    if not path.is_file():
        raise ResultError(f"{path.parent} is not a complete robocosim result ({path.name} missing)")
    with open(path, "rb") as file:
        data = file.read()
    lines = data.count(b"\n") + (0 if data.endswith(b"\n") or not data else 1)
    return max(lines - 1, 0)  # the header


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if hasattr(value, "item"):  # numpy scalars
        return value.item()
    return value


def write_timeseries_csv(frame: pd.DataFrame, path: Path) -> None:
    """Write a time series (index ``time``) as CSV, every float written to round-trip exactly.

    pyarrow's CSV writer rather than ``DataFrame.to_csv``: pandas formats each float in
    Python and took 1.1 s of the 1.3 s that saving a 70 000-row interrupted run took (a 300 s
    run at 1 ms: about 20 s, longer than the simulation), pyarrow about a sixth of that. The
    header is written here so that names are quoted only where CSV needs it, as pandas does
    (a Modelica array name such as ``x[1,2]`` has a comma).
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    frame = frame.reset_index()
    for column in frame.columns:  # an Enumeration's column: its values (CSV has no dictionary type)
        if isinstance(frame[column].dtype, pd.CategoricalDtype):
            frame[column] = frame[column].astype(frame[column].cat.categories.dtype)
    table = pa.Table.from_pandas(frame, preserve_index=False)
    header = ",".join(_csv_field(str(name)) for name in table.column_names) + "\n"
    with open(path, "wb") as out:
        out.write(header.encode("utf-8"))
        pacsv.write_csv(table, out, write_options=pacsv.WriteOptions(include_header=False, quoting_style="needed"))


def _csv_field(text: str) -> str:
    if any(c in text for c in ',"\r\n'):
        return '"' + text.replace('"', '""') + '"'
    return text


#: The metric a result's one-line summary shows per tracked signal (``repr``).
HEADLINE_METRIC = "rms_error"


def _headline(metrics: pd.DataFrame) -> str:
    """``rms_error joint 1 0.0123 deg, joint 2 ...``: the headline metric of every signal."""
    if HEADLINE_METRIC not in metrics.columns or metrics.empty:
        return "no metrics"
    units = metrics["unit"] if "unit" in metrics.columns else pd.Series("", index=metrics.index)
    values = ", ".join(f"{signal} {value:.4g} {units[signal]}".rstrip()
                       for signal, value in metrics[HEADLINE_METRIC].items())
    return f"{HEADLINE_METRIC} {values}"


def _case_line(result: "Result") -> str:
    samples = len(result.timeseries)
    span = (f"t {result.timeseries.index[0]:g}..{result.timeseries.index[-1]:g} s" if samples else "no samples")
    return f"{result.status}, {span} ({samples} samples, {len(result.timeseries.columns)} signals); {_headline(result.metrics)}"


@dataclass
class Result:
    """One run: ``timeseries`` (DataFrame indexed by ``time``), ``metrics`` (indexed by
    ``signal``), ``metadata`` (dict), and the final String outputs."""

    timeseries: pd.DataFrame
    metrics: pd.DataFrame
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def completed(self) -> bool:
        """Whether the run reached its stop time."""
        return self.metadata.get("status") == "completed"

    @property
    def text_outputs(self) -> dict[str, str]:
        return dict(self.metadata.get("text_outputs", {}))

    @property
    def status(self) -> str:
        """``completed``, ``failed`` or ``interrupted``."""
        return str(self.metadata.get("status", "failed"))

    def __repr__(self) -> str:
        """A few lines (a notebook shows this, not the whole time series)."""
        name = "/".join(str(self.metadata[k]) for k in ("scenario", "case") if k in self.metadata) or "unnamed"
        signals = list(self.timeseries.columns)
        shown = ", ".join(signals[:6]) + (f", ... ({len(signals)} in all)" if len(signals) > 6 else "")
        return f"Result {name}: {_case_line(self)}\n  signals: {shown or 'none'}"

    __str__ = __repr__

    def _repr_html_(self) -> str:
        """The metrics table (Jupyter shows this)."""
        return f"<p>{html.escape(repr(self).splitlines()[0])}</p>" + self.metrics.to_html()

    def save(self, directory: str | Path) -> Path:
        """Write the result files into ``directory`` as they are (no staging).

        :meth:`ResultSet.save` and the runner call this inside a staging folder; to save a
        lone Result atomically use ``ResultSet.save`` or :class:`cosim.io.storage.ResultWriter`.
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        self.timeseries.to_parquet(directory / "timeseries.parquet")
        write_timeseries_csv(self.timeseries, directory / "timeseries.csv")
        self.metrics.to_parquet(directory / "metrics.parquet")
        self.metrics.to_csv(directory / "metrics.csv")
        metadata = dict(self.metadata, rows=len(self.timeseries), metric_rows=len(self.metrics))
        (directory / RESULT_FILE).write_text(json.dumps(_json_safe(metadata), indent=2) + "\n")
        return directory

    @classmethod
    def load(cls, directory: str | Path) -> "Result":
        """Read a case directory back, checking it (one-line :class:`ResultError` if not)."""
        directory = Path(directory)
        with reading(directory):
            return cls._load(directory)

    @classmethod
    def _load(cls, directory: Path) -> "Result":
        if not directory.is_dir():
            raise ResultError(f"{directory} is not a directory")
        metadata = _read_json(directory / RESULT_FILE)
        _check_fields(directory / RESULT_FILE, metadata)
        status = metadata.get("status")
        if status not in STATUSES:
            raise ResultError(f"{directory / RESULT_FILE}: unknown status {status!r}; expected one of {', '.join(STATUSES)}")
        timeseries = _read_parquet(directory / "timeseries.parquet")
        metrics = _read_parquet(directory / "metrics.parquet")
        expected = metadata.pop("rows", None)
        expected_metrics = metadata.pop("metric_rows", None)
        counts = {"timeseries.parquet": len(timeseries), "timeseries.csv": _csv_rows(directory / "timeseries.csv")}
        if expected is not None:
            counts["result.json"] = expected
        if len(set(counts.values())) > 1:
            found = ", ".join(f"{name} {n}" for name, n in counts.items())
            raise ResultError(f"{directory} is inconsistent: time series rows differ ({found})")
        metric_counts = {len(metrics), _csv_rows(directory / "metrics.csv")} | (
            {expected_metrics} if expected_metrics is not None else set())
        if len(metric_counts) > 1:
            raise ResultError(f"{directory} is inconsistent: metrics rows differ between metrics.parquet, "
                              "metrics.csv and result.json")
        for column, kind in (metadata.get("types") or {}).items():
            # parquet keeps Int64 and boolean; an Enumeration's category comes back as integers
            if kind == "Enumeration" and column in timeseries and not isinstance(timeseries[column].dtype,
                                                                                  pd.CategoricalDtype):
                timeseries[column] = timeseries[column].astype("Int64").astype("category")
        return cls(timeseries=timeseries, metrics=metrics, metadata=metadata)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Result):
            return NotImplemented
        return (self.timeseries.equals(other.timeseries) and self.metrics.equals(other.metrics)
                and _json_safe(self.metadata) == _json_safe(other.metadata))


@dataclass(frozen=True)
class PaperFigure:
    """A figure a paper reports: a value (``1.4``) or a bound (``"< 1e-3"``, ``"> 0.03"``),
    optionally as a table ``{value = ..., where = ..., reason = ..., fidelity = ...}`` that
    says where the paper states it and why ours differs (for the report)."""

    text: str
    op: str  # "=", "<", "<=", ">", ">=", "~"
    value: float
    where: str | None = None
    reason: str | None = None
    fidelity: str | None = None

    @property
    def is_bound(self) -> bool:
        """Whether the paper states a bound (a verdict holds/fails), not a value."""
        return self.op in ("<", "<=", ">", ">=")

    @classmethod
    def parse(cls, raw: Any) -> "PaperFigure":
        if isinstance(raw, Mapping):
            unknown = set(raw) - {"value", "where", "reason", "fidelity"}
            if "value" not in raw or unknown:
                raise ValueError(f"paper figure {dict(raw)!r} needs 'value' and at most 'where', 'reason', "
                                 "'fidelity'")
            figure = cls.parse(raw["value"])
            return dataclasses.replace(figure, where=raw.get("where"), reason=raw.get("reason"),
                                       fidelity=raw.get("fidelity"))
        if isinstance(raw, bool):
            raise ValueError(f"paper figure must be a number or a bound like '< 1e-3', got {raw!r}")
        if isinstance(raw, (int, float)):
            return cls(text=f"{raw:g}", op="=", value=float(raw))
        text = str(raw).strip()
        for op in ("<=", ">=", "<", ">", "~", "≈"):
            if text.startswith(op):
                number = text[len(op):].strip()
                try:
                    return cls(text=text, op="~" if op == "≈" else op, value=float(number))
                except ValueError:
                    break
        try:
            return cls(text=text, op="=", value=float(text))
        except ValueError:
            raise ValueError(f"paper figure {raw!r} is not a number or a bound like '< 1e-3'") from None

    def verdict(self, ours: float) -> str:
        """``holds``/``fails`` for a bound; for a value, ``ours/paper`` as ``x1.23``."""
        if ours is None or not math.isfinite(ours):
            return "n/a"
        if self.is_bound:
            ok = {"<": ours < self.value, "<=": ours <= self.value,
                  ">": ours > self.value, ">=": ours >= self.value}[self.op]
            return "holds" if ok else "fails"
        if self.value == 0:
            return ""
        return f"x{ours / self.value:.3g}"


@dataclass
class ResultSet:
    """The cases of one scenario run, with the paper's figures and the claims.

    Behaves like a mapping from case name to :class:`Result`.
    """

    scenario: str
    results: dict[str, Result]
    metadata: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, case: str) -> Result:
        return self.results[case]

    def __repr__(self) -> str:
        """One line per case (status, span, the headline metric per signal), not the data."""
        lines = [f"ResultSet {self.scenario}: {len(self.results)} case{'s' if len(self.results) != 1 else ''}, {self.status}"]
        lines += [f"  {case}: {_case_line(result)}" for case, result in self.results.items()]
        return "\n".join(lines)

    __str__ = __repr__

    def _repr_html_(self) -> str:
        """A metrics table per case (Jupyter shows this)."""
        parts = [f"<p><b>{html.escape(self.scenario)}</b>: {len(self.results)} cases, {html.escape(self.status)}</p>"]
        for case, result in self.results.items():
            parts.append(f"<h4>{html.escape(case)} ({html.escape(result.status)})</h4>{result.metrics.to_html()}")
        return "\n".join(parts)

    def __iter__(self) -> Iterator[str]:
        return iter(self.results)

    def __len__(self) -> int:
        return len(self.results)

    @property
    def completed(self) -> bool:
        return all(r.completed for r in self.results.values())

    @property
    def status(self) -> str:
        """``completed`` if every case completed, else the first other status of a case."""
        return next((r.status for r in self.results.values() if not r.completed), "completed")

    def metrics_by_case(self) -> dict[str, pd.DataFrame]:
        """Each case's metrics table (what :func:`cosim.analysis.claims.evaluate_claims` compares)."""
        return {case: r.metrics for case, r in self.results.items()}

    @property
    def metrics(self) -> pd.DataFrame:
        """All cases' metrics, indexed by ``(case, signal)``."""
        if not self.results:
            return pd.DataFrame()
        return pd.concat({case: r.metrics for case, r in self.results.items()}, names=["case", "signal"])

    def comparison(self) -> pd.DataFrame:
        """Long table of every figure the paper reports beside ours.

        Columns: case, signal, metric, unit, ours, paper, verdict.
        """
        rows = []
        paper = self.metadata.get("paper", {})
        for case, result in self.results.items():
            for signal_key, figures in paper.get(case, {}).items():
                signals = list(result.metrics.index) if signal_key == "*" else [signal_key]
                for signal in signals:
                    if signal not in result.metrics.index:
                        continue
                    for metric, raw in figures.items():
                        figure = PaperFigure.parse(raw)
                        ours = float(result.metrics.at[signal, metric])
                        rows.append({"case": case, "signal": signal, "metric": metric,
                                     "unit": result.metrics.at[signal, "unit"], "ours": ours,
                                     "paper": figure.text, "verdict": figure.verdict(ours)})
        return pd.DataFrame(rows, columns=["case", "signal", "metric", "unit", "ours", "paper", "verdict"])

    def claims(self) -> pd.DataFrame:
        """The scenario's claims (orderings between cases) with our numbers and verdicts."""
        claims = [Claim.from_dict(c) for c in self.metadata.get("claims", [])]
        return evaluate_claims(claims, self.metrics_by_case())

    def save(self, directory: str | Path) -> Path:
        """Write the whole set atomically into ``directory`` (see :mod:`cosim.io.storage`)."""
        with ResultWriter(directory) as writer:
            for case, result in self.results.items():
                result.save(writer.staging / case)
            self.save_summary(writer.staging)
            return writer.commit()

    def save_summary(self, directory: Path) -> None:
        """Write ``resultset.json`` and the set's tables into ``directory`` (cases already there)."""
        statuses = {case: r.status for case, r in self.results.items()}
        meta = dict(self.metadata, scenario=self.scenario, cases=list(self.results), statuses=statuses,
                    status=self.status)
        if self.results:
            self.metrics.to_csv(directory / "metrics.csv")
            self.comparison().to_csv(directory / "comparison.csv", index=False)
            if self.metadata.get("claims"):
                self.claims().to_csv(directory / "claims.csv", index=False)
        (directory / SET_FILE).write_text(json.dumps(_json_safe(meta), indent=2) + "\n")

    @classmethod
    def load(cls, directory: str | Path) -> "ResultSet":
        """Read a run directory back, checking it (one-line :class:`ResultError` if not)."""
        directory = Path(directory)
        with reading(directory):
            meta = _read_json(directory / SET_FILE)
            _check_set_fields(directory / SET_FILE, meta)
            cases, scenario = meta.pop("cases", None), meta.pop("scenario", None)
            statuses, status = meta.pop("statuses", None), meta.pop("status", None)
            if not isinstance(cases, list) or not all(isinstance(c, str) and valid_case_name(c) for c in cases):
                raise ResultError(f"{directory / SET_FILE} is corrupt: 'cases' must list case names, got {cases!r}")
            if not isinstance(scenario, str):
                raise ResultError(f"{directory / SET_FILE} is corrupt: 'scenario' missing")
            results = {}
            for case in cases:
                if not (directory / case).is_dir():
                    raise ResultError(f"{directory} is incomplete: case {case} is listed but its directory is missing")
                results[case] = Result._load(directory / case)
        loaded = cls(scenario=scenario, results=results, metadata=meta)
        if statuses is not None and statuses != {c: r.status for c, r in results.items()}:
            raise ResultError(f"{directory} is inconsistent: the case statuses in {SET_FILE} differ from the cases'")
        if status is not None and status != loaded.status:
            raise ResultError(f"{directory} is inconsistent: {SET_FILE} says {status!r}, its cases say {loaded.status}")
        return loaded

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ResultSet):
            return NotImplemented
        return (self.scenario == other.scenario and self.results == other.results
                and _json_safe(self.metadata) == _json_safe(other.metadata))


def load_result(path: str | Path) -> Result | ResultSet:
    """Load what ``robocosim run`` (or :meth:`Result.save`) wrote into ``path``.

    Returns a :class:`ResultSet` for a run directory and a :class:`Result` for the
    directory of a single case.
    """
    path = Path(path)
    if not path.exists():
        raise ResultError(f"{path} does not exist")
    if not path.is_dir():
        raise ResultError(f"{path} is not a result directory")
    if (path / SET_FILE).is_file():
        return ResultSet.load(path)
    if (path / RESULT_FILE).is_file():
        return Result.load(path)
    raise ResultError(f"{path} holds no robocosim result ({SET_FILE} or {RESULT_FILE})")
