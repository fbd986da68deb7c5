"""Results on disk and in memory (cosim/io/results.py)."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cosim.core.errors import ResultError
from cosim.io.results import Result, ResultSet, load_result


def test_a_result_without_a_status_is_refused(tmp_path):
    """load-unknown-status. result.json must say completed, failed or interrupted."""
    frame = pd.DataFrame({"plant.q[1]": [0.0, 1.0]}, index=pd.Index([0.0, 0.1], name="time"))
    metrics = pd.DataFrame({"unit": ["m"]}, index=pd.Index(["q"], name="signal"))
    directory = Result(frame, metrics, {"status": "completed"}).save(tmp_path / "case")
    assert load_result(directory).status == "completed"
    text = (directory / "result.json").read_text()
    (directory / "result.json").write_text(text.replace('"status": "completed",', ""))
    with pytest.raises(ResultError, match="unknown status None"):
        load_result(directory)


def _hand_made(status: str = "completed") -> Result:
    """Two tracked joints over t = 0..1 s (11 samples): RMS errors 0.5 deg and 2 mm."""
    time = pd.Index(np.linspace(0.0, 1.0, 11), name="time")
    timeseries = pd.DataFrame({f"plant.q[{i}]": np.zeros(11) for i in range(1, 9)}, index=time)
    metrics = pd.DataFrame({"unit": ["deg", "mm"], "rms_error": [0.5, 2.0], "max_abs_error": [1.0, 3.0]},
                           index=pd.Index(["joint 1", "joint 2"], name="signal"))
    return Result(timeseries=timeseries, metrics=metrics,
                  metadata={"scenario": "hand", "case": "a", "status": status})


def test_the_repr_of_a_result_and_a_result_set_is_a_summary_not_the_data():
    """Issue 23: a user who types the variable's name sees scenario, cases, status, signals and
    the headline metric (RMS error) per case, in a few lines, not 10 000 characters of data."""
    result = _hand_made()
    assert repr(result) == str(result) == (
        "Result hand/a: completed, t 0..1 s (11 samples, 8 signals); rms_error joint 1 0.5 deg, joint 2 2 mm\n"
        "  signals: plant.q[1], plant.q[2], plant.q[3], plant.q[4], plant.q[5], plant.q[6], ... (8 in all)")
    results = ResultSet(scenario="hand", results={"a": result, "b": _hand_made("interrupted")})
    assert repr(results).splitlines() == [
        "ResultSet hand: 2 cases, interrupted",
        "  a: completed, t 0..1 s (11 samples, 8 signals); rms_error joint 1 0.5 deg, joint 2 2 mm",
        "  b: interrupted, t 0..1 s (11 samples, 8 signals); rms_error joint 1 0.5 deg, joint 2 2 mm"]
    assert str(results) == repr(results)
    page = results._repr_html_()
    assert page.count("<table") == 2 and "<h4>b (interrupted)</h4>" in page and "0.5" in page
    assert result._repr_html_().count("<table") == 1
    empty = Result(timeseries=pd.DataFrame(), metrics=pd.DataFrame(), metadata={"status": "failed"})
    assert repr(empty) == "Result unnamed: failed, no samples (0 samples, 0 signals); no metrics\n  signals: none"
