"""Fixed-step integrators for plants: classical RK4 and the trapezoidal (Tustin) rule.

Each stepper has the signature ``step(f, t, x, h) -> x_next`` with ``f(t, x) -> dx/dt``.
The inputs of the plant are held constant over the step (zero-order hold), so ``f`` is
an ordinary function of ``(t, x)`` inside a step.

States and derivatives are sequences of floats (the steppers return lists). The plants
have 2 to 12 states, and at that size a list comprehension over Python floats costs less
than one numpy operation (whose fixed cost is about a microsecond), so a step is computed
on floats; any sequence works, numpy arrays included.

These are written here rather than taken from scipy because scipy's integrators are
variable-step (``solve_ivp``) or per-call objects whose set-up cost dominates a single
0.1-1 ms step; a plant FMU takes thousands of such steps per simulated second.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

from plant_models.errors import ParameterError

Derivative = Callable[[float, Sequence[float]], Sequence[float]]
Stepper = Callable[[Derivative, float, Sequence[float], float], list[float]]

__all__ = ["rk4_step", "trapezoidal_step", "stepper", "STEPPERS"]


def rk4_step(f: Derivative, t: float, x: Sequence[float], h: float) -> list[float]:
    """One step of the classical fourth-order Runge-Kutta method."""
    half = 0.5 * h
    k1 = f(t, x)
    k2 = f(t + half, [xi + half * ki for xi, ki in zip(x, k1)])
    k3 = f(t + half, [xi + half * ki for xi, ki in zip(x, k2)])
    k4 = f(t + h, [xi + h * ki for xi, ki in zip(x, k3)])
    sixth = h / 6.0
    return [xi + sixth * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]


TRAPEZOIDAL_TOLERANCE = 1e-12
TRAPEZOIDAL_MAX_ITERATIONS = 50


def trapezoidal_step(f: Derivative, t: float, x: Sequence[float], h: float) -> list[float]:
    """One step of the implicit trapezoidal rule (Tustin), ``x+ = x + h/2 (f(x) + f(x+))``.

    The implicit equation is solved by fixed-point iteration started from the explicit
    Euler predictor, until successive iterates differ by at most
    ``TRAPEZOIDAL_TOLERANCE * (1 + max|x|)`` in every element. The iteration contracts
    when ``h/2`` times the Lipschitz constant of ``f`` is below one, which holds for the
    plants' sample intervals; if it does not converge the step is too large for the plant
    and a :class:`ParameterError` says so (use more ``substeps``).
    """
    f0 = f(t, x)
    half = 0.5 * h
    x_next = [xi + h * fi for xi, fi in zip(x, f0)]
    tolerance = TRAPEZOIDAL_TOLERANCE * (1.0 + max(map(abs, x)))
    for _ in range(TRAPEZOIDAL_MAX_ITERATIONS):
        candidate = [xi + half * (a + b) for xi, a, b in zip(x, f0, f(t + h, x_next))]
        if all(abs(c - n) <= tolerance for c, n in zip(candidate, x_next)):  # False on NaN
            return candidate
        x_next = candidate
    raise ParameterError(
        f"trapezoidal step of {h:g} s did not converge at t = {t:g} s; "
        "the step is too large for this plant: increase 'substeps'"
    )


STEPPERS: dict[str, Stepper] = {"rk4": rk4_step, "trapezoidal": trapezoidal_step}


def stepper(name: str) -> Stepper:
    """The stepper called ``name`` ('rk4' or 'trapezoidal')."""
    try:
        return STEPPERS[name]
    except KeyError:
        raise ParameterError(
            f"unknown integrator {name!r}; valid: {', '.join(STEPPERS)}"
        ) from None
