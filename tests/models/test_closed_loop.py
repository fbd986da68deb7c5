"""Closed loops that exercise what their controllers claim, against closed forms.

The papers' own experiments start on the reference with nothing to reject, so damping,
integral action and adaptation are hardly exercised by them (a wrong damping term in
computed torque passes simulation 1). Here every loop starts away from its reference or
carries a constant disturbance, and its error is compared with the solution of the error
dynamics the controller is designed to impose:

* computed torque, exact model, moving reference, initial offset: per joint
  e'' + Kd e' + Kp e = 0 (closed form by the matrix exponential);
* PID on a linear plant under a constant disturbance: the exactly discretised sampled loop;
  with Ki > 0 the error goes to zero, without it to the final-value-theorem offset;
* the adaptive fuzzy compensator under a constant disturbance: the third-order linear loop
  of its adaptation law (its estimate removes the error over time), plain FL keeping the
  offset -D^-1 d / Kp;
* the DC-motor arm: one joint under a voltage step against the closed form of the motor
  and the link; with the voltage FLC in the loop, the energy balances of the circuit
  (including the resistor's dissipation) and of the arm, and the steady state
  i = G(q) / (n Kt), v = R i + Kb q'.

The controllers are sampled (zero-order hold over the communication step h), so a
continuous-time closed form holds to O(h): each comparison also checks that the deviation
halves with h and that the Richardson combination 2 e(h/2) - e(h) matches far more tightly.
All runs go through ``robocosim.run`` on scenario files written here (FMU backend).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_lyapunov

import robocosim

TRACKING_CONNECTIONS = """
[connections]
"ref.q_ref" = "ctl.q_ref"
"ref.qd_ref" = "ctl.qd_ref"
"ref.qdd_ref" = "ctl.qdd_ref"
"plant.q" = "ctl.q"
"plant.qd" = "ctl.qd"
"ctl.tau" = "plant.tau"
"""


def run(tmp_path: Path, name: str, text: str, fmu_dir: Path, **overrides) -> "robocosim.Result":
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    result = robocosim.run(path, fmu_dir=fmu_dir, **overrides)["run"]
    assert result.completed, result.metadata["error"]
    return result


def columns(result, name: str, count: int = 3) -> np.ndarray:
    return result.timeseries[[f"{name}[{i}]" for i in range(1, count + 1)]].to_numpy()


def first_order_in_h(errors: dict[float, np.ndarray], closed_form: np.ndarray, scale: np.ndarray,
                     coarse_bound: float, richardson_bound: float) -> None:
    """``errors[h]`` (coarse h) and ``errors[h / 2]`` against the closed form at the coarse
    points: the deviation is below ``coarse_bound`` (relative to ``scale``), halves with h,
    and 2 e(h/2) - e(h) is within ``richardson_bound``."""
    coarse, fine = sorted(errors, reverse=True)
    e_coarse, e_fine = errors[coarse], errors[fine][::2]
    deviation = np.abs(e_coarse - closed_form).max(axis=0) / scale
    assert np.all(deviation < coarse_bound), deviation
    ratio = deviation / (np.abs(e_fine - closed_form).max(axis=0) / scale)
    assert np.all((ratio > 1.9) & (ratio < 2.1)), ratio
    residual = np.abs(2.0 * e_fine - e_coarse - closed_form).max(axis=0) / scale
    assert np.all(residual < richardson_bound), residual


# -- computed torque from an initial offset ---------------------------------------------------------

KP_CT, KD_CT = np.array([200.0, 400.0, 100.0]), np.array([20.0, 10.0, 30.0])  # zeta 0.71, 0.25, 1.5
Q0, QD0 = np.array([0.1, -0.1, 0.02]), np.array([0.2, 0.0, -0.05])

COMPUTED_TORQUE = f"""
[experiment]
step = 0.001
stop_time = 1.5

[components.ref]   # seed 004's trajectory: A (1 - cos(2 pi t / 5))
model = "joint_reference_3"
parameters = {{ profile = "sinusoid", A = [0.5, 0.5, 0.05], q0 = [0.5, 0.5, 0.05], omega = 1.2566370614359172, phi = -1.5707963267948966 }}

[components.ctl]   # the exact model, friction included
model = "scara_computed_torque"
parameters = {{ Kp = {KP_CT.tolist()}, Kd = {KD_CT.tolist()}, fv = 0.2 }}

[components.plant]
model = "scara"
parameters = {{ fv = 0.2, q0 = {Q0.tolist()}, qd0 = {QD0.tolist()} }}
{TRACKING_CONNECTIONS}
"""


def second_order_error(t: np.ndarray, kp: float, kd: float, e0: float, ed0: float) -> np.ndarray:
    """Solution of e'' + kd e' + kp e = 0 from (e0, ed0)."""
    a = np.array([[0.0, 1.0], [-kp, -kd]])
    return np.array([(expm(a * tk) @ [e0, ed0])[0] for tk in t])


def test_computed_torque_imposes_its_error_dynamics_from_an_initial_offset(tmp_path, fmu_dir):
    """Exact model, seed 004's moving reference, the arm starting 0.1 rad / 0.02 m off with
    a velocity offset, different gains per joint (under-, near-critically and over-damped):
    each joint's error is the closed form of e'' + Kd e' + Kp e = 0 from (e0, e'0), up to the
    zero-order hold (below 1.5 % of e0 at 1 ms, first order in h, Richardson to 1e-4)."""
    errors, t = {}, None
    for h in (1e-3, 5e-4):
        result = run(tmp_path, f"ct_{h:g}", COMPUTED_TORQUE, fmu_dir, step=h)
        errors[h] = columns(result, "ref.q_ref") - columns(result, "plant.q")
        t = result.timeseries.index.to_numpy() if h == 1e-3 else t
    assert np.abs(errors[1e-3][0] + Q0).max() == 0.0  # the reference starts at 0 at rest
    closed_form = np.column_stack([second_order_error(t, KP_CT[j], KD_CT[j], -Q0[j], -QD0[j]) for j in range(3)])
    first_order_in_h(errors, closed_form, np.abs(Q0), coarse_bound=0.015, richardson_bound=1e-4)


# -- PID under a constant disturbance ------------------------------------------------------------------

MASS, DAMPING, STIFFNESS = np.array([1.0, 0.5, 2.0]), np.array([0.3, 0.1, 0.0]), np.array([10.0, 0.0, 40.0])
KP_PID, KD_PID, KI_PID = np.array([400.0, 100.0, 900.0]), np.array([20.0, 5.0, 30.0]), np.array([2000.0, 300.0, 3000.0])
TARGET, DISTURBANCE = np.array([0.5, -0.2, 1.0]), np.array([8.0, -2.0, 10.0])

PID = f"""
[experiment]
step = 0.001
stop_time = 4.0

[components.ref]
model = "joint_reference_3"
parameters = {{ profile = "step", q1 = {TARGET.tolist()} }}

[components.dist]   # a constant force: the pulse's offset, no pulse
model = "square_pulse_3"
parameters = {{ amplitude = 0.0, offset = {DISTURBANCE.tolist()} }}

[components.ctl]
model = "scara_pid"
parameters = {{ Kp = {KP_PID.tolist()}, Kd = {KD_PID.tolist()}, Ki = @KI@ }}

[components.plant]
model = "mass_spring_damper_3"
parameters = {{ m = {MASS.tolist()}, c = {DAMPING.tolist()}, k = {STIFFNESS.tolist()}, substeps = 20 }}

[connections]
"ref.q_ref" = "ctl.q_ref"
"ref.qd_ref" = "ctl.qd_ref"
"plant.q" = "ctl.q"
"plant.qd" = "ctl.qd"
"ctl.tau" = "plant.tau"
"dist.tau_dist" = "plant.tau_dist"
"""


def sampled_pid_loop(ki: np.ndarray, h: float, steps: int) -> np.ndarray:
    """m q'' + c q' + k q = u_k + d with u_k = Kp e_k - Kd q'_k + Ki I_k held over each step,
    I_k+1 = I_k + h e_k (the controller's Euler integral), exactly discretised."""
    q = np.zeros((steps + 1, 3))
    for j in range(3):
        a = np.array([[0.0, 1.0], [-STIFFNESS[j] / MASS[j], -DAMPING[j] / MASS[j]]])
        b = np.array([0.0, 1.0 / MASS[j]])
        big = expm(np.block([[a, b[:, None]], [np.zeros((1, 3))]]) * h)
        phi, gamma = big[:2, :2], big[:2, 2]
        x, integral = np.zeros(2), 0.0
        for k in range(steps + 1):
            q[k, j] = x[0]
            e = TARGET[j] - x[0]
            u = KP_PID[j] * e - KD_PID[j] * x[1] + ki[j] * integral
            integral += h * e
            x = phi @ x + gamma * (u + DISTURBANCE[j])
    return q


@pytest.mark.parametrize("ki", [KI_PID, np.zeros(3)], ids=["with Ki", "without Ki"])
def test_pid_rejects_a_constant_disturbance_only_with_integral_action(ki, tmp_path, fmu_dir):
    """The sampled loop is the exact discretisation (to round-off); with Ki > 0 the error
    goes to zero, without it to the final-value-theorem offset e = (k r - d) / (Kp + k)."""
    result = run(tmp_path, "pid", PID.replace("@KI@", str(ki.tolist())), fmu_dir)
    q = columns(result, "plant.q")
    np.testing.assert_allclose(q, sampled_pid_loop(ki, 1e-3, len(q) - 1), rtol=0, atol=1e-10)
    final = TARGET - q[-1]
    if ki.any():
        assert np.all(np.abs(final) < 1e-6), final
    else:
        offset = (STIFFNESS * TARGET - DISTURBANCE) / (KP_PID + STIFFNESS)
        assert np.all(np.abs(offset) > 5e-3)
        np.testing.assert_allclose(final, offset, rtol=1e-6)


# -- the adaptive fuzzy compensator under a constant disturbance ----------------------------------------

KP_AFC, KD_AFC, GAMMA = 200.0, 20.0, 8e5
Q_WEIGHTS = (1.0, 0.01)  # Q = diag(1 (positions), 0.01 (velocities)): see the test's docstring
D_CONSTANT = np.array([2.0, 1.0, 5.0])  # N.m, N.m, N

AFC = f"""
[experiment]
step = 0.001
stop_time = 4.0

[components.ref]   # hold q = 0
model = "joint_reference_3"
parameters = {{ profile = "step", q1 = 0.0 }}

[components.dist]
model = "square_pulse_3"
parameters = {{ amplitude = 0.0, offset = {D_CONSTANT.tolist()} }}

[components.ctl]   # the exact model
model = "@MODEL@"
parameters = {{ Kp = {KP_AFC}, Kd = {KD_AFC}@ADAPTATION@ }}

[components.plant]
model = "scara"
{TRACKING_CONNECTIONS}
"dist.tau_dist" = "plant.tau_dist"
"""
ADAPTATION = (f', gamma = {GAMMA}, xc = 5.0, sigma = 1.0, '
              f'Q = {np.diag([Q_WEIGHTS[0]] * 3 + [Q_WEIGHTS[1]] * 3).tolist()}')


def afc_scenario(model: str, adaptation: str) -> str:
    return AFC.replace("@MODEL@", model).replace("@ADAPTATION@", adaptation)


def adaptive_loop_error(t: np.ndarray, w: float) -> np.ndarray:
    """e'' + Kd e' + Kp e = -f^ - w, f^' = gamma (p12 e + p22 e'), from rest: the loop of
    004 eqs. (9), (10), (20) per joint when the fuzzy basis is constant (zeta = e_ZZZ at q = 0)
    and the uncertainty is the constant w = D^-1 d. P solves A^T P + P A = -Q for the
    per-joint A = [[0, 1], [-Kp, -Kd]]."""
    a = np.array([[0.0, 1.0], [-KP_AFC, -KD_AFC]])
    p = solve_continuous_lyapunov(a.T, -np.diag(Q_WEIGHTS))
    loop = np.zeros((4, 4))  # (e, e', f^, 1)
    loop[:3, :3] = [[0.0, 1.0, 0.0], [-KP_AFC, -KD_AFC, -1.0], [GAMMA * p[0, 1], GAMMA * p[1, 1], 0.0]]
    loop[1, 3] = -w
    return np.array([(expm(loop * tk) @ [0.0, 0.0, 0.0, 1.0])[0] for tk in t])


def test_the_adaptive_compensator_removes_a_constant_disturbance_over_time(tmp_path, fmu_dir):
    """Exact model, a constant disturbance d, holding q = 0: plain feedback linearisation
    keeps the offset e = -w / Kp (w = D(0)^-1 d, the final value of e'' + Kd e' + Kp e = -w);
    with the compensator the error is the closed form of its adaptation loop, a third-order
    linear system whose estimate f^ integrates the error away (with Q = diag(1, 0.01) its
    slowest pole is at -4.7 1/s, so 4 s remove it; the paper's Q = I would need 20 s: docs/
    fidelity.md seed 004, item 12), up to the sampling (below 2 % of the peak at 1 ms, first
    order in h); at the end the error is below 1e-6 of plain FL's."""
    from plant_models.scara import Scara

    w = np.linalg.solve(Scara().mass_matrix(np.zeros(3)), D_CONSTANT)
    plain = run(tmp_path, "fl", afc_scenario("scara_computed_torque", ""), fmu_dir)
    plain_final = (columns(plain, "ref.q_ref") - columns(plain, "plant.q"))[-1]
    np.testing.assert_allclose(plain_final, -w / KP_AFC, rtol=1e-4)

    errors, t = {}, None
    for h in (1e-3, 5e-4):
        result = run(tmp_path, f"afc_{h:g}", afc_scenario("scara_adaptive_fuzzy", ADAPTATION),
                     fmu_dir, step=h)
        errors[h] = columns(result, "ref.q_ref") - columns(result, "plant.q")
        t = result.timeseries.index.to_numpy() if h == 1e-3 else t
    closed_form = np.column_stack([adaptive_loop_error(t, w[j]) for j in range(3)])
    peak = np.abs(closed_form).max(axis=0)
    first_order_in_h(errors, closed_form, peak, coarse_bound=0.02, richardson_bound=2e-4)
    assert np.all(np.abs(errors[1e-3][-1]) < 1e-6 * np.abs(plain_final))
    assert np.all(np.abs(errors[1e-3][t >= 3.0]).max(axis=0) < 1e-3 * peak)  # removed over time


# -- the DC-motor arm ---------------------------------------------------------------------------------

# seed 003, ch. 2 and 5 defaults of revolute_dc
N, KT, KB, R, L, FV = 156.0, 0.178, 3.12, 1.0, 0.025, 10.0
J, M1, M2, L1, L2, G = 0.5, 10.0, 10.0, 0.6, 0.8, 9.8

VOLTAGE_STEP = """
[experiment]
step = @H@
stop_time = 1.0

[components.src]   # 5 V on joint 1's motor from t = 0 (a step source used as a voltage)
model = "joint_reference_3r"
parameters = { profile = "step", q1 = [5.0, 0.0, 0.0] }

[components.plant]  # no gravity; joints 2 and 3 at 0, where nothing couples them to joint 1
model = "revolute_dc"
parameters = { g = 0.0 }

[connections]
"src.q_ref" = "plant.v"
"""


def test_one_joint_of_the_dc_motor_arm_follows_the_motor_closed_form(tmp_path, fmu_dir):
    """With g = 0 and links 2, 3 level and at rest, joint 1 is a rigid inertia
    D11 = J + m1 l1^2 + m2 (l1 + l2)^2 behind its motor: L i' = v - R i - Kb w,
    D11 w' = n Kt i - fv w, a linear system (closed form by the matrix exponential);
    the trapezoidal plant matches it to second order in h, and joints 2, 3 never move."""
    inertia = J + M1 * L1**2 + M2 * (L1 + L2) ** 2
    a = np.array([[0.0, 1.0, 0.0], [0.0, -FV / inertia, N * KT / inertia], [0.0, -KB / L, -R / L]])
    forced = np.zeros((4, 4))
    forced[:3, :3], forced[2, 3] = a, 5.0 / L
    deviation = {}
    for h in (1e-3, 5e-4):
        result = run(tmp_path, f"dc_{h:g}", VOLTAGE_STEP.replace("@H@", str(h)), fmu_dir)
        frame = result.timeseries
        t = frame.index.to_numpy()
        exact = np.array([expm(forced * tk) @ [0.0, 0.0, 0.0, 1.0] for tk in t])[:, :3]
        ours = frame[["plant.q[1]", "plant.qd[1]", "plant.i[1]"]].to_numpy()
        deviation[h] = np.abs(ours - exact).max(axis=0) / np.abs(exact).max(axis=0)
        assert np.abs(frame[["plant.q[2]", "plant.q[3]", "plant.i[2]", "plant.i[3]"]].to_numpy()).max() == 0.0
        np.testing.assert_allclose(frame["plant.tau_m[1]"], N * KT * frame["plant.i[1]"], rtol=1e-12)
    assert np.all(deviation[1e-3] < 1e-4), deviation[1e-3]
    ratio = deviation[1e-3] / deviation[5e-4]
    assert np.all((ratio > 3.8) & (ratio < 4.2)), ratio  # the trapezoidal rule: second order
    # the speed approaches n Kt v / (R fv + n Kt Kb) (steady state of the two equations)
    assert exact[-1, 1] == pytest.approx(N * KT * 5.0 / (R * FV + N * KT * KB), rel=2e-2)


START, END = [-0.5, 1.2, -1.0], [0.3, 1.4, -0.8]

VOLTAGE_FLC = f"""
[experiment]
step = 0.0005
stop_time = 3.0

[components.ref]   # a 1 s quintic move, then 2 s holding the end point
model = "joint_reference_3r"
parameters = {{ profile = "quintic", q0 = {START}, q1 = {END}, T = 1.0 }}

[components.ctl]
model = "revolute_flc_voltage"

[components.plant]  # the thesis' motors (Kb = 3.12 V.s/rad on the joint speed), plant at 0.1 ms
model = "revolute_dc"
parameters = {{ q0 = {START}, substeps = 5 }}

[connections]
"ref.q_ref" = "ctl.q_ref"
"ref.qd_ref" = "ctl.qd_ref"
"plant.q" = "ctl.q"
"plant.qd" = "ctl.qd"
"ctl.v" = "plant.v"
"""


def point_masses(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions of m1 (end of link 1) and m2 (end of link 2): th1 the base rotation, th2 the
    elevation of link 1, th3 the absolute elevation of link 2 (thesis eq. 2-6)."""
    t1, t2, t3 = q[..., 0], q[..., 1], q[..., 2]
    p1 = L1 * np.stack([np.cos(t2) * np.cos(t1), np.cos(t2) * np.sin(t1), np.sin(t2)], axis=-1)
    p2 = p1 + L2 * np.stack([np.cos(t3) * np.cos(t1), np.cos(t3) * np.sin(t1), np.sin(t3)], axis=-1)
    return p1, p2


def mechanical_energy(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Kinetic energy of the base inertia and of the two point masses (their velocities by
    central differences of their positions) plus their potential energy."""
    p1, p2 = point_masses(q)
    v1, v2 = np.zeros_like(p1), np.zeros_like(p2)
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = 1e-6
        (a1, a2), (b1, b2) = point_masses(q + dq), point_masses(q - dq)
        v1 += (a1 - b1) / 2e-6 * qd[:, j:j + 1]
        v2 += (a2 - b2) / 2e-6 * qd[:, j:j + 1]
    kinetic = 0.5 * J * qd[:, 0] ** 2 + 0.5 * M1 * (v1**2).sum(axis=1) + 0.5 * M2 * (v2**2).sum(axis=1)
    return kinetic + G * (M1 * p1[:, 2] + M2 * p2[:, 2])


def test_the_voltage_flc_drives_the_dc_motor_arm_with_balanced_energy(tmp_path, fmu_dir):
    """revolute_flc_voltage on revolute_dc through a 1 s move and a 2 s hold (no voltage
    limit reached). Per motor, the supplied energy int v i dt equals the resistor's
    dissipation int R i^2 dt plus the inductor's 1/2 L i^2 plus the back-EMF work
    int Kb q' i dt; the arm's mechanical energy changes by the work of the joint torques
    n Kt i less the friction fv q'^2 (energies of the point masses computed here from their
    positions, not from the model); and at rest at the end the motors carry the gravity
    torque, i = G(q) / (n Kt) with G = (0, (m1 + m2) g l1 cos th2, m2 g l2 cos th3), at the
    voltage v = R i + Kb q' (the circuit in steady state)."""
    result = run(tmp_path, "flc_dc", VOLTAGE_FLC, fmu_dir)
    t = result.timeseries.index.to_numpy()
    q, qd, i, v = (columns(result, name) for name in ("plant.q", "plant.qd", "plant.i", "ctl.v"))
    assert np.abs(columns(result, "plant.saturated")).max() == 0.0 and np.abs(v).max() < 36.0
    assert np.abs(q[-1] - END).max() < 0.1  # it follows (the thesis' Kb makes it sag under gravity)

    supplied = np.sum(v[:-1] * 0.5 * (i[:-1] + i[1:]) * np.diff(t)[:, None], axis=0)  # v held over each step
    resistor = np.trapezoid(R * i**2, t, axis=0)
    inductor = 0.5 * L * (i[-1] ** 2 - i[0] ** 2)
    back_emf = np.trapezoid(KB * qd * i, t, axis=0)
    assert np.all(resistor > 0.2 * supplied)  # the resistor takes a real share
    np.testing.assert_allclose(resistor + inductor + back_emf, supplied, rtol=1e-5)

    energy = mechanical_energy(q, qd)
    work = np.trapezoid(((N * KT * i - FV * qd) * qd).sum(axis=1), t)
    assert abs(energy[-1] - energy[0]) > 1.0  # the move lifts the masses
    assert energy[-1] - energy[0] == pytest.approx(work, rel=1e-4)

    assert np.abs(qd[-1]).max() < 1e-3  # at rest
    gravity = np.array([0.0, (M1 + M2) * G * L1 * math.cos(q[-1, 1]), M2 * G * L2 * math.cos(q[-1, 2])])
    np.testing.assert_allclose(i[-1], gravity / (N * KT), rtol=1e-3, atol=1e-4)
    np.testing.assert_allclose(v[-1], R * i[-1] + KB * qd[-1], rtol=1e-4, atol=1e-5)
