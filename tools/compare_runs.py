#!/usr/bin/env python
"""Record runs of robocosim, and compare two recordings bit for bit ("behaviour unchanged").

A refactoring that should change nothing (issue 23's package re-layout, a speed-up, a
clean-up) is checked by recording before and after and comparing::

    python tools/compare_runs.py record /tmp/before            # on the old revision
    python tools/compare_runs.py record /tmp/after             # on the new one
    python tools/compare_runs.py compare /tmp/before /tmp/after   # exit 0: bit-identical

``record DIR`` runs, through the public API only (``robocosim.*``) and the CLI, so that it
runs unchanged whatever the package layout under it:

native
    every case of every shipped scenario under both coupling algorithms (gauss-seidel and
    jacobi) on the native backend, stop time 0.5 s (81 cases x 2 = 162 runs at ed9b804);
fmu
    the cases of ``seed004_scara`` and ``seed003_table5_1`` on the FMU backend (FMI 2.0),
    at full length and with each case's own algorithm, the FMUs built afresh by the
    revision under test into a temporary directory;
cli
    ``robocosim run seed004_scara --backend native --stop-time 0.5`` in an empty directory:
    its exit code, stdout and stderr (wall times masked) and the result files it wrote
    (names; the keys and, wall times and dates masked, the values of the JSON files; the
    CSV files byte for byte; the contents of the Parquet files).

Each run is saved whole: its time series (every column, float64 exactly, Parquet), its
metrics (Parquet), its status, error and metadata (JSON; wall time, date and versions left
out of the comparison), and ``manifest.json`` says what was recorded (revision from
``git rev-parse HEAD``, versions, command, wall time). ``--quick`` leaves out the FMU part;
``--part`` records one part (repeatable), adding to what DIR holds.

``compare DIR_A DIR_B`` compares run by run -- the same runs, the same columns in the same
order with the same dtypes, the same times, every value bit-identical (NaN equal to NaN;
else the largest absolute difference and the first column and time that differ), the
same metrics, status and metadata -- and the CLI capture, prints a summary table and
exits 1 if anything differs, 0 if nothing does (2 for a directory that is not a recording).

Runs go through a pool of ``--workers`` processes (default 2; 0 runs them in this
process). BLAS/OpenMP threads are pinned to one, in this process and the workers, so that
a recording does not depend on the machine's load.
"""
from __future__ import annotations

import os

if __name__ in ("__main__", "__mp_main__"):  # run as the tool (or its spawned worker), not imported
    for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
        os.environ.setdefault(_variable, "1")  # before numpy is imported

import argparse
import concurrent.futures
import datetime
import hashlib
import json
import multiprocessing
import platform
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import pandas as pd

FORMAT = 1
NATIVE_STOP_TIME = 0.5
ALGORITHMS = ("gauss-seidel", "jacobi")
FMU_SCENARIOS = ("seed004_scara", "seed003_table5_1")
CLI_ARGS = ("run", "seed004_scara", "--backend", "native", "--stop-time", "0.5")
PARTS = ("native", "fmu", "cli")
#: metadata of a run that differs from one run to the next, not compared
VOLATILE = ("wall_time_s", "created", "versions")
PACKAGES = ("robocosim", "numpy", "scipy", "pandas", "pyarrow", "fmpy", "pythonfmu", "pythonfmu3", "pydantic")
_WALL = re.compile(r"\d+(?:\.\d+)?(?:e[-+]?\d+)? s wall")
_PROGRESS = re.compile(r"\d+%\|.*\|\s*\d+/\d+")  # a tqdm bar: "simulating:  90%|####  | 4525/5000 [...]"
_TIMESTAMP = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(?:\.\d+)?(?:[+-]\d\d:\d\d|Z)?")


# --------------------------------------------------------------------------- helpers

def _git(checkout: str, *args: str) -> str:
    """git in the checkout robocosim is imported from (not where this script lies)."""
    try:
        return subprocess.run(["git", *args], cwd=checkout, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for package in PACKAGES:
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = "not installed"
    return out


def _canonical(value: Any) -> str:
    """JSON text that is equal exactly when the values are (NaN equal to NaN, floats by repr)."""
    return json.dumps(value, sort_keys=True, allow_nan=True, default=str)


def _json_ready(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        return value.item()  # numpy scalars
    return value


def _mask_paths(value: Any, replacements: list[tuple[str, str]]) -> Any:
    """``value`` with the directories of this recording (FMU dir, checkout) as placeholders."""
    if isinstance(value, dict):
        return {k: _mask_paths(v, replacements) for k, v in value.items()}
    if isinstance(value, list):
        return [_mask_paths(v, replacements) for v in value]
    if isinstance(value, str):
        for old, new in replacements:
            if old:
                value = value.replace(old, new)
    return value


def _first_difference(a: Any, b: Any, where: str = "") -> str | None:
    """Path of the first place two JSON-like values differ (None if equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in list(a) + [k for k in b if k not in a]:
            if key not in a or key not in b:
                return f"{where}.{key}" + (" (only in B)" if key not in a else " (only in A)")
            found = _first_difference(a[key], b[key], f"{where}.{key}")
            if found:
                return found
        if list(a) != list(b):
            return f"{where} (key order)"
        return None
    if isinstance(a, list) and isinstance(b, list):
        for i, (x, y) in enumerate(zip(a, b)):
            found = _first_difference(x, y, f"{where}[{i}]")
            if found:
                return found
        return None if len(a) == len(b) else f"{where} (length {len(a)} vs {len(b)})"
    if _canonical(a) != _canonical(b):
        return f"{where or '.'}: {a!r:.80} vs {b!r:.80}"
    return None


def _run_dir(root: Path, run_id: str) -> Path:
    return root / "runs" / run_id


# --------------------------------------------------------------------------- planning

def _cases_in_chains(scenario: Any) -> list[list[str]]:
    """The cases of a scenario in groups that must run together (a case and those that
    carry from it, directly or not), each in file order."""
    names = list(scenario.cases)
    root: dict[str, str] = {}
    for name in names:
        current, seen = name, set()
        while True:
            parent = getattr(scenario.cases[current], "carry_from", None)
            if parent is None or parent in seen or parent not in scenario.cases:
                break
            seen.add(current)
            current = parent
        root[name] = current
    groups: dict[str, list[str]] = {}
    for name in names:
        groups.setdefault(root[name], []).append(name)
    return list(groups.values())


def plan(parts: Iterable[str], only: list[str] | None = None) -> list[dict[str, Any]]:
    """The jobs of a recording: each runs one group of cases of one scenario (of ``only``'s
    scenarios, if given)."""
    import robocosim

    jobs = []
    for part in parts:
        if part == "native":
            for name in robocosim.scenario_names():
                if only and name not in only:
                    continue
                scenario = robocosim.load_scenario(name)
                for algorithm in ALGORITHMS:
                    for group in _cases_in_chains(scenario):
                        jobs.append({"part": part, "scenario": name, "cases": group, "backend": "native",
                                     "algorithm": algorithm, "stop_time": NATIVE_STOP_TIME})
        elif part == "fmu":
            for name in FMU_SCENARIOS:
                if only and name not in only:
                    continue
                scenario = robocosim.load_scenario(name)
                for group in _cases_in_chains(scenario):
                    jobs.append({"part": part, "scenario": name, "cases": group, "backend": "fmu",
                                 "algorithm": None, "stop_time": None})
    return jobs


def run_id(job: dict[str, Any], case: str) -> str:
    """``native/jacobi/seed004_scara/sim1``; ``fmu/scenario/...`` for the scenario's own algorithm."""
    return f"{job['backend']}/{job['algorithm'] or 'scenario'}/{job['scenario']}/{case}"


# --------------------------------------------------------------------------- running (in a worker)

def _error_text(error: BaseException) -> str:
    first = str(error).splitlines()[0] if str(error) else ""
    return f"{type(error).__name__}: {first}"


def _save_run(root: Path, rid: str, result: Any, masks: list[tuple[str, str]]) -> dict[str, Any]:
    directory = _run_dir(root, rid)
    directory.mkdir(parents=True, exist_ok=True)
    result.timeseries.to_parquet(directory / "timeseries.parquet")
    result.metrics.to_parquet(directory / "metrics.parquet")
    metadata = _mask_paths(_json_ready({k: v for k, v in result.metadata.items() if k not in VOLATILE}), masks)
    record = {"id": rid, "status": str(result.metadata.get("status")), "error": result.metadata.get("error"),
              "rows": int(len(result.timeseries)), "columns": int(result.timeseries.shape[1]),
              "metadata": metadata, "wall_time_s": result.metadata.get("wall_time_s")}
    (directory / "run.json").write_text(json.dumps(record, indent=1, allow_nan=True) + "\n")
    return {k: record[k] for k in ("id", "status", "error", "rows", "columns", "wall_time_s")}


def _save_not_run(root: Path, rid: str, reason: str) -> dict[str, Any]:
    directory = _run_dir(root, rid)
    directory.mkdir(parents=True, exist_ok=True)
    record = {"id": rid, "status": "not run", "error": reason, "rows": 0, "columns": 0, "metadata": None,
              "wall_time_s": None}
    (directory / "run.json").write_text(json.dumps(record, indent=1) + "\n")
    return {k: record[k] for k in ("id", "status", "error", "rows", "columns", "wall_time_s")}


def _run_cases(job: dict[str, Any], cases: list[str], fmu_dir: str | None) -> tuple[dict[str, Any], str | None]:
    """Run ``cases`` of the job's scenario; the results it got (also of a run that stopped
    early) and the error that stopped it, if any."""
    import robocosim

    options: dict[str, Any] = {"backend": job["backend"], "cases": cases}
    if job["stop_time"] is not None:
        options["stop_time"] = job["stop_time"]
    if job["algorithm"] is not None:
        options["algorithm"] = job["algorithm"]
    if fmu_dir is not None and job["backend"] == "fmu":
        options["fmu_dir"] = Path(fmu_dir)
    try:
        results = robocosim.run_scenario(job["scenario"], **options)
        return dict(results.results), None
    except robocosim.SimulationError as error:  # a case stopped early: what ran is in error.result
        got = dict(error.result.results) if getattr(error, "result", None) is not None else {}
        return got, _error_text(error)
    except Exception as error:  # bad input etc.: nothing ran; recorded as such
        return {}, _error_text(error)


def run_job(job: dict[str, Any], root: str, fmu_dir: str | None, masks: list[tuple[str, str]]) -> list[dict[str, Any]]:
    """Run one job's cases and save every one of them (a case that could not run as 'not run')."""
    root_path = Path(root)
    results, error = _run_cases(job, job["cases"], fmu_dir)
    records = {}
    for case in job["cases"]:
        if case in results:
            records[case] = _save_run(root_path, run_id(job, case), results[case], masks)
    for case in job["cases"]:  # after a stop: each remaining case on its own (with what it carries from)
        if case in records:
            continue
        alone, alone_error = _run_cases(job, [case], fmu_dir)
        if case in alone:
            records[case] = _save_run(root_path, run_id(job, case), alone[case], masks)
        else:
            records[case] = _save_not_run(root_path, run_id(job, case), alone_error or error or "not run")
    return [records[c] for c in job["cases"]]


# --------------------------------------------------------------------------- CLI capture

def _robocosim_command() -> list[str]:
    beside = Path(sys.executable).parent / "robocosim"
    if beside.is_file():
        return [str(beside)]
    found = shutil.which("robocosim")
    if found:
        return [found]
    return [sys.executable, "-c", "import sys; from cosim.cli import main; sys.exit(main())"]


def _mask_text(text: str, masks: list[tuple[str, str]]) -> str:
    text = _WALL.sub("<wall> s wall", text)
    text = _TIMESTAMP.sub("<date>", text)
    for old, new in masks:
        if old:
            text = text.replace(old, new)
    return text


def _without_progress(text: str) -> str:
    """Text without tqdm's progress bars (which appear or not with the machine's speed) and
    the blank lines they leave."""
    lines = text.replace("\r", "\n").split("\n")
    kept = [line for line in lines if line.strip() and not _PROGRESS.search(line)]
    return "".join(line + "\n" for line in kept)


def _frame_digest(frame: pd.DataFrame) -> str:
    digest = hashlib.sha256()
    digest.update(_canonical([list(map(str, frame.columns)), [str(t) for t in frame.dtypes],
                              str(frame.index.name), str(frame.index.dtype), len(frame)]).encode())
    digest.update(np.ascontiguousarray(frame.index.to_numpy()).tobytes() if frame.index.dtype.kind in "fiub"
                  else _canonical(list(map(str, frame.index))).encode())
    for column in frame.columns:
        values = frame[column].to_numpy()
        digest.update(np.ascontiguousarray(values).tobytes() if values.dtype.kind in "fiub"
                      else _canonical(list(map(str, values))).encode())
    return digest.hexdigest()


def _describe_file(path: Path, masks: list[tuple[str, str]]) -> dict[str, Any]:
    entry: dict[str, Any] = {"kind": "file", "size": path.stat().st_size}
    if path.suffix == ".json":
        data = json.loads(path.read_text())
        entry["keys"] = list(data) if isinstance(data, dict) else None
        masked = _mask_paths(_json_ready(data), masks)
        if isinstance(masked, dict):
            masked = {k: ("<masked>" if k in VOLATILE else v) for k, v in masked.items()}
        entry["content"] = masked
        del entry["size"]  # wall times and dates change the length
    elif path.suffix == ".parquet":
        frame = pd.read_parquet(path)
        entry["columns"] = list(map(str, frame.columns))
        entry["rows"] = len(frame)
        entry["digest"] = _frame_digest(frame)
        del entry["size"]  # the writer's version is in the file
    elif path.suffix in (".csv", ".txt", ".md", ".html"):
        entry["sha256"] = hashlib.sha256(_mask_text(path.read_text(), masks).encode()).hexdigest()
    else:
        entry["note"] = "name only"  # lock files hold a process id
        del entry["size"]
    return entry


def capture_cli(root: Path) -> dict[str, Any]:
    """Run the CLI once in an empty directory; save what it printed and wrote."""
    work = root / "cli" / "work"
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    masks = [(str(work.resolve()), "<CLI_DIR>"), (str(root.resolve()), "<RECORD_DIR>")]
    command = [*_robocosim_command(), *CLI_ARGS]
    start = time.perf_counter()
    done = subprocess.run(command, cwd=work, capture_output=True, text=True)
    wall = time.perf_counter() - start
    files = {}
    for path in sorted(work.rglob("*")):
        relative = path.relative_to(work).as_posix()
        files[relative] = {"kind": "directory"} if path.is_dir() else _describe_file(path, masks)
    capture = {"command": shlex.join(["robocosim", *CLI_ARGS]), "returncode": done.returncode,
               "stdout": _mask_text(done.stdout, masks), "stderr": _mask_text(_without_progress(done.stderr), masks),
               "files": files, "wall_time_s": wall}
    (root / "cli" / "stdout.txt").write_text(capture["stdout"])
    (root / "cli" / "stderr.txt").write_text(capture["stderr"])
    (root / "cli" / "stderr_raw.txt").write_text(done.stderr)  # with progress bars; not compared
    (root / "cli" / "capture.json").write_text(json.dumps(capture, indent=1, allow_nan=True) + "\n")
    return capture


# --------------------------------------------------------------------------- record

def _load_manifest(root: Path) -> dict[str, Any]:
    path = root / "manifest.json"
    if not path.is_file():
        raise SystemExit(f"compare_runs: error: {root} is not a recording (no manifest.json)")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise SystemExit(f"compare_runs: error: {path} is unreadable: {error}") from None
    if manifest.get("format") != FORMAT:
        raise SystemExit(f"compare_runs: error: {path} has format {manifest.get('format')!r}, expected {FORMAT}")
    return manifest


def record(root: Path, parts: list[str], workers: int, fmu_dir: Path | None, argv: list[str],
           only: list[str] | None = None) -> int:
    """Record ``parts`` into ``root`` (see the module docstring); returns the exit code."""
    from tqdm import tqdm

    import robocosim

    root.mkdir(parents=True, exist_ok=True)
    manifest_path = root / "manifest.json"
    manifest = _load_manifest(root) if manifest_path.is_file() else {
        "format": FORMAT, "runs": {}, "parts": {}, "cli": None}
    checkout = str(Path(robocosim.__file__).resolve().parents[1])
    revision = _git(checkout, "rev-parse", "HEAD")
    dirty = bool(_git(checkout, "status", "--porcelain", "--untracked-files=no"))
    for part, info in manifest["parts"].items():
        if info["revision"] != revision or info["dirty"] != dirty:
            print(f"compare_runs: note: part {part} of {root} was recorded at {info['revision'][:12]}"
                  f"{' (dirty)' if info['dirty'] else ''}, now at {revision[:12]}{' (dirty)' if dirty else ''}",
                  file=sys.stderr)
    own_fmu_dir = fmu_dir is None and "fmu" in parts
    fmus = Path(tempfile.mkdtemp(prefix="compare_runs_fmus_")) if own_fmu_dir else fmu_dir
    masks = [(str(fmus.resolve()), "<FMU_DIR>")] if fmus is not None else []
    masks.append((checkout, "<CHECKOUT>"))
    exit_code = 0
    try:
        for part in parts:
            start = time.perf_counter()
            info = {"revision": revision, "dirty": dirty, "checkout": checkout, "versions": _versions(),
                    "command": shlex.join([Path(sys.executable).name, *argv]),
                    "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                    "workers": workers}
            if part == "cli":
                capture = capture_cli(root)
                manifest["cli"] = {"returncode": capture["returncode"], "files": len(capture["files"])}
                print(f"cli: `{capture['command']}` exit {capture['returncode']}, {len(capture['files'])} paths "
                      f"written ({capture['wall_time_s']:.1f} s)")
            else:
                if part == "fmu":  # built once here: workers must not build into one directory at once
                    build_start = time.perf_counter()
                    robocosim.build_fmus(directory=fmus)
                    info["fmu_build_s"] = time.perf_counter() - build_start
                jobs = plan([part], only)
                for job in jobs:  # a part recorded again replaces its runs
                    for case in job["cases"]:
                        shutil.rmtree(_run_dir(root, run_id(job, case)), ignore_errors=True)
                        manifest["runs"].pop(run_id(job, case), None)
                total = sum(len(job["cases"]) for job in jobs)
                records = _execute(jobs, root, fmus, masks, workers, tqdm(total=total, desc=part, unit="run"))
                for rec in records:
                    manifest["runs"][rec["id"]] = {"part": part, **rec}
                statuses = {}
                for rec in records:
                    statuses[rec["status"]] = statuses.get(rec["status"], 0) + 1
                info["runs"] = len(records)
                info["statuses"] = statuses
                print(f"{part}: {len(records)} runs ({', '.join(f'{n} {s}' for s, n in sorted(statuses.items()))})")
            info["wall_time_s"] = time.perf_counter() - start
            manifest["parts"][part] = info
            manifest["runs"] = dict(sorted(manifest["runs"].items()))
            manifest_path.write_text(json.dumps(manifest, indent=1, allow_nan=True) + "\n")
            print(f"{part}: recorded in {info['wall_time_s']:.1f} s into {root}")
    finally:
        if own_fmu_dir and fmus is not None:
            shutil.rmtree(fmus, ignore_errors=True)
    return exit_code


def _execute(jobs: list[dict[str, Any]], root: Path, fmus: Path | None, masks: list[tuple[str, str]],
             workers: int, bar: Any) -> list[dict[str, Any]]:
    records: list[dict[str, Any]] = []
    fmu_dir = str(fmus) if fmus is not None else None
    with bar:
        if workers <= 0:
            for job in jobs:
                got = run_job(job, str(root), fmu_dir, masks)
                records += got
                bar.update(len(got))
            return records
        context = multiprocessing.get_context("spawn")  # fresh interpreters: no state forked from here
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            futures = {pool.submit(run_job, job, str(root), fmu_dir, masks): job for job in jobs}
            for future in concurrent.futures.as_completed(futures):
                job = futures[future]
                try:
                    got = future.result()
                except Exception:  # a worker died: every case of the job is recorded so
                    reason = "worker failed: " + traceback.format_exc().strip().splitlines()[-1]
                    got = [_save_not_run(root, run_id(job, c), reason) for c in job["cases"]]
                records += got
                bar.update(len(got))
    return records


# --------------------------------------------------------------------------- compare

def _compare_frames(a: pd.DataFrame, b: pd.DataFrame, what: str) -> list[str]:
    """Differences between two frames, one line each (empty: bit-identical)."""
    problems = []
    columns_a, columns_b = list(map(str, a.columns)), list(map(str, b.columns))
    if columns_a != columns_b:
        only_a = [c for c in columns_a if c not in columns_b]
        only_b = [c for c in columns_b if c not in columns_a]
        if only_a or only_b:
            problems.append(f"{what}: columns differ (only in A: {only_a[:5]}, only in B: {only_b[:5]})")
        else:
            problems.append(f"{what}: the same columns in another order")
    if a.index.name != b.index.name:
        problems.append(f"{what}: index named {a.index.name!r} vs {b.index.name!r}")
    if len(a) != len(b):
        problems.append(f"{what}: {len(a)} vs {len(b)} rows")
        return problems
    index_a, index_b = a.index.to_numpy(), b.index.to_numpy()
    if index_a.dtype != index_b.dtype or not _equal(index_a, index_b):
        where = _first_unequal(index_a, index_b)
        problems.append(f"{what}: index ({a.index.name}) differs, dtype {index_a.dtype} vs {index_b.dtype}"
                        + (f", first at row {where}: {_plain(index_a[where])!r} vs {_plain(index_b[where])!r}"
                           if where is not None else ""))
    differing = []  # (row, column, max abs difference)
    largest = 0.0
    for column in [c for c in a.columns if c in b.columns]:
        x, y = a[column].to_numpy(), b[column].to_numpy()
        if x.dtype != y.dtype:
            problems.append(f"{what}: column {column!r} dtype {x.dtype} vs {y.dtype}")
        if _equal(x, y):
            continue
        row = _first_unequal(x, y)
        difference = np.nan
        if x.dtype.kind in "fiub" and y.dtype.kind in "fiub":
            with np.errstate(invalid="ignore", over="ignore"):
                gaps = np.abs(x.astype(np.float64) - y.astype(np.float64))
            nan_mismatch = np.isnan(x.astype(np.float64)) != np.isnan(y.astype(np.float64))
            difference = np.inf if nan_mismatch.any() else float(np.nanmax(gaps))
            largest = max(largest, difference)
        differing.append((row if row is not None else 0, str(column), difference))
    if differing:
        row, column, _ = min(differing, key=lambda d: d[0])
        at = _plain(a.index[row]) if row < len(a) else "?"
        x, y = _plain(a[column].to_numpy()[row]), _plain(b[column].to_numpy()[row])
        problems.append(f"{what}: {len(differing)} of {a.shape[1]} columns differ, max |A-B| = {largest:.3g}; "
                        f"first at {a.index.name or 'row'} = {at!r}, column {column!r}: {x!r} vs {y!r}")
    return problems


def _plain(value: Any) -> Any:
    """A numpy scalar as the Python value (its repr is the shortest exact one)."""
    return value.item() if isinstance(value, np.generic) else value


def _unequal(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Where two equally long arrays differ: NaN equals NaN; -0.0 differs from 0.0."""
    if x.dtype.kind == "f" and y.dtype.kind == "f":
        both_nan = np.isnan(x) & np.isnan(y)
        return ~both_nan & ((x != y) | (np.signbit(x) != np.signbit(y)))
    if x.dtype.kind in "iub" and y.dtype.kind in "iub":
        return x != y
    return np.array([type(a) is not type(b) or repr(a) != repr(b) for a, b in zip(x, y)], dtype=bool)


def _equal(x: np.ndarray, y: np.ndarray) -> bool:
    """Bit-identical values (np.array_equal with NaN equal, and the sign of zeros)."""
    if x.shape != y.shape:
        return False
    if x.dtype.kind == "f" and y.dtype.kind == "f" and not np.array_equal(x, y, equal_nan=True):
        return False
    return not _unequal(x, y).any()


def _first_unequal(x: np.ndarray, y: np.ndarray) -> int | None:
    n = min(len(x), len(y))
    where = np.flatnonzero(_unequal(x[:n], y[:n]))
    if len(where):
        return int(where[0])
    return None if len(x) == len(y) else n


def compare_run(root_a: Path, root_b: Path, rid: str) -> list[str]:
    """Every difference between run ``rid`` of two recordings (empty: identical)."""
    dir_a, dir_b = _run_dir(root_a, rid), _run_dir(root_b, rid)
    rec_a = json.loads((dir_a / "run.json").read_text())
    rec_b = json.loads((dir_b / "run.json").read_text())
    problems = []
    if rec_a["status"] != rec_b["status"]:
        problems.append(f"status {rec_a['status']!r} vs {rec_b['status']!r}")
    if _canonical(rec_a["error"]) != _canonical(rec_b["error"]):
        problems.append(f"error {rec_a['error']!r:.120} vs {rec_b['error']!r:.120}")
    found = _first_difference(rec_a["metadata"], rec_b["metadata"], "metadata")
    if found:
        problems.append(f"metadata differs at {found}")
    for name in ("timeseries", "metrics"):
        file_a, file_b = dir_a / f"{name}.parquet", dir_b / f"{name}.parquet"
        if file_a.is_file() != file_b.is_file():
            problems.append(f"{name}: present in {'A' if file_a.is_file() else 'B'} only")
        elif file_a.is_file():
            problems += _compare_frames(pd.read_parquet(file_a), pd.read_parquet(file_b), name)
    return problems


def compare_cli(root_a: Path, root_b: Path) -> list[str]:
    """Differences between the CLI captures of two recordings."""
    path_a, path_b = root_a / "cli" / "capture.json", root_b / "cli" / "capture.json"
    if not path_a.is_file() or not path_b.is_file():
        return [] if not path_a.is_file() and not path_b.is_file() else [
            f"CLI captured in {'A' if path_a.is_file() else 'B'} only"]
    a, b = json.loads(path_a.read_text()), json.loads(path_b.read_text())
    problems = []
    if a["command"] != b["command"]:
        problems.append(f"command {a['command']!r} vs {b['command']!r}")
    if a["returncode"] != b["returncode"]:
        problems.append(f"exit code {a['returncode']} vs {b['returncode']}")
    for stream in ("stdout", "stderr"):
        if a[stream] != b[stream]:
            lines_a, lines_b = a[stream].splitlines(), b[stream].splitlines()
            first = next((i for i, (x, y) in enumerate(zip(lines_a, lines_b)) if x != y), min(len(lines_a), len(lines_b)))
            problems.append(f"{stream} differs from line {first + 1}: "
                            f"{(lines_a[first] if first < len(lines_a) else '<end>')!r:.100} vs "
                            f"{(lines_b[first] if first < len(lines_b) else '<end>')!r:.100}")
    names_a, names_b = list(a["files"]), list(b["files"])
    if names_a != names_b:
        problems.append(f"files written differ: only in A {[n for n in names_a if n not in b['files']]}, "
                        f"only in B {[n for n in names_b if n not in a['files']]}")
    for name in [n for n in names_a if n in b["files"]]:
        entry_a, entry_b = a["files"][name], b["files"][name]
        if entry_a.get("keys") != entry_b.get("keys"):
            problems.append(f"{name}: keys differ: {entry_a.get('keys')} vs {entry_b.get('keys')}")
            continue
        found = _first_difference(entry_a, entry_b, name)
        if found:
            problems.append(f"{name} differs at {found}")
    return problems


def compare(root_a: Path, root_b: Path, show: int = 20) -> int:
    """Compare two recordings, print the summary; 0 if identical, 1 if anything differs."""
    from tqdm import tqdm

    manifest_a, manifest_b = _load_manifest(root_a), _load_manifest(root_b)
    for label, root, manifest in (("A", root_a, manifest_a), ("B", root_b, manifest_b)):
        parts = ", ".join(f"{p} @ {i['revision'][:12]}{' (dirty)' if i['dirty'] else ''}"
                          for p, i in manifest["parts"].items())
        print(f"{label}: {root}  ({parts})")
    for part in [p for p in manifest_a["parts"] if p in manifest_b["parts"]]:
        versions_a = manifest_a["parts"][part].get("versions", {})
        versions_b = manifest_b["parts"][part].get("versions", {})
        changed = [f"{k} {versions_a.get(k)} vs {versions_b.get(k)}" for k in dict.fromkeys([*versions_a, *versions_b])
                   if versions_a.get(k) != versions_b.get(k)]
        if changed:  # a difference may come from a package, not from the change under test
            print(f"note: {part} recorded with other versions: {'; '.join(changed)}")
    runs_a, runs_b = manifest_a["runs"], manifest_b["runs"]
    only_a = [r for r in runs_a if r not in runs_b]
    only_b = [r for r in runs_b if r not in runs_a]
    common = [r for r in runs_a if r in runs_b]
    differing: dict[str, list[str]] = {}
    for rid in tqdm(common, desc="comparing", unit="run", leave=False):
        problems = compare_run(root_a, root_b, rid)
        if problems:
            differing[rid] = problems
    cli = compare_cli(root_a, root_b)

    rows = []
    for part in PARTS[:2]:
        ids = [r for r in common if runs_a[r]["part"] == part]
        missing = [r for r in only_a + only_b if (runs_a.get(r) or runs_b.get(r))["part"] == part]
        if ids or missing:
            bad = sum(r in differing for r in ids)
            rows.append((part, len(ids), len(ids) - bad, bad, len(missing)))
    total = (sum(r[1] for r in rows), sum(r[2] for r in rows), sum(r[3] for r in rows), sum(r[4] for r in rows))
    print()
    print(f"{'part':<8} {'compared':>9} {'identical':>10} {'differing':>10} {'in one only':>12}")
    for part, compared, same, bad, missing in rows:
        print(f"{part:<8} {compared:>9} {same:>10} {bad:>10} {missing:>12}")
    print(f"{'total':<8} {total[0]:>9} {total[1]:>10} {total[2]:>10} {total[3]:>12}")
    has_cli = (root_a / "cli" / "capture.json").is_file() or (root_b / "cli" / "capture.json").is_file()
    print(f"{'cli':<8} {'identical' if not cli else f'{len(cli)} difference(s)'}" if has_cli else "cli      not captured")

    if only_a or only_b:
        print(f"\nruns in one recording only: {len(only_a)} in A only, {len(only_b)} in B only")
        for rid in (only_a + only_b)[:show]:
            print(f"  {rid}  (only in {'A' if rid in runs_a else 'B'})")
    if differing:
        print(f"\ndiffering runs ({len(differing)}; the first {min(show, len(differing))}):")
        for rid, problems in list(differing.items())[:show]:
            print(f"  {rid}")
            for problem in problems:
                print(f"      {problem}")
    if cli:
        print("\nCLI differences:")
        for problem in cli:
            print(f"  {problem}")
    same = not (differing or only_a or only_b or cli) and total[0] > 0
    print("\nbehaviour " + ("unchanged: every run bit-identical" if same else "CHANGED (or nothing compared)"))
    return 0 if same else 1


# --------------------------------------------------------------------------- main

def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="compare_runs.py", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("record", help="run the scenarios and save every run into DIR")
    p.add_argument("dir", type=Path)
    p.add_argument("--quick", action="store_true", help="leave out the FMU part (native runs and the CLI only)")
    p.add_argument("--part", action="append", choices=PARTS,
                   help="record only this part (repeatable; added to what DIR holds)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2; 0: in this process)")
    p.add_argument("--fmu-dir", type=Path, help="FMU directory (default: a temporary one, built afresh)")
    p.add_argument("--scenario", action="append", help="only this scenario's runs (repeatable; to look into a "
                   "difference: a recording of a few scenarios compares as 'in one only' against a whole one)")
    p = sub.add_parser("compare", help="compare two recordings run by run (exit 1 if anything differs)")
    p.add_argument("dir_a", type=Path)
    p.add_argument("dir_b", type=Path)
    p.add_argument("--show", type=int, default=20, help="differing runs to describe (default 20)")
    args = parser.parse_args(argv)
    if args.command == "record":
        parts = args.part or [p for p in PARTS if not (args.quick and p == "fmu")]
        return record(args.dir, list(dict.fromkeys(parts)), args.workers, args.fmu_dir, [sys.argv[0], *argv],
                      args.scenario)
    return compare(args.dir_a, args.dir_b, args.show)


if __name__ == "__main__":
    sys.exit(main())
