"""Adaptive fuzzy compensator of seed 004: Lyapunov matrix, adaptation target, closed loop."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controller_models.adaptive_fuzzy import ScaraAdaptiveFuzzy, error_dynamics, lyapunov_matrix
from controller_models.computed_torque import ScaraComputedTorque
from controller_models.references import JointReference3
from plant_models.base import ParameterError
from plant_models.disturbances import SquarePulse3
from plant_models.scara import Scara

TABLE_2 = dict(l1=0.4, l2=0.4, l3=0.3, m1=10.0, m2=10.0, m3=3.9, I1=0.88, I2=0.58, I3=0.15)
NOMINAL_90 = {k: 0.9 * v for k, v in TABLE_2.items()}


def closed_loop(reference, controller, plant, disturbance, h, stop):
    """Master semantics: plant and sources report at t_k, the controller computes tau(t_k) from
    q(t_k), the plant holds tau(t_k) and tau_dist(t_k) over [t_k, t_k + h); then all advance.
    Returns the tracking error e = q_ref - q at every t_k."""
    n = int(round(stop / h))
    errors = np.zeros((n + 1, 3))
    for k in range(n + 1):
        t = k * h
        reference.evaluate(t)
        plant.evaluate(t)
        for name in ("q_ref", "qd_ref", "qdd_ref"):
            controller.input[name][:] = reference.output[name]
        controller.input["q"][:] = plant.output["q"]
        controller.input["qd"][:] = plant.output["qd"]
        controller.evaluate(t)
        plant.input["tau"][:] = controller.output["tau"]
        plant.input["tau_dist"][:] = disturbance(t)
        errors[k] = reference.output["q_ref"] - plant.output["q"]
        if k < n:
            for model in (reference, controller, plant):
                model.advance(t, h)
    return errors


def test_lyapunov_matrix_solves_eq17_and_matches_the_closed_form():
    kp, kd = np.array([200.0, 150.0, 90.0]), np.array([20.0, 30.0, 12.0])
    a, b = error_dynamics(kp, kd)
    rng = np.random.default_rng(0)
    m = rng.normal(size=(6, 6))
    for q in (np.eye(6), m @ m.T + 0.5 * np.eye(6)):
        p = lyapunov_matrix(a, q)
        np.testing.assert_allclose(a.T @ p + p @ a, -q, atol=1e-10 * np.abs(q).max())
        np.testing.assert_array_equal(p, p.T)
        assert np.linalg.eigvalsh(p).min() > 0.0
    # Q = I decouples into 2x2 blocks per joint: from A^T P + P A = -I,
    # p12 = 1/(2 kp), p22 = (1 + 2 p12)/(2 kd), p11 = kd p12 + kp p22.
    p = lyapunov_matrix(a, np.eye(6))
    p12 = 1 / (2 * kp)
    p22 = (1 + 2 * p12) / (2 * kd)
    np.testing.assert_allclose(np.diag(p[3:, :3]), p12, rtol=1e-12)
    np.testing.assert_allclose(np.diag(p[3:, 3:]), p22, rtol=1e-12)
    np.testing.assert_allclose(np.diag(p[:3, :3]), kd * p12 + kp * p22, rtol=1e-12)
    controller = ScaraAdaptiveFuzzy(Kp=kp, Kd=kd)
    np.testing.assert_allclose(controller.P, p, rtol=1e-12)


def test_with_zero_estimate_the_law_is_plain_computed_torque():
    rng = np.random.default_rng(1)
    afc, ct = ScaraAdaptiveFuzzy(**NOMINAL_90), ScaraComputedTorque(**NOMINAL_90)
    for _ in range(5):
        afc.u[:] = ct.u[:] = rng.normal(size=15)
        afc.evaluate(0.0)
        ct.evaluate(0.0)
        np.testing.assert_allclose(afc.output["tau"], ct.output["tau"], rtol=1e-13)
        assert np.all(afc.output["f_hat"] == 0.0)


def test_estimate_converges_to_the_value_that_cancels_a_constant_uncertainty():
    # Robot held at q_d, constant disturbance d on the plant, nominal m3 at 90 %. At rest
    # (q'' = q' = 0) eq. (10) gives eta = D^(q_d)^-1 (G(q_d) - G^(q_d) - d); the adaptation must
    # drive f^ to eta and e to 0. Q = diag(I, 0.01 I) and gamma = 1e6 make the linearised loop
    # per joint, s^3 + kd s^2 + (kp + gamma p22) s + gamma p12, settle in ~1 s (poles -5 and
    # -7.5 +- 21i), so 4 s leave a residual far below the 1e-4 tolerance.
    q_d = np.array([0.3, -0.6, 0.05])
    d = np.array([2.0, -1.5, 3.0])
    nominal = dict(TABLE_2, m3=0.9 * 3.9)
    controller = ScaraAdaptiveFuzzy(gamma=1e6, Q=np.diag([1.0, 1.0, 1.0, 0.01, 0.01, 0.01]), **nominal)
    reference = JointReference3(profile=("step",) * 3, q0=q_d, q1=q_d)
    plant = Scara(q0=q_d)
    errors = closed_loop(reference, controller, plant, lambda t: d, h=1e-3, stop=4.0)
    model = Scara(**nominal)
    gravity_error = np.array([0.0, 0.0, -9.81 * (3.9 - 0.9 * 3.9)])
    eta = np.linalg.solve(model.mass_matrix(q_d), gravity_error - d)
    controller.evaluate(4.0)
    np.testing.assert_allclose(controller.output["f_hat"], eta, rtol=1e-4, atol=1e-6)
    assert np.abs(errors[-1]).max() < 1e-7
    assert np.abs(errors).max() > 1e-3  # the disturbance did displace the robot first


def test_adaptation_with_reversed_sign_diverges():
    # Same set-up with the sign of eq. (20) flipped: the estimate runs away from eta.
    q_d = np.array([0.3, -0.6, 0.05])
    controller = ScaraAdaptiveFuzzy(gamma=8000.0)
    controller._gain = -controller._gain
    reference = JointReference3(profile=("step",) * 3, q0=q_d, q1=q_d)
    errors = closed_loop(reference, controller, Scara(q0=q_d), lambda t: np.array([2.0, -1.5, 3.0]),
                         h=1e-3, stop=2.0)
    assert np.abs(errors[-1]).max() > 10 * np.abs(errors[:200]).max()


def test_compensator_tracks_better_than_computed_torque_under_uncertainty():
    # Seed 004 simulation 3 for 2 s (the largest errors occur in the first second): 90 %
    # nominal model, friction 0.2, 1 N.m square pulse, q_d = A (1 - cos(2 pi t / 5)).
    # With gamma = 8000, Q = I the adaptation adds gamma p22 = 201 to the effective stiffness
    # Kp = 200 (see the loop polynomial above), so errors should roughly halve; we require a
    # reduction by at least 30 % on every joint, and no larger RMS error.
    amplitude = (0.5, 0.5, 0.05)

    def run(controller):
        reference = JointReference3(profile=("sinusoid",) * 3, q0=amplitude, A=amplitude,
                                    phi=-math.pi / 2, omega=2 * math.pi / 5)
        pulse = SquarePulse3(amplitude=1.0, period=5.0)

        def disturbance(t):
            pulse.evaluate(t)
            return pulse.output["tau_dist"]

        return closed_loop(reference, controller, Scara(fv=0.2), disturbance, h=1e-3, stop=2.0)

    fl = run(ScaraComputedTorque(**NOMINAL_90))
    afc = run(ScaraAdaptiveFuzzy(**NOMINAL_90))
    assert np.all(np.abs(afc).max(axis=0) < 0.7 * np.abs(fl).max(axis=0))
    assert np.all(np.sqrt((afc**2).mean(axis=0)) < np.sqrt((fl**2).mean(axis=0)))


def test_adaptation_scale_multiplies_each_joints_error_in_the_adaptation_law_only():
    # eq. (20) with the error in other units: theta' = gamma zeta (S X)^T P B, S = diag(s, s).
    # With Q = I the closed form P (p12 = 1/(2 kp), p22 = (1 + 2 p12)/(2 kd), per joint) makes
    # column j of theta' equal gamma zeta s_j (p12 e_j + p22 e'_j): computed here by hand.
    scale = np.array([180.0 / math.pi, 180.0 / math.pi, 1000.0])
    rng = np.random.default_rng(3)
    inputs = rng.normal(scale=0.1, size=15)
    scaled, plain = ScaraAdaptiveFuzzy(adaptation_scale=scale), ScaraAdaptiveFuzzy()
    for controller in (scaled, plain):
        controller.u[:] = inputs
        controller.evaluate(0.0)
    np.testing.assert_array_equal(scaled.output["tau"], plain.output["tau"])  # the control law is SI
    zeta = scaled.basis(inputs[9:12])
    e = inputs[0:3] - inputs[9:12]   # q_ref - q
    ed = inputs[3:6] - inputs[12:15]  # qd_ref - qd
    kp, kd, gamma, h = plain.p.Kp, plain.p.Kd, plain.p.gamma, 1e-3   # defaults 200, 20, 8000
    p12 = 1 / (2 * kp)
    p22 = (1 + 2 * p12) / (2 * kd)
    for controller, s in ((scaled, scale), (plain, np.ones(3))):
        controller.advance(0.0, h)
        expected = h * gamma * np.outer(zeta, s * (p12 * e + p22 * ed))
        np.testing.assert_allclose(controller.theta, expected, rtol=1e-12, atol=1e-15)


def test_state_is_theta_and_evaluate_does_not_change_it():
    controller = ScaraAdaptiveFuzzy()
    controller.u[:] = np.linspace(-1.0, 1.0, 15)
    controller.evaluate(0.0)
    controller.advance(0.0, 1e-3)
    saved = controller.get_state()
    assert set(saved) == {"theta"} and np.array(saved["theta"]).shape == (27, 3)
    controller.evaluate(1e-3)
    tau = controller.output["tau"].copy()
    controller.evaluate(1e-3)
    np.testing.assert_array_equal(controller.output["tau"], tau)
    controller.advance(1e-3, 1e-3)
    controller.set_state(saved)
    controller.evaluate(1e-3)
    np.testing.assert_array_equal(controller.output["tau"], tau)


def test_initial_theta_and_fmi_scalar_parameters():
    theta0 = np.zeros((27, 3))
    theta0[13] = [0.5, -1.0, 2.0]  # rule (Z, Z, Z)
    controller = ScaraAdaptiveFuzzy.from_scalars({"theta0[14,1]": 0.5, "theta0[14,2]": -1.0,
                                                  "theta0[14,3]": 2.0, "Q[6,6]": 2.0, "xc[3]": 0.2})
    np.testing.assert_array_equal(controller.theta, theta0)
    assert controller.p.Q[5, 5] == 2.0 and controller.p.xc[2] == 0.2
    controller.u[:] = 0.0
    controller.evaluate(0.0)
    zeta = controller.basis(np.zeros(3))
    np.testing.assert_allclose(controller.output["f_hat"], zeta @ theta0, rtol=1e-15)


@pytest.mark.parametrize("values, message", [
    ({"Q": np.triu(np.ones((6, 6)))}, r"Q must be symmetric positive definite; it is not symmetric"),
    ({"Q": np.diag([1.0, 1.0, 1.0, 1.0, 1.0, -1.0])}, r"Q must be symmetric positive definite; its smallest"),
    ({"Q": np.zeros((6, 6))}, r"Q must be symmetric positive definite"),
    ({"sigma": (1.0, 0.0, 1.0)}, r"sigma\[2\] = 0 must be > 0"),
    ({"sigma": -1.0}, r"sigma\[1\] = -1 must be > 0"),
    ({"xc": (5.0, 5.0, 0.0)}, r"xc\[3\] = 0 must be > 0"),
    ({"adaptation_scale": (1.0, -1.0, 1.0)}, r"adaptation_scale\[2\] = -1 must be > 0"),
    ({"Kd": (20.0, 0.0, 20.0)}, r"Kp and Kd must be > 0"),
    ({"Q": np.eye(3)}, r"Q must have shape \(6, 6\)"),
])
def test_bad_parameters(values, message):
    with pytest.raises(ParameterError, match=message):
        ScaraAdaptiveFuzzy(**values)
