"""Self-learning FLC of seed 003 (4.2): rule-base modification, credit assignment, limits and
the rule base's round trip through the String parameter and text output."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controller_models.fuzzy.rules_003 import TABLE_4_1, TABLE_5_4
from controller_models.fuzzy_pid import RevoluteFLC
from controller_models.self_learning import (
    RevoluteSelfLearningFLC,
    format_rule_bases,
    parse_rule_bases,
)
from cosim.core.catalog import get_model
from plant_models.base import ParameterError

RNG = np.random.default_rng(11)
H = 1e-4


def drive(flc, errors: np.ndarray, rates: np.ndarray, start: int = 0) -> np.ndarray:
    """Feed tracking errors (rad) and velocity errors (rad/s); return the torques."""
    out = []
    for k, (e, ed) in enumerate(zip(errors, rates), start=start):
        flc.input["q_ref"][:] = e
        flc.input["qd_ref"][:] = ed
        flc.evaluate(k * H)
        out.append(flc.output["tau"].copy())
        flc.advance(k * H, H)
    return np.array(out)


def random_signals(n: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) * H
    phase = RNG.uniform(0, 2 * math.pi, 3)
    errors = np.radians(5.0) * np.sin(40.0 * t[:, None] + phase)
    rates = np.radians(5.0) * 40.0 * np.cos(40.0 * t[:, None] + phase)
    return errors, rates


def test_without_learning_it_is_the_basic_flc():
    errors, rates = random_signals(400)
    basic = drive(RevoluteFLC(r=0.3), errors, rates)
    for flc in (RevoluteSelfLearningFLC(r=0.3, learn=False), RevoluteSelfLearningFLC(r=0.3, learn_rate=0.0)):
        assert np.allclose(drive(flc, errors, rates), basic, atol=1e-9)
        assert np.array_equal(flc.R, parse_rule_bases(TABLE_4_1))


def test_no_learning_in_the_origin_region_and_learning_outside():
    flc = RevoluteSelfLearningFLC(d=5, window=5)
    small = np.full((200, 3), math.radians(0.5))  # e = 0.43 levels, ec = 0: origin region
    drive(flc, small, np.zeros((200, 3)))
    assert np.array_equal(flc.R, parse_rule_bases(TABLE_4_1))
    flc = RevoluteSelfLearningFLC(d=5, window=5)
    large = np.full((200, 3), math.radians(4.0))  # e = 3.4 levels, standing still: not desired
    drive(flc, large, np.zeros((200, 3)))
    changed = flc.R - parse_rule_bases(TABLE_4_1)
    assert np.all(changed.sum(axis=(1, 2)) > 0.0)  # a steady positive error asks for more torque
    rows, cols = np.nonzero(changed[0])
    assert set(rows) <= {9, 10} and set(cols) == {6}  # only rules around e = 3.4, ec = 0


def test_desired_motion_on_the_switching_line_needs_no_change():
    flc = RevoluteSelfLearningFLC()
    k = flc._k
    e = np.array([3.0, -2.0, 4.5])
    ec = -e  # on the switching line, sliding towards the origin at de/dt = k ec
    delta = flc.motion_deviation(e, ec, -k * ec)
    assert np.allclose(delta, 0.0)
    activation = np.ones((3, 13, 13))
    assert np.all(flc.rule_changes(e, ec, -k * ec, activation) == 0.0)


def test_modification_is_proportional_to_the_delayed_activation():
    flc = RevoluteSelfLearningFLC(learn_rate=0.01, dR_max=1.0)
    e, ec, rate = np.array([4.0, 4.0, -4.0]), np.zeros(3), np.zeros(3)
    activation = RNG.uniform(0.0, 1.0, (3, 13, 13))
    change = flc.rule_changes(e, ec, rate, activation)
    delta = flc.motion_deviation(e, ec, rate)  # = reach * sign(e): standing off the line
    assert np.allclose(delta, [1.0, 1.0, -1.0])
    assert np.allclose(change, 0.01 * np.sign(delta)[:, None, None] * activation)


def test_rule_change_is_limited_to_dr_max_and_the_universe():
    flc = RevoluteSelfLearningFLC(learn_rate=10.0, dR_max=0.05)
    change = flc.rule_changes(np.array([5.0, -5.0, 2.0]), np.zeros(3), np.zeros(3), np.ones((3, 13, 13)))
    assert np.max(np.abs(change)) == pytest.approx(0.05)
    flc = RevoluteSelfLearningFLC(learn_rate=10.0, dR_max=10.0, d=2, window=2)
    drive(flc, np.full((50, 3), math.radians(6.0)), np.zeros((50, 3)))
    assert np.max(np.abs(flc.R)) <= 6.0


def test_credit_goes_to_the_rules_active_d_samples_earlier():
    d = 30
    flc = RevoluteSelfLearningFLC(d=d, window=1, learn_rate=0.01)
    errors = np.zeros((d + 2, 3))
    errors[0] = math.radians(7.0)  # sample 0: rule (PE, ZR) fires alone
    errors[1:] = math.radians(3.5)  # afterwards: (PM, ZR) fires, and the state is off the line
    drive(flc, errors[: d + 1], np.zeros((d + 1, 3)))
    changed = np.argwhere(flc.R[0] != parse_rule_bases(TABLE_4_1)[0])
    assert changed.tolist() == [[12, 6]]  # learned at sample d, credited to sample 0's rule


def test_rule_base_round_trip_through_parameter_and_text_output():
    flc = RevoluteSelfLearningFLC(rules=TABLE_5_4["PE"], d=10, window=5)
    errors, rates = random_signals(600)
    drive(flc, 2.0 * errors, rates)
    text = flc.text("rule_base_out")
    again = RevoluteSelfLearningFLC(rules=text)
    assert np.array_equal(again.R, flc.R)
    assert not np.array_equal(flc.R[0], flc.R[1])  # one rule base per joint
    assert format_rule_bases(parse_rule_bases(text)) == text


def test_get_state_set_state_continues_identically():
    errors, rates = random_signals(500)
    first = RevoluteSelfLearningFLC(d=20, window=10)
    drive(first, errors[:300], rates[:300])
    state = first.get_state()
    expected = drive(first, errors[300:], rates[300:], start=300)
    second = RevoluteSelfLearningFLC(d=20, window=10)
    second.set_state(state)
    assert np.array_equal(drive(second, errors[300:], rates[300:], start=300), expected)
    assert np.array_equal(second.R, first.R)


def test_rule_base_parameter_errors():
    with pytest.raises(ParameterError, match="1 or 3 rule tables"):
        RevoluteSelfLearningFLC(rules=f"{TABLE_4_1} | {TABLE_4_1}")
    with pytest.raises(ParameterError, match=r"\[-6, 6\]"):
        RevoluteSelfLearningFLC(rules=TABLE_4_1.replace("PB", "7.5", 1))
    with pytest.raises(ParameterError, match="row 1, column 1"):
        RevoluteSelfLearningFLC(rules=TABLE_4_1.replace("NE", "XX", 1))
    three = " | ".join([TABLE_4_1, TABLE_5_4["ZR"], TABLE_5_4["PZ"]])
    bases = RevoluteSelfLearningFLC(rules=three).R
    assert np.all(bases[1] == 0.0) and bases[0][0][0] == -6.0


def test_self_learning_credits_a_deviation_beyond_half_the_tolerance_band():
    """sl-tolerance-band. Thesis eq. 4-10: C = 0 if |delta| <= b/2, else sgn(delta).
    At e = 2, ec = 0 (levels) the desired dec/dt is -reach k e; a measured rate that deviates
    by delta = 0.15 (b = 0.2) earns credit 0.15: dR = learn_rate 0.15 W = 0.003 W;
    delta = 0.05 earns nothing."""
    flc = get_model("revolute_self_learning_flc")()
    k = flc.p.GE[0] / flc.p.GC[0]
    e, ec, activation = np.full(3, 2.0), np.zeros(3), np.ones((3, 13, 13))
    for delta, expected in ((0.15, 0.02 * 0.15), (0.05, 0.0)):
        rate = np.full(3, -flc.p.reach * k * 2.0 + delta * k * 2.0)
        change = flc.rule_changes(e, ec, rate, activation)
        np.testing.assert_allclose(change, expected, rtol=1e-12, atol=1e-15)
