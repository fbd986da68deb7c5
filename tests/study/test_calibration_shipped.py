"""The shipped calibrations ([calibrations.NAME] of the scenarios): each plans, and runs in a short form.

The short form (the table's ``ci_budget`` evaluations, every run stopped early, native backend,
in this process) checks the machinery -- the unknowns resolve in every fitted and held-out
case, the runs happen, the files are written -- not the fit; the full runs are recorded in
cosim/scenarios/calibrations/ (docs/calibration.md says how they were made).
"""
from __future__ import annotations

import json

import pytest

from cosim.study.calibration import calibrate, file_calibrations, plan
from cosim.study.scenario import scenario_names

SHIPPED = [(scenario, name) for scenario in scenario_names() for name in file_calibrations(scenario)]
#: a tenth of a second of every run (seed 003's 0.1 ms steps: 1000 of them)
SHORT = 0.1


def test_the_papers_ship_calibrations():
    assert {("seed001_continuum", "noise_level"), ("seed001_continuum", "plant_springs_dampers_masses"),
            ("seed003_table5_1", "flc_scales")} <= set(SHIPPED)


@pytest.mark.parametrize("scenario, name", SHIPPED)
def test_a_shipped_calibration_plans(scenario, name):
    checked = plan(scenario, name)
    spec = checked.spec
    assert checked.start == tuple(1.0 for _ in spec.parameters)  # factors on the reasoned values: 1 is ours
    assert all(p.low < 1.0 <= p.high for p in spec.parameters)  # the start is inside
    assert checked.held_out, "a shipped calibration must hold something out"
    assert spec.budget > spec.popsize * len(spec.parameters)


@pytest.mark.parametrize("scenario, name", SHIPPED)
def test_a_shipped_calibration_runs_in_short(scenario, name, tmp_path):
    out = tmp_path / "cal"
    found = calibrate(scenario, name, ci=True, stop_time=SHORT, workers=0, backend="native", out=out)
    summary = json.loads((out / "calibration.json").read_text())
    _, table = file_calibrations(scenario)[name]
    assert summary["budget"] == table.ci_budget == summary["evaluations"]
    assert len(summary["losses"]) == table.ci_budget + 1
    held = found.figures[found.figures["role"] == "held-out"]
    assert sorted(set(held["scenario"] + ":" + held["case"])) == sorted(
        (v if ":" in v else f"{scenario}:{v}") for v in table.held_out)
    for column in ("ours_before", "ours_after"):  # every held-out case ran (a short run may miss a rise)
        assert held.groupby("case")[column].apply(lambda values: values.notna().any()).all()
    assert set(found.values) == set(table.parameters)
