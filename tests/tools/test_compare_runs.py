"""tools/compare_runs.py judges correctly: identical recordings pass, any changed bit fails.

No simulation runs here: recordings are written by the tool's own saving function from
hand-made results, so that each kind of difference (one ulp, the sign of a zero, NaN
against a number, a dtype, a column, a status, a missing run, the CLI's output) is
planted exactly once and must be found.
"""
from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("compare_runs", ROOT / "tools" / "compare_runs.py")
compare_runs = importlib.util.module_from_spec(_spec)
sys.modules["compare_runs"] = compare_runs
_spec.loader.exec_module(compare_runs)


def _frame(rows: int = 5) -> pd.DataFrame:
    time = pd.Index(np.arange(rows) * 0.1, name="time")
    return pd.DataFrame({"plant.q[1]": np.sin(time.to_numpy()), "plant.q[2]": np.cos(time.to_numpy()),
                         "ctl.u[1]": np.r_[np.nan, np.ones(rows - 1)]}, index=time)


def _metrics() -> pd.DataFrame:
    return pd.DataFrame({"unit": ["rad"], "max_abs_error": [0.25], "rise_time_s": [np.nan]},
                        index=pd.Index(["joint 1"], name="signal"))


def _result(status: str = "completed", frame: pd.DataFrame | None = None) -> SimpleNamespace:
    metadata = {"scenario": "s", "case": "c", "status": status, "error": None, "step": 0.1,
                "wall_time_s": 0.5, "created": "2026-01-01T00:00:00+00:00", "versions": {"numpy": "x"}}
    return SimpleNamespace(timeseries=_frame() if frame is None else frame, metrics=_metrics(), metadata=metadata)


def _recording(root: Path, runs: dict[str, SimpleNamespace]) -> Path:
    manifest = {"format": compare_runs.FORMAT, "runs": {}, "cli": None,
                "parts": {"native": {"revision": "0" * 40, "dirty": False}}}
    for rid, result in runs.items():
        manifest["runs"][rid] = {"part": "native", **compare_runs._save_run(root, rid, result, [])}
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


@pytest.fixture
def pair(tmp_path):
    runs = {"native/jacobi/s/c1": _result(), "native/jacobi/s/c2": _result()}
    a = _recording(tmp_path / "a", runs)
    b = tmp_path / "b"
    shutil.copytree(a, b)
    return a, b


def _rewrite(b: Path, rid: str, change) -> None:
    path = b / "runs" / rid / "timeseries.parquet"
    frame = pd.read_parquet(path)
    change(frame)
    frame.to_parquet(path)


def test_a_copy_compares_identical_and_exits_0(pair, capsys):
    assert compare_runs.compare(*pair) == 0
    out = capsys.readouterr().out
    assert "behaviour unchanged" in out
    assert "native           2          2          0            0" in out


def test_one_ulp_in_one_value_is_found_with_its_column_time_and_size(pair, capsys):
    a, b = pair
    before = _frame()["plant.q[2]"].iloc[3]

    def nudge(frame):
        frame.iloc[3, 1] = np.nextafter(before, np.inf)

    _rewrite(b, "native/jacobi/s/c2", nudge)
    assert compare_runs.compare(a, b) == 1
    out = capsys.readouterr().out
    assert "native           2          1          1            0" in out
    assert "native/jacobi/s/c2" in out and "native/jacobi/s/c1\n" not in out
    assert "1 of 3 columns differ" in out
    assert f"max |A-B| = {np.spacing(before):.3g}" in out
    assert "time = 0.30000000000000004, column 'plant.q[2]'" in out


@pytest.mark.parametrize("change, expected", [
    (lambda f: f.__setitem__("plant.q[1]", np.where(f.index == 0, -0.0, f["plant.q[1]"])), "column 'plant.q[1]'"),
    (lambda f: f.__setitem__("ctl.u[1]", f["ctl.u[1]"].fillna(1.0)), "column 'ctl.u[1]'"),
    (lambda f: f.__setitem__("plant.q[1]", f["plant.q[1]"].astype(np.float32)), "dtype float64 vs float32"),
    (lambda f: f.pop("ctl.u[1]"), "only in A: ['ctl.u[1]']"),
])
def test_a_signed_zero_nan_dtype_or_column_difference_is_found(pair, capsys, change, expected):
    a, b = pair
    _rewrite(b, "native/jacobi/s/c1", change)
    assert compare_runs.compare(a, b) == 1
    assert expected in capsys.readouterr().out


def test_the_same_values_with_nan_in_the_same_places_are_identical():
    frame = _frame()
    assert np.isnan(frame["ctl.u[1]"].iloc[0])
    assert compare_runs._compare_frames(frame, frame.copy(), "timeseries") == []


def test_another_status_a_missing_run_or_other_metrics_each_fail(tmp_path, capsys):
    a = _recording(tmp_path / "a", {"native/jacobi/s/c1": _result(), "native/jacobi/s/c2": _result()})
    b = _recording(tmp_path / "b", {"native/jacobi/s/c1": _result(status="failed")})
    assert compare_runs.compare(a, b) == 1
    out = capsys.readouterr().out
    assert "status 'completed' vs 'failed'" in out
    assert "native/jacobi/s/c2  (only in A)" in out
    c = tmp_path / "c"
    shutil.copytree(a, c)
    metrics = _metrics()
    metrics.loc["joint 1", "max_abs_error"] = 0.5
    metrics.to_parquet(c / "runs" / "native/jacobi/s/c1" / "metrics.parquet")
    assert compare_runs.compare(a, c) == 1
    assert "metrics: 1 of 3 columns differ" in capsys.readouterr().out


def test_wall_time_and_date_are_not_compared(tmp_path):
    slow = _result()
    slow.metadata.update(wall_time_s=9.0, created="2027-01-01T00:00:00+00:00")
    a = _recording(tmp_path / "a", {"native/jacobi/s/c1": _result()})
    b = _recording(tmp_path / "b", {"native/jacobi/s/c1": slow})
    assert compare_runs.compare(a, b) == 0


def test_cli_output_and_files_are_compared(pair, capsys):
    a, b = pair
    capture = {"command": "robocosim run x", "returncode": 0, "stdout": "[sim1] (<wall> s wall)\nmax 1.5\n",
               "stderr": "", "files": {"results/x/result.json": {"kind": "file", "keys": ["a", "b"]}}}
    for root in (a, b):
        (root / "cli").mkdir()
        (root / "cli" / "capture.json").write_text(json.dumps(capture))
    assert compare_runs.compare(a, b) == 0
    changed = dict(capture, stdout="[sim1] (<wall> s wall)\nmax 1.6\n",
                   files={"results/x/result.json": {"kind": "file", "keys": ["a", "c"]}})
    (b / "cli" / "capture.json").write_text(json.dumps(changed))
    assert compare_runs.compare(a, b) == 1
    out = capsys.readouterr().out
    assert "stdout differs from line 2: 'max 1.5' vs 'max 1.6'" in out
    assert "keys differ: ['a', 'b'] vs ['a', 'c']" in out


def test_wall_times_in_cli_output_are_masked():
    text = "[sim1] title  (0.1 s wall, native)\n[sim2] (12.25 s wall, fmu)\n"
    assert compare_runs._mask_text(text, []) == "[sim1] title  (<wall> s wall, native)\n[sim2] (<wall> s wall, fmu)\n"


def test_cases_that_carry_run_in_one_group_with_their_source():
    case = lambda carry=None: SimpleNamespace(carry_from=carry)  # noqa: E731
    scenario = SimpleNamespace(cases={"a1": case(), "b": case(), "a2": case("a1"), "a3": case("a2"), "c": case()})
    assert compare_runs._cases_in_chains(scenario) == [["a1", "a2", "a3"], ["b"], ["c"]]


def test_a_directory_that_is_not_a_recording_is_one_line(tmp_path):
    with pytest.raises(SystemExit, match="is not a recording"):
        compare_runs.compare(tmp_path, tmp_path)


def test_progress_bars_in_cli_stderr_are_left_out_and_the_rest_kept():
    bar = "simulating:  90%|\u2588\u2588\u2588\u2588\u2588\u2588\u2588\u2588\u2588 | 4525/5000 [00:02<00:00, 2261.65step/s]"
    slow = f"running s / sim1 ...\n\n{bar}\r{' ' * 60}\rrunning s / sim2 ...\nrobocosim: warning: w\n"
    fast = "running s / sim1 ...\nrunning s / sim2 ...\nrobocosim: warning: w\n"
    assert compare_runs._without_progress(slow) == compare_runs._without_progress(fast) == fast
