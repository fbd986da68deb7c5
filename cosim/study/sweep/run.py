"""Running a planned sweep on the Dask machinery (cosim.study.parallel), its rows kept as they arrive."""
from __future__ import annotations

import contextlib
import datetime
from pathlib import Path
from typing import Any

import pandas as pd

from cosim.core.errors import ConfigurationError, RunInterrupted
from cosim.io.results import STATUSES
from cosim.study.parallel import RunOutcome, run_tasks
from cosim.study.runner import prepare_fmus, versions
from cosim.study.sweep.plan import SweepPlan
from cosim.study.sweep.plot import check_plottable, plot_sweep
from cosim.study.sweep.store import SweepStore
from cosim.study.sweep.table import column_units, columns_of, sweep_frame, sweep_row

__all__ = ['run_sweep']


# -- running ---------------------------------------------------------------------------------

def _counts(frame: pd.DataFrame) -> dict[str, int]:
    return {status: int((frame["status"] == status).sum()) for status in STATUSES}


def run_sweep(plan: SweepPlan, out: str | Path | None = None, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, progress: bool = False,
              plot: bool = False, command: str = "") -> pd.DataFrame:
    """Run a planned sweep and return its table (:func:`sweep_frame`).

    Parameters
    ----------
    plan : SweepPlan
        From :func:`plan_sweep`.
    out : path, optional
        Keep the table there (:class:`SweepStore`): every finished row at once, the whole
        result when the sweep ends, also when it is interrupted.
    workers, scheduler
        As for :func:`cosim.study.parallel.run_tasks` (default: a local cluster of one worker
        process per core; ``workers=0`` runs in this process).
    resume : bool
        Run only the runs that ``out`` does not hold as completed.
    progress : bool
        A progress bar over runs, with failures counted.
    plot : bool
        Also draw ``sweep.png`` in ``out`` (:func:`plot_sweep`).
    command : str
        How the sweep was started, for sweep.json.

    Raises
    ------
    RunInterrupted
        SIGINT/SIGTERM: what finished is kept in ``out``; ``error.result`` is the table.
    """

    if plot and out is None:
        raise ConfigurationError("--plot needs a place for the plot (--out DIR)")
    if resume and out is None:
        raise ConfigurationError("resume needs the directory of the sweep to resume (--out DIR)")
    if plan.keep_timeseries and out is None:
        raise ConfigurationError("keep_timeseries needs a directory to keep the time series in (out)")
    if plot:
        check_plottable(plan)
    labels = plan.labels
    rows: dict[str, dict[str, Any]] = {}
    store = SweepStore(out, plan.settings(), resume) if out is not None else None
    started = datetime.datetime.now(datetime.timezone.utc)
    interrupted: RunInterrupted | None = None
    with store if store is not None else contextlib.nullcontext():
        if store is not None:
            planned = {r.key for r in plan.runs}
            rows.update({k: r for k, r in store.previous.items() if k in planned and r.get("status") == "completed"})
        tasks = [t for t in plan.tasks() if t.key not in rows]
        if store is not None:  # rows carried over are journal rows too, until the swap
            for row in rows.values():
                store.add(row)

        def arrived(outcome: "RunOutcome") -> None:
            row = sweep_row(plan.run(outcome.key), outcome, labels)
            rows[outcome.key] = row
            if store is not None:
                store.add(row, outcome.result if plan.keep_timeseries and outcome.result is not None else None)

        try:
            if tasks:
                prepare_fmus({t.case: plan.scenario.cases[t.case].system for t in tasks}.values(),
                             Path(plan.fmu_dir) if plan.fmu_dir else None, progress, backend=plan.backend)
            if tasks:
                run_tasks(tasks, workers=workers, scheduler=scheduler, on_outcome=arrived, progress=progress,
                          description=f"{plan.scenario.name} {plan.spec.name}")
        except RunInterrupted as error:
            interrupted = error
        frame = sweep_frame(plan, rows)
        counts = _counts(frame)
        frame.attrs["sweep"] = _summary(plan, out)
        if store is not None:
            metadata = {
                "kind": "robocosim sweep", "scenario": plan.scenario.name, "scenario_path": str(plan.scenario.path),
                "name": plan.spec.name, "title": plan.spec.title, "command": command, "spec": plan.spec.as_dict(),
                "seed": plan.spec.seed, "backend": plan.backend, "runs": len(frame), "counts": counts,
                "status": "interrupted" if interrupted is not None else "completed",
                "labels": labels, "units": column_units(plan), "columns": columns_of(plan),
                "versions": versions(), "started": started.isoformat(timespec="seconds"),
                "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            }
            figure = (lambda staging: plot_sweep(frame, plan, staging / "sweep.png")) if plot else None
            store.finish(frame, metadata, figure)
    if interrupted is not None:
        saved = f"; rows saved in {out} (add --resume to run the rest)" if out is not None else ""
        raise RunInterrupted(f"sweep interrupted after {counts['completed'] + counts['failed']} of {len(frame)} runs"
                             f"{saved}", result=frame, signal=interrupted.signal)
    return frame


def _summary(plan: SweepPlan, out: str | Path | None) -> dict[str, Any]:
    """What a reader of the table needs to know about it (``frame.attrs["sweep"]``)."""
    spec = plan.spec
    return {"scenario": plan.scenario.name, "name": spec.name, "title": spec.title, "cases": list(spec.cases),
            "targets": spec.targets, "seed": spec.seed, "samples": spec.samples if spec.random else None,
            "labels": plan.labels, "units": column_units(plan), "metric": spec.plot.metric or "max_abs_error",
            "signal": spec.plot.signal if spec.plot.signal not in (None, "all") else "max",
            "out": str(out) if out is not None else None}


