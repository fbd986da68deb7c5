"""Linguistic variables: a universe ``(lo, hi)`` and named terms (fuzzy sets) on it.

Inputs outside the universe saturate: :meth:`LinguisticVariable.memberships` clips ``x``
to ``[lo, hi]`` before evaluating the terms, so the edge sets of an evenly spaced
partition (shoulders) keep membership 1 beyond the edges.

Convenience constructors build the partitions the seed papers use:

* :func:`evenly_spaced` -- N triangles with peaks evenly spaced over the universe,
  neighbours crossing at 0.5, shoulder sets at both ends (:data:`LABELS_13` of seed 003,
  :data:`LABELS_7` of seed 000);
* :func:`gaussian_nzp` -- Gaussian sets N, Z, P with centres ``-xc, 0, +xc`` and width
  ``sigma`` (seed 004).
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from controller_models.fuzzy.membership import (
    Gaussian,
    MembershipFunction,
    PiecewiseLinear,
    Triangular,
)
from plant_models.base import ParameterError

__all__ = [
    "LABELS_13",
    "LABELS_7",
    "LABELS_NZP",
    "LinguisticVariable",
    "evenly_spaced",
    "thirteen_levels",
    "seven_levels",
    "gaussian_nzp",
]

LABELS_13: tuple[str, ...] = ("NE", "NX", "NB", "NM", "NS", "NZ", "ZR",
                              "PZ", "PS", "PM", "PB", "PX", "PE")
"""The 13 linguistic levels of seed 003 (negative extreme ... positive extreme)."""

LABELS_7: tuple[str, ...] = ("NB", "NM", "NS", "ZE", "PS", "PM", "PB")
"""The 7 linguistic levels of seed 000."""

_VERTICAL_SLOPE = 1e300

LABELS_NZP: tuple[str, ...] = ("N", "Z", "P")
"""Negative, zero, positive: the three Gaussian sets of seed 004."""


class LinguisticVariable:
    """A universe of discourse with named fuzzy sets (terms).

    Parameters
    ----------
    name : str
        Name used in error messages (``"e"``, ``"ec"``, ``"U"``, ``"q1"``).
    universe : (float, float)
        ``(lo, hi)`` with ``lo < hi``. Inputs are clipped to it.
    terms : mapping of str to MembershipFunction
        Labels and their sets, in order (the order of rule-table rows/columns).

    Examples
    --------
    >>> e = thirteen_levels("e")
    >>> e.labels[0], float(e.centres[0]), float(e.memberships(-9.0)[0])
    ('NE', -6.0, 1.0)
    """

    def __init__(self, name: str, universe: tuple[float, float],
                 terms: Mapping[str, MembershipFunction]) -> None:
        lo, hi = (float(v) for v in universe)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ParameterError(f"variable {name!r}: universe must be finite with lo < hi, got {universe}")
        if not terms:
            raise ParameterError(f"variable {name!r}: needs at least one term")
        for label, mf in terms.items():
            if not isinstance(label, str) or not label or any(ch.isspace() or ch in ",;" for ch in label):
                raise ParameterError(
                    f"variable {name!r}: label {label!r} must be a non-empty string without "
                    "whitespace, ',' or ';'")
            if not isinstance(mf, MembershipFunction):
                raise ParameterError(f"variable {name!r}: term {label!r} is not a membership function")
        self.name = name
        self.universe = (lo, hi)
        self.terms: dict[str, MembershipFunction] = dict(terms)
        self.labels: tuple[str, ...] = tuple(self.terms)
        self._index = {label: k for k, label in enumerate(self.labels)}
        self.centres = np.array([mf.centre for mf in self.terms.values()])
        self._compile()

    def _compile(self) -> None:
        """Stack the parameters of each family so all terms are evaluated at once."""
        mfs = list(self.terms.values())
        self._linear = np.array([k for k, mf in enumerate(mfs) if isinstance(mf, PiecewiseLinear)], dtype=int)
        self._gauss = np.array([k for k, mf in enumerate(mfs) if isinstance(mf, Gaussian)], dtype=int)
        if len(self._linear) + len(self._gauss) != len(mfs):
            raise ParameterError(
                f"variable {self.name!r}: terms must be Gaussian, Triangular or Trapezoidal sets")
        self.all_gaussian = len(self._gauss) == len(mfs)
        self.all_piecewise_linear = len(self._linear) == len(mfs)
        if len(self._linear):
            a, b, c, d = np.array([mfs[k].as_trapezoid() for k in self._linear]).T
            self._a, self._b, self._c, self._d = a, b, c, d
            # A vertical side (a == b or c == d) gets a slope so steep that any representable
            # x off the edge is clipped to 0: 1e300 over the universe width cannot overflow
            # for x inside the universe (nor can the slope itself: the width counts as at
            # least 1e-8).
            steep = _VERTICAL_SLOPE / max(self.universe[1] - self.universe[0], 1e-8)
            self._rise = np.divide(1.0, b - a, out=np.full_like(a, steep), where=b > a)
            self._fall = np.divide(1.0, d - c, out=np.full_like(a, steep), where=d > c)
        if len(self._gauss):
            self.gauss_centres = np.array([mfs[k].c for k in self._gauss], dtype=float)
            self.gauss_sigmas = np.array([mfs[k].sigma for k in self._gauss], dtype=float)
        self._compile_active_terms()

    def _compile_active_terms(self) -> None:
        """Lookup table for :meth:`active_terms`: the universe cut at every breakpoint, and
        for each piece ``[left, right)`` the piecewise-linear terms that can be non-zero on
        it (on its interior, or at ``left``; on the last piece also at ``right``, the upper
        edge of the universe).

        The core's ends ``b`` and ``c`` are cuts (or outside the universe), so a piece lies
        wholly before ``b``, wholly after ``c`` or inside ``[b, c]``, and there a term is one
        line, ``1 + (x - edge) slope``, stored as ``(k, edge, slope)``: ``(b, rise)`` before
        the core, ``(c, -fall)`` after it and ``(0, 0)`` (the constant 1) inside. These are
        :meth:`_piecewise_linear`'s values without its min and max, to the bit: before the
        core its rising line is the smaller one and at most 1, after it ``(x - c) (-fall)``
        is ``(c - x) fall`` exactly, since negation is exact."""
        lo, hi = self.universe
        linear = []
        if len(self._linear):
            linear = list(zip(self._linear.tolist(), self._a.tolist(), self._b.tolist(),
                              self._c.tolist(), self._d.tolist()))
        cuts = sorted({lo, hi, *(p for term in linear for p in term[1:] if lo < p < hi)})
        mu_at_cuts = self._piecewise_linear(np.array(cuts)[:, None]) if linear else None
        self._cuts = cuts
        self._piece_terms = []
        last = len(cuts) - 2
        for piece, (left, right) in enumerate(zip(cuts[:-1], cuts[1:])):
            terms = []
            for position, (k, a, b, c, d) in enumerate(linear):
                if ((a < right and d > left) or mu_at_cuts[piece, position] > 0.0
                        or (piece == last and mu_at_cuts[piece + 1, position] > 0.0)):
                    if right <= b:
                        terms.append((k, b, float(self._rise[position])))
                    elif left >= c:
                        terms.append((k, c, -float(self._fall[position])))
                    else:
                        terms.append((k, 0.0, 0.0))
            self._piece_terms.append(terms)
        self._gauss_terms = (list(zip(self._gauss.tolist(), self.gauss_centres.tolist(),
                                      self.gauss_sigmas.tolist())) if len(self._gauss) else [])
        self._mixed = bool(linear) and bool(self._gauss_terms)
        self.most_active = max(map(len, self._piece_terms), default=0) + len(self._gauss_terms)
        """A bound on the terms :meth:`active_terms` returns: the most piecewise-linear terms
        that can be non-zero on one piece of the universe, plus every Gaussian term (2 for an
        evenly spaced partition)."""

    def __repr__(self) -> str:
        return f"LinguisticVariable({self.name!r}, {self.universe}, labels={self.labels})"

    def __len__(self) -> int:
        return len(self.labels)

    def index(self, label: str) -> int:
        """Position of ``label`` among the terms; ParameterError listing the valid labels."""
        try:
            return self._index[label]
        except KeyError:
            raise ParameterError(
                f"variable {self.name!r} has no term {label!r}; valid: {', '.join(self.labels)}"
            ) from None

    def clip(self, x: ArrayLike) -> np.ndarray:
        """``x`` saturated to the universe."""
        lo, hi = self.universe
        return np.minimum(np.maximum(np.asarray(x, dtype=float), lo), hi)

    def memberships(self, x: ArrayLike) -> np.ndarray:
        """Membership of (saturated) ``x`` in every term.

        Parameters
        ----------
        x : array_like, shape (...)
            Input values; values outside the universe are clipped to its edges.

        Returns
        -------
        numpy.ndarray, shape (..., n_terms)
        """
        x = self.clip(x)[..., None]
        if self.all_piecewise_linear:
            return self._piecewise_linear(x)
        if self.all_gaussian:
            z = (x - self.gauss_centres) / self.gauss_sigmas
            return np.exp(-0.5 * z * z)
        out = np.empty(x.shape[:-1] + (len(self),))
        if len(self._linear):
            out[..., self._linear] = self._piecewise_linear(x)
        z = (x - self.gauss_centres) / self.gauss_sigmas
        out[..., self._gauss] = np.exp(-0.5 * z * z)
        return out

    def active_terms(self, x: float) -> list[tuple[int, float]]:
        """The terms with non-zero membership at one (saturated) input, as ``(index, mu)``.

        The same numbers as the non-zero entries of :meth:`memberships`, in term order (to
        the bit for piecewise-linear terms; Gaussian ones may differ in the last bit,
        ``math.exp`` against numpy's), computed on Python floats for only the terms whose
        support contains ``x`` (at most two for an evenly spaced partition): what sparse
        inference needs, at a fraction of the cost of evaluating every term with numpy. A
        NaN input gives ``[]``.
        """
        lo, hi = self.universe
        if not lo < x < hi:  # on or beyond an edge (saturate), or NaN
            if x != x:
                return []
            x = lo if x <= lo else hi
        cuts = self._cuts
        piece = bisect.bisect_right(cuts, x) - 1
        if piece == len(cuts) - 1:  # x == hi: the last piece
            piece -= 1
        active = []
        for k, edge, slope in self._piece_terms[piece]:
            mu = (x - edge) * slope + 1.0
            if mu > 0.0:
                active.append((k, mu))
        if self._gauss_terms:
            for k, centre, sigma in self._gauss_terms:
                z = (x - centre) / sigma
                mu = math.exp(-0.5 * z * z)
                if mu > 0.0:
                    active.append((k, mu))
            if self._mixed:
                active.sort()
        return active

    def _piecewise_linear(self, x: np.ndarray) -> np.ndarray:
        # Each side as 1 + signed distance past the core times its slope, then clipped:
        # equal to (x - a)/(b - a) on the rising side and (d - x)/(d - c) on the falling one.
        rise = (x - self._b) * self._rise
        fall = (self._c - x) * self._fall
        return np.maximum(np.minimum(np.minimum(rise, fall) + 1.0, 1.0), 0.0)

    def normalised_memberships(self, x: ArrayLike) -> np.ndarray:
        """Memberships of ``x`` divided by their sum over the terms (they sum to 1).

        For an all-Gaussian variable the division is done in the log domain, so it stays
        exact where every membership underflows. Raises ParameterError where no term
        covers ``x`` (all memberships zero).
        """
        if self.all_gaussian:
            z = (self.clip(x)[..., None] - self.gauss_centres) / self.gauss_sigmas
            log_mu = -0.5 * z * z
            weights = np.exp(log_mu - log_mu.max(axis=-1, keepdims=True))
        else:
            weights = self.memberships(x)
        total = weights.sum(axis=-1, keepdims=True)
        if np.any(total <= 0.0):
            raise ParameterError(f"variable {self.name!r}: an input is covered by no term")
        return weights / total

    def uncovered_points(self) -> list[float]:
        """Points of the universe where every membership is zero (empty if fully covered).

        The sum of piecewise-linear memberships is linear between consecutive breakpoints,
        so checking the breakpoints inside the universe and its two edges is exhaustive.
        """
        lo, hi = self.universe
        points = {lo, hi}
        for mf in self.terms.values():
            points.update(p for p in mf.breakpoints() if lo <= p <= hi)
        probe = np.array(sorted(points))
        return [float(p) for p, s in zip(probe, self.memberships(probe).sum(axis=-1)) if s <= 0.0]

    def require_coverage(self) -> None:
        """Raise ParameterError if some point of the universe belongs to no term."""
        gaps = self.uncovered_points()
        if gaps:
            raise ParameterError(
                f"variable {self.name!r}: no term covers x = {', '.join(f'{g:g}' for g in gaps)}; "
                "the terms must cover the whole universe"
            )


def evenly_spaced(name: str, universe: tuple[float, float], labels: Sequence[str]) -> LinguisticVariable:
    """N triangular sets with evenly spaced peaks and shoulders at both ends.

    Peaks at ``lo + k w`` with ``w = (hi - lo) / (N - 1)``; interior sets are
    ``Triangular(c - w, c, c + w)`` (neighbours cross at 0.5, memberships sum to 1);
    the first set is the left shoulder ``Triangular(lo, lo, lo + w)`` and the last the
    right shoulder ``Triangular(hi - w, hi, hi)``. With the input saturated at the
    edges, the shoulders are 1 for every input beyond them.

    Parameters
    ----------
    name : str
        Variable name.
    universe : (float, float)
        ``(lo, hi)``.
    labels : sequence of str
        At least two labels, from the most negative to the most positive.
    """
    labels = tuple(labels)
    if len(labels) < 2:
        raise ParameterError(f"variable {name!r}: evenly spaced sets need at least 2 labels, got {len(labels)}")
    if len(set(labels)) != len(labels):
        raise ParameterError(f"variable {name!r}: labels must be distinct, got {labels}")
    lo, hi = (float(v) for v in universe)
    if not lo < hi:
        raise ParameterError(f"variable {name!r}: universe must have lo < hi, got {universe}")
    peaks = np.linspace(lo, hi, len(labels))
    width = (hi - lo) / (len(labels) - 1)
    terms: dict[str, MembershipFunction] = {}
    for k, (label, c) in enumerate(zip(labels, peaks)):
        left = c if k == 0 else c - width
        right = c if k == len(labels) - 1 else c + width
        terms[label] = Triangular(float(left), float(c), float(right))
    return LinguisticVariable(name, (lo, hi), terms)


def thirteen_levels(name: str, universe: tuple[float, float] = (-6.0, 6.0)) -> LinguisticVariable:
    """The 13-level partition NE ... PE of seed 003 (peaks at -6, -5, ..., 6 by default)."""
    return evenly_spaced(name, universe, LABELS_13)


def seven_levels(name: str, universe: tuple[float, float] = (-3.0, 3.0)) -> LinguisticVariable:
    """The 7-level partition NB ... PB of seed 000 (peaks at -3, -2, ..., 3 by default)."""
    return evenly_spaced(name, universe, LABELS_7)


def gaussian_nzp(name: str, xc: float, sigma: float,
                 universe: tuple[float, float] | None = None) -> LinguisticVariable:
    """Gaussian sets N, Z, P with centres ``-xc, 0, +xc`` and standard deviation ``sigma``.

    Parameters
    ----------
    name : str
        Variable name.
    xc : float
        Distance of the N and P centres from zero, positive.
    sigma : float
        Standard deviation of every set, positive (see :func:`~controller_models.fuzzy.membership.gaussian`).
    universe : (float, float), optional
        Defaults to ``(-xc, xc)``: inputs beyond the outer centres saturate there, so N
        and P act as shoulders.
    """
    if not (np.isfinite(xc) and xc > 0.0):
        raise ParameterError(f"variable {name!r}: xc must be > 0, got {xc!r}")
    if not (np.isfinite(sigma) and sigma > 0.0):
        raise ParameterError(f"variable {name!r}: sigma must be > 0, got {sigma!r}")
    terms = {"N": Gaussian(-float(xc), float(sigma)), "Z": Gaussian(0.0, float(sigma)),
             "P": Gaussian(float(xc), float(sigma))}
    return LinguisticVariable(name, universe if universe is not None else (-xc, xc), terms)
