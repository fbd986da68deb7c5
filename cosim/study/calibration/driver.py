"""Running a calibration: the search, its evaluations on Dask, the journal, the files it leaves.

An *evaluation* is one point of the unknowns: every fitted case run once with those values
(one :class:`cosim.study.parallel.RunTask` each, on the same worker processes as a sweep's runs)
and the loss of their figures (:mod:`cosim.study.calibration.loss`).

The search works in the unit cube (``[0, 1]`` per unknown, linear or logarithmic in the
unknown's range):

``differential-evolution``
    :func:`scipy.optimize.differential_evolution` with ``updating="deferred"`` (the whole
    population of a generation is evaluated at once: its ``workers`` map sends the
    population's runs to Dask together), seeded from ``seed``, the scenario's values as one
    member of the first population when they lie in the ranges; then the ``least-squares``
    polish below from the best point with the evaluations left (about a quarter of the budget).
``least-squares``
    :func:`scipy.optimize.least_squares` (trust-region reflective, finite-difference Jacobian)
    on the weighted residuals, whose sum of squares is the loss, from the scenario's values
    (the centre of the ranges if they lie outside): Gauss-Newton, fast near a good fit.
``nelder-mead``
    :func:`scipy.optimize.minimize` (bounded Nelder-Mead) from the same start, derivative-free.

Both are deterministic given the seed and the losses, so a resumed calibration asks for the
same points in the same order: those in the journal are answered from it (not run again) and
the rest are run -- the result is the uninterrupted one. Evaluations are numbered in the
order the search asks for them (0: the scenario as it is, not counted in the budget).
"""
from __future__ import annotations

import datetime
import json
import math
import os
import shlex
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim.core.errors import ConfigurationError, RunInterrupted
from cosim.engine import interrupts
from cosim.study.calibration.journal import Journal
from cosim.study.calibration.loss import loss_of, loss_table, metrics_of, residual
from cosim.study.calibration.spec import CalibrationPlan, PlannedCase, point_key, unit_start

__all__ = ["BudgetSpent", "CalibrationResult", "Evaluation", "run_calibration"]

#: the share of the budget differential evolution's generations may use (the rest polishes)
SEARCH_SHARE = 0.75


class BudgetSpent(Exception):
    """The search asked for a new point after the budget was spent."""


@dataclass
class Evaluation:
    """One point: its values, the loss, and our figure for every fitted paper figure."""

    index: int
    key: str
    phase: str  # "before" (the scenario as it is), "search", "polish"
    values: tuple[float, ...] | None
    loss: float
    figures: dict[str, float]
    status: str
    error: str | None = None
    wall_time_s: float = 0.0
    finished: float = 0.0  # when it was journaled (Unix time, s)

    def record(self) -> dict[str, Any]:
        return {"kind": "evaluation", "index": self.index, "key": self.key, "phase": self.phase,
                "values": list(self.values) if self.values is not None else None, "loss": self.loss,
                "figures": self.figures, "status": self.status, "error": self.error, "wall_time_s": self.wall_time_s,
                "finished": self.finished}

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> Evaluation:
        loss = record.get("loss")
        return cls(index=int(record["index"]), key=str(record["key"]), phase=str(record["phase"]),
                   values=tuple(record["values"]) if record.get("values") is not None else None,
                   loss=math.inf if loss is None else float(loss),
                   figures={k: (math.nan if v is None else float(v)) for k, v in record["figures"].items()},
                   status=str(record["status"]), error=record.get("error"),
                   wall_time_s=float(record.get("wall_time_s") or 0.0), finished=float(record.get("finished") or 0.0))


class _Runs:
    """Runs tasks on the calibration's Dask cluster (or here, ``workers=0``), one call per batch."""

    def __init__(self, workers: int | None, scheduler: str | None) -> None:
        self.workers, self.scheduler = workers, scheduler
        self.cluster: Any = None

    def __enter__(self) -> _Runs:  # noqa: PYI034 -- a private class, never subclassed
        if self.workers != 0 and not self.scheduler:
            # one local cluster for the whole calibration (run_tasks would start one per call):
            # its workers keep their loaded scenarios and extracted FMUs from generation to generation
            import warnings

            from dask.distributed import LocalCluster

            from cosim.study.parallel import configure_dask, default_workers

            configure_dask()
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
                self.cluster = LocalCluster(n_workers=self.workers or default_workers(), threads_per_worker=1,
                                            processes=True, dashboard_address=None, silence_logs=40)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.cluster is not None:
            self.cluster.close(timeout=10)
            self.cluster = None

    def __call__(self, tasks: Sequence[Any], on_outcome: Callable[[Any], None]) -> None:
        from cosim.study.parallel import run_tasks

        if not tasks:
            return
        address = self.cluster.scheduler_address if self.cluster is not None else self.scheduler
        run_tasks(tasks, workers=0 if self.workers == 0 and not address else None, scheduler=address,
                  on_outcome=on_outcome, description="calibration runs")


class _Evaluator:
    """Answers the search's points: from the journal, or by running them (and journaling them)."""

    def __init__(self, plan: CalibrationPlan, journal: Journal, runs: _Runs, budget: int,
                 bar: Any = None) -> None:
        self.plan, self.journal, self.runs, self.budget, self.bar = plan, journal, runs, budget, bar
        self.known = {e["key"]: Evaluation.from_record(e) for e in journal.entries if e.get("kind") == "evaluation"}
        self.asked: dict[str, Evaluation] = {}  # this search's points, in the order asked
        self.used = 0  # points of the budget asked for
        self.ran = 0  # evaluations actually run in this process

    def values(self, unit: Sequence[float]) -> tuple[float, ...]:
        return tuple(p.value(u) for p, u in zip(self.plan.spec.parameters, unit))

    def evaluate(self, points: Iterable[Sequence[float] | None], phase: str) -> list[float]:
        """Losses of ``points`` (unit-cube vectors; None: the scenario as it is)."""
        requested = [None if p is None else self.values(p) for p in points]
        new: dict[str, tuple[int, tuple[float, ...] | None]] = {}
        for values in requested:
            key = point_key(values)
            if key in self.asked or key in new:
                continue
            if values is not None:
                if self.used >= self.budget:
                    break
                self.used += 1
            index = len(self.asked) + len(new)
            if key in self.known:
                self.asked[key] = self.known[key]
                self._advance(self.known[key])
            else:
                new[key] = (index, values)
        if new:
            self._run(new, phase)
        if any(point_key(v) not in self.asked for v in requested):
            raise BudgetSpent
        return [self.asked[point_key(v)].loss for v in requested]

    def _advance(self, evaluation: Evaluation) -> None:
        if self.bar is not None and evaluation.phase != "before":
            self.bar.update(1)
            best = min((e.loss for e in self.asked.values()), default=math.inf)
            self.bar.set_postfix_str(f"best loss {best:.4g}", refresh=False)

    def _run(self, new: dict[str, tuple[int, tuple[float, ...] | None]], phase: str) -> None:
        if interrupts.pending():
            raise RunInterrupted("calibration interrupted", signal=interrupts.pending())
        tasks = [t for values in (v for _, v in new.values()) for t in self.plan.tasks(values)]
        per_point = len(self.plan.fitted)
        outcomes: dict[str, dict[str, Any]] = {key: {} for key in new}
        started = {key: time.perf_counter() for key in new}
        cases = {c.label: c for c in self.plan.fitted}

        def arrived(outcome: Any) -> None:
            key, _, label = outcome.key.partition(":")
            outcomes[key][label] = outcome
            if len(outcomes[key]) == per_point:
                self._finish(key, new[key], outcomes[key], cases, phase, time.perf_counter() - started[key])

        # the journal's points finished before the interrupt are kept; the others are run again
        self.runs(tasks, arrived)

    def _finish(self, key: str, point: tuple[int, tuple[float, ...] | None], outcomes: dict[str, Any],
                cases: dict[str, PlannedCase], phase: str, wall: float) -> None:
        index, values = point
        metrics = {}
        errors = []
        for label, outcome in outcomes.items():
            if outcome.status == "completed" and outcome.result is not None:
                metrics[cases[label].case] = metrics_of(outcome.result.metrics)
            else:
                errors.append(f"{label}: {outcome.error or outcome.status}")
        table = loss_table(self.plan.terms, metrics)
        evaluation = Evaluation(index=index, key=key, phase="before" if values is None else phase, values=values,
                                loss=loss_of(table), figures=dict(zip(table["term"], table["ours"].astype(float))),
                                status="failed" if errors else "completed", error="; ".join(errors) or None,
                                wall_time_s=wall, finished=time.time())
        self.journal.add(evaluation.record())
        self.known[key] = evaluation
        self.asked[key] = evaluation
        self.ran += 1
        self._advance(evaluation)


def _search(evaluator: _Evaluator, plan: CalibrationPlan) -> None:
    """Run the spec's method until it converges or the budget is spent."""
    from scipy.optimize import differential_evolution, least_squares, minimize

    spec = plan.spec
    dimension = len(spec.parameters)
    bounds = [(0.0, 1.0)] * dimension
    start = unit_start(plan)
    terms = plan.terms
    total = sum(t.weight for t in terms)
    roots = np.sqrt(np.array([t.weight for t in terms]) / total)

    def single(phase: str) -> Callable[[np.ndarray], float]:
        return lambda x: evaluator.evaluate([x], phase)[0]

    def residuals(phase: str) -> Callable[[np.ndarray], np.ndarray]:
        # the loss is the sum of squares of these (weighted residuals)
        def vector(x: np.ndarray) -> np.ndarray:
            evaluator.evaluate([x], phase)
            figures = evaluator.asked[point_key(evaluator.values(x))].figures
            return roots * np.array([residual(t, figures.get(t.label, math.nan)) for t in terms])
        return vector

    def polish(x: np.ndarray, phase: str, evaluations: int) -> None:
        if evaluations > dimension:
            least_squares(residuals(phase), np.clip(x, 0.0, 1.0), bounds=(0.0, 1.0), method="trf",
                          max_nfev=evaluations, xtol=1e-12, ftol=1e-15, gtol=1e-15)

    try:
        if spec.method in ("nelder-mead", "least-squares"):
            x0 = start if start is not None else np.full(dimension, 0.5)
            if spec.method == "nelder-mead":
                minimize(single("search"), x0, method="Nelder-Mead", bounds=bounds,
                         options={"maxfev": spec.budget, "xatol": 1e-10, "fatol": 1e-14})
            else:
                polish(x0, "search", spec.budget)
            return
        popsize, members = _population(spec.popsize, dimension, spec.budget)
        generations = max(0, int(SEARCH_SHARE * spec.budget) // members - 1)

        def population(_func: Any, points: Iterable[np.ndarray]) -> list[float]:
            # differential evolution's ``workers``: the whole population on Dask at once
            return evaluator.evaluate(list(points), "search")

        differential_evolution(single("search"), bounds, maxiter=generations, popsize=popsize, rng=spec.seed,
                               polish=False, init="latinhypercube", updating="deferred", workers=population,
                               x0=start, tol=0.01)
        best = min((e for e in evaluator.asked.values() if e.values is not None), key=lambda e: (e.loss, e.index))
        polish(np.array([p.unit(v) for p, v in zip(spec.parameters, best.values)]), "polish",
               spec.budget - evaluator.used)
    except BudgetSpent:
        pass


def _population(popsize: int, dimension: int, budget: int) -> tuple[int, int]:
    """Differential evolution's ``popsize`` and its population (at least 5 members, scipy's
    least), smaller when the budget could not pay for two generations of it."""
    popsize = max(1, min(popsize, (budget // 2) // dimension))
    return popsize, max(5, popsize * dimension)


@dataclass
class CalibrationResult:
    """What a calibration found.

    Attributes
    ----------
    values : dict
        The best point, ``{target: value}`` (fitted, not the paper's).
    loss, loss_before : float
        The loss at the best point and with the scenario as it is.
    evaluations : DataFrame
        One row per evaluation (evaluations.parquet).
    figures : DataFrame
        The fitted and held-out paper figures, ours before and after (figures.csv).
    summary : dict
        The content of calibration.json.
    path : Path or None
        The directory of the files.
    """

    values: dict[str, float]
    loss: float
    loss_before: float
    evaluations: pd.DataFrame
    figures: pd.DataFrame
    summary: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None


def _held_out(plan: CalibrationPlan, journal: Journal, runs: _Runs,
              points: dict[str, tuple[float, ...] | None]) -> dict[str, dict[str, dict[str, Any]]]:
    """The held-out cases at each named point: ``{point: {case label: {signal: {metric: v}}}}``
    (``None`` for a run that failed), from the journal or run now."""
    done = {(e["point"], e["case"]): e for e in journal.entries if e.get("kind") == "held_out"}
    tasks = []
    for name, values in points.items():
        for task in plan.tasks(values, plan.held_out, prefix=f"{name}/"):
            label = task.key.partition(":")[2]
            if (point_key(values), label) not in done:
                tasks.append(task)
    keys = {name: point_key(values) for name, values in points.items()}

    def arrived(outcome: Any) -> None:
        name, _, rest = outcome.key.partition("/")
        label = rest.partition(":")[2]
        metrics = metrics_of(outcome.result.metrics) if outcome.status == "completed" and outcome.result else None
        entry = {"kind": "held_out", "point": keys[name], "case": label, "metrics": metrics,
                 "error": outcome.error}
        journal.add(entry)
        done[(keys[name], label)] = journal.entries[-1]

    runs(tasks, arrived)
    return {name: {c.label: done[(keys[name], c.label)].get("metrics") for c in plan.held_out} for name in points}


def _figures(plan: CalibrationPlan, before: Evaluation, best: Evaluation,
             held: dict[str, dict[str, Any]]) -> pd.DataFrame:
    """Every fitted and held-out figure: the paper's, ours before and after, residuals, verdicts."""
    frames = []
    for role, cases in (("fitted", plan.fitted), ("held-out", plan.held_out)):
        for case in cases:
            tables = {}
            for name, evaluation in (("before", before), ("after", best)):
                if role == "fitted":
                    figures = evaluation.figures
                    table = loss_table(case.terms, {})
                    table["ours"] = [figures.get(t, math.nan) for t in table["term"]]
                    table["residual"] = [residual(t, o) for t, o in zip(case.terms, table["ours"])]
                    table["verdict"] = [t.figure.verdict(o) for t, o in zip(case.terms, table["ours"])]
                else:
                    metrics = held[name].get(case.label)
                    table = loss_table(case.terms, {case.case: metrics} if metrics else {})
                tables[name] = table
            frame = tables["before"][["term", "case", "signal", "metric", "paper", "weight"]].copy()
            frame.insert(0, "role", role)
            frame.insert(1, "scenario", case.scenario.name)
            for name, table in tables.items():
                frame[f"ours_{name}"] = table["ours"].to_numpy(dtype=float)
                frame[f"residual_{name}"] = table["residual"].to_numpy(dtype=float)
                frame[f"verdict_{name}"] = table["verdict"].to_numpy()
            frames.append(frame)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _role_loss(figures: pd.DataFrame, role: str, when: str) -> float | None:
    part = figures[figures["role"] == role]
    if part.empty:
        return None
    weights = part["weight"].to_numpy(dtype=float)
    return float(np.sum(weights * part[f"residual_{when}"].to_numpy(dtype=float) ** 2) / max(weights.sum(), 1e-300))


def _change(before: float | None, after: float | None) -> str | None:
    """``better``/``worse``/``same`` (within 2 % of the loss) for a loss before and after."""
    if before is None or after is None:
        return None
    if abs(after - before) <= 0.02 * max(abs(before), 1e-12):
        return "same"
    return "better" if after < before else "worse"


def evaluations_frame(plan: CalibrationPlan, evaluations: Sequence[Evaluation]) -> pd.DataFrame:
    """One row per evaluation: index, key, phase, the unknowns, loss, status, every fitted figure."""
    targets = [p.target for p in plan.spec.parameters]
    labels = [t.label for t in plan.terms]
    rows = []
    for e in sorted(evaluations, key=lambda e: e.index):
        row: dict[str, Any] = {"index": e.index, "key": e.key, "phase": e.phase}
        values = e.values if e.values is not None else plan.start
        row.update({t: (math.nan if values is None else float(v)) for t, v in zip(targets, values or [None] * len(targets))})
        row.update(loss=e.loss, status=e.status, error=e.error or "", wall_time_s=e.wall_time_s)
        row.update({label: e.figures.get(label, math.nan) for label in labels})
        rows.append(row)
    frame = pd.DataFrame(rows, columns=["index", "key", "phase", *targets, "loss", "status", "error", "wall_time_s",
                                        *labels])
    for column in [*targets, "loss", "wall_time_s", *labels]:
        frame[column] = frame[column].astype(float)
    return frame


def _write(path: Path, writer: Callable[[Path], Any]) -> None:
    staging = path.with_name(f".{path.name}.tmp")
    writer(staging)
    os.replace(staging, path)


def run_calibration(plan: CalibrationPlan, out: str | Path | None = None, workers: int | None = None,
                    scheduler: str | None = None, resume: bool = False, progress: bool = False,
                    plot: bool = False, command: str | None = None) -> CalibrationResult:
    """Run a planned calibration and write its files into ``out``.

    Parameters
    ----------
    plan : CalibrationPlan
        From :func:`cosim.study.calibration.spec.plan_calibration`.
    out : path, optional
        The calibration's directory: ``journal.jsonl`` as evaluations arrive, then
        ``calibration.json``, ``evaluations.parquet``, ``figures.csv`` (and with ``plot``
        ``loss.png``, ``landscape.png``). Without it the journal lives in a temporary folder.
    workers, scheduler
        As for :func:`cosim.study.parallel.run_tasks`; ``workers=0`` runs everything in this process.
    resume : bool
        Go on with the journal in ``out``: its points are not run again.
    progress : bool
        A progress bar over the budget's evaluations.
    plot : bool
        Draw the loss over the evaluations and, for one or two unknowns, the loss landscape.
    command : str, optional
        How it was started (for calibration.json).

    Raises
    ------
    RunInterrupted
        SIGINT/SIGTERM: the evaluations finished are in the journal (``--resume`` goes on).
    """
    from cosim.study.runner import prepare_fmus, versions

    if resume and out is None:
        raise ConfigurationError("--resume needs the directory of the calibration to resume (--out DIR)")
    if plot and out is None:
        raise ConfigurationError("--plot needs a place for the plots (--out DIR)")
    temporary = tempfile.TemporaryDirectory(prefix="robocosim_calibration_") if out is None else None
    directory = Path(out) if out is not None else Path(temporary.name)  # type: ignore[union-attr]
    started = time.perf_counter()
    started_at = datetime.datetime.now(datetime.UTC)
    try:
        journal = Journal(directory, plan.settings(), resume=resume)
        if plan.backend != "native":  # the Python FMUs or the standalone ones
            systems = [c.scenario.cases[c.case].system for c in (*plan.fitted, *plan.held_out)]
            prepare_fmus(systems, Path(plan.fmu_dir) if plan.fmu_dir else None, progress, backend=plan.backend)
        bar = _bar(plan.spec.budget, progress)
        with interrupts.deferred(), _Runs(workers, scheduler) as runs:
            evaluator = _Evaluator(plan, journal, runs, plan.spec.budget, bar)
            try:
                evaluator.evaluate([None], "before")
                _search(evaluator, plan)
                before = evaluator.asked[point_key(None)]
                searched = [e for e in evaluator.asked.values() if e.values is not None]
                best = min(searched, key=lambda e: (e.loss, e.index)) if searched else before
                held = _held_out(plan, journal, runs, {"before": None, "after": best.values})
            except RunInterrupted as error:
                kept = sum(1 for e in journal.entries if e.get("kind") == "evaluation")
                where = f"{out} (add --resume to go on)" if out is not None else "nowhere (no --out)"
                raise RunInterrupted(f"calibration interrupted after {kept} evaluations; journal kept in {where}",
                                     signal=error.signal) from None
            finally:
                if bar is not None:
                    bar.close()
        evaluations = evaluations_frame(plan, list(evaluator.asked.values()))
        figures = _figures(plan, before, best, held)
        spec = plan.spec
        summary = {
            "kind": "robocosim calibration", "scenario": plan.scenario.name, "scenario_path": str(plan.scenario.path),
            "name": spec.name, "title": spec.title, "description": spec.description,
            "command": command if command is not None else shlex.join(sys.argv),
            "method": spec.method, "budget": spec.budget, "seed": spec.seed, "popsize": spec.popsize,
            "backend": plan.backend, "workers": workers, "scheduler": scheduler,
            "parameters": [p.as_dict() for p in spec.parameters],
            "fit": [c.case for c in plan.fitted], "validate": [c.label for c in plan.held_out],
            "loss_definition": "docs/calibration.md (cosim/study/calibration/loss.py)",
            "star": dict(spec.star), "case_weights": dict(spec.case_weights), "metric_weights": dict(spec.metric_weights),
            "start": dict(zip([p.target for p in spec.parameters], plan.start)) if plan.start else None,
            "best": {"index": best.index, "values": dict(zip([p.target for p in spec.parameters], best.values or ())),
                     "loss": best.loss},
            "before": {"loss": before.loss},
            "fitted_loss": {"before": _role_loss(figures, "fitted", "before"),
                            "after": _role_loss(figures, "fitted", "after")},
            "held_out_loss": {"before": _role_loss(figures, "held-out", "before"),
                              "after": _role_loss(figures, "held-out", "after")},
            "evaluations": int((evaluations["phase"] != "before").sum()),
            "evaluations_run_here": evaluator.ran,
            "losses": [None if not math.isfinite(v) else v for v in evaluations["loss"].tolist()],
            "figures": json.loads(figures.to_json(orient="records")),
            "versions": versions(), "started": started_at.isoformat(timespec="seconds"),
            "wall_time_s": time.perf_counter() - started, "status": "completed",
        }
        summary["fitted_change"] = _change(summary["fitted_loss"]["before"], summary["fitted_loss"]["after"])
        summary["held_out_change"] = _change(summary["held_out_loss"]["before"], summary["held_out_loss"]["after"])
        if out is not None:
            _write(directory / "evaluations.parquet", lambda p: evaluations.to_parquet(p, index=False))
            _write(directory / "figures.csv", lambda p: figures.to_csv(p, index=False))
            if plot:
                from cosim.study.calibration.plot import plot_calibration

                plot_calibration(plan, evaluations, directory)
            _write(directory / "calibration.json", lambda p: p.write_text(json.dumps(_json(summary), indent=1) + "\n"))
        return CalibrationResult(values=summary["best"]["values"], loss=best.loss, loss_before=before.loss,
                                 evaluations=evaluations, figures=figures, summary=summary,
                                 path=directory if out is not None else None)
    finally:
        if temporary is not None:
            temporary.cleanup()


def _json(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json(v) for v in value]
    if hasattr(value, "item"):
        return value.item()
    return value


def _bar(total: int, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="evaluation", desc="calibration", dynamic_ncols=True, leave=False, delay=0.5)
