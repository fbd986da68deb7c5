"""Basic FLC of seed 003: rebuilt table 4-1, control surface (against scikit-fuzzy) and the
resetting PI form against its closed-form recurrences."""
from __future__ import annotations

import math

import numpy as np
import pytest
import skfuzzy as fuzz

from controller_models.fuzzy.rules_003 import (
    INFERRED_CELLS,
    LABELS,
    TABLE_4_1,
    TABLE_4_1_AS_PRINTED,
    TABLE_4_1_PRINTED,
    TABLE_5_4,
    initial_rule_base,
    table_4_1,
    table_4_1_as_printed,
)
from controller_models.fuzzy_pid import RevoluteFLC, RevoluteFLCVoltage
from plant_models.base import ParameterError

LEVEL = {label: k - 6 for k, label in enumerate(LABELS)}
RNG = np.random.default_rng(7)


def levels(cells) -> np.ndarray:
    return np.array([[LEVEL[c] for c in row] for row in cells])


def test_rebuilt_table_is_odd_monotone_and_a_function_of_the_deviation():
    t = levels(table_4_1())
    assert np.array_equal(t, -t[::-1, ::-1])  # U(-e, -ec) = -U(e, ec)
    assert np.all(np.diff(t, axis=0) >= 0) and np.all(np.diff(t, axis=1) >= 0)
    s = np.add.outer(np.arange(13) - 6, np.arange(13) - 6)
    assert np.all(t[s == 0] == 0)  # guideline (1)/(2): ZR on the switching line e + ec = 0
    assert np.all(np.sign(t) == np.sign(s))
    for k in range(-12, 13):  # one value per deviation s, except the fine levels at s = +-1
        assert len(set(t[s == k])) == (2 if abs(k) == 1 else 1)


def test_rebuilt_table_differs_from_the_print_only_in_the_listed_cells():
    printed, rebuilt = table_4_1_as_printed(), table_4_1()
    listed = {(LABELS.index(error), LABELS.index(change))
              for change, error, _p, _r, _why in INFERRED_CELLS}
    changed = {(i, j) for i in range(13) for j in range(13) if printed[i][j] != rebuilt[i][j]}
    illegible = {(LABELS.index("NM"), LABELS.index("NZ"))}
    assert changed | illegible == listed
    by_change = dict(TABLE_4_1_PRINTED)
    for change, error, was, now, _why in INFERRED_CELLS:
        assert by_change[change][LABELS.index(error)] == was
        assert rebuilt[LABELS.index(error)][LABELS.index(change)] == now


def test_table_5_4_initial_rule_bases():
    for x in ("ZR", "PZ", "PE"):
        t = levels(initial_rule_base(x))
        s = np.add.outer(np.arange(13) - 6, np.arange(13) - 6)
        assert np.all(t == np.sign(s) * LEVEL[x])
        assert TABLE_5_4[x].count(";") == 12


def skfuzzy_output(table, e: float, ec: float) -> float:
    """Mamdani min/max with centroid, written with scikit-fuzzy's primitives."""
    x = np.linspace(-6.0, 6.0, 1201)
    sets = []
    for k in range(13):
        c = k - 6.0
        sets.append(fuzz.trimf(x, [max(c - 1.0, -6.0), c, min(c + 1.0, 6.0)]))
    mu_e = [fuzz.interp_membership(x, m, float(np.clip(e, -6, 6))) for m in sets]
    mu_ec = [fuzz.interp_membership(x, m, float(np.clip(ec, -6, 6))) for m in sets]
    aggregate = np.zeros_like(x)
    for i in range(13):
        for j in range(13):
            w = min(mu_e[i], mu_ec[j])
            if w > 0.0:
                aggregate = np.fmax(aggregate, np.fmin(w, sets[LABELS.index(table[i][j])]))
    return float(fuzz.defuzz(x, aggregate, "centroid"))


def test_control_surface_agrees_with_scikit_fuzzy():
    flc = RevoluteFLC()
    table = table_4_1()
    for e, ec in RNG.uniform(-7.0, 7.0, (25, 2)):
        ours = float(flc.fuzzy_output(np.array([e]), np.array([ec]))[0])
        assert ours == pytest.approx(skfuzzy_output(table, e, ec), abs=2e-3)


def test_control_surface_is_odd_and_hits_the_rule_centres_at_the_grid_points():
    flc = RevoluteFLC()
    e, ec = RNG.uniform(-7.0, 7.0, (2, 200))
    assert np.allclose(flc.fuzzy_output(e, ec), -flc.fuzzy_output(-e, -ec), atol=1e-12)
    grid_e, grid_ec = np.meshgrid(np.arange(-6.0, 7.0), np.arange(-6.0, 7.0), indexing="ij")
    surface = flc.fuzzy_output(grid_e.ravel(), grid_ec.ravel()).reshape(13, 13)
    centres = levels(table_4_1()).astype(float)
    # a lone rule gives its consequent's centroid: the centre, except for the shoulders
    # NE/PE (half triangles on [-6, -5] and [5, 6]): -6 + 1/3 and 6 - 1/3
    expected = np.where(np.abs(centres) == 6.0, np.sign(centres) * (6.0 - 1.0 / 3.0), centres)
    assert np.allclose(surface, expected, atol=1e-9)


def test_scaling_defaults_are_the_thesis_numbers_in_si_units():
    flc = RevoluteFLC()
    assert flc.p.GE[0] == pytest.approx(12 / 14 * 180 / math.pi)
    assert flc.p.GC[0] == pytest.approx(12 / 100 * 180 / math.pi)
    assert flc.p.GU[0] == pytest.approx(12 / 200)
    # an error of 7 deg at zero error change is level e = 6: table 4-1 says PB (4 levels)
    flc.input["q_ref"][:] = math.radians(7.0)
    flc.evaluate(0.0)
    assert flc.e == pytest.approx(6.0)
    assert flc.output["dU"] == pytest.approx(4.0 / (12 / 200))


def run_flc(r: float, errors: np.ndarray, rates: np.ndarray) -> np.ndarray:
    flc = RevoluteFLC(r=r)
    out = []
    for k, (e, ed) in enumerate(zip(errors, rates)):
        flc.input["q_ref"][:] = e
        flc.input["qd_ref"][:] = ed
        flc.evaluate(k * 1e-3)
        out.append(flc.output["tau"].copy())
        flc.advance(k * 1e-3, 1e-3)
    return np.array(out)


def increments(errors: np.ndarray, rates: np.ndarray) -> np.ndarray:
    flc = RevoluteFLC()
    return np.array([flc.fuzzy_output(flc.p.GE * e, flc.p.GC * ed) / flc.p.GU
                     for e, ed in zip(errors, rates)])


def test_resetting_form_is_pd_at_r0_pi_at_r1_and_geometric_between():
    errors = np.radians(RNG.uniform(-8, 8, (40, 3)))
    rates = np.radians(RNG.uniform(-60, 60, (40, 3)))
    dU = increments(errors, rates)
    assert np.allclose(run_flc(0.0, errors, rates), dU)                  # U(k) = dU(k)
    assert np.allclose(run_flc(1.0, errors, rates), np.cumsum(dU, axis=0))  # U(k) = U(k-1) + dU(k)
    r = 0.2
    k = np.arange(40)[:, None]
    constant = np.radians(np.array([[1.5, -3.0, 6.0]]).repeat(40, axis=0))
    zero = np.zeros_like(constant)
    du = increments(constant[:1], zero[:1])
    assert np.allclose(run_flc(r, constant, zero), du * (1 - r ** (k + 1)) / (1 - r))


def test_voltage_variant_scales_the_torque_law():
    torque, volts = RevoluteFLC(r=0.5), RevoluteFLCVoltage(r=0.5)
    for flc in (torque, volts):
        flc.input["q_ref"][:] = (0.02, -0.05, 0.1)
        flc.input["qd_ref"][:] = (0.3, 0.0, -0.2)
        flc.evaluate(0.0)
    assert np.allclose(volts.output["v"], torque.output["tau"] * 1.0 / (156 * 0.178))


def test_rule_table_parameter_errors():
    with pytest.raises(ParameterError, match="unknown label 'PQ'"):
        RevoluteFLC(rules=TABLE_4_1.replace("PB", "PQ", 1))
    with pytest.raises(ParameterError, match="row 2 has 12 cells"):
        rows = TABLE_4_1.split("; ")
        rows[1] = " ".join(rows[1].split()[:12])
        RevoluteFLC(rules="; ".join(rows))
    with pytest.raises(ParameterError, match="rows"):
        RevoluteFLC(rules="; ".join(TABLE_4_1.split("; ")[:12]))
    with pytest.raises(ParameterError, match="r"):
        RevoluteFLC(r=1.5)
    assert RevoluteFLC(rules=TABLE_4_1_AS_PRINTED).engine.rules.cells == table_4_1_as_printed()
    assert RevoluteFLC(rules=TABLE_5_4["PE"]).engine.rules.cells == initial_rule_base("PE")


def test_rule_bases_by_name():
    from controller_models.fuzzy.rules_003 import TABLE_4_1_AS_PRINTED, TABLE_5_4
    from controller_models.fuzzy_pid import RevoluteFLC
    from controller_models.self_learning import RevoluteSelfLearningFLC

    named = RevoluteFLC(rules="Table 5-4 PE")
    explicit = RevoluteFLC(rules=TABLE_5_4["PE"])
    np.testing.assert_array_equal(named.engine.rule_centres(), explicit.engine.rule_centres())
    printed = RevoluteFLC(rules="table 4-1 as printed")
    np.testing.assert_array_equal(printed.engine.rule_centres(), RevoluteFLC(rules=TABLE_4_1_AS_PRINTED).engine.rule_centres())
    learner = RevoluteSelfLearningFLC(rules="table 5-4 ZR")
    np.testing.assert_array_equal(learner.initial_rules[0], RevoluteFLC(rules=TABLE_5_4["ZR"]).engine.rule_centres())
