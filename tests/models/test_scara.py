"""SCARA dynamics of seed 004 against independent truth: energy conservation, the
structure of the Lagrangian model, and Pinocchio's rigid-body algorithms."""
from __future__ import annotations

import numpy as np
import pytest

from plant_models.base import ParameterError
from plant_models.scara import Scara

RNG = np.random.default_rng(2026)


def random_states(n: int = 20):
    for _ in range(n):
        q = RNG.uniform([-np.pi, -np.pi, -0.2], [np.pi, np.pi, 0.3])
        qd = RNG.uniform(-3.0, 3.0, 3)
        yield q, qd


def test_energy_is_conserved_without_input_or_friction():
    arm = Scara(q0=[0.3, -1.0, 0.05], qd0=[1.5, -2.0, 0.4], substeps=1)
    e0 = arm.energy(arm.x)
    h = 1e-3
    worst = 0.0
    for k in range(5000):
        arm.advance(k * h, h)
        worst = max(worst, abs(arm.energy(arm.x) - e0))
    assert worst / abs(e0) < 1e-6


def test_friction_dissipates_at_the_rate_of_its_power():
    arm = Scara(qd0=[1.0, 1.0, 0.0], fv=[0.5, 0.5, 0.5], g=0.0)
    x = arm.x.copy()
    h = 1e-4
    power = -float(x[3:] @ (arm.p.fv * x[3:]))
    arm.advance(0.0, h)
    assert (arm.energy(arm.x) - arm.energy(x)) / h == pytest.approx(power, rel=1e-3)


def test_mass_matrix_is_symmetric_positive_definite():
    arm = Scara()
    for q, _ in random_states():
        d = arm.mass_matrix(q)
        np.testing.assert_allclose(d, d.T, atol=0)
        assert np.all(np.linalg.eigvalsh(d) > 0)


def test_ddot_minus_2c_is_skew_symmetric():
    arm = Scara()
    eps = 1e-6
    for q, qd in random_states():
        d_dot = sum((arm.mass_matrix(q + eps * e) - arm.mass_matrix(q - eps * e)) / (2 * eps) * qd[k]
                    for k, e in enumerate(np.eye(3)))
        n = d_dot - 2 * arm.coriolis(q, qd)
        np.testing.assert_allclose(n + n.T, 0.0, atol=1e-8)


# seed 004, table 2 ("Actual parameters of links"): l, m, I of links 1-3
TABLE_2 = {"l1": 0.4, "l2": 0.4, "l3": 0.3, "m1": 10.0, "m2": 10.0, "m3": 3.9, "I1": 0.88, "I2": 0.58, "I3": 0.15}


def test_printed_d22_of_the_paper_is_not_an_inertia():
    """The paper prints D22 = -(m2/3 + m3) l2^2 + I2 + I3. A diagonal entry of an inertia
    matrix is twice the kinetic energy of a unit speed of that joint alone, so it is
    positive. Pinocchio's kinetic energy of the bodies the other printed terms imply
    (docs/fidelity.md) gives 2 T = (m2/3 + m3) l2^2 + I2 + I3 in every configuration: ours,
    with the sign of the l2^2 term the print lost. With table 2 the print is -0.43 kg.m2."""
    pin = pytest.importorskip("pinocchio")
    arm = Scara()
    assert {name: float(getattr(arm.p, name)) for name in TABLE_2} == TABLE_2  # the defaults are table 2
    _, model, data = pinocchio_scara(arm)
    p = arm.p
    printed_d22 = -(p.m2 / 3 + p.m3) * p.l2**2 + p.I2 + p.I3
    assert printed_d22 == pytest.approx(-0.43, abs=0.005)
    unit_speed_of_joint_2 = np.array([0.0, 1.0, 0.0])
    for q, _ in random_states(5):
        twice_kinetic = 2.0 * pin.computeKineticEnergy(model, data, q, unit_speed_of_joint_2)
        assert twice_kinetic == pytest.approx((p.m2 / 3 + p.m3) * p.l2**2 + p.I2 + p.I3, rel=1e-10)
        assert arm.mass_matrix(q)[1, 1] == pytest.approx(twice_kinetic, rel=1e-10)
        assert twice_kinetic > 0 > printed_d22


def pinocchio_scara(arm: Scara):
    pin = pytest.importorskip("pinocchio")
    p = arm.p
    model = pin.Model()
    rod = lambda m, l, extra: pin.Inertia(m, np.array([l / 2, 0.0, 0.0]),  # noqa: E731
                                          np.diag([1e-12, m * l**2 / 12, m * l**2 / 12 + extra]))
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "joint1")
    model.appendBodyToJoint(j1, rod(p.m1, p.l1, p.I1), pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([p.l1, 0.0, 0.0])), "joint2")
    model.appendBodyToJoint(j2, rod(p.m2, p.l2, p.I2), pin.SE3.Identity())
    downward = pin.SE3(pin.utils.rotate("x", np.pi), np.array([p.l2, 0.0, 0.0]))
    j3 = model.addJoint(j2, pin.JointModelPZ(), downward, "joint3")
    model.appendBodyToJoint(j3, pin.Inertia(p.m3, np.zeros(3), np.diag([1e-12, 1e-12, p.I3])), pin.SE3.Identity())
    model.gravity = pin.Motion(np.array([0.0, 0.0, -p.g, 0.0, 0.0, 0.0]))
    return pin, model, model.createData()


def test_dynamics_agree_with_pinocchio():
    arm = Scara()
    pin, model, data = pinocchio_scara(arm)
    for q, qd in random_states():
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        np.testing.assert_allclose(arm.mass_matrix(q), m, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(arm.gravity(q), pin.computeGeneralizedGravity(model, data, q), atol=1e-10)
        bias = pin.rnea(model, data, q, qd, np.zeros(3))  # C(q, qd) qd + G(q)
        np.testing.assert_allclose(arm.coriolis(q, qd) @ qd + arm.gravity(q), bias, rtol=1e-10, atol=1e-10)


def test_forward_dynamics_agree_with_pinocchio_aba():
    arm = Scara(fv=[0.0, 0.0, 0.0])
    pin, model, data = pinocchio_scara(arm)
    for q, qd in random_states(5):
        tau = RNG.uniform(-20, 20, 3)
        arm.input["tau"][:] = tau
        qdd = arm.derivatives(0.0, np.concatenate([q, qd]))[3:]
        np.testing.assert_allclose(qdd, pin.aba(model, data, q, qd, tau), rtol=1e-9, atol=1e-9)


def test_inverse_dynamics_and_bias_force_agree_with_pinocchio_rnea():
    """The scalar hot path (what computed torque evaluates) against Pinocchio's RNEA, and
    the viscous friction on top of it against the matrix forms."""
    arm = Scara()
    pin, model, data = pinocchio_scara(arm)
    for q, qd in random_states(10):
        qdd = RNG.uniform(-5.0, 5.0, 3)
        np.testing.assert_allclose(arm.inverse_dynamics(q, qd, qdd), pin.rnea(model, data, q, qd, qdd),
                                   rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(arm.bias_force(q, qd), pin.rnea(model, data, q, qd, np.zeros(3)),
                                   rtol=1e-10, atol=1e-10)
    rough = Scara(fv=[0.3, 0.2, 0.1])
    for q, qd in random_states(5):
        qdd = RNG.uniform(-5.0, 5.0, 3)
        tau = rough.mass_matrix(q) @ qdd + rough.coriolis(q, qd) @ qd + rough.gravity(q) + rough.friction(qd)
        np.testing.assert_allclose(rough.inverse_dynamics(q, qd, qdd), tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rough.joint_acceleration(q, qd, tau), qdd, rtol=1e-10, atol=1e-10)


def test_bad_parameters_are_clear_errors():
    with pytest.raises(ParameterError, match="m1 = -1 is below its minimum 0"):
        Scara(m1=-1.0)
    with pytest.raises(ParameterError, match="no parameter 'mass'.*valid: l1"):
        Scara(mass=1.0)
    with pytest.raises(ParameterError, match="unknown integrator 'euler'"):
        Scara(integrator="euler")
    with pytest.raises(ParameterError, match=r"fv must have shape \(3,\)"):
        Scara(fv=[0.1, 0.2])


def test_vector_element_errors_use_fmi_one_based_names():
    with pytest.raises(ParameterError, match=r"scara\.fv\[2\] = -0\.2 is below its minimum 0"):
        Scara(fv=[0.1, -0.2, 0.0])
