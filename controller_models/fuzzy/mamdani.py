"""Mamdani inference for two-input rule tables, vectorised over a batch of input pairs.

Rule ``(i, j)``: IF x1 is A_i AND x2 is B_j THEN u is C_ij. With

* AND = min: firing strength (activation) ``w_ij = min(mu_Ai(x1), mu_Bj(x2))``,
* implication = min (clipping): rule output set ``min(w_ij, mu_Cij(y))``,
* aggregation = max over the rules,
* centre of area on the discretised output universe ``y_0 < ... < y_{R-1}``
  (``resolution`` = R points), written as two dot products with precomputed weight
  vectors, ``u = sum_k m_k agg(y_k) / sum_k a_k agg(y_k)``. Two variants:
  ``defuzzification="centroid"`` (default) is the exact centroid of the piecewise-linear
  interpolant of the sampled aggregate -- the rule of scikit-fuzzy's
  ``defuzz(..., 'centroid')``; ``"sum"`` is the discrete form
  ``sum_k y_k agg(y_k) / sum_k agg(y_k)`` printed as eq. (30) in seeds 000/001. On a
  uniform grid they differ by O(h^2) plus the half weight the centroid gives the two
  end points.

Consequents are either labels of the output variable (a :class:`~controller_models.fuzzy.rules.RuleTable`)
or numeric centres: rule ``(i, j)`` then has the set ``shape(y - c_ij)``, the consequent
shape translated to its centre (a self-learning controller moves the centres
continuously). Numeric centres are one ``(n1, n2)`` table shared by the whole batch, or
one table per batch item (shape ``batch + (n1, n2)``, e.g. one rule base per joint). The
consequent shape defaults to the output term whose centre is nearest the middle of the
output universe, moved to centre 0 (``ZR`` of the 13-level set: a triangle of half-width
one level).

Inputs saturate at the edges of their universes. If no rule fires anywhere on the output
universe (possible only with sets that do not cover their universes, or numeric centres
far outside the output universe), the output is the middle of the output universe.

Sparse inference: only the rules whose antecedents both have non-zero membership fire
(:meth:`~controller_models.fuzzy.variables.LinguisticVariable.active_terms`; with
overlapping triangular partitions at most 2 x 2 per input pair), and only those count:
a rule that does not fire has activation 0 and clips its set to 0, so leaving it out of
the max changes nothing. The fired rules are found on Python floats, pair by pair;
clipping, the max and the two sums of the centre of area are numpy calls on one array for
the whole batch. At this size a numpy call costs about a microsecond whatever it does, so
the count of calls, not of rules, is what an inference costs.

* With label consequents the aggregate is built per output term: each term is clipped once,
  at its *strength*, the largest activation of the fired rules that conclude it. That is
  the max over those rules of their clipped sets, exactly, since min and max are exact:
  ``max(min(w1, mu), min(w2, mu)) = min(max(w1, w2), mu)``. At each grid point only the
  terms non-zero there count (at most two for an evenly spaced partition), so the array
  is ``(K, pairs, resolution)`` with ``K`` the most terms non-zero at one grid point.
* With numeric centres every fired rule has its own set: the array is
  ``(pairs, width, resolution)`` with ``width`` the most rules one pair can fire.

Both give the dense engine's output to round-off.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike

from controller_models.fuzzy.membership import MembershipFunction
from controller_models.fuzzy.rules import RuleTable, TableLike, parse_rule_table
from controller_models.fuzzy.variables import LinguisticVariable
from plant_models.base import ParameterError

__all__ = ["Mamdani", "centroid_weights"]

DEFUZZIFICATIONS = ("centroid", "sum")

DEFAULT_RESOLUTION = 241
"""Output universe points: 240 intervals, aligned with the peaks of 13- and 7-level partitions."""


def centroid_weights(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weights ``(area, moment)`` with ``centroid = (mu @ moment) / (mu @ area)``.

    For samples ``mu`` of a membership function at increasing points ``y`` this is the
    exact centroid of the piecewise-linear interpolant: per interval
    ``[y_k, y_k+1]`` of width ``h`` the area is ``h (mu_k + mu_k+1) / 2`` and the first
    moment ``h (mu_k (2 y_k + y_k+1) + mu_k+1 (y_k + 2 y_k+1)) / 6``.
    """
    y = np.asarray(y, dtype=float)
    h = np.diff(y)
    area = np.zeros_like(y)
    moment = np.zeros_like(y)
    area[:-1] += h / 2
    area[1:] += h / 2
    moment[:-1] += h * (2 * y[:-1] + y[1:]) / 6
    moment[1:] += h * (y[:-1] + 2 * y[1:]) / 6
    return area, moment


def _terms_on_grid(memberships: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The output terms that are non-zero at each grid point, from the memberships
    ``(resolution, terms)`` on the grid: their indices and memberships, each ``(K,
    resolution)`` with ``K`` the most terms non-zero at one point. A point with fewer
    repeats its last term, which changes no maximum; a point where none is non-zero lists
    term 0, whose membership there is 0."""
    nonzero = memberships > 0.0
    width = max(int(nonzero.sum(axis=1).max()), 1)
    indices = np.empty((width, len(memberships)), dtype=np.intp)
    for k, row in enumerate(nonzero):
        listed = np.flatnonzero(row).tolist() or [0]
        indices[:, k] = listed + listed[-1:] * (width - len(listed))
    return indices, np.take_along_axis(memberships.T, indices, axis=0)


def _input_pairs(x1: ArrayLike, x2: ArrayLike) -> tuple[list[float], list[float], tuple[int, ...]]:
    """The input pairs as two lists of floats, and their broadcast shape.

    Two floats, or two lists of numbers of one length (what the controllers pass), are used
    as they are, without numpy's conversions (more than a microsecond per call). Anything
    else goes through numpy and is broadcast.
    """
    if isinstance(x1, float) and isinstance(x2, float):
        return [float(x1)], [float(x2)], ()
    if type(x1) is list and type(x2) is list and len(x1) == len(x2):
        try:
            return [float(v) for v in x1], [float(v) for v in x2], (len(x1),)
        except TypeError:  # not all numbers (nested lists, a batch of more dimensions): numpy decides
            pass
    x1, x2 = np.asarray(x1, dtype=float), np.asarray(x2, dtype=float)
    if x1.shape != x2.shape:
        x1, x2 = np.broadcast_arrays(x1, x2)
    return x1.ravel().tolist(), x2.ravel().tolist(), x1.shape


class Mamdani:
    """Two-input Mamdani fuzzy system (min, max, centre of area).

    Parameters
    ----------
    first, second : LinguisticVariable
        Inputs; rows of the rule table follow the terms of ``first``, columns those of
        ``second``. Each must cover its universe.
    output : LinguisticVariable
        Output variable; its universe is discretised for the centre of area.
    rules : RuleTable, str or sequence of rows, optional
        Consequent labels (terms of ``output``). Needed unless every call passes numeric
        ``centres``.
    resolution : int
        Number of points of the discretised output universe (at least 2).
    defuzzification : {"centroid", "sum"}
        Centre-of-area variant (see the module docstring).
    consequent_shape : MembershipFunction, optional
        Set centred at 0 used for numeric consequents (see module docstring).

    Examples
    --------
    A 13 x 13 table with COA (the antisymmetric "diagonal" table ``u = -(e + ec)``):

    >>> from controller_models.fuzzy import LABELS_13, thirteen_levels
    >>> rows = [" ".join(LABELS_13[min(max(12 - i - j + 6, 0), 12)] for j in range(13)) for i in range(13)]
    >>> engine = Mamdani(thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U"), rows)
    >>> round(float(engine.infer(1.0, 2.0)), 12)
    -3.0
    >>> engine.infer([0.5, -0.5, 0.0], [0.0, 0.0, 0.0]).shape
    (3,)
    """

    def __init__(self, first: LinguisticVariable, second: LinguisticVariable, output: LinguisticVariable,
                 rules: RuleTable | TableLike | None = None, *, resolution: int = DEFAULT_RESOLUTION,
                 defuzzification: str = "centroid",
                 consequent_shape: MembershipFunction | None = None) -> None:
        if int(resolution) != resolution or resolution < 2:
            raise ParameterError(f"Mamdani: resolution must be an integer >= 2, got {resolution!r}")
        if defuzzification not in DEFUZZIFICATIONS:
            raise ParameterError(f"Mamdani: unknown defuzzification {defuzzification!r}; "
                                 f"valid: {', '.join(DEFUZZIFICATIONS)}")
        first.require_coverage()
        second.require_coverage()
        self.first, self.second, self.output = first, second, output
        self.shape = (len(first), len(second))
        self.y = np.linspace(*output.universe, int(resolution))
        self.defuzzification = defuzzification
        if defuzzification == "centroid":
            area_weights, moment_weights = centroid_weights(self.y)
        else:
            area_weights, moment_weights = np.ones_like(self.y), self.y.copy()
        self._weights = np.column_stack([area_weights, moment_weights])
        """(area, moment) weights: ``aggregate @ _weights`` gives both sums of the centre of area."""
        self._fallback = 0.5 * (output.universe[0] + output.universe[1])
        if consequent_shape is None:
            middle = self._fallback
            nearest = min(output.terms.values(), key=lambda mf: abs(mf.centre - middle))
            consequent_shape = nearest.translated(-nearest.centre)
        self.consequent_shape = consequent_shape
        self._grid_terms, self._grid_memberships = _terms_on_grid(output.memberships(self.y))
        self._gathers: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.rules: RuleTable | None = None
        if rules is not None:
            self.set_rules(rules)

    def set_rules(self, rules: RuleTable | TableLike) -> None:
        """Replace the label consequents (validated against the output's terms)."""
        table = parse_rule_table(rules, self.output.labels, self.shape)
        self.rules = table
        self._rule_terms = table.indices.ravel().tolist()
        """The output term of rule ``(i, j)`` at ``i n2 + j``."""

    def rule_centres(self) -> np.ndarray:
        """The label table as numeric centres (centres of the output terms), shape (n1, n2)."""
        if self.rules is None:
            raise ParameterError("Mamdani: no label rule table set")
        return self.rules.centres(self.output.centres)

    def activation(self, x1: ArrayLike, x2: ArrayLike) -> np.ndarray:
        """Rule firing strengths ``min(mu_Ai(x1), mu_Bj(x2))``, shape ``(..., n1, n2)``."""
        mu1 = self.first.memberships(x1)
        mu2 = self.second.memberships(x2)
        return np.minimum(mu1[..., :, None], mu2[..., None, :])

    def infer(self, x1: ArrayLike, x2: ArrayLike, centres: ArrayLike | None = None, *,
              return_activation: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Crisp output for each input pair.

        Parameters
        ----------
        x1, x2 : array_like
            Inputs, broadcast against each other (a batch of pairs, e.g. one per joint).
        centres : array_like, shape (n1, n2) or batch + (n1, n2), optional
            Numeric consequent centres: one table for every pair, or one table per pair
            (leading dimensions equal to the broadcast shape of ``x1``, ``x2``). If
            omitted the label table is used.
        return_activation : bool
            Also return the activation matrix.

        Returns
        -------
        u : numpy.ndarray
            Output, shape of the broadcast inputs (0-d for scalars). NaN for a NaN input.
        activation : numpy.ndarray, shape (..., n1, n2)
            Only if ``return_activation``.
        """
        firsts, seconds, batch_shape = _input_pairs(x1, x2)
        pairs = len(firsts)
        if not pairs:
            u = np.zeros(batch_shape)
            return (u, np.zeros(batch_shape + self.shape)) if return_activation else u
        nan_pairs = []
        if math.isnan(sum(firsts) + sum(seconds)):  # a NaN input (or infinities that cancel)
            nan_pairs = [k for k, (a, b) in enumerate(zip(firsts, seconds)) if a != a or b != b]
            for k in nan_pairs:  # infer anything, report NaN
                firsts[k] = seconds[k] = 0.0
        if centres is None:
            if self.rules is None:
                raise ParameterError("Mamdani: no label rule table set; pass numeric centres")
            # max over the output terms non-zero at each grid point of min(strength, membership)
            indices, memberships = self._gather(pairs)
            sets = np.array(self._term_strengths(firsts, seconds)).take(indices)
            np.minimum(sets, memberships, out=sets)
            aggregate = functools.reduce(np.maximum, sets)
            if return_activation:  # the activation matrix is rule by rule
                rules, weights, width = self._fired_rules(firsts, seconds)
        else:
            rules, weights, width = self._fired_rules(firsts, seconds)
            centres = np.asarray(centres, dtype=float)
            if centres.shape == self.shape:
                rule_centres = centres.take(rules)
            elif centres.shape == batch_shape + self.shape:
                owner = [k for k in range(pairs) for _ in range(width)]
                rule_centres = centres.reshape(pairs, -1)[owner, rules]
            else:
                raise ParameterError(
                    f"Mamdani: centres must have shape {self.shape} (one table) or "
                    f"{batch_shape + self.shape} (one table per input pair), got {centres.shape}")
            sets = self.consequent_shape(self.y - rule_centres[:, None])
            # max over each pair's rules of min(activation, consequent set); ``sets`` is a
            # fresh (rules, resolution) array, clipped in place
            np.minimum(sets, np.array(weights)[:, None], out=sets)
            clipped = sets.reshape(pairs, width, -1)
            aggregate = clipped[:, 0] if width == 1 else np.maximum.reduce(clipped, axis=1)
        u = [moment / area if area > 0.0 else self._fallback
             for area, moment in aggregate.dot(self._weights).tolist()]
        for k in nan_pairs:
            u[k] = math.nan
        u = np.array(u if batch_shape else u[0])  # 0-d for scalars
        if len(batch_shape) > 1:
            u = u.reshape(batch_shape)
        if return_activation:
            activation = np.zeros((pairs, self.shape[0] * self.shape[1]))
            fired = [(k // width, r, w) for k, (r, w) in enumerate(zip(rules, weights)) if w > 0.0]
            if fired:
                owners, flat_rules, values = zip(*fired)
                activation[owners, flat_rules] = values
            activation[nan_pairs] = math.nan
            return u, activation.reshape(batch_shape + self.shape)
        return u

    def _gather(self, pairs: int) -> tuple[np.ndarray, np.ndarray]:
        """What the label path gathers for a batch of ``pairs``, both ``(K, pairs,
        resolution)``: at ``[k, p, r]``, the position in the flat list of term strengths (pair
        after pair) of the ``k``-th output term non-zero at grid point ``r``, for pair ``p``;
        and that term's membership at ``r``. Kept for batches of up to 16 pairs (the
        controllers' sizes)."""
        found = self._gathers.get(pairs)
        if found is not None:
            return found
        indices = self._grid_terms[:, None, :] + len(self.output) * np.arange(pairs)[:, None]
        memberships = np.broadcast_to(self._grid_memberships[:, None, :], indices.shape)
        if pairs <= 16:
            memberships = memberships.copy()  # contiguous: np.minimum takes half the time
            self._gathers[pairs] = indices, memberships
        return indices, memberships

    def _term_strengths(self, firsts: list[float], seconds: list[float]) -> list[float]:
        """For each input pair, the strength of each output term: the largest activation
        ``min(mu_i, mu_j)`` of the fired rules that conclude it, 0 where none does; pair
        after pair in one list. The inputs must not be NaN.

        The pairing is :meth:`_fired_rules`', folded into the strengths as the rules are
        found: building its per-rule lists first would cost the label path a microsecond."""
        first, second, n2 = self.first, self.second, self.shape[1]
        rule_terms, terms = self._rule_terms, len(self.output)
        strengths = [0.0] * (terms * len(firsts))
        for pair, (a, b) in enumerate(zip(firsts, seconds)):
            start = pair * terms
            terms2 = second.active_terms(b)
            for i, mu1 in first.active_terms(a):
                row = i * n2
                for j, mu2 in terms2:
                    activation = mu1 if mu1 < mu2 else mu2
                    slot = start + rule_terms[row + j]
                    if activation > strengths[slot]:
                        strengths[slot] = activation
        return strengths

    def _fired_rules(self, firsts: list[float], seconds: list[float]) -> tuple[list[int], list[float], int]:
        """The rules that fire for each input pair, pair after pair: flat rule index
        ``i n2 + j`` and activation ``min(mu_i, mu_j) > 0``, ``width`` per pair. The width
        bounds the rules one pair can fire (4 with evenly spaced triangular partitions); a
        pair that fires fewer is padded with a rule at activation 0, which clips its set to
        0 and changes no maximum. The inputs must not be NaN."""
        first, second, n2 = self.first, self.second, self.shape[1]
        width = first.most_active * second.most_active
        rules, weights = [], []
        for a, b in zip(firsts, seconds):
            terms1, terms2 = first.active_terms(a), second.active_terms(b)
            for i, mu1 in terms1:
                row = i * n2
                for j, mu2 in terms2:
                    rules.append(row + j)
                    weights.append(mu1 if mu1 < mu2 else mu2)
            missing = width - len(terms1) * len(terms2)
            if missing:
                rules += [rules[-1] if rules else 0] * missing  # (none yet: any rule)
                weights += [0.0] * missing
        return rules, weights, width
