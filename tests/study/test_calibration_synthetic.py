"""Calibration with a known answer: a mass-spring-damper whose 'paper' figures are closed form.

Three identical axes ``m q'' + c q' + k q = F`` (m = 1 kg) from rest under a constant force F
(a square pulse of amplitude 0 and offset F), tracked against a unit step reference. The
step response is closed form (underdamped: ``y = F/k (1 - e^{-zeta wn t} (cos wd t +
zeta/sqrt(1-zeta^2) sin wd t))``), so the 'paper' figures of the true stiffness and damping are
known without our simulator: the largest overshoot over the recorded instants, the steady-state
error ``1 - F/k``, the 10-90 % rise time. The scenario ships a wrong k and c; the calibration
must find the true ones from the fitted case's figures and predict the held-out case's.
"""
from __future__ import annotations

import json
import math
import signal
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.core.errors import RunInterrupted
from cosim.study.calibration import calibrate

TRUE_K, TRUE_C = 400.0, 20.0   # N/m, N.s/m: wn = 20 rad/s, zeta = 0.5
WRONG_K, WRONG_C = 150.0, 6.0  # what the scenario ships (inside the ranges)
STEP, STOP = 0.004, 1.5
FIT_FORCE, CHECK_FORCE = 500.0, 800.0  # N: final positions 1.25 m and 2 m
PARAMETERS = ["plant.k~log[50, 1000]", "plant.c~[1, 40]"]


def closed_form(k: float, c: float, force: float, m: float = 1.0) -> dict[str, float]:
    """The figures of the exact step response, sampled at the communication points."""
    time = np.arange(round(STOP / STEP) + 1) * STEP
    wn = math.sqrt(k / m)
    zeta = c / (2.0 * math.sqrt(k * m))
    wd = wn * math.sqrt(1.0 - zeta ** 2)
    final = force / k
    y = final * (1.0 - np.exp(-zeta * wn * time) * (np.cos(wd * time) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * time)))

    def crossing(level: float) -> float:
        i = int(np.argmax(y >= level))
        return float(time[i - 1] + (level - y[i - 1]) / (y[i] - y[i - 1]) * STEP)

    return {"overshoot_pct": 100.0 * max(0.0, float(y.max()) - 1.0), "steady_state_error": 1.0 - final,
            "rise_time_s": crossing(0.9) - crossing(0.1)}


def write_scenario(path: Path) -> Path:
    fit = closed_form(TRUE_K, TRUE_C, FIT_FORCE)
    check = closed_form(TRUE_K, TRUE_C, CHECK_FORCE)
    path.write_text(f"""
title = "Synthetic calibration: mass-spring-damper axes under a constant force"
[experiment]
step = {STEP}
stop_time = {STOP}
[components.ref]
model = "joint_reference_3"
parameters = {{ profile = "step", q1 = [1.0, 1.0, 1.0] }}
[components.force]
model = "square_pulse_3"
parameters = {{ amplitude = [0.0, 0.0, 0.0], offset = [{FIT_FORCE}, {FIT_FORCE}, {FIT_FORCE}] }}
[components.plant]
model = "mass_spring_damper_3"
parameters = {{ m = 1.0, k = {WRONG_K}, c = {WRONG_C}, substeps = 4 }}
[connections]
"force.tau_dist" = "plant.tau_dist"
[[tracking]]
signal = "plant.q[3]"
reference = "ref.q_ref[3]"
[cases.fit]
[cases.fit.paper]
"*" = {{ overshoot_pct = {fit['overshoot_pct']!r}, steady_state_error = {fit['steady_state_error']!r} }}
[cases.check]
components.force.parameters = {{ offset = [{CHECK_FORCE}, {CHECK_FORCE}, {CHECK_FORCE}] }}
[cases.check.paper]
"*" = {{ overshoot_pct = {check['overshoot_pct']!r}, rise_time_s = {check['rise_time_s']!r} }}
[cases.bare]
title = "no paper figure"
[cases.fit_copy]
title = "the fitted case again, other figures"
[cases.fit_copy.paper]
"*" = {{ rise_time_s = 0.1 }}
[calibrations.stiffness_damping]
title = "k and c of the axes from the fitted case"
parameters = {{ "plant.k" = "log[50, 1000]", "plant.c" = "[1, 40]" }}
fit = ["fit"]
validate = ["check"]
budget = 70
ci_budget = 12
seed = 5
popsize = 5
""")
    return path


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_scenario(tmp_path_factory.mktemp("synthetic") / "msd.toml")


@pytest.fixture(scope="module")
def recovered(scenario: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("recovered") / "cal"
    return calibrate(scenario, "stiffness_damping", workers=0, backend="native", out=out, plot=True), out


def test_closed_form_figures_are_what_a_run_at_the_true_values_gives(scenario: Path):
    import robocosim

    result = robocosim.run(scenario, assignments=[f"plant.k={TRUE_K}", f"plant.c={TRUE_C}"], backend="native",
                           out=None)
    for case, force in (("fit", FIT_FORCE), ("check", CHECK_FORCE)):
        metrics = result[case].metrics.iloc[0]
        truth = closed_form(TRUE_K, TRUE_C, force)
        for name, value in truth.items():
            assert metrics[name] == pytest.approx(value, rel=1e-5, abs=1e-9), (case, name)


def test_recovers_stiffness_and_damping_from_a_wrong_start(recovered):
    found, _out = recovered
    assert found.summary["start"] == {"plant.k": WRONG_K, "plant.c": WRONG_C}
    assert found.values["plant.k"] == pytest.approx(TRUE_K, rel=1e-3)
    assert found.values["plant.c"] == pytest.approx(TRUE_C, rel=1e-3)
    assert found.loss < 1e-6 < found.loss_before
    assert found.summary["evaluations"] <= 70


def test_held_out_figures_match_the_true_values(recovered):
    found, _ = recovered
    held = found.figures[found.figures["role"] == "held-out"].set_index("metric")
    truth = closed_form(TRUE_K, TRUE_C, CHECK_FORCE)
    for metric in ("overshoot_pct", "rise_time_s"):
        assert held.at[metric, "ours_after"] == pytest.approx(truth[metric], rel=2e-3)
        assert abs(held.at[metric, "residual_after"]) < abs(held.at[metric, "residual_before"])
    assert found.summary["held_out_change"] == "better"


def test_files_of_a_calibration(recovered):
    found, out = recovered
    summary = json.loads((out / "calibration.json").read_text())
    evaluations = pd.read_parquet(out / "evaluations.parquet")
    assert summary["best"]["values"] == found.values
    assert len(summary["losses"]) == len(evaluations) == summary["evaluations"] + 1  # + the scenario as it is
    assert evaluations["index"].tolist() == list(range(len(evaluations)))
    assert evaluations.loc[evaluations["loss"].idxmin(), "plant.k"] == found.values["plant.k"]
    assert {"fit/max(*)/overshoot_pct", "fit/mean(*)/steady_state_error"} <= set(evaluations.columns)
    assert summary["parameters"][0] == {"target": "plant.k", "low": 50.0, "high": 1000.0, "scale": "log"}
    assert summary["versions"]["scipy"] and summary["command"]
    figures = pd.read_csv(out / "figures.csv")
    assert set(figures["role"]) == {"fitted", "held-out"}
    assert (out / "loss.png").stat().st_size > 1000 and (out / "landscape.png").stat().st_size > 1000
    journal = (out / "journal.jsonl").read_text().splitlines()
    assert json.loads(journal[0])["kind"] == "settings"
    assert sum(json.loads(line)["kind"] == "evaluation" for line in journal) == len(evaluations)


def _searched(frame: pd.DataFrame) -> pd.DataFrame:
    return frame[["index", "key", "phase", "plant.k", "plant.c", "loss"]].reset_index(drop=True)


def test_same_seed_same_evaluations_other_seed_others(scenario: Path, tmp_path: Path):
    options = {"parameters": PARAMETERS, "fit": ["fit"], "budget": 12, "popsize": 3, "workers": 0, "backend": "native"}
    one = calibrate(scenario, seed=11, out=tmp_path / "one", **options)
    two = calibrate(scenario, seed=11, out=tmp_path / "two", **options)
    other = calibrate(scenario, seed=12, out=tmp_path / "other", **options)
    pd.testing.assert_frame_equal(_searched(one.evaluations), _searched(two.evaluations))
    assert not _searched(one.evaluations)["plant.k"].equals(_searched(other.evaluations)["plant.k"])


def test_resume_after_an_interrupt_runs_no_journaled_point_again(scenario: Path, tmp_path: Path, monkeypatch):
    import cosim.study.parallel
    from cosim.study.calibration.journal import Journal

    options = {"parameters": PARAMETERS, "fit": ["fit"], "validate": ["check"], "budget": 14, "popsize": 3,
               "seed": 2, "workers": 0, "backend": "native"}
    whole = calibrate(scenario, out=tmp_path / "whole", **options)

    run_keys: list[str] = []
    execute = cosim.study.parallel.execute

    def recording(task):
        run_keys.append(task.key)
        return execute(task)

    monkeypatch.setattr(cosim.study.parallel, "execute", recording)
    add = Journal.add

    def interrupting(self, record):  # Ctrl-C as the 6th evaluation is journaled
        add(self, record)
        if sum(e.get("kind") == "evaluation" for e in self.entries) == 6:
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(Journal, "add", interrupting)
    with pytest.raises(RunInterrupted, match="interrupted after 6 evaluations"):
        calibrate(scenario, out=tmp_path / "cut", **options)
    monkeypatch.setattr(Journal, "add", add)
    journaled = [json.loads(line) for line in (tmp_path / "cut" / "journal.jsonl").read_text().splitlines()]
    kept = {e["key"] for e in journaled if e["kind"] == "evaluation"}
    assert len(kept) == 6
    run_keys.clear()
    resumed = calibrate(scenario, out=tmp_path / "cut", resume=True, **options)
    ran = {key.partition(":")[0] for key in run_keys if "/" not in key}
    assert ran and not ran & kept
    assert resumed.summary["evaluations_run_here"] == len(whole.evaluations) - 6
    pd.testing.assert_frame_equal(_searched(resumed.evaluations), _searched(whole.evaluations))
    assert resumed.values == whole.values
    pd.testing.assert_frame_equal(resumed.figures, whole.figures)


def test_the_short_form_of_a_table(scenario: Path, tmp_path: Path):
    found = calibrate(scenario, "stiffness_damping", ci=True, workers=0, backend="native", out=tmp_path / "ci")
    assert found.summary["budget"] == 12 and found.summary["evaluations"] <= 12
    assert found.loss <= found.loss_before
