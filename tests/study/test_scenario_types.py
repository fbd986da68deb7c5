"""Metrics take numbers: tracking an Integer signal gives its figures; a Boolean or String
signal is a one-line error before running (our C ticker, FMI 2.0 co-simulation)."""
import numpy as np
import pytest
from helpers.c_fmus import c_fmu

import robocosim
from cosim.cli import main


def scenario(tmp_path, signal, reference="tick.level"):
    path = tmp_path / "track.toml"
    path.write_text(f'[experiment]\nstep = 0.05\nstop_time = 1.0\n[components.tick]\nfmu = "{c_fmu("ticker", 2)}"\n'
                    f'[[tracking]]\nsignal = "{signal}"\nreference = "{reference}"\n')
    return path


def test_an_integer_signal_has_metrics(tmp_path):
    result = robocosim.run(scenario(tmp_path, "tick.count"), out=tmp_path / "out")["run"]
    t = result.timeseries.index.to_numpy()
    error = t - np.floor(t / 0.1 + 1e-9)  # reference level = t minus the count
    assert result.metrics.loc["tick.count", "max_abs_error"] == pytest.approx(np.max(np.abs(error)), abs=1e-12)


@pytest.mark.parametrize("signal, reference, message", [
    ("tick.odd", "tick.level", "signal 'tick.odd' is a Boolean output; metrics apply to numeric signals"),
    ("tick.label", "tick.level", "signal 'tick.label' is a String output; metrics apply to numeric signals"),
    ("tick.count", "tick.odd", "reference 'tick.odd' is a Boolean output"),
])
def test_a_metric_of_a_boolean_or_string_signal_is_one_line_before_running(tmp_path, capsys, signal, reference,
                                                                           message):
    code = main(["run", str(scenario(tmp_path, signal, reference)), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and err.count("\n") == 0
    assert not (tmp_path / "out").exists()
