"""Self-tuning PI-like fuzzy backstepping of seed 000 on the continuum robot.

* with tuning and adaptation switched off it is the backstepping law with gains K1, K2;
* under a 1 % model error it removes BSC's steady-state error (000's claim), with the
  adapted parameters and the tuned gains staying inside their bounds;
* the adapted parameters and integrator states are the controller's FMU state.
"""
from __future__ import annotations

import numpy as np
import pytest
from test_backstepping import HOME, TARGET, closed_loop, nominal_at

from controller_models.backstepping import ContinuumBackstepping
from controller_models.self_tuning_backstepping import BASIS_SIZE, ContinuumSelfTuningBackstepping
from cosim.core.catalog import get_model
from plant_models.base import ParameterError


def test_without_tuning_and_adaptation_it_is_backstepping_with_gains_k1_k2():
    rng = np.random.default_rng(3)
    fixed = ContinuumSelfTuningBackstepping(K1=4.0, K2=7.0, GI=0.0, Gamma=0.0)
    plain = ContinuumBackstepping(Kp=4.0, Kd=7.0)
    for _ in range(5):
        values = {"q_ref": TARGET, "qd_ref": rng.normal(size=6), "qdd_ref": rng.normal(size=6),
                  "q": HOME + rng.normal(scale=0.01, size=6), "qd": rng.normal(size=6)}
        for controller in (fixed, plain):
            for name, value in values.items():
                controller.input[name][:] = value
            controller.evaluate(0.0)
        np.testing.assert_allclose(fixed.output["F"], plain.output["F"], rtol=1e-12, atol=1e-12)
        fixed.advance(0.0, 1e-3)
        assert not fixed.theta.any() and not fixed.nu.any()


def test_removes_the_steady_state_error_of_bsc_under_model_error():
    nominal = nominal_at(0.99)
    h, stop = 5e-4, 4.0
    step = TARGET - HOME
    plain = closed_loop(ContinuumBackstepping(**nominal), h, stop)
    controller = ContinuumSelfTuningBackstepping(**nominal)
    tuned = closed_loop(controller, h, stop)
    tail = plain["time"] > stop - 0.5
    plain_error = np.abs(TARGET - plain["q"][tail]).mean(axis=0) / np.abs(step)
    tuned_error = np.abs(TARGET - tuned["q"][tail]).mean(axis=0) / np.abs(step)
    assert plain_error.max() > 0.05  # BSC keeps a steady-state error of several percent
    assert tuned_error.max() < 0.01
    assert np.all(tuned_error < 0.25 * plain_error)
    p = controller.p
    assert np.all(np.abs(controller.theta) <= p.theta_bound[:, None])
    assert np.abs(controller.theta).max() > 0.0
    scale = controller.output["gain_scale"]
    assert np.all((scale >= 1.0) & (scale <= p.sigma_max)) and scale.max() > 1.0


def test_adapted_parameters_and_integrators_are_the_state():
    controller = ContinuumSelfTuningBackstepping()
    assert controller.state_attributes == ("nu", "theta")
    assert controller.theta.shape == (6, BASIS_SIZE)
    controller.input["q_ref"][:] = TARGET
    controller.input["q"][:] = HOME
    controller.evaluate(0.0)
    controller.advance(0.0, 1e-3)
    saved = controller.get_state()
    assert np.abs(saved["theta"]).max() > 0.0 and np.abs(saved["nu"]).max() > 0.0
    first = controller.output["F"].copy()
    controller.evaluate(1e-3)
    after = controller.output["F"].copy()
    controller.advance(1e-3, 1e-3)
    controller.set_state(saved)
    controller.evaluate(1e-3)
    np.testing.assert_array_equal(controller.output["F"], after)
    assert not np.array_equal(first, after)


def test_parameter_errors_are_clear():
    with pytest.raises(ParameterError, match=r"sigma_max = 0\.5 is below its minimum 1"):
        ContinuumSelfTuningBackstepping(sigma_max=0.5)
    with pytest.raises(ParameterError, match=r"Gamma\[\d\] = -1 is below its minimum 0"):
        ContinuumSelfTuningBackstepping(Gamma=(-1.0,) + (12.0,) * 5)


def test_self_tuning_gains_scale_with_the_magnitude_of_nu():
    """stbs-gain-scale-signed. With theta = 0 the self-tuning law is backstepping with gains
    K (1 + |nu|): for nu = +-0.5 it commands exactly what plain backstepping with
    Kp = Kd = 1.5 K commands."""
    tuned = get_model("continuum_self_tuning_backstepping")()
    plain = get_model("continuum_backstepping")(Kp=1.5 * tuned.p.K1, Kd=1.5 * tuned.p.K2)
    target = np.array([0.27, 0.23, 0.20, 0.05, -0.04, 0.03])
    for controller in (tuned, plain):
        controller.input["q_ref"][:] = target
        controller.input["q"][:] = target - np.array([0.01, -0.005, 0.004, 0.02, 0.01, -0.01])
        controller.input["qd"][:] = [0.02, 0.0, -0.01, 0.1, 0.0, 0.05]
    plain.evaluate(0.0)
    for nu in (0.5, -0.5):
        tuned.nu[:] = nu
        tuned.evaluate(0.0)
        np.testing.assert_allclose(tuned.output["F"], plain.output["F"], rtol=1e-12, atol=1e-12)
