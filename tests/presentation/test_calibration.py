"""The report shows each shipped calibration's recorded run: values, loss curve, figures before/after."""
from __future__ import annotations

import json

import pytest

from cosim.presentation.calibration import recorded_calibrations
from cosim.presentation.report import render, report_context
from cosim.study.calibration import file_calibrations
from cosim.study.calibration.recorded import recorded_path
from cosim.study.runner import run_scenario


@pytest.mark.parametrize("scenario", ["seed001_continuum", "seed003_table5_1"])
def test_every_shipped_calibration_has_its_recorded_run_matching_its_table(scenario):
    for name, (spec, _table) in file_calibrations(scenario).items():
        path = recorded_path(scenario, name)
        assert path.is_file(), f"{path} missing: record the full run (docs/calibration.md)"
        summary = json.loads(path.read_text())
        assert summary["budget"] == spec.budget and summary["seed"] == spec.seed
        assert [p["target"] for p in summary["parameters"]] == [p.target for p in spec.parameters]
        assert summary["fit"] == list(spec.fit)
        assert len(summary["losses"]) == summary["evaluations"] + 1
        assert min(v for v in summary["losses"][1:] if v is not None) == pytest.approx(summary["best"]["loss"])


def test_the_report_shows_the_recorded_calibration():
    results = run_scenario("seed001_continuum", cases=["bsc"], stop_time=0.01, backend="native")
    page = render(report_context([results]))
    summary = json.loads(recorded_path("seed001_continuum", "noise_level").read_text())
    assert 'id="calibration-seed001_continuum-noise_level"' in page
    value = summary["best"]["values"]["dist.power_scale"]
    assert f"<code>dist.power_scale</code> = {value:.4g}" in page
    assert f"held-out figures {summary['held_out_loss']['before']:.4g} &rarr; {summary['held_out_loss']['after']:.4g}" \
        in page
    shown = {c["name"]: c for c in recorded_calibrations("seed001_continuum")}
    figures = shown["noise_level"]["figures"]
    assert {f["role"] for f in figures} == {"fitted", "held-out"}
    assert shown["noise_level"]["curve"].startswith("data:image/png;base64,")


@pytest.mark.parametrize("scenario, case", [("seed003_table5_1", "r00"), ("seed001_continuum", "bsc")])
def test_the_report_shows_every_recorded_calibration_of_a_scenario(scenario, case):
    results = run_scenario(scenario, cases=[case], stop_time=0.01, backend="native")
    page = render(report_context([results]))
    for name in file_calibrations(scenario):
        summary = json.loads(recorded_path(scenario, name).read_text())
        assert f'id="calibration-{scenario}-{name}"' in page
        held = summary["held_out_loss"]
        assert (f"held-out figures {held['before']:.4g} &rarr; {held['after']:.4g} "
                f"(<b>{summary['held_out_change']}</b>)") in page
        for target, value in summary["best"]["values"].items():
            assert f"<code>{target}</code> = {value:.4g}" in page
