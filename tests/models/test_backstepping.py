"""Backstepping (001 eqs. 18-25) and robust backstepping (eqs. 26-61) on the continuum robot.

The closed loop is run in the master's semantics (controller evaluated from the plant's
outputs at t_k, command held over [t_k, t_k + h)). With the exact model the error must
follow the closed-form solution of e'' + (Kp + Kd) e' + Kp Kd e = 0; the remaining
difference is the zero-order hold, first order in h.
"""
from __future__ import annotations

import numpy as np
import pytest

from controller_models.backstepping import (
    ContinuumBackstepping,
    ContinuumRobustBackstepping,
    lyapunov_weight,
    rise_time_double_pole,
)
from plant_models.base import ParameterError
from plant_models.continuum import Continuum

HOME = np.array([0.25, 0.22, 0.19, 0.0, 0.0, 0.0])
TARGET = np.array([0.28, 0.25, 0.22, 0.3, 0.3, 0.3])
PHYSICAL = ("m1", "m2", "m3", "I1", "I2", "I3", "k1", "k2", "c1", "c2")


def nominal_at(fraction: float) -> dict:
    """Nominal physical parameters at ``fraction`` of the plant's defaults (model error)."""
    p = Continuum().p
    return {name: np.asarray(getattr(p, name)) * fraction for name in PHYSICAL}


def closed_loop(controller, h: float, stop: float, plant: Continuum | None = None,
                target: np.ndarray = TARGET) -> dict[str, np.ndarray]:
    """Step from HOME to ``target`` at t = 0 (constant reference), master semantics."""
    plant = plant or Continuum(q0=tuple(HOME))
    n = int(round(stop / h))
    inp = controller.input
    inp["q_ref"][:] = target
    inp["qd_ref"][:] = 0.0
    inp["qdd_ref"][:] = 0.0
    q = np.empty((n + 1, 6))
    force = np.empty((n + 1, 6))
    for k in range(n + 1):
        plant.evaluate(k * h)
        inp["q"][:] = plant.output["q"]
        inp["qd"][:] = plant.output["qd"]
        controller.evaluate(k * h)
        plant.input["F"][:] = controller.output["F"]
        q[k], force[k] = plant.output["q"], controller.output["F"]
        if k < n:
            controller.advance(k * h, h)
            plant.advance(k * h, h)
    return {"time": np.arange(n + 1) * h, "q": q, "F": force}


def closed_form_error(t: np.ndarray, e0: np.ndarray, kp: float, kd: float) -> np.ndarray:
    """Solution of e'' + (kp + kd) e' + kp kd e = 0 with e(0) = e0, e'(0) = 0 (kp != kd)."""
    shape = (kd * np.exp(-kp * t) - kp * np.exp(-kd * t)) / (kd - kp)
    return np.outer(shape, e0)


def test_double_pole_rise_time_closed_form():
    # 10-90 % of 1 - (1 + x) exp(-x): x = 0.531812 and 3.889720.
    for x, level in ((0.5318116084, 0.1), (3.8897201699, 0.9)):
        assert 1 - (1 + x) * np.exp(-x) == pytest.approx(level, abs=1e-9)
    assert rise_time_double_pole(6.85) == pytest.approx((3.8897201699 - 0.5318116084) / 6.85, rel=1e-9)


def test_exact_model_gives_the_designed_linear_error_dynamics():
    kp, kd = 5.0, 9.0
    e0 = TARGET - HOME
    deviation = {}
    for h in (4e-4, 2e-4):
        run = closed_loop(ContinuumBackstepping(Kp=kp, Kd=kd), h, 1.0)
        error = TARGET - run["q"]
        deviation[h] = np.abs(error - closed_form_error(run["time"], e0, kp, kd)).max(axis=0) / np.abs(e0)
    # Zero-order hold at 5 kHz: below 0.5 % of the initial error on every coordinate...
    assert deviation[2e-4].max() < 0.005
    # ... and first order in h: halving h halves the deviation.
    ratio = deviation[4e-4] / deviation[2e-4]
    assert np.all((ratio > 1.6) & (ratio < 2.4)), ratio
    # The wrong order of 000 eq. 33 as printed, e'' + Kp Kd e' + (Kp + Kd) e = 0, is far off.
    wrong = closed_form_error(run["time"], e0, *np.roots([1.0, kp * kd, kp + kd]).real * -1)
    assert np.abs(error - wrong).max(axis=0).min() > 0.1 * np.abs(e0).min()


def test_lyapunov_weight_solves_the_lyapunov_equation_in_closed_form():
    kp, kd = np.array([4.0, 5.0]), np.array([6.0, 3.0])
    p_pos, p_vel = np.array([2.0, 7.0]), np.array([0.5, 1.5])
    weight = lyapunov_weight(kp, kd, np.concatenate([p_pos, p_vel]))
    # Per coordinate, A = [[0, 1], [-b, -a]], A^T Q + Q A = -diag(p1, p2):
    # Q12 = p1 / (2 b), Q22 = (2 Q12 + p2) / (2 a), no coupling between coordinates.
    b, a = kp * kd, kp + kd
    q12 = p_pos / (2 * b)
    q22 = (2 * q12 + p_vel) / (2 * a)
    np.testing.assert_allclose(weight, np.hstack([np.diag(q12), np.diag(q22)]), rtol=1e-10, atol=1e-14)


def test_robust_backstepping_removes_most_of_the_model_error_without_chattering():
    nominal = nominal_at(0.99)
    h, stop = 1e-3, 3.0
    plain = closed_loop(ContinuumBackstepping(**nominal), h, stop)
    robust = closed_loop(ContinuumRobustBackstepping(**nominal), h, stop)
    tail = plain["time"] > stop - 0.5
    plain_error = np.abs(TARGET - plain["q"][tail]).mean(axis=0)
    robust_error = np.abs(TARGET - robust["q"][tail]).mean(axis=0)
    assert plain_error.max() > 0.05 * np.abs(TARGET - HOME).max()  # the model error matters
    assert np.all(robust_error < 0.2 * plain_error)
    # Boundary layer: the command settles; no switching at the sampling rate.
    last = robust["time"] > stop - 1.0
    variation = np.abs(np.diff(robust["F"][last], axis=0)).sum(axis=0)
    assert variation.max() < 1e-3
    assert np.abs(robust["F"]).max() < 50.0
    # Without it (epsilon -> 0) the unit vector z/|z| switches every step near the target.
    chattering = closed_loop(ContinuumRobustBackstepping(epsilon=1e-12, **nominal), h, stop)
    assert np.abs(np.diff(chattering["F"][last], axis=0)).sum(axis=0).max() > 1.0


def test_reference_outside_the_working_range_is_a_clear_error():
    controller = ContinuumBackstepping()
    controller.input["q_ref"][:] = [0.28, 0.25, 0.22, 0.3, 0.3, 0.9]
    controller.input["q"][:] = HOME
    with pytest.raises(ParameterError, match=r"reference q_ref\[6\] = th3 = 0\.9 rad is outside the working range"):
        controller.evaluate(0.0)


def test_parameter_errors_are_clear():
    with pytest.raises(ParameterError, match="Kp and Kd must be positive"):
        ContinuumRobustBackstepping(Kp=0.0)
    with pytest.raises(ParameterError, match=r"epsilon = 0 must be positive"):
        ContinuumRobustBackstepping(epsilon=0.0)
    with pytest.raises(ParameterError, match=r"continuum_backstepping\.Kd\[\d\] = -1 is below its minimum 0"):
        ContinuumBackstepping(Kd=(6.85, 6.85, -1.0, 6.85, 6.85, 6.85))
    with pytest.raises(ParameterError, match=r"continuum\.l = 0 must be positive"):
        ContinuumBackstepping(l=0.0)  # the nominal model is checked like the plant


def test_bad_nominal_model_is_reported_as_the_controllers():
    from controller_models.backstepping import ContinuumBackstepping

    with pytest.raises(ParameterError, match=r"continuum_backstepping \(nominal model\): continuum\.s_min\[1\]"):
        ContinuumBackstepping(s_min=[0.5, 0.16, 0.14])
