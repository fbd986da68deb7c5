"""The calibration loss on the paper figures as the scenarios store them, one test per kind."""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from cosim.core.errors import ConfigurationError
from cosim.study.calibration.loss import (
    LOG_FLOOR,
    MISSING_RESIDUAL,
    case_terms,
    loss_of,
    loss_table,
    residual,
    table_scales,
    term_value,
)

SCENARIOS = Path(__file__).resolve().parents[2] / "cosim" / "scenarios"


def stored(name: str) -> dict:
    """The scenario file as parsed TOML (the figures exactly as stored)."""
    return tomllib.loads((SCENARIOS / f"{name}.toml").read_text())


def papers(data: dict) -> dict[str, dict]:
    return {case: table.get("paper", {}) for case, table in data["cases"].items()}


JOINTS = ("joint 1", "joint 2", "joint 3")
CONTINUUM = ("s1", "s2", "s3", "th1", "th2", "th3")


def one(terms, signal, metric):
    (term,) = [t for t in terms if t.signal == signal and t.metric == metric]
    return term


def test_positive_figure_is_a_floored_log_ratio():
    data = stored("seed003_table5_1")
    terms = case_terms("r02", papers(data)["r02"], JOINTS, table_scales(papers(data).values()))
    sigma = one(terms, "joint 2", "rms_error")  # 2.22 deg in the thesis
    assert sigma.figure.value == 2.22 and sigma.logarithmic
    assert residual(sigma, 2.22) == 0.0
    floor = LOG_FLOOR * 2.22
    assert residual(sigma, 4.44) == pytest.approx(math.log((4.44 + floor) / (2.22 + floor)), rel=1e-15)
    # a factor of two either way costs about the same (a ratio, not a difference)
    assert residual(sigma, 4.44) == pytest.approx(-residual(sigma, 1.11), rel=0.02)
    assert residual(sigma, 4.44) == pytest.approx(math.log(2), rel=0.01)


def test_a_near_zero_positive_figure_does_not_blow_up():
    data = stored("seed001_continuum")
    terms = case_terms("bsc", papers(data)["bsc"], CONTINUUM, table_scales(papers(data).values()))
    overshoot = one(terms, "*", "overshoot_pct")  # 1.6 % in the paper; ours 4e-6 % (exact model)
    numerical_zero = residual(overshoot, 4e-6)
    assert numerical_zero == pytest.approx(math.log((4e-6 + 0.016) / (1.6 + 0.016)), rel=1e-12)
    assert -4.7 < numerical_zero < -4.5
    assert residual(overshoot, 0.0) == pytest.approx(math.log(0.01 / 1.01))
    assert residual(overshoot, -1e-9) == residual(overshoot, 0.0)  # below zero counts as zero
    assert residual(overshoot, 0.0) < numerical_zero < residual(overshoot, 0.1) < 0  # still monotone


def test_signed_figure_is_a_difference_scaled_by_the_tables_magnitude():
    data = stored("seed003_table5_1")
    scales = table_scales(papers(data).values())
    thesis_m = [1.03, 3.60, 0.22, 0.83, 1.88, 0.07, 0.51, 1.17, 0.06, 0.25, 1.35, 0.27]
    assert scales["mean_error"] == pytest.approx(sum(thesis_m) / len(thesis_m), rel=1e-12)
    terms = case_terms("r02", papers(data)["r02"], JOINTS, scales)
    m3 = one(terms, "joint 3", "mean_error")  # 0.07 deg: a log ratio or a relative error would blow up
    assert not m3.logarithmic
    assert residual(m3, 0.07) == 0.0
    assert residual(m3, 0.17) == pytest.approx(0.10 / scales["mean_error"], rel=1e-12)
    assert residual(m3, -0.03) == pytest.approx(-0.10 / scales["mean_error"], rel=1e-12)


def test_about_figures_are_values():
    data = stored("seed000_continuum")
    scales = table_scales(papers(data).values())
    terms = case_terms("bsc", papers(data)["bsc"], CONTINUUM, scales)
    ess = one(terms, "s1", "steady_state_error")  # "~1.5" (mm)
    assert ess.figure.op == "~" and ess.figure.value == 1.5
    assert residual(ess, 1.5) == 0.0
    assert residual(ess, 2.0) == pytest.approx(0.5 / scales["steady_state_error"])
    overshoot = one(terms, "*", "overshoot_pct")  # "~1" (%): a positive value
    assert residual(overshoot, 2.0) == pytest.approx(math.log(2.01 / 1.01))


def test_upper_bound_is_zero_inside_and_the_log_distance_outside():
    data = stored("seed004_scara")
    terms = case_terms("sim1", papers(data)["sim1"], JOINTS, table_scales(papers(data).values()))
    bound = one(terms, "*", "max_abs_error")  # "< 1e-3" over every joint
    assert bound.aggregate == "max" and bound.signals == JOINTS
    assert residual(bound, 5e-4) == 0.0
    assert residual(bound, 1e-3) == pytest.approx(0.0, abs=1e-15)  # continuous at the bound
    assert residual(bound, 4e-3) == pytest.approx(math.log((4e-3 + 1e-5) / (1e-3 + 1e-5)))
    # the worst joint decides: two inside and one outside is outside
    metrics = {"joint 1": {"max_abs_error": 1e-4}, "joint 2": {"max_abs_error": 4e-3},
               "joint 3": {"max_abs_error": 2e-4}}
    assert term_value(bound, metrics) == 4e-3


def test_lower_bound_is_zero_inside_and_the_distance_below_outside():
    data = stored("seed004_scara")
    terms = case_terms("sim2", papers(data)["sim2"], JOINTS, table_scales(papers(data).values()))
    bound = one(terms, "joint 2", "max_abs_error")  # "> 0.03"
    assert residual(bound, 0.05) == 0.0
    assert residual(bound, 0.01) == pytest.approx(math.log((0.01 + 3e-4) / (0.03 + 3e-4)))
    assert residual(bound, 0.01) < 0


def test_bound_on_a_signed_figure_is_scaled_by_the_table():
    paper = {"joint 1": {"steady_state_error": "< 0.5", "mean_error": 2.0}}
    scales = table_scales([paper])
    assert scales == {"steady_state_error": 0.5, "mean_error": 2.0}
    (bound,) = [t for t in case_terms("c", paper, ["joint 1"], scales) if t.metric == "steady_state_error"]
    assert residual(bound, -3.0) == 0.0
    assert residual(bound, 1.5) == pytest.approx((1.5 - 0.5) / 0.5)


def test_a_zero_paper_figure_of_a_positive_metric_is_a_scaled_difference():
    paper = {"a": {"overshoot_pct": 0.0}, "b": {"overshoot_pct": 4.0}}
    (zero,) = [t for t in case_terms("c", paper, ["a", "b"], table_scales([paper])) if t.signal == "a"]
    assert not zero.logarithmic and zero.scale == 4.0  # zeros left out of the magnitude
    assert residual(zero, 1.0) == pytest.approx(0.25)


def test_star_aggregates_by_metric_and_each_counts_once():
    data = stored("seed001_continuum")
    paper = papers(data)["bsc_noise"]  # "*" = { overshoot_pct = 3.0, rise_time_s = 0.49 }
    scales = table_scales(papers(data).values())
    terms = case_terms("bsc_noise", paper, CONTINUUM, scales)
    assert {t.metric: t.aggregate for t in terms} == {"overshoot_pct": "max", "rise_time_s": "mean"}
    metrics = {label: {"overshoot_pct": float(i), "rise_time_s": 0.4 + 0.02 * i} for i, label in enumerate(CONTINUUM)}
    assert term_value(one(terms, "*", "overshoot_pct"), metrics) == 5.0
    assert term_value(one(terms, "*", "rise_time_s"), metrics) == pytest.approx(0.45)
    each = case_terms("bsc_noise", paper, CONTINUUM, scales, star={"overshoot_pct": "each"})
    split = [t for t in each if t.metric == "overshoot_pct"]
    assert [t.signal for t in split] == list(CONTINUUM)
    assert sum(t.weight for t in split) == pytest.approx(1.0)
    with pytest.raises(ConfigurationError, match="'median' is not one of max, mean, min, each"):
        case_terms("bsc_noise", paper, CONTINUUM, scales, star={"overshoot_pct": "median"})


def test_missing_figure_costs_the_missing_residual():
    data = stored("seed001_continuum")
    terms = case_terms("bsc_noise", papers(data)["bsc_noise"], CONTINUUM, table_scales(papers(data).values()))
    table = loss_table(terms, {})  # the case did not run
    assert list(table["residual"]) == [MISSING_RESIDUAL, MISSING_RESIDUAL]
    assert loss_of(table) == pytest.approx(MISSING_RESIDUAL ** 2)


def test_loss_is_the_weighted_mean_of_squares():
    paper = {"joint 1": {"rms_error": 1.0, "mean_error": 1.0}, "joint 2": {"rms_error": 2.0}}
    scales = table_scales([paper])
    terms = case_terms("c", paper, ["joint 1", "joint 2"], scales, case_weight=2.0,
                       metric_weights={"mean_error": 3.0})
    assert sorted(t.weight for t in terms) == [2.0, 2.0, 6.0]
    metrics = {"c": {"joint 1": {"rms_error": 1.0, "mean_error": 1.5}, "joint 2": {"rms_error": 4.0}}}
    table = loss_table(terms, metrics)
    r_rms2 = math.log((4.0 + 0.02) / (2.0 + 0.02))
    r_mean = 0.5 / 1.0
    expected = (2.0 * 0.0 + 6.0 * r_mean ** 2 + 2.0 * r_rms2 ** 2) / 10.0
    assert loss_of(table) == pytest.approx(expected, rel=1e-12)
    assert list(table["verdict"]) == ["x1", "x1.5", "x2"]


def test_paper_figure_of_an_untracked_signal_is_refused():
    with pytest.raises(ConfigurationError, match="names no tracked signal"):
        case_terms("c", {"joint 9": {"rms_error": 1.0}}, JOINTS, {})
