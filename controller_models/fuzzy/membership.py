"""Membership functions: Gaussian, triangular and trapezoidal.

Each shape exists as a plain function of an array (``gaussian(x, c, sigma)``) and as a
small frozen class (:class:`Gaussian`, :class:`Triangular`, :class:`Trapezoidal`) that a
linguistic variable holds as one of its terms. Evaluation is pure arithmetic on the
argument: there is no saturation here; :class:`~controller_models.fuzzy.variables.LinguisticVariable`
clips its input to the universe before it evaluates its terms.

Gaussian form
-------------
We use ``exp(-(x - c)^2 / (2 sigma^2))``: sigma is the standard deviation of the bell.
It is the form of MATLAB's ``gaussmf`` (the tool seed 004 simulated with) and of
scikit-fuzzy's ``gaussmf`` (the oracle of the tests). Wang's *A Course in Fuzzy Systems*,
which 004 cites for its fuzzy system, writes ``exp(-((x - c)/sigma)^2)``; that width is
``sqrt(2)`` times ours for the same sigma (see docs/fidelity.md).

Shoulders
---------
Triangles and trapezoids may be degenerate on one side (``a == b`` or ``c == d``): the
set then jumps to 1 at that edge. Placed at the edge of a universe, with the input
saturated at that edge, such a set is an open-ended shoulder.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from plant_models.base import ParameterError

__all__ = [
    "gaussian",
    "triangular",
    "trapezoidal",
    "MembershipFunction",
    "PiecewiseLinear",
    "Gaussian",
    "Triangular",
    "Trapezoidal",
]


def gaussian(x: ArrayLike, c: float, sigma: float) -> np.ndarray:
    """Gaussian membership ``exp(-(x - c)^2 / (2 sigma^2))``.

    Parameters
    ----------
    x : array_like
        Points of the universe.
    c : float
        Centre (membership 1).
    sigma : float
        Standard deviation, positive.

    Returns
    -------
    numpy.ndarray
        Membership degrees in (0, 1], same shape as ``x``.
    """
    z = (np.asarray(x, dtype=float) - c) / sigma
    return np.exp(-0.5 * z * z)


def trapezoidal(x: ArrayLike, a: float, b: float, c: float, d: float) -> np.ndarray:
    """Trapezoidal membership: 0 outside ``(a, d)``, 1 on ``[b, c]``, linear in between.

    ``a == b`` (or ``c == d``) makes the left (right) side a vertical edge: membership 1
    from ``b`` on (up to ``c``), 0 below ``a``.

    Parameters
    ----------
    x : array_like
        Points of the universe.
    a, b, c, d : float
        Breakpoints, ``a <= b <= c <= d``.

    Returns
    -------
    numpy.ndarray
        Membership degrees in [0, 1], same shape as ``x``.
    """
    x = np.asarray(x, dtype=float)
    # each side's line (>= 1 beyond it on the core's side), the lower of the two, clipped
    rise = (x - a) / (b - a) if b > a else np.where(x >= b, 1.0, 0.0)
    fall = (d - x) / (d - c) if d > c else np.where(x <= c, 1.0, 0.0)
    return np.maximum(np.minimum(np.minimum(rise, fall), 1.0), 0.0)


def triangular(x: ArrayLike, a: float, b: float, c: float) -> np.ndarray:
    """Triangular membership with feet ``a``, ``c`` and peak ``b`` (``a <= b <= c``).

    Equal to ``trapezoidal(x, a, b, b, c)``; ``a == b`` or ``b == c`` gives a shoulder.
    """
    return trapezoidal(x, a, b, b, c)


class MembershipFunction:
    """A fuzzy set of a one-dimensional universe (base of the concrete shapes)."""

    family: ClassVar[str] = ""

    def __call__(self, x: ArrayLike) -> np.ndarray:
        raise NotImplementedError

    @property
    def centre(self) -> float:
        """The point of maximum membership (midpoint of the core for a trapezoid)."""
        raise NotImplementedError

    def translated(self, offset: float) -> "MembershipFunction":
        """The same shape moved by ``offset`` along the universe."""
        raise NotImplementedError

    def breakpoints(self) -> tuple[float, ...]:
        """Points where the function is not smooth (empty for a Gaussian)."""
        return ()


@dataclass(frozen=True)
class Gaussian(MembershipFunction):
    """Gaussian set ``exp(-(x - c)^2 / (2 sigma^2))``; ``sigma`` must be positive."""

    c: float
    sigma: float
    family: ClassVar[str] = "gaussian"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.c) and np.isfinite(self.sigma)):
            raise ParameterError(f"Gaussian set: centre and sigma must be finite, got {self.c}, {self.sigma}")
        if self.sigma <= 0.0:
            raise ParameterError(f"Gaussian set: sigma must be > 0, got {self.sigma:g}")

    def __call__(self, x: ArrayLike) -> np.ndarray:
        return gaussian(x, self.c, self.sigma)

    @property
    def centre(self) -> float:
        return float(self.c)

    def translated(self, offset: float) -> "Gaussian":
        return Gaussian(self.c + offset, self.sigma)


def _check_breakpoints(kind: str, points: tuple[float, ...]) -> None:
    if not all(np.isfinite(points)):
        raise ParameterError(f"{kind} set: breakpoints must be finite, got {points}")
    if any(p > q for p, q in zip(points, points[1:])) or points[0] == points[-1]:
        order = " <= ".join("abcd"[: len(points)])
        raise ParameterError(
            f"{kind} set: breakpoints must satisfy {order} with a < {'abcd'[len(points) - 1]}, got {points}"
        )


class PiecewiseLinear(MembershipFunction):
    """A triangle or trapezoid: evaluated through its trapezoid breakpoints."""

    family: ClassVar[str] = "piecewise_linear"

    def as_trapezoid(self) -> tuple[float, float, float, float]:
        """The breakpoints ``(a, b, c, d)`` of the equivalent trapezoid."""
        raise NotImplementedError

    def __call__(self, x: ArrayLike) -> np.ndarray:
        return trapezoidal(x, *self.as_trapezoid())

    @property
    def centre(self) -> float:
        _, b, c, _ = self.as_trapezoid()
        return 0.5 * (b + c)

    def breakpoints(self) -> tuple[float, ...]:
        return self.as_trapezoid()


@dataclass(frozen=True)
class Trapezoidal(PiecewiseLinear):
    """Trapezoidal set with breakpoints ``a <= b <= c <= d`` and ``a < d``."""

    a: float
    b: float
    c: float
    d: float

    def __post_init__(self) -> None:
        _check_breakpoints("trapezoidal", (self.a, self.b, self.c, self.d))

    def as_trapezoid(self) -> tuple[float, float, float, float]:
        return (float(self.a), float(self.b), float(self.c), float(self.d))

    def translated(self, offset: float) -> "Trapezoidal":
        return Trapezoidal(self.a + offset, self.b + offset, self.c + offset, self.d + offset)


@dataclass(frozen=True)
class Triangular(PiecewiseLinear):
    """Triangular set with feet ``a``, ``c`` and peak ``b`` (``a <= b <= c``, ``a < c``).

    ``Triangular(lo, lo, lo + w)`` is a left shoulder, ``Triangular(hi - w, hi, hi)`` a
    right shoulder.
    """

    a: float
    b: float
    c: float

    def __post_init__(self) -> None:
        _check_breakpoints("triangular", (self.a, self.b, self.c))

    def as_trapezoid(self) -> tuple[float, float, float, float]:
        return (float(self.a), float(self.b), float(self.b), float(self.c))

    def translated(self, offset: float) -> "Triangular":
        return Triangular(self.a + offset, self.b + offset, self.c + offset)
