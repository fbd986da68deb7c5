"""Continuum robot of seeds 001/000: physics checked against independent routes.

* energy conservation without damping, input and disturbance;
* D(q) symmetric positive definite over the working range; dD/dt - 2C skew-symmetric;
* D, C q' and the gravity forces against Pinocchio (a PZ-RY-PZ-RY-PZ-RY chain with point
  masses and rod inertias, written here from 001 eqs. 1-2);
* the whole Euler-Lagrange expression, G, the Rayleigh damping and the generalized forces
  against numerical derivatives of energies and of virtual work written here from the
  mass-point positions (no code shared with the model);
* F_coeff: det = l^3, invertible in every configuration; clear errors where it is not.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from plant_models.base import ParameterError
from plant_models.continuum import Continuum, check_working_range

RNG_SEED = 20240601


def random_configurations(robot: Continuum, n: int, seed: int = RNG_SEED) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = robot.p
    s = rng.uniform(p.s_min, p.s_max, size=(n, 3))
    th = rng.uniform(-p.theta_max, p.theta_max, size=(n, 3))
    return np.hstack([s, th])


# -- independent model: positions, energies, virtual work (001 eqs. 1-12) -------------------

def positions(q: np.ndarray) -> list[np.ndarray]:
    """Mass points m1, m2, m3 in the base frame (x along n1, z along n3 = gravity)."""
    s1, s2, s3, t1, t2 = q[:5]
    p1 = np.array([0.0, s1])
    p2 = np.array([s2 * math.sin(t1), s1 + s2 * math.cos(t1)])
    p3 = p2 + np.array([s3 * math.sin(t1 + t2), s3 * math.cos(t1 + t2)])
    return [p1, p2, p3]


def rod_angles(q: np.ndarray) -> np.ndarray:
    """Absolute angles of rods 1, 2, 3."""
    return np.array([q[3], q[3] + q[4], q[3] + q[4] + q[5]])


def numeric_jacobian(f, q: np.ndarray, step: float = 1e-6) -> np.ndarray:
    cols = []
    for k in range(len(q)):
        dq = np.zeros_like(q)
        dq[k] = step
        cols.append((np.asarray(f(q + dq)) - np.asarray(f(q - dq))) / (2 * step))
    return np.stack(cols, axis=-1)


def kinetic(p, q: np.ndarray, qd: np.ndarray) -> float:
    masses = (p.m1, p.m2, p.m3)
    energy = 0.0
    for i, mass in enumerate(masses):
        v = numeric_jacobian(lambda x, i=i: positions(x)[i], q) @ qd
        energy += 0.5 * mass * float(v @ v)
    omega = numeric_jacobian(rod_angles, q) @ qd
    return energy + 0.5 * float(np.array([p.I1, p.I2, p.I3]) @ omega**2)


def potential(p, q: np.ndarray) -> float:
    z = [pt[1] for pt in positions(q)]
    energy = -p.g * (p.m1 * z[0] + p.m2 * z[1] + p.m3 * z[2])
    for i in range(3):
        energy += 0.5 * p.k1[i] * (q[i] + p.l / 2 * q[3 + i] - p.s0[i]) ** 2
        energy += 0.5 * p.k2[i] * (q[i] - p.l / 2 * q[3 + i] - p.s0[i]) ** 2
    return energy


def rayleigh(p, qd: np.ndarray) -> float:
    return sum(0.5 * p.c1[i] * (qd[i] + p.l / 2 * qd[3 + i]) ** 2
               + 0.5 * p.c2[i] * (qd[i] - p.l / 2 * qd[3 + i]) ** 2 for i in range(3))


def virtual_work_force(p, q: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """Generalized force of module forces along each module's axis at its mass point and
    rod torques (l/2)(F1i - F2i) (001 eqs. 7-12), by the principle of virtual work."""
    directions = [np.array([0.0, 1.0]),
                  np.array([math.sin(q[3]), math.cos(q[3])]),
                  np.array([math.sin(q[3] + q[4]), math.cos(q[3] + q[4])])]
    jac_angles = numeric_jacobian(rod_angles, q)
    total = np.zeros(6)
    for i in range(3):
        f_sum, f_diff = forces[2 * i] + forces[2 * i + 1], forces[2 * i] - forces[2 * i + 1]
        jac = numeric_jacobian(lambda x, i=i: positions(x)[i], q)
        total += jac.T @ (f_sum * directions[i]) + jac_angles[i] * (p.l / 2 * f_diff)
    return total


# -- tests ------------------------------------------------------------------------------

def test_energy_is_conserved_without_damping_input_and_disturbance():
    robot = Continuum(c1=(0.0,) * 3, c2=(0.0,) * 3, q0=(0.27, 0.2, 0.17, 0.2, -0.3, 0.25),
                      qd0=(0.1, -0.2, 0.1, 0.5, -0.5, 1.0), substeps=2)
    h, steps = 1e-3, 5000
    e0 = robot.energy(robot.x)
    drift, kinetic_values = 0.0, []
    for k in range(steps):
        robot.advance(k * h, h)
        if k % 10 == 9:
            drift = max(drift, abs(robot.energy(robot.x) - e0))
            kinetic_values.append(robot.kinetic_energy(robot.x[:6], robot.x[6:]))
    t_max, t_min = max(kinetic_values), min(kinetic_values)
    assert t_max - t_min > 0.5 * t_max, "the motion must exchange energy for the test to mean anything"
    assert drift < 1e-6 * abs(e0)
    assert drift < 1e-6 * t_max


def test_mass_matrix_is_symmetric_positive_definite_over_the_working_range():
    robot = Continuum()
    for q in random_configurations(robot, 300):
        d = robot.mass_matrix(q)
        np.testing.assert_array_equal(d, d.T)
        assert np.linalg.eigvalsh(d).min() > 0.0


def test_mass_matrix_is_the_hessian_of_the_kinetic_energy_from_positions():
    robot = Continuum()
    for q in random_configurations(robot, 10):
        d_numeric = np.zeros((6, 6))
        basis = np.eye(6)
        for i in range(6):
            for j in range(6):
                # T is quadratic in q': T(ei + ej) - T(ei) - T(ej) = D_ij.
                d_numeric[i, j] = (kinetic(robot.p, q, basis[i] + basis[j])
                                   - kinetic(robot.p, q, basis[i]) - kinetic(robot.p, q, basis[j]))
        np.testing.assert_allclose(robot.mass_matrix(q), d_numeric, atol=1e-8)


def test_ddot_minus_2c_is_skew_symmetric():
    robot = Continuum()
    rng = np.random.default_rng(RNG_SEED + 1)
    for q in random_configurations(robot, 50):
        qd = rng.normal(size=6)
        step = 1e-6
        d_dot = (robot.mass_matrix(q + step * qd) - robot.mass_matrix(q - step * qd)) / (2 * step)
        n = d_dot - 2.0 * robot.coriolis(q, qd)
        assert np.abs(n + n.T).max() < 1e-7 * (1.0 + np.abs(d_dot).max())


def test_euler_lagrange_terms_match_numerical_derivatives_of_the_energies():
    """D q'' + C q' + G + B q' = d/dt dL/dq' - dL/dq + dR/dq' with L, R built from positions."""
    robot = Continuum()
    p = robot.p
    rng = np.random.default_rng(RNG_SEED + 2)
    lagrangian = lambda q, qd: kinetic(p, q, qd) - potential(p, q)  # noqa: E731
    step = 1e-4
    for q in random_configurations(robot, 4):
        qd, qdd = rng.normal(size=6), rng.normal(size=6)
        dl_dq = np.array([(lagrangian(q + step * e, qd) - lagrangian(q - step * e, qd)) / (2 * step)
                          for e in np.eye(6)])
        # dL/dq' is linear in q' (T quadratic): its derivative along the motion.
        def dl_dqd(x, v):
            return np.array([(lagrangian(x, v + step * e) - lagrangian(x, v - step * e)) / (2 * step)
                             for e in np.eye(6)])
        ddt = ((dl_dqd(q + step * qd, qd) - dl_dqd(q - step * qd, qd)) / (2 * step)
               + (dl_dqd(q, qd + step * qdd) - dl_dqd(q, qd - step * qdd)) / (2 * step))
        dr_dqd = np.array([(rayleigh(p, qd + step * e) - rayleigh(p, qd - step * e)) / (2 * step)
                           for e in np.eye(6)])
        expected = ddt - dl_dq + dr_dqd
        ours = (robot.mass_matrix(q) @ qdd + robot.coriolis(q, qd) @ qd + robot.gravity(q)
                + robot.friction(qd))
        np.testing.assert_allclose(ours, expected, rtol=1e-5, atol=1e-6 * np.abs(expected).max())


def test_potential_and_damping_match_their_energies():
    robot = Continuum()
    p = robot.p
    rng = np.random.default_rng(RNG_SEED + 3)
    for q in random_configurations(robot, 20):
        np.testing.assert_allclose(robot.gravity(q),
                                   numeric_jacobian(lambda x: potential(p, x), q), atol=1e-7)
        assert robot.potential_energy(q) == pytest.approx(potential(p, q), abs=1e-12)
        qd = rng.normal(size=6)
        np.testing.assert_allclose(robot.friction(qd),
                                   numeric_jacobian(lambda v: rayleigh(p, v), qd), atol=1e-8)


def test_dynamics_match_pinocchio():
    pin = pytest.importorskip("pinocchio")
    robot = Continuum()
    p = robot.p
    model = pin.Model()
    parent = 0
    rods = (p.I1, p.I2, p.I3)
    masses = (p.m1, p.m2, p.m3)
    for i in range(3):
        joint = model.addJoint(parent, pin.JointModelPZ(), pin.SE3.Identity(), f"s{i + 1}")
        model.appendBodyToJoint(joint, pin.Inertia(masses[i], np.zeros(3), np.zeros((3, 3))),
                                pin.SE3.Identity())
        parent = model.addJoint(joint, pin.JointModelRY(), pin.SE3.Identity(), f"th{i + 1}")
        model.appendBodyToJoint(parent, pin.Inertia(0.0, np.zeros(3), np.diag([0.0, rods[i], 0.0])),
                                pin.SE3.Identity())
    model.gravity.linear = np.array([0.0, 0.0, p.g])
    data = model.createData()
    order = [0, 3, 1, 4, 2, 5]  # pinocchio's (s1, th1, s2, th2, s3, th3) in our indices
    rng = np.random.default_rng(RNG_SEED + 4)
    for q in random_configurations(robot, 20):
        qd = rng.normal(size=6)
        mass = pin.crba(model, data, q[order])
        mass = np.triu(mass) + np.triu(mass, 1).T
        np.testing.assert_allclose(robot.mass_matrix(q)[np.ix_(order, order)], mass, atol=1e-12)
        nle = pin.nonLinearEffects(model, data, q[order], qd[order])
        ours = robot.coriolis(q, qd) @ qd + robot.gravity_force(q)
        np.testing.assert_allclose(ours[order], nle, atol=1e-11)


def test_forward_and_inverse_dynamics_match_pinocchio_aba_and_rnea():
    """The scalar hot path: joint_acceleration (the state equation) against Pinocchio's ABA
    and inverse_dynamics against RNEA, with the springs and dampers (which Pinocchio does
    not model) added as generalized forces from the matrix forms."""
    pin = pytest.importorskip("pinocchio")
    robot = Continuum()
    p = robot.p
    model = pin.Model()
    parent = 0
    for i, (mass, rod) in enumerate(zip((p.m1, p.m2, p.m3), (p.I1, p.I2, p.I3))):
        joint = model.addJoint(parent, pin.JointModelPZ(), pin.SE3.Identity(), f"s{i + 1}")
        model.appendBodyToJoint(joint, pin.Inertia(mass, np.zeros(3), np.zeros((3, 3))), pin.SE3.Identity())
        parent = model.addJoint(joint, pin.JointModelRY(), pin.SE3.Identity(), f"th{i + 1}")
        model.appendBodyToJoint(parent, pin.Inertia(0.0, np.zeros(3), np.diag([0.0, rod, 0.0])),
                                pin.SE3.Identity())
    model.gravity.linear = np.array([0.0, 0.0, p.g])
    data = model.createData()
    order = [0, 3, 1, 4, 2, 5]
    rng = np.random.default_rng(RNG_SEED + 7)
    for q in random_configurations(robot, 20):
        qd, qdd = rng.normal(size=6), rng.normal(size=6)
        elastic = robot.spring_force(q) + robot.friction(qd)
        rigid = np.empty(6)
        rigid[order] = pin.rnea(model, data, q[order], qd[order], qdd[order])
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), rigid + elastic, atol=1e-11)
        force = rng.normal(scale=5.0, size=6)
        expected = np.empty(6)
        expected[order] = pin.aba(model, data, q[order], qd[order], (force - elastic)[order])
        np.testing.assert_allclose(robot.joint_acceleration(q, qd, force), expected, rtol=1e-9, atol=1e-9)


def test_actuator_force_is_the_actuator_matrix_times_the_forces():
    robot = Continuum()
    rng = np.random.default_rng(RNG_SEED + 8)
    for q in random_configurations(robot, 20):
        forces = rng.normal(scale=10.0, size=6)
        np.testing.assert_allclose(robot.actuator_force(q, forces), robot.actuator_matrix(q) @ forces,
                                   rtol=1e-13, atol=1e-13)


def test_generalized_forces_match_virtual_work():
    robot = Continuum()
    rng = np.random.default_rng(RNG_SEED + 5)
    for q in random_configurations(robot, 20):
        forces = rng.normal(scale=10.0, size=6)
        np.testing.assert_allclose(robot.actuator_matrix(q) @ forces,
                                   virtual_work_force(robot.p, q, forces), atol=1e-7)


def test_actuator_matrix_has_determinant_l_cubed_and_is_inverted_exactly():
    robot = Continuum(l=0.05)
    rng = np.random.default_rng(RNG_SEED + 6)
    for q in random_configurations(robot, 100):
        matrix = robot.actuator_matrix(q)
        assert np.linalg.det(matrix) == pytest.approx(0.05**3, rel=1e-9)
        tau = rng.normal(size=6)
        np.testing.assert_allclose(matrix @ robot.actuator_forces(q, tau), tau, atol=1e-12)


def test_parameter_errors_are_clear():
    with pytest.raises(ParameterError, match=r"continuum\.l = 0 must be positive: det F_coeff = l\^3"):
        Continuum(l=0.0)
    with pytest.raises(ParameterError, match=r"continuum\.k1\[\d\] = -1 is below its minimum 0"):
        Continuum(k1=(-1.0, 150.0, 100.0))
    with pytest.raises(ParameterError, match=r"continuum\.c2\[\d\] = -0\.5 is below its minimum 0"):
        Continuum(c2=(4.0, 3.0, -0.5))
    with pytest.raises(ParameterError, match=r"continuum\.m2 = 0 must be positive"):
        Continuum(m2=0.0)
    with pytest.raises(ParameterError, match=r"continuum\.q0\[2\] = s2 = 0\.4 m is outside the working range \[0\.16, 0\.3\] m"):
        Continuum(q0=(0.25, 0.4, 0.19, 0.0, 0.0, 0.0))
    with pytest.raises(ParameterError, match=r"continuum\.q0\[6\] = th3 = 0\.6 rad is outside"):
        Continuum(q0=(0.25, 0.22, 0.19, 0.0, 0.0, 0.6))
    with pytest.raises(ParameterError, match="actuator length would be non-positive"):
        Continuum(s_min=(0.01, 0.16, 0.14), l=0.08, theta_max=(0.5, 0.5, 0.5))
    with pytest.raises(ParameterError, match="s_min < s_max"):
        Continuum(s_min=(0.35, 0.16, 0.14))


def test_step_target_outside_the_working_range_is_a_clear_error():
    Continuum.validate_target(np.array([0.28, 0.25, 0.22, 0.3, 0.3, 0.3]))
    with pytest.raises(ParameterError, match=r"step target\[4\] = th1 = -0\.7 rad is outside the working range \[-0\.5, 0\.5\] rad"):
        Continuum.validate_target(np.array([0.28, 0.25, 0.22, -0.7, 0.3, 0.3]))
    with pytest.raises(ParameterError, match=r"q1\[1\] = s1 = 0\.1 m"):
        Continuum.validate_target([0.1, 0.25, 0.22, 0.0, 0.0, 0.0], label="q1", s_min=(0.15, 0.15, 0.14))
    with pytest.raises(ParameterError, match="6 elements"):
        check_working_range(np.zeros(3), np.zeros(3), np.ones(3), np.ones(3))
