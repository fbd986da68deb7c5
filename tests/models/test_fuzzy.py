"""Fuzzy engine against closed forms and against scikit-fuzzy (an independent implementation).

The Mamdani oracle is built from scikit-fuzzy's low-level functions (``trapmf``,
``interp_membership``, ``fmin``/``fmax`` aggregation, ``defuzz(..., 'centroid')``);
``skfuzzy.control`` needs networkx, which is not a project dependency.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import skfuzzy as fuzz

from controller_models.fuzzy import (
    LABELS_7,
    LABELS_13,
    FuzzyBasis,
    Gaussian,
    LinguisticVariable,
    Mamdani,
    Trapezoidal,
    Triangular,
    centroid_weights,
    evenly_spaced,
    format_centres,
    gaussian,
    gaussian_nzp,
    parse_centres,
    parse_rule_table,
    seven_levels,
    thirteen_levels,
    trapezoidal,
    triangular,
)
from controller_models.fuzzy.rules import RuleTable
from plant_models.base import ParameterError

# -- membership functions -------------------------------------------------------------------


def test_gaussian_closed_form():
    # exp(-(x-c)^2/(2 sigma^2)): 1 at the centre, exp(-1/2) one sigma away, 1/2 at the
    # half-width sigma*sqrt(2 ln 2).
    c, sigma = 0.7, 0.3
    assert gaussian(c, c, sigma) == 1.0
    assert gaussian(c + sigma, c, sigma) == pytest.approx(math.exp(-0.5), rel=1e-15)
    assert gaussian(c - sigma * math.sqrt(2 * math.log(2)), c, sigma) == pytest.approx(0.5, rel=1e-14)
    x = np.linspace(-2, 2, 101)
    np.testing.assert_allclose(Gaussian(c, sigma)(x), fuzz.gaussmf(x, c, sigma), rtol=1e-13)


def test_triangular_and_trapezoidal_closed_forms():
    assert triangular(1.0, 1.0, 2.0, 4.0) == 0.0
    assert triangular(1.5, 1.0, 2.0, 4.0) == 0.5
    assert triangular(2.0, 1.0, 2.0, 4.0) == 1.0
    assert triangular(3.5, 1.0, 2.0, 4.0) == 0.25
    assert triangular(4.5, 1.0, 2.0, 4.0) == 0.0
    assert trapezoidal(2.5, 0.0, 1.0, 3.0, 5.0) == 1.0
    assert trapezoidal(4.0, 0.0, 1.0, 3.0, 5.0) == 0.5
    x = np.linspace(-1, 6, 141)
    np.testing.assert_allclose(Triangular(1.0, 2.0, 4.0)(x), fuzz.trimf(x, [1.0, 2.0, 4.0]), atol=1e-15)
    np.testing.assert_allclose(Trapezoidal(0.0, 1.0, 3.0, 5.0)(x), fuzz.trapmf(x, [0.0, 1.0, 3.0, 5.0]),
                               atol=1e-15)


def test_shoulders_jump_at_the_vertical_side():
    left = Triangular(-1.0, -1.0, 0.0)          # a == b
    assert left(-1.0) == 1.0 and left(-1.0 - 1e-9) == 0.0 and left(-0.25) == 0.25
    right = Trapezoidal(0.0, 1.0, 2.0, 2.0)     # c == d
    assert right(2.0) == 1.0 and right(2.0 + 1e-9) == 0.0 and right(0.5) == 0.5


def test_variable_memberships_match_the_membership_functions_and_saturate():
    var = LinguisticVariable("x", (-2.0, 3.0), {
        "A": Triangular(-2.0, -2.0, 0.0), "B": Gaussian(0.5, 0.7),
        "C": Trapezoidal(-1.0, 0.0, 1.0, 3.0), "D": Triangular(1.0, 3.0, 3.0)})
    x = np.linspace(-2.0, 3.0, 57)
    expected = np.stack([mf(x) for mf in var.terms.values()], axis=-1)
    np.testing.assert_allclose(var.memberships(x), expected, atol=1e-15)
    np.testing.assert_array_equal(var.memberships(-50.0), var.memberships(-2.0))
    np.testing.assert_array_equal(var.memberships(7.0), var.memberships(3.0))


@pytest.mark.parametrize("make, labels", [(thirteen_levels, LABELS_13), (seven_levels, LABELS_7)])
def test_evenly_spaced_partitions(make, labels):
    var = make("e")
    assert var.labels == labels
    lo, hi = var.universe
    np.testing.assert_allclose(var.centres, np.linspace(lo, hi, len(labels)))
    x = np.linspace(lo - 1, hi + 1, 333)
    mu = var.memberships(x)
    np.testing.assert_allclose(mu.sum(axis=-1), 1.0, atol=1e-14)  # a partition of unity
    assert mu[0, 0] == 1.0 and mu[-1, -1] == 1.0                     # shoulders beyond the edges
    width = (hi - lo) / (len(labels) - 1)
    assert var.memberships(lo + width / 2)[:2] == pytest.approx([0.5, 0.5])


def test_coverage_gap_is_an_error():
    gappy = LinguisticVariable("x", (0.0, 4.0), {"A": Triangular(0.0, 0.0, 2.0), "B": Triangular(2.0, 4.0, 4.0)})
    assert gappy.uncovered_points() == [2.0]
    with pytest.raises(ParameterError, match="no term covers x = 2"):
        FuzzyBasis([gappy])
    with pytest.raises(ParameterError, match="no term covers"):
        Mamdani(gappy, thirteen_levels("b"), thirteen_levels("u"), [["ZR"] * 13] * 2)


def test_bad_sets_are_errors():
    with pytest.raises(ParameterError, match="sigma must be > 0"):
        Gaussian(0.0, 0.0)
    with pytest.raises(ParameterError, match="a <= b <= c"):
        Triangular(1.0, 0.0, 2.0)
    with pytest.raises(ParameterError, match="sigma must be > 0"):
        gaussian_nzp("q1", 5.0, -1.0)
    with pytest.raises(ParameterError, match="no term 'XX'; valid: NB, NM"):
        seven_levels("e").index("XX")


# -- fuzzy basis functions ------------------------------------------------------------------


def zeta_by_definition(variables, x):
    """Eq. (5) literally: product of memberships per rule, divided by the sum over rules."""
    mus = [v.memberships(xi) for v, xi in zip(variables, x)]
    products = np.array([math.prod(mus[i][k] for i, k in enumerate(combo))
                         for combo in itertools.product(*(range(len(v)) for v in variables))])
    return products / products.sum()


def test_zeta_sums_to_one_and_matches_eq5_on_a_random_grid():
    rng = np.random.default_rng(4)
    gaussian_inputs = [gaussian_nzp(f"q{i}", xc=5.0, sigma=1.0) for i in (1, 2, 3)]
    mixed_inputs = [thirteen_levels("e"), seven_levels("ec"), gaussian_nzp("z", xc=1.0, sigma=0.4)]
    for variables in (gaussian_inputs, mixed_inputs):
        basis = FuzzyBasis(variables)
        assert basis.n_rules == math.prod(len(v) for v in variables)
        x = rng.uniform(-7.0, 7.0, size=(200, 3))
        zeta = basis(x)
        assert zeta.shape == (200, basis.n_rules)
        assert np.all(zeta >= 0.0)
        np.testing.assert_allclose(zeta.sum(axis=1), 1.0, atol=1e-13)
        for row in range(0, 200, 17):
            np.testing.assert_allclose(zeta[row], zeta_by_definition(variables, x[row]), atol=1e-13)
            np.testing.assert_allclose(basis(x[row]), zeta[row], atol=1e-15)


def test_zeta_rule_order_and_centre_average_output():
    basis = FuzzyBasis([gaussian_nzp(f"q{i}", xc=5.0, sigma=1.0) for i in (1, 2, 3)])
    assert basis.rules[0] == ("N", "N", "N") and basis.rules[1] == ("N", "N", "Z")
    assert basis.rules[13] == ("Z", "Z", "Z") and basis.rules[26] == ("P", "P", "P")
    # With theta = centres of rule l's sets along input 1, f is the centre average of q1's centres.
    theta = np.array([[{"N": -5.0, "Z": 0.0, "P": 5.0}[rule[0]]] for rule in basis.rules])
    x = np.array([1.3, -0.4, 2.0])
    mu = gaussian_nzp("q1", 5.0, 1.0).memberships(x[0])
    assert basis.output(theta, x)[0] == pytest.approx(float(mu @ [-5.0, 0.0, 5.0] / mu.sum()), rel=1e-13)


def test_zeta_is_exact_where_memberships_underflow():
    # sigma = 0.02: at x = 2.5 (halfway between Z and P) both memberships are exp(-7812.5),
    # 0 in floating point; in the log domain they are equal, so each carries weight 1/2.
    basis = FuzzyBasis([gaussian_nzp("q", xc=5.0, sigma=0.02)])
    np.testing.assert_allclose(basis([2.5]), [0.0, 0.5, 0.5], atol=1e-300)


# -- Mamdani inference against scikit-fuzzy ---------------------------------------------------


def random_table(rng, labels, n_rows, n_cols):
    return [[labels[k] for k in rng.integers(len(labels), size=n_cols)] for _ in range(n_rows)]


def skfuzzy_mamdani(first, second, output, consequent_sets, x1, x2, y, input_resolution=241):
    """Oracle: scikit-fuzzy low-level Mamdani (min AND, min implication, max, centroid).

    ``consequent_sets[i][j]`` are the rule output sets sampled on ``y``. Input sets are sampled
    on their universes and interpolated with ``interp_membership`` (exact for piecewise-linear
    sets whose breakpoints lie on the sample grid, as here).
    """
    def memberships(var, x):
        grid = np.linspace(*var.universe, input_resolution)
        xs = float(np.clip(x, *var.universe))
        return [fuzz.interp_membership(grid, fuzz.trapmf(grid, list(mf.as_trapezoid())), xs)
                for mf in var.terms.values()]

    m1, m2 = memberships(first, x1), memberships(second, x2)
    aggregate = np.zeros_like(y)
    for i, j in itertools.product(range(len(m1)), range(len(m2))):
        aggregate = np.fmax(aggregate, np.fmin(np.fmin(m1[i], m2[j]), consequent_sets[i][j]))
    return fuzz.defuzz(y, aggregate, "centroid")


def test_mamdani_matches_skfuzzy_on_a_13x13_label_table():
    # Same output discretisation in both: both compute the exact centroid of the piecewise-linear
    # interpolant of the same samples, so they agree to rounding (1e-9 allows for summation order).
    rng = np.random.default_rng(13)
    e, ec, u = thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U", (-6.0, 6.0))
    table = random_table(rng, LABELS_13, 13, 13)
    engine = Mamdani(e, ec, u, table)
    sets = {label: fuzz.trapmf(engine.y, list(mf.as_trapezoid())) for label, mf in u.terms.items()}
    consequents = [[sets[c] for c in row] for row in table]
    grid = np.linspace(-6.6, 6.6, 23)  # off the peaks, and beyond the edges (saturation)
    x1, x2 = (a.ravel() for a in np.meshgrid(grid, grid + 0.137))
    ours = engine.infer(x1, x2)
    theirs = [skfuzzy_mamdani(e, ec, u, consequents, a, b, engine.y) for a, b in zip(x1, x2)]
    np.testing.assert_allclose(ours, theirs, atol=1e-9)


def test_mamdani_converges_to_skfuzzy_on_a_fine_output_grid():
    # Against the oracle at 100x finer resolution, the difference is our discretisation error:
    # the interpolant misses the kinks where clipping levels meet the set slopes (slope 1 per
    # level); per kink the area error is below h^2/8, which moves the centroid by well under
    # the step h = 0.05. We assert h/2.
    rng = np.random.default_rng(7)
    e, ec, u = seven_levels("e"), seven_levels("ec"), seven_levels("U")
    table = random_table(rng, LABELS_7, 7, 7)
    engine = Mamdani(e, ec, u, table, resolution=121)
    fine = np.linspace(*u.universe, 12001)
    sets = {label: fuzz.trapmf(fine, list(mf.as_trapezoid())) for label, mf in u.terms.items()}
    consequents = [[sets[c] for c in row] for row in table]
    step = engine.y[1] - engine.y[0]
    for a, b in rng.uniform(-3.2, 3.2, size=(40, 2)):
        reference = skfuzzy_mamdani(e, ec, u, consequents, a, b, fine)
        assert abs(float(engine.infer(a, b)) - reference) < step / 2


def test_discrete_sum_coa_of_seeds_000_001():
    # eq. (30) of 000/001: sum_k y_k agg_k / sum_k agg_k, on the oracle's aggregate. At a peak
    # whose consequent is the left shoulder (a right triangle of width w sampled with step h)
    # the closed form is lo + (w - h)/3; interior symmetric triangles give their peak.
    rng = np.random.default_rng(21)
    e, ec, u = seven_levels("e"), seven_levels("ec"), seven_levels("U")
    table = random_table(rng, LABELS_7, 7, 7)
    table[0][0] = "NB"
    engine = Mamdani(e, ec, u, table, defuzzification="sum")
    y = engine.y
    sets = {label: fuzz.trapmf(y, list(mf.as_trapezoid())) for label, mf in u.terms.items()}
    for a, b in rng.uniform(-3.3, 3.3, size=(30, 2)):
        m1, m2 = e.memberships(a), ec.memberships(b)
        aggregate = np.zeros_like(y)
        for i, j in itertools.product(range(7), range(7)):
            aggregate = np.fmax(aggregate, np.fmin(min(m1[i], m2[j]), sets[table[i][j]]))
        assert float(engine.infer(a, b)) == pytest.approx(float(y @ aggregate / aggregate.sum()), abs=1e-12)
    h = y[1] - y[0]
    assert float(engine.infer(-3.0, -3.0)) == pytest.approx(-3.0 + (1.0 - h) / 3, abs=1e-12)
    interior = next((i, j) for i in range(1, 6) for j in range(1, 6) if table[i][j] not in ("NB", "PB"))
    centre = u.centres[u.index(table[interior[0]][interior[1]])]
    assert float(engine.infer(e.centres[interior[0]], ec.centres[interior[1]])) == pytest.approx(centre, abs=1e-12)
    with pytest.raises(ParameterError, match="unknown defuzzification 'mom'; valid: centroid, sum"):
        Mamdani(e, ec, u, table, defuzzification="mom")


def test_numeric_consequents_match_skfuzzy_with_translated_sets():
    rng = np.random.default_rng(3)
    e, ec, u = thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U")
    engine = Mamdani(e, ec, u)
    centres = rng.uniform(-6.0, 6.0, size=(13, 13))
    # default consequent shape: ZR = triangle of half-width one level, moved to each centre
    consequents = [[fuzz.trimf(engine.y, [c - 1.0, c, c + 1.0]) for c in row] for row in centres]
    pairs = rng.uniform(-6.5, 6.5, size=(60, 2))
    ours = engine.infer(pairs[:, 0], pairs[:, 1], centres)
    theirs = [skfuzzy_mamdani(e, ec, u, consequents, a, b, engine.y) for a, b in pairs]
    np.testing.assert_allclose(ours, theirs, atol=1e-9)


def test_numeric_centres_of_a_label_table_reproduce_the_label_inference():
    # Interior labels have the consequent shape; the edge shoulders equal the translated
    # triangle cut at the universe edge, so the two modes agree everywhere.
    rng = np.random.default_rng(5)
    engine = Mamdani(thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U"),
                     random_table(rng, LABELS_13, 13, 13))
    pairs = rng.uniform(-7, 7, size=(300, 2))
    np.testing.assert_allclose(engine.infer(pairs[:, 0], pairs[:, 1], engine.rule_centres()),
                               engine.infer(pairs[:, 0], pairs[:, 1]), atol=1e-12)


@pytest.mark.parametrize("defuzzification", ["centroid", "sum"])
@pytest.mark.parametrize("batch_shape", [(3,), (2, 3), (40,)])
def test_one_centre_table_per_pair_equals_inferring_pair_by_pair(defuzzification, batch_shape):
    """Centres with a leading batch dimension (one rule base per joint) give, item by item,
    what one inference per item with that item's table gives, activations included."""
    rng = np.random.default_rng(17)
    engine = Mamdani(thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U"),
                     defuzzification=defuzzification)
    centres = rng.uniform(-6.0, 6.0, size=batch_shape + (13, 13))
    x1 = rng.uniform(-7.0, 7.0, size=batch_shape)
    x2 = rng.uniform(-7.0, 7.0, size=batch_shape)
    flat = x1.ravel()
    flat[::3] = np.round(flat[::3])  # on a peak of e: only one row of rules fires
    u, activation = engine.infer(x1, x2, centres, return_activation=True)
    assert u.shape == batch_shape and activation.shape == batch_shape + (13, 13)
    for index in np.ndindex(*batch_shape):
        one, one_activation = engine.infer(x1[index], x2[index], centres[index], return_activation=True)
        assert abs(float(u[index]) - float(one)) <= 1e-12
        np.testing.assert_array_equal(activation[index], one_activation)


def test_one_centre_table_per_pair_matches_skfuzzy():
    rng = np.random.default_rng(19)
    e, ec, u = thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U")
    engine = Mamdani(e, ec, u)
    centres = rng.uniform(-6.0, 6.0, size=(3, 13, 13))
    pairs = rng.uniform(-6.5, 6.5, size=(3, 2))
    ours = engine.infer(pairs[:, 0], pairs[:, 1], centres)
    for k in range(3):
        sets = [[fuzz.trimf(engine.y, [c - 1.0, c, c + 1.0]) for c in row] for row in centres[k]]
        assert float(ours[k]) == pytest.approx(skfuzzy_mamdani(e, ec, u, sets, *pairs[k], engine.y), abs=1e-9)


def test_per_pair_centres_far_outside_the_universe_give_the_middle_and_bad_shapes_are_errors():
    engine = Mamdani(thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U"))
    centres = np.zeros((2, 13, 13))
    centres[0] = 50.0  # no consequent reaches the output universe: fallback, the middle
    centres[1] = 2.0  # every rule says 2: the centroid of clipped triangles about 2
    u = engine.infer([1.3, 1.3], [-0.4, -0.4], centres)
    assert u[0] == 0.0
    assert u[1] == pytest.approx(2.0, abs=1e-12)
    with pytest.raises(ParameterError, match=r"centres must have shape \(13, 13\) .* \(3, 13, 13\)"):
        engine.infer([0.0, 1.0, 2.0], [0.0, 0.0, 0.0], np.zeros((2, 13, 13)))


def antisymmetric_table(rng, labels):
    """Random table with cell(-i, -j) = -cell(i, j) (labels mirrored about the middle one)."""
    n = len(labels)
    table = [[None] * n for _ in range(n)]
    for i, j in itertools.product(range(n), range(n)):
        if table[i][j] is None:
            k = 0 if (i, j) == (n // 2, n // 2) else rng.integers(-(n // 2), n // 2 + 1)
            table[i][j] = labels[n // 2 + k]
            table[n - 1 - i][n - 1 - j] = labels[n // 2 - k]
    return table


def test_control_surface_of_an_antisymmetric_table_is_odd():
    rng = np.random.default_rng(11)
    var = thirteen_levels("x")
    engine = Mamdani(var, var, var, antisymmetric_table(rng, LABELS_13))
    pairs = rng.uniform(-7, 7, size=(500, 2))
    np.testing.assert_allclose(engine.infer(-pairs[:, 0], -pairs[:, 1]),
                               -engine.infer(pairs[:, 0], pairs[:, 1]), atol=1e-12)
    assert float(engine.infer(0.0, 0.0)) == pytest.approx(0.0, abs=1e-14)


def test_at_grid_points_the_output_is_the_consequent_centre():
    # At the peaks (e_i, ec_j) only rule (i, j) fires, with strength 1: COA is the centroid of
    # the consequent set -- its peak for the symmetric interior triangles, and lo + w/3
    # (hi - w/3) for the shoulder sets NE (PE), which are right triangles inside the universe.
    rng = np.random.default_rng(2)
    var = thirteen_levels("x")
    table = random_table(rng, LABELS_13, 13, 13)
    table[0][0], table[12][12] = "NE", "PE"
    engine = Mamdani(var, var, var, table)
    x1, x2 = (a.ravel() for a in np.meshgrid(var.centres, var.centres, indexing="ij"))
    u, activation = engine.infer(x1, x2, return_activation=True)
    width = 1.0
    expected = np.array([{"NE": -6.0 + width / 3, "PE": 6.0 - width / 3}.get(c, var.centres[var.index(c)])
                         for row in table for c in row])
    np.testing.assert_allclose(u, expected, atol=1e-12)
    assert np.all(activation.reshape(169, -1).sum(axis=1) == 1.0)
    assert np.all(activation.reshape(169, -1).argmax(axis=1) == np.arange(169))


def test_activation_and_batching():
    rng = np.random.default_rng(8)
    e, ec = thirteen_levels("e"), thirteen_levels("ec")
    engine = Mamdani(e, ec, thirteen_levels("U"), random_table(rng, LABELS_13, 13, 13))
    x1, x2 = np.array([0.25, -3.6, 9.0]), np.array([1.5, 2.0, -0.1])
    u, w = engine.infer(x1, x2, return_activation=True)
    assert u.shape == (3,) and w.shape == (3, 13, 13)
    for k in range(3):
        expected = np.minimum.outer(e.memberships(x1[k]), ec.memberships(x2[k]))
        np.testing.assert_array_equal(w[k], expected)
        assert np.count_nonzero(w[k]) <= 4
        assert float(engine.infer(x1[k], x2[k])) == pytest.approx(u[k], abs=1e-14)
    assert float(engine.infer(9.0, -0.1)) == float(engine.infer(6.0, -0.1))  # saturation


def dense_mamdani(engine, x1, x2, centres=None, chunk=32):
    """The dense engine the sparse one replaced, written out: every rule of the table fires
    with min(mu_i, mu_j) (zero or not), clips its set on the whole output grid, the max
    over all rules is defuzzified with the centre-of-area weights. Returns (u, activation)."""
    x1, x2 = np.broadcast_arrays(np.asarray(x1, dtype=float), np.asarray(x2, dtype=float))
    shape = x1.shape
    mu1, mu2 = engine.first.memberships(x1.ravel()), engine.second.memberships(x2.ravel())
    activation = np.minimum(mu1[:, :, None], mu2[:, None, :])
    if centres is not None:
        centres = np.broadcast_to(np.asarray(centres, dtype=float), activation.shape)
    label_sets = engine.output.memberships(engine.y).T[engine.rules.indices] if centres is None else None
    aggregate = np.empty((len(activation), len(engine.y)))
    for start in range(0, len(activation), chunk):
        part = slice(start, start + chunk)
        sets = label_sets if centres is None else engine.consequent_shape(engine.y - centres[part, ..., None])
        aggregate[part] = np.minimum(activation[part, ..., None], sets).max(axis=(1, 2))
    if engine.defuzzification == "centroid":
        area, moment = (aggregate @ w for w in centroid_weights(engine.y))
    else:
        area, moment = aggregate.sum(axis=1), aggregate @ engine.y
    middle = 0.5 * sum(engine.output.universe)
    u = np.where(area > 0.0, moment / np.where(area > 0.0, area, 1.0), middle)
    return u.reshape(shape), activation.reshape(shape + engine.shape)


def special_inputs(variable, rng, n_random):
    """Every peak and breakpoint, the universe's edges and beyond, points just off them, and
    random points (some outside the universe)."""
    lo, hi = variable.universe
    points = {lo, hi, lo - 1.0, hi + 1.0, -1e9, 1e9}
    for mf in variable.terms.values():
        for p in (*mf.breakpoints(), mf.centre):
            points.update((p, p - 1e-12, p + 1e-12, math.nextafter(p, -math.inf), math.nextafter(p, math.inf)))
    span = hi - lo
    return np.concatenate([sorted(points), rng.uniform(lo - 0.1 * span, hi + 0.1 * span, n_random)])


def partitions():
    """Input/output variables: the papers' evenly spaced triangles, uneven trapezoids with
    vertical sides, all-Gaussian and mixed sets."""
    uneven = LinguisticVariable("x", (-2.0, 3.0), {
        "A": Trapezoidal(-2.0, -2.0, -1.5, -0.5), "B": Triangular(-1.0, 0.0, 0.2),
        "C": Trapezoidal(0.0, 0.5, 1.0, 1.0), "D": Trapezoidal(0.9, 1.2, 3.0, 3.0),
        "E": Trapezoidal(3.0, 3.0, 3.5, 4.0)})  # non-zero in the universe only at its upper edge
    mixed = LinguisticVariable("m", (-3.0, 3.0), {
        "L": Triangular(-3.0, -3.0, 0.0), "G": Gaussian(0.0, 0.8), "R": Triangular(0.0, 3.0, 3.0)})
    return {
        "13 levels": (thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U")),
        "7 levels": (seven_levels("e", (-1.0, 1.0)), seven_levels("de", (-1.0, 1.0)), seven_levels("u", (-1.0, 1.0))),
        "uneven": (uneven, thirteen_levels("ec", (-1.0, 2.0)), uneven),
        "gaussian": (gaussian_nzp("a", 1.0, 0.6), mixed, gaussian_nzp("u", 2.0, 0.7)),
    }


def assert_active_terms_are_the_memberships(variable, xs):
    """active_terms(x) is the non-zero memberships in term order: piecewise-linear terms to
    the bit, Gaussian ones (math.exp against numpy's) to an ulp. Only where ``x`` is within
    an ulp beyond a foot may a term differ: ``memberships`` may give it 1e-16 there (its
    ``1 + (x - b) rise`` rounds), ``active_terms`` leaves it out (x is outside its support)."""
    gaussian = set(variable._gauss.tolist())
    for x in xs:
        expected = {k: mu for k, mu in enumerate(variable.memberships(x).tolist()) if mu > 0.0}
        active = variable.active_terms(float(x))
        assert [k for k, _ in active] == sorted(k for k, _ in active)
        active = dict(active)
        for k in expected.keys() ^ active.keys():
            assert max(expected.get(k, 0.0), active.get(k, 0.0)) <= 2e-16, (variable, x, k)
        for k in expected.keys() & active.keys():
            if k in gaussian:
                assert active[k] == pytest.approx(expected[k], rel=1e-15), (variable, x, k)
            else:
                assert active[k] == expected[k], (variable, x, k)


@pytest.mark.parametrize("name", list(partitions()))
def test_active_terms_are_the_non_zero_memberships_in_term_order(name):
    rng = np.random.default_rng(3)
    for variable in partitions()[name]:
        assert_active_terms_are_the_memberships(variable, special_inputs(variable, rng, 200))
    assert thirteen_levels("e").active_terms(math.nan) == []


@pytest.mark.parametrize("universe", [(-1.0, 1.0), (-0.1, 0.1), (0.0, 0.7), (-2.3, 4.1), (1e-3, 2.5e-3),
                                      (0.0, 1e-9), (1e300, 1.7e308), (-1.7e308, -1e300)])
@pytest.mark.parametrize("levels", [3, 7, 13])
def test_active_terms_at_every_cut_of_evenly_spaced_partitions(universe, levels):
    # breakpoints that fall between floats put a foot one ulp from its neighbour's peak,
    # pieces one ulp wide; universes narrower than 1e-8 and near the float limit
    variable = evenly_spaced("x", universe, [f"L{k}" for k in range(levels)])
    cuts = np.array(variable._cuts)
    xs = np.concatenate([cuts, np.nextafter(cuts, -np.inf), np.nextafter(cuts, np.inf),
                         np.linspace(*universe, 1001)])
    assert_active_terms_are_the_memberships(variable, xs)


@pytest.mark.parametrize("name", list(partitions()))
@pytest.mark.parametrize("defuzzification", ["centroid", "sum"])
def test_sparse_inference_equals_the_dense_engine(name, defuzzification):
    """Inferring over the fired rules only gives the dense engine's numbers (1e-12), with
    label and numeric consequents, on peaks, breakpoints, edges and random inputs."""
    first, second, output = partitions()[name]
    rng = np.random.default_rng(sum(map(ord, name)))
    table = random_table(rng, output.labels, len(first), len(second))
    engine = Mamdani(first, second, output, table, defuzzification=defuzzification)
    specials1, specials2 = special_inputs(first, rng, 40), special_inputs(second, rng, 40)
    x1 = np.concatenate([specials1, rng.choice(specials1, 4 * len(specials2))])
    x2 = np.concatenate([rng.choice(specials2, len(specials1)), np.repeat(specials2, 4)])
    expected, activation = dense_mamdani(engine, x1, x2)
    ours, our_activation = engine.infer(x1, x2, return_activation=True)
    np.testing.assert_allclose(ours, expected, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(our_activation, activation, rtol=0.0, atol=1e-15)
    lo, hi = output.universe
    shared = rng.uniform(lo, hi, engine.shape)
    np.testing.assert_allclose(engine.infer(x1, x2, shared), dense_mamdani(engine, x1, x2, shared)[0],
                               rtol=0.0, atol=1e-12)
    own = rng.uniform(lo, hi, (len(x1),) + engine.shape)
    np.testing.assert_allclose(engine.infer(x1, x2, own), dense_mamdani(engine, x1, x2, own)[0],
                               rtol=0.0, atol=1e-12)


def test_sparse_inference_keeps_batch_shapes_and_reports_nan_inputs():
    rng = np.random.default_rng(5)
    engine = Mamdani(thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U"),
                     random_table(rng, LABELS_13, 13, 13))
    x1, x2 = rng.uniform(-7.0, 7.0, (2, 1)), rng.uniform(-7.0, 7.0, 3)
    u, activation = engine.infer(x1, x2, return_activation=True)
    expected, dense_activation = dense_mamdani(engine, x1, x2)
    assert u.shape == (2, 3) and activation.shape == (2, 3, 13, 13)
    np.testing.assert_allclose(u, expected, atol=1e-12)
    np.testing.assert_array_equal(activation, dense_activation)
    assert engine.infer([], []).shape == (0,)
    u = engine.infer([0.5, math.nan, 1.0], [math.nan, 0.2, -1.0])
    assert math.isnan(u[0]) and math.isnan(u[1])
    assert u[2] == pytest.approx(float(dense_mamdani(engine, 1.0, -1.0)[0]), abs=1e-12)


def test_pairs_that_fire_no_rule_give_the_middle_of_the_output_universe():
    """Gaussian sets so narrow that between them every membership underflows to 0: a pair
    there fires no rule (first in its batch or not), which the dense engine answers with
    the middle of the output universe and zero activations."""
    x = LinguisticVariable("x", (-1.0, 1.0), {"N": Gaussian(-1.0, 0.01), "P": Gaussian(1.0, 0.01)})
    engine = Mamdani(x, seven_levels("y"), seven_levels("U", (-3.0, 5.0)), [["NB"] * 7, ["PB"] * 7])
    centres = np.array([[-2.0] * 7, [2.0] * 7])
    for x1, x2 in (([0.0, 1.0], [0.0, 0.5]), ([1.0, 0.0, 0.0], [0.5, 0.0, -0.3]), ([0.0], [0.0])):
        expected, dense_activation = dense_mamdani(engine, x1, x2)
        u, activation = engine.infer(x1, x2, return_activation=True)
        np.testing.assert_allclose(u, expected, atol=1e-12)
        np.testing.assert_array_equal(activation, dense_activation)
        assert u[x1.index(0.0)] == 1.0  # the middle of [-3, 5]
        np.testing.assert_allclose(engine.infer(x1, x2, centres), dense_mamdani(engine, x1, x2, centres)[0],
                                   atol=1e-12)
    assert float(engine.infer(0.0, 0.0)) == 1.0


# -- rule tables ------------------------------------------------------------------------------


def test_rule_table_round_trip_and_forms():
    rng = np.random.default_rng(1)
    table = random_table(rng, LABELS_13, 13, 13)
    parsed = parse_rule_table(table, LABELS_13, (13, 13))
    assert parse_rule_table(parsed.to_string(), LABELS_13, (13, 13)) == parsed
    assert RuleTable.from_string(parsed.to_string(), LABELS_13) == parsed
    assert parse_rule_table([" ".join(r) for r in table], LABELS_13) == parsed
    assert parse_rule_table("\n".join(",".join(r) for r in table), LABELS_13) == parsed
    np.testing.assert_array_equal(parsed.indices, [[LABELS_13.index(c) for c in r] for r in table])


def test_rule_table_errors_name_the_cell_and_the_valid_labels():
    rows = ["NB NS ZE", "NS ZE PS", "ZE PS PQ"]
    with pytest.raises(ParameterError, match=r"row 3, column 3: unknown label 'PQ'; valid: NB, NM, NS, ZE"):
        parse_rule_table(rows, LABELS_7)
    with pytest.raises(ParameterError, match="row 2 has 2 cells, expected 3"):
        parse_rule_table(["NB NS ZE", "NS ZE", "ZE PS PB"], LABELS_7)
    with pytest.raises(ParameterError, match="has 3 rows, expected 7"):
        parse_rule_table(rows[:2] + ["ZE PS PB"], LABELS_7, (7, 7))
    with pytest.raises(ParameterError, match="row 1 has 3 cells, expected 7"):
        parse_rule_table(rows[:2] + ["ZE PS PB"], LABELS_7, (3, 7))
    with pytest.raises(ParameterError, match="is empty"):
        parse_rule_table(" ; ", LABELS_7)
    with pytest.raises(ParameterError, match=r"rule table has 3 rows, expected 13"):
        Mamdani(thirteen_levels("e"), thirteen_levels("ec"), seven_levels("U"), ["ZE ZE ZE"] * 3)


def test_numeric_consequents_round_trip_exactly():
    rng = np.random.default_rng(9)
    centres = rng.normal(size=(13, 13)) * 3.0
    text = format_centres(centres)
    np.testing.assert_array_equal(parse_centres(text, (13, 13)), centres)
    u = seven_levels("U")
    mixed = parse_centres("NB 0.25; -1e-3 PB", (2, 2), dict(zip(u.labels, u.centres)))
    np.testing.assert_array_equal(mixed, [[-3.0, 0.25], [-0.001, 3.0]])
    with pytest.raises(ParameterError, match="row 2, column 1: 'abc' is not a number"):
        parse_centres("1 2; abc 4")
    with pytest.raises(ParameterError, match="row 1, column 2: 'QQ' is not a number or one of NB"):
        parse_centres("NB QQ", centre_of=dict(zip(u.labels, u.centres)))
