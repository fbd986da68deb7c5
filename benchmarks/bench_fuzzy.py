"""Per-inference cost of the fuzzy engine, side by side with scikit-fuzzy in one process.

Rerun (from the root of a checkout, with its virtual environment)::

    python benchmarks/bench_fuzzy.py

The engine before and after sparse inference (issue 11) is compared in
``benchmarks/bench_models.py``; this script sets it against scikit-fuzzy.

Cases (13 x 13 rule base of random labels over NE ... PE, universes (-6, 6), output
discretised with 241 points in both engines):

* ``Mamdani.infer`` on one input pair vs the same Mamdani inference with scikit-fuzzy's
  low-level functions (``interp_membership`` per term, ``fmin``/``fmax`` over the 169 rules,
  ``defuzz(..., 'centroid')``), sets sampled once outside the timed loop. (``skfuzzy.control``
  needs networkx, which is not installed; its per-call overhead is larger still.)
* ``Mamdani.infer`` on a batch of 3 pairs (one per joint) vs 3 scikit-fuzzy inferences.
* the same with one numeric consequent table shared by the batch, and with one table per
  pair and the activations returned (the self-learning controller's call);
* ``FuzzyBasis`` (seed 004: 3 inputs x 3 Gaussian sets = 27 rules) vs eq. (5) evaluated
  rule by rule with scikit-fuzzy's ``gaussmf``.

Timings are the best of 5 repeats; the ratios are what to compare across machines.
"""
from __future__ import annotations

import itertools
import timeit

import numpy as np
import skfuzzy as fuzz

from controller_models.fuzzy import LABELS_13, FuzzyBasis, Mamdani, gaussian_nzp, thirteen_levels


def best(stmt, number: int) -> float:
    """Seconds per call: best of 5 repeats of ``number`` calls."""
    return min(timeit.repeat(stmt, number=number, repeat=5)) / number


def main() -> None:
    rng = np.random.default_rng(0)
    table = [[LABELS_13[k] for k in rng.integers(13, size=13)] for _ in range(13)]
    e, ec, u = thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U")
    engine = Mamdani(e, ec, u, table, resolution=241)
    centres = engine.rule_centres()

    grid_in = np.linspace(-6.0, 6.0, 241)
    y = engine.y
    in_sets = [fuzz.trapmf(grid_in, list(mf.as_trapezoid())) for mf in e.terms.values()]
    out_sets = {label: fuzz.trapmf(y, list(mf.as_trapezoid())) for label, mf in u.terms.items()}
    consequents = [[out_sets[c] for c in row] for row in table]

    def skfuzzy_infer(x1: float, x2: float) -> float:
        m1 = [fuzz.interp_membership(grid_in, s, x1) for s in in_sets]
        m2 = [fuzz.interp_membership(grid_in, s, x2) for s in in_sets]
        aggregate = np.zeros_like(y)
        for i in range(13):
            for j in range(13):
                aggregate = np.fmax(aggregate, np.fmin(np.fmin(m1[i], m2[j]), consequents[i][j]))
        return fuzz.defuzz(y, aggregate, "centroid")

    x1, x2 = 0.37, -2.21
    xs1, xs2 = np.array([0.37, 2.9, -4.4]), np.array([-2.21, 1.05, 5.3])
    assert abs(skfuzzy_infer(x1, x2) - float(engine.infer(x1, x2))) < 1e-9

    ours = best(lambda: engine.infer(x1, x2), 2000)
    theirs = best(lambda: skfuzzy_infer(x1, x2), 20)
    ours_batch = best(lambda: engine.infer(xs1, xs2), 2000)
    theirs_batch = best(lambda: [skfuzzy_infer(a, b) for a, b in zip(xs1, xs2)], 10)
    ours_numeric = best(lambda: engine.infer(xs1, xs2, centres), 2000)
    per_pair = np.stack([centres] * 3)
    ours_per_pair = best(lambda: engine.infer(xs1, xs2, per_pair, return_activation=True), 2000)

    basis = FuzzyBasis([gaussian_nzp(f"q{i}", xc=5.0, sigma=1.0) for i in (1, 2, 3)])
    q = np.array([0.3, -0.4, 0.05])

    def zeta_rule_by_rule(x: np.ndarray) -> np.ndarray:
        mu = [[fuzz.gaussmf(np.array([xi]), c, 1.0)[0] for c in (-5.0, 0.0, 5.0)] for xi in x]
        products = np.array([mu[0][a] * mu[1][b] * mu[2][c]
                             for a, b, c in itertools.product(range(3), repeat=3)])
        return products / products.sum()

    assert np.allclose(zeta_rule_by_rule(q), basis(q), atol=1e-14)
    zeta_ours = best(lambda: basis(q), 5000)
    zeta_naive = best(lambda: zeta_rule_by_rule(q), 200)

    rows = [
        ("Mamdani 13x13 COA, 1 pair", ours, theirs),
        ("Mamdani 13x13 COA, batch of 3 pairs", ours_batch, theirs_batch),
        ("Mamdani 13x13 numeric centres, batch of 3", ours_numeric, theirs_batch),
        ("  same, one table per pair + activations", ours_per_pair, theirs_batch),
        ("zeta(x), 3 inputs x 3 Gaussian sets (27 rules)", zeta_ours, zeta_naive),
    ]
    print(f"{'case':48s} {'robocosim':>12s} {'reference':>12s} {'ratio':>8s}")
    for name, a, b in rows:
        print(f"{name:48s} {a * 1e6:9.1f} us {b * 1e6:9.1f} us {b / a:7.1f}x")
    print("reference: scikit-fuzzy low-level Mamdani (rows 1-3, 3 inferences for a batch); "
          "eq. (5) rule by rule with skfuzzy.gaussmf (row 4)")
    print(f"batch of 3 costs {ours_batch / ours:.2f} x one pair")


if __name__ == "__main__":
    main()
