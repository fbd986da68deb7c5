"""Results on disk and in memory (cosim/io/results.py)."""
from __future__ import annotations

import pandas as pd
import pytest

from cosim.core.errors import ResultError
from cosim.io.results import Result, load_result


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
