"""Revolute arm of seed 003: Lagrangian dynamics against energy conservation, pinocchio and
the DC-motor closed forms."""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from cosim.core.catalog import get_model
from plant_models.base import ParameterError
from plant_models.revolute import (
    LINKS_CH2,
    LINKS_CH5,
    RevoluteArm,
    RevoluteArmDC,
    forward_kinematics,
    inverse_kinematics,
)

RNG = np.random.default_rng(3)


def random_state(n: int = 10) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(RNG.uniform(-math.pi, math.pi, 3), RNG.uniform(-3.0, 3.0, 3)) for _ in range(n)]


def free_motion(arm: RevoluteArm, h: float, duration: float) -> float:
    """Largest relative energy error over an unforced, frictionless motion."""
    e0 = arm.energy(arm.x)
    worst = 0.0
    for k in range(int(round(duration / h))):
        arm.advance(k * h, h)
        worst = max(worst, abs(arm.energy(arm.x) - e0) / abs(e0))
    return worst


def test_energy_is_conserved_without_friction_and_input():
    arm = RevoluteArm(fv=0.0, q0=(0.0, 0.3, -0.5), qd0=(1.0, -0.5, 2.0), integrator="rk4")
    assert free_motion(arm, 1e-3, 5.0) < 1e-6


def test_trapezoidal_energy_error_is_second_order():
    def drift(h: float) -> float:
        arm = RevoluteArm(fv=0.0, q0=(0.0, 0.3, -0.5), qd0=(1.0, -0.5, 2.0))
        assert arm.p.integrator == "trapezoidal"  # the thesis' Tustin rule is this plant's default
        return free_motion(arm, h, 1.0)

    ratio = drift(2e-3) / drift(1e-3)
    assert 3.5 < ratio < 4.5  # halving h divides a second-order error by 4


def test_friction_dissipates_at_the_rate_qd_fv_qd():
    arm = RevoluteArm(fv=(10.0, 10.0, 10.0), q0=(0.0, 0.4, -0.8), qd0=(1.0, 0.5, -1.0), integrator="rk4")
    x = arm.x.copy()
    h = 1e-4
    arm.advance(0.0, h)
    power = (arm.energy(arm.x) - arm.energy(x)) / h
    assert power == pytest.approx(-float(x[3:] @ (arm.p.fv * x[3:])), rel=1e-3)


@pytest.mark.parametrize("q, qd", random_state())
def test_mass_matrix_is_symmetric_positive_definite(q, qd):
    arm = RevoluteArm(m2=20.0)
    D = arm.mass_matrix(q)
    assert np.allclose(D, D.T)
    assert np.all(np.linalg.eigvalsh(D) > 0.0)


@pytest.mark.parametrize("q, qd", random_state())
def test_ddot_minus_2c_is_skew_symmetric(q, qd):
    arm = RevoluteArm(m2=7.0, l1=LINKS_CH2[0], l2=LINKS_CH2[1])
    eps = 1e-6
    d_dot = (arm.mass_matrix(q + eps * qd) - arm.mass_matrix(q - eps * qd)) / (2 * eps)
    N = d_dot - 2.0 * arm.coriolis(q, qd)
    assert np.allclose(N, -N.T, atol=1e-7)


def pinocchio_arm(arm: RevoluteArm) -> pin.Model:
    """The same point masses as a pinocchio chain with *relative* joint angles.

    Joint 1 turns about z and carries the base inertia J; joints 2 and 3 pitch about -y
    (positive angle raises the link); m1 sits at the end of link 1, m2 at the end of link 2.
    """
    p = arm.p
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -p.g])
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(j1, pin.Inertia(0.0, np.zeros(3), np.diag([0.0, 0.0, p.J])), pin.SE3.Identity())
    axis = np.array([0.0, -1.0, 0.0])
    j2 = model.addJoint(j1, pin.JointModelRevoluteUnaligned(axis), pin.SE3.Identity(), "shoulder")
    model.appendBodyToJoint(j2, pin.Inertia(p.m1, np.array([p.l1, 0.0, 0.0]), np.zeros((3, 3))),
                            pin.SE3.Identity())
    j3 = model.addJoint(j2, pin.JointModelRevoluteUnaligned(axis),
                        pin.SE3(np.eye(3), np.array([p.l1, 0.0, 0.0])), "elbow")
    model.appendBodyToJoint(j3, pin.Inertia(p.m2, np.array([p.l2, 0.0, 0.0]), np.zeros((3, 3))),
                            pin.SE3.Identity())
    return model


# pinocchio's coordinates p = (th1, th2, th3 - th2) = A q; velocities likewise; generalized
# forces map back with A^T (virtual work), so D = A^T M A, G = A^T G_p, C q' = A^T (C_p p').
ABSOLUTE_TO_RELATIVE = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 1.0]])


@pytest.mark.parametrize("links", [LINKS_CH5, LINKS_CH2])
def test_dynamics_agree_with_pinocchio(links):
    arm = RevoluteArm(J=0.7, m1=9.0, m2=15.0, l1=links[0], l2=links[1], fv=0.0)
    model = pinocchio_arm(arm)
    data = model.createData()
    A = ABSOLUTE_TO_RELATIVE
    for q, qd in random_state(8):
        pq, pv = A @ q, A @ qd
        M = pin.crba(model, data, pq)
        M = np.triu(M) + np.triu(M, 1).T
        gravity = pin.computeGeneralizedGravity(model, data, pq)
        nonlinear = pin.nonLinearEffects(model, data, pq, pv)
        assert np.allclose(arm.mass_matrix(q), A.T @ M @ A, atol=1e-10)
        assert np.allclose(arm.gravity(q), A.T @ gravity, atol=1e-10)
        assert np.allclose(arm.coriolis(q, qd) @ qd, A.T @ (nonlinear - gravity), atol=1e-10)
        tau = RNG.uniform(-200, 200, 3)
        qdd = np.array(arm.joint_acceleration(q, qd, tau))
        pa = pin.aba(model, data, pq, pv, np.linalg.solve(A.T, tau))
        assert np.allclose(A @ qdd, pa, atol=1e-9)


def test_inverse_dynamics_agrees_with_pinocchio_rnea_and_inverts_joint_acceleration():
    arm = RevoluteArm(J=0.7, m1=9.0, m2=15.0, fv=0.0)
    model = pinocchio_arm(arm)
    data = model.createData()
    A = ABSOLUTE_TO_RELATIVE
    rough = RevoluteArm(fv=(3.0, 5.0, 7.0))
    for q, qd in random_state(8):
        qdd = RNG.uniform(-10.0, 10.0, 3)
        tau = A.T @ pin.rnea(model, data, A @ q, A @ qd, A @ qdd)
        assert np.allclose(arm.inverse_dynamics(q, qd, qdd), tau, atol=1e-9)
        tau = rough.inverse_dynamics(q, qd, qdd)
        assert np.allclose(rough.joint_acceleration(q, qd, tau), qdd, atol=1e-9)
        assert np.allclose(tau, rough.mass_matrix(q) @ qdd + rough.coriolis(q, qd) @ qd
                           + rough.gravity(q) + rough.friction(qd), atol=1e-9)


def test_forward_kinematics_matches_pinocchio_tip():
    arm = RevoluteArm(l1=0.8, l2=0.6)
    model = pinocchio_arm(arm)
    frame = model.addFrame(pin.Frame("tip", 3, 0, pin.SE3(np.eye(3), np.array([0.6, 0.0, 0.0])),
                                     pin.FrameType.OP_FRAME))
    data = model.createData()
    for q, _ in random_state(5):
        pin.framesForwardKinematics(model, data, ABSOLUTE_TO_RELATIVE @ q)
        assert np.allclose(arm.forward_kinematics(q), data.oMf[frame].translation, atol=1e-12)


def test_payload_range_is_enforced():
    for m2 in (4.9, 20.5):
        with pytest.raises(ParameterError, match="m2"):
            RevoluteArm(m2=m2)
    with pytest.raises(ParameterError, match="integrator"):
        RevoluteArm(integrator="euler")


def test_torque_saturation_is_flagged_and_applied():
    arm = RevoluteArm(q0=(0.0, 0.5, -0.5))
    arm.input["tau"][:] = (2500.0, -300.0, -1000.0)
    arm.evaluate(0.0)
    assert np.all(arm.output["saturated"] == 0.0)  # nothing limited yet
    x0 = arm.x.copy()
    h = 1e-4
    arm.advance(0.0, h)
    arm.evaluate(h)
    assert list(arm.output["saturated"]) == [1.0, 0.0, 0.0]
    reference = RevoluteArm(q0=(0.0, 0.5, -0.5))
    reference.input["tau"][:] = (1000.0, -300.0, -1000.0)
    reference.advance(0.0, h)
    assert np.array_equal(arm.x, reference.x)
    assert not np.array_equal(arm.x, x0)


class HeldArmDC(RevoluteArmDC):
    """The DC-motor arm with its joints driven at constant speed (zero: locked rotor)."""

    def joint_acceleration(self, q, qd, torque):
        return 0.0, 0.0, 0.0


def locked_joint_currents(v: float, speed: float, h: float, duration: float) -> tuple[HeldArmDC, np.ndarray]:
    """Current history at a fixed joint speed."""
    dc = HeldArmDC(integrator="rk4", qd0=(speed,) * 3)
    dc.input["v"][:] = v
    out = []
    for k in range(int(round(duration / h))):
        dc.advance(k * h, h)
        out.append(dc.x[6:9].copy())
    return dc, np.array(out)


def test_dc_motor_reaches_stall_torque_with_time_constant_l_over_r():
    p = RevoluteArmDC().p
    h = 1e-4
    dc, currents = locked_joint_currents(p.Vmax, 0.0, h, 10 * p.L / p.R)
    stall = p.n * p.Kt * p.Vmax / p.R
    assert stall == pytest.approx(1000.0, rel=1e-3)  # thesis eq. 2-30: 156 * 0.178 * 36 / 1
    dc.evaluate(0.0)
    assert dc.output["tau_m"] == pytest.approx(stall * (1 - math.exp(-10)), rel=1e-6)
    tau_e = p.L / p.R
    at_tau = currents[int(round(tau_e / h)) - 1]
    assert at_tau == pytest.approx(p.Vmax / p.R * (1 - math.exp(-1)), rel=1e-6)


def test_back_emf_uses_the_joint_speed():
    p = RevoluteArmDC().p
    dc, currents = locked_joint_currents(20.0, 2.0, 1e-4, 20 * p.L / p.R)
    # steady state of L di/dt = v - R i - Kb th': (20 - 3.12 * 2) / 1 = 13.76 A
    assert currents[-1] == pytest.approx((20.0 - p.Kb * 2.0) / p.R * (1 - math.exp(-20)), rel=1e-6)


def test_voltage_saturation_is_flagged():
    dc = RevoluteArmDC()
    dc.input["v"][:] = (50.0, -36.0, -80.0)
    dc.advance(0.0, 1e-4)
    dc.evaluate(1e-4)
    assert list(dc.output["saturated"]) == [1.0, 0.0, 1.0]


def test_inverse_kinematics_inverts_forward_kinematics():
    for elbow in ("up", "down"):
        for l1, l2 in (LINKS_CH5, LINKS_CH2):
            q = np.column_stack([RNG.uniform(-3, 3, 50), RNG.uniform(-1.2, 1.2, 50), RNG.uniform(-2, 2, 50)])
            p = forward_kinematics(q, l1, l2)
            q_back = inverse_kinematics(p, l1, l2, elbow)
            assert np.allclose(forward_kinematics(q_back, l1, l2), p, atol=1e-12)
            relative = q_back[:, 2] - q_back[:, 1]
            assert np.all(relative <= 1e-12) if elbow == "up" else np.all(relative >= -1e-12)
    with pytest.raises(ParameterError, match="reach"):
        inverse_kinematics(np.array([2.0, 0.0, 0.0]), *LINKS_CH5)


def test_the_revolute_arm_limits_its_command_but_not_the_disturbance():
    """revolute-saturation-includes-disturbance. At rest at q = 0, joint 1 sees
    D11 = J + m1 l1^2 + m2 (l1 + l2)^2 = 0.5 + 3.6 + 19.6 = 23.7 kg.m2 and no other torque:
    a command of 2000 N.m is limited to 1000, the 300 N.m disturbance adds on top."""
    arm = get_model("revolute")()
    arm.input["tau"][:] = [2000.0, 0.0, 0.0]
    arm.input["tau_dist"][:] = [300.0, 0.0, 0.0]
    qdd1 = arm.derivatives(0.0, arm.x.tolist())[3]
    assert qdd1 == pytest.approx(1300.0 / 23.7, rel=1e-12)
