"""Fixed-step integrators against closed forms, on every catalogue plant, and at the edge of
the floating-point range."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.core.catalog import models
from plant_models import errors
from plant_models.base import ParameterError, Plant
from plant_models.integrators import rk4_step, trapezoidal_step
from plant_models.linear import MassSpringDamper1
from plant_models.scara import Scara


def oscillator(t, x):
    """x'' = -x: x(t) = cos t from (1, 0)."""
    return [x[1], -x[0]]


@pytest.mark.parametrize("step, order", [(rk4_step, 4), (trapezoidal_step, 2)])
def test_global_error_has_the_method_s_order(step, order):
    def error(h):
        x = [1.0, 0.0]
        for k in range(int(round(1.0 / h))):
            x = step(oscillator, k * h, x, h)
        return abs(x[0] - math.cos(1.0))

    assert error(0.02) / error(0.01) == pytest.approx(2.0**order, rel=0.05)


def test_steppers_accept_any_sequence_and_return_lists():
    for step in (rk4_step, trapezoidal_step):
        from_list = step(oscillator, 0.0, [1.0, 0.0], 0.1)
        from_array = step(lambda t, x: np.array([x[1], -x[0]]), 0.0, np.array([1.0, 0.0]), 0.1)
        assert isinstance(from_list, list)
        np.testing.assert_allclose(from_array, from_list, rtol=1e-15)


def test_trapezoidal_step_solves_its_implicit_equation():
    h = 0.1
    x = trapezoidal_step(oscillator, 0.0, [1.0, 0.0], h)
    residual = np.array(x) - (np.array([1.0, 0.0]) + h / 2 * (np.array(oscillator(0.0, [1.0, 0.0]))
                                                              + np.array(oscillator(h, x))))
    assert np.max(np.abs(residual)) < 1e-11
    # the closed form of the trapezoidal rule on x'' = -x: a rotation by 2 atan(h/2)
    angle = 2.0 * math.atan(h / 2)
    np.testing.assert_allclose(x, [math.cos(angle), -math.sin(angle)], atol=1e-12)
    with pytest.raises(ParameterError, match="did not converge"):
        trapezoidal_step(lambda t, x: [-1e6 * x[0]], 0.0, [1.0], 0.1)


@pytest.mark.parametrize("integrator", ["rk4", "trapezoidal"])
def test_every_catalogue_plant_advances_with_either_integrator(integrator):
    plants = [cls for cls in models().values() if issubclass(cls, Plant)]
    assert len(plants) >= 5
    for cls in plants:
        plant = cls(integrator=integrator)
        x0, identity = plant.x.copy(), id(plant.x)
        plant.u[:] = 0.1
        plant.advance(0.0, 1e-3)
        plant.evaluate(1e-3)
        assert id(plant.x) == identity and plant.x.shape == x0.shape
        assert np.all(np.isfinite(plant.x)) and not np.array_equal(plant.x, x0), cls.name


def test_mass_spring_damper_steps_match_the_exact_solution():
    plant = MassSpringDamper1(m=2.0, k=8.0, q0=0.1)  # omega = 2 rad/s, undamped
    h = 1e-3
    for k in range(1000):
        plant.advance(k * h, h)
    assert plant.x[0] == pytest.approx(0.1 * math.cos(2.0), abs=1e-12)


def test_a_diverged_motion_leaves_nan_and_a_genuine_error_is_raised():
    arm = Scara()
    arm.input["tau"][:] = 1e308  # the stage states overflow: math.cos(inf) inside D(q)
    arm.advance(0.0, 1.0)
    assert np.all(np.isnan(arm.x))

    class Broken(Scara):
        name = ""

        def derivatives(self, t, x):
            raise ValueError("a bug, not a divergence")

    with pytest.raises(ValueError, match="a bug"):
        Broken().advance(0.0, 1e-3)


def test_parameter_error_lives_in_plant_models_errors():
    assert ParameterError is errors.ParameterError


def test_a_trapezoidal_step_from_rest_converges_to_the_exact_implicit_trapezoid():
    """trapezoidal-tolerance-absolute. For x' = A x + B u from x = 0 the implicit trapezoid is
    x+ = (I - hA/2)^-1 h B u. At rest the iteration's tolerance is the absolute 1e-12 of
    ``TRAPEZOIDAL_TOLERANCE * (1 + max|x|)``; a purely relative one (zero at rest) leaves a few
    per cent of such steps alternating between two floating-point neighbours until "did not
    converge". 1000 random damped oscillators, each step must converge to the closed form."""
    from plant_models.integrators import trapezoidal_step

    rng = np.random.default_rng(2024)
    for _ in range(1000):
        k, c, u, h = rng.uniform(1, 1000), rng.uniform(0, 20), rng.uniform(-10, 10), rng.uniform(1e-4, 1e-2)
        x = trapezoidal_step(lambda t, x: [x[1], -k * x[0] - c * x[1] + u], 0.0, [0.0, 0.0], h)
        a = np.array([[0.0, 1.0], [-k, -c]])
        exact = np.linalg.solve(np.eye(2) - 0.5 * h * a, np.array([0.0, h * u]))
        np.testing.assert_allclose(x, exact, rtol=0, atol=1e-11)
