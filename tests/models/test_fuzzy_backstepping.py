"""Fuzzy backstepping (001 eqs. 43-47) and 000's rule table 1.

* table 1 as rebuilt equals the printed table and the closed form -(i + j) saturated;
* the PD-like Mamdani system (shared engine) agrees with scikit-fuzzy, implemented here
  from its low-level functions (triangular sets, min/max, centroid);
* FBSC on the continuum robot: stable step with the papers' 0.5 s rise time, and a
  smaller steady-state error and overshoot than BSC under a 1 % model error (001's
  ordering).
"""
from __future__ import annotations

import numpy as np
import pytest
from test_backstepping import HOME, TARGET, closed_loop, nominal_at

from controller_models.backstepping import ContinuumBackstepping
from controller_models.fuzzy.rules_000 import (
    LABELS,
    TABLE_1,
    TABLE_1_PRINTED,
    level_sum_table,
    table_1,
)
from controller_models.fuzzy_backstepping import ContinuumFuzzyBackstepping, pd_like_engine
from plant_models.base import ParameterError

PRINTED_ORDER = ("PB", "PM", "PS", "Z", "NS", "NM", "NB")


def test_table_1_is_the_printed_table_in_the_engine_layout():
    printed = {row: cells for row, cells in TABLE_1_PRINTED}
    for i, e in enumerate(LABELS):
        for j, de in enumerate(LABELS):
            cell = printed[e if e != "ZE" else "Z"][PRINTED_ORDER.index(de if de != "ZE" else "Z")]
            assert TABLE_1[i][j] == (cell if cell != "Z" else "ZE")


def test_table_1_is_the_saturated_negative_level_sum():
    assert TABLE_1 == level_sum_table(-1)
    index = {label: k - 3 for k, label in enumerate(LABELS)}
    for i, row in enumerate(TABLE_1):
        for j, cell in enumerate(row):
            assert index[cell] == max(-3, min(3, -((i - 3) + (j - 3))))
            assert index[TABLE_1[6 - i][6 - j]] == -index[cell]  # odd symmetry


def test_pd_like_engine_agrees_with_scikit_fuzzy():
    skfuzzy = pytest.importorskip("skfuzzy")
    engine = pd_like_engine(table_1())
    y = np.linspace(-1.0, 1.0, 241)
    peaks = np.linspace(-1.0, 1.0, 7)
    width = peaks[1] - peaks[0]

    def sets(x):
        out = []
        for k, c in enumerate(peaks):
            a = c if k == 0 else c - width
            b = c if k == 6 else c + width
            out.append(float(skfuzzy.interp_membership(y, skfuzzy.trimf(y, [a, c, b]), x)))
        return out

    output_sets = [skfuzzy.trimf(y, [c if k == 0 else c - width, c, c if k == 6 else c + width])
                   for k, c in enumerate(peaks)]
    rng = np.random.default_rng(7)
    pairs = np.vstack([rng.uniform(-1, 1, size=(40, 2)), [[0.0, 0.0], [1.0, -1.0], [0.33, 0.5]]])
    for x1, x2 in pairs:
        mu1, mu2 = sets(x1), sets(x2)
        aggregate = np.zeros_like(y)
        for i in range(7):
            for j in range(7):
                strength = min(mu1[i], mu2[j])
                if strength > 0:
                    label = TABLE_1[i][j]
                    aggregate = np.fmax(aggregate, np.fmin(strength, output_sets[LABELS.index(label)]))
        expected = skfuzzy.defuzz(y, aggregate, "centroid")
        assert float(engine.infer(x1, x2)) == pytest.approx(expected, abs=1e-9)


def test_fbsc_step_is_stable_with_the_papers_rise_time():
    run = closed_loop(ContinuumFuzzyBackstepping(), 5e-4, 2.0)
    t, q = run["time"], run["q"]
    step = TARGET - HOME
    normalised = (q - HOME) / step
    rise = np.array([t[np.argmax(normalised[:, i] >= 0.9)] - t[np.argmax(normalised[:, i] >= 0.1)]
                     for i in range(6)])
    assert np.all(np.abs(rise - 0.5) < 0.03), rise  # 001: FBSC rise time 0.5 s
    assert np.all(normalised.max(axis=0) < 1.0 + 1e-3)  # exact model: no overshoot
    np.testing.assert_allclose(q[-1], TARGET, atol=1e-4 * np.abs(step).max())


def test_fbsc_reduces_the_steady_state_error_and_overshoot_of_bsc_under_model_error():
    nominal = nominal_at(0.99)
    h, stop = 5e-4, 3.0
    step = TARGET - HOME
    plain = closed_loop(ContinuumBackstepping(**nominal), h, stop)
    fuzzy = closed_loop(ContinuumFuzzyBackstepping(**nominal), h, stop)
    tail = plain["time"] > stop - 0.5

    def steady(run):
        return np.abs(TARGET - run["q"][tail]).mean(axis=0) / np.abs(step)

    def overshoot(run):
        return np.clip(((run["q"] - TARGET) * np.sign(step)).max(axis=0), 0.0, None) / np.abs(step)

    assert np.all(steady(fuzzy) < 0.5 * steady(plain))
    assert overshoot(fuzzy).max() < overshoot(plain).max()
    assert overshoot(plain).max() > 0.01  # the model error does produce an overshoot


def test_bad_rule_table_is_a_clear_error():
    with pytest.raises(ParameterError, match="unknown label 'PX'"):
        ContinuumFuzzyBackstepping(rules=table_1().replace("NB", "PX", 1))
    with pytest.raises(ParameterError, match="rows, expected 7"):
        ContinuumFuzzyBackstepping(rules="NB PB; PB NB")
