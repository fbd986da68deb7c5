"""Three-joint revolute arm of seed 003 (thesis ch. 2), torque- or voltage-driven.

Joint 1 turns the base (inertia ``J``) about the vertical; joints 2 and 3 pitch links 1
and 2 in the vertical plane of the base. ``theta2`` is the elevation of link 1 above the
horizontal and ``theta3`` the *absolute* elevation of link 2 (not its angle relative to
link 1), as the thesis' potential energy (eq. 2-6) shows. Point mass ``m1`` sits at the
end of link 1, point mass ``m2`` (payload included) at the end of link 2::

    K = 1/2 [J + m1 (l1 c2)^2 + m2 (l1 c2 + l2 c3)^2] th1'^2
        + 1/2 (m1 + m2) l1^2 th2'^2 + 1/2 m2 l2^2 th3'^2 + m2 l1 l2 cos(th2 - th3) th2' th3'
    P = m1 g l1 s2 + m2 g (l1 s2 + l2 s3)

    D(q) q'' + C(q, q') q' + G(q) + Fv q' = tau + tau_dist

with ``c_i = cos(theta_i)``, ``s_i = sin(theta_i)``. D, C (Christoffel symbols of D) and G
come from this one Lagrangian; the printed eqs. 2-8 ... 2-19 agree with it term by term
where they are legible (docs/fidelity.md).

Two actuator models, two catalogue classes:

:class:`RevoluteArm` (``revolute``)
    Torque-driven: the inputs ``tau[i]`` are joint torques, limited to ``+-tau_max``
    (ch. 5: actuator output range +-1000 N.m).
:class:`RevoluteArmDC` (``revolute_dc``)
    Voltage-driven, one geared DC motor per joint (eqs. 2-20 ... 2-24), the motor currents
    are three more states::

        L di/dt = v - R i - Kb th'     (v limited to +-Vmax)
        tau_m   = n Kt i               (joint torque)

    ``Kb`` is referred to the *joint* speed, as in eq. 2-24 where the back-EMF term is
    ``Kv th'`` with ``th'`` the joint velocity; the gear ratio ``n`` multiplies the motor
    torque (eq. 2-30: ``T_max = n Kt Vmax / R = 1000 N.m``). See docs/fidelity.md.

Both have outputs ``saturated[i]``: 1.0 if joint ``i``'s command was limited during the
communication step that ended at the output instant (plant outputs depend on the state
only, so the flag is recorded when the step is taken and reported one sample later).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from plant_models import ops
from plant_models.base import INTEGRATION_PARAMETERS, Parameter, ParameterError, Plant, Port

__all__ = [
    "LINKS_CH5", "LINKS_CH2", "RevoluteArm", "RevoluteArmDC",
    "forward_kinematics", "inverse_kinematics", "tip_position",
]

LINKS_CH5 = (0.6, 0.8)
"""(l1, l2) of the ch. 5 simulation set-up, behind the thesis' tables: the default."""
LINKS_CH2 = (0.8, 0.6)
"""(l1, l2) printed in ch. 2 (used there for the joint-2/joint-3 torque sizing)."""

RAD3 = ("rad", "rad", "rad")
RATE3 = ("rad/s", "rad/s", "rad/s")
TORQUE3 = ("N.m", "N.m", "N.m")


def _integration_parameters(default: str) -> tuple[Parameter, ...]:
    integrator, substeps = INTEGRATION_PARAMETERS
    return (Parameter(integrator.name, default, integrator.unit, integrator.description,
                      group=integrator.group, choices=integrator.choices), substeps)


def tip_position(theta1: Any, theta2: Any, theta3: Any, l1: float, l2: float, *,
                 cos: Callable = math.cos, sin: Callable = math.sin) -> tuple[Any, Any, Any]:
    """Tip position ``(x, y, z)`` of joint angles given as floats (or, with numpy's ``cos``
    and ``sin``, as arrays): ``rho = l1 cos th2 + l2 cos th3``,
    ``(rho cos th1, rho sin th1, l1 sin th2 + l2 sin th3)``."""
    reach = l1 * cos(theta2) + l2 * cos(theta3)
    return reach * cos(theta1), reach * sin(theta1), l1 * sin(theta2) + l2 * sin(theta3)


def forward_kinematics(q: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """Tip position ``(x, y, z)`` in the base frame (origin at joint 2, z up).

    Parameters
    ----------
    q : array_like, shape (3,) or (N, 3)
        Joint angles ``(theta1, theta2, theta3)``, theta3 absolute.
    l1, l2 : float
        Link lengths.

    Returns
    -------
    numpy.ndarray, shape (3,) or (N, 3)
    """
    q = np.asarray(q, dtype=float)
    return np.stack(tip_position(q[..., 0], q[..., 1], q[..., 2], l1, l2, cos=np.cos, sin=np.sin),
                    axis=-1)


def inverse_kinematics(p: np.ndarray, l1: float, l2: float, elbow: str = "up") -> np.ndarray:
    """Joint angles that put the tip at ``p`` (inverse of :func:`forward_kinematics`).

    Branch: ``theta1 = atan2(y, x)`` (the tip in front of the base, positive reach
    ``rho = sqrt(x^2 + y^2)``) and, in the vertical plane, the elbow above the line from
    joint 2 to the tip (``elbow="up"``: ``theta3 - theta2 <= 0``) or below it
    (``"down"``). theta1 is unwrapped along an (N, 3) path so that it is continuous.

    Parameters
    ----------
    p : array_like, shape (3,) or (N, 3)
        Tip positions.
    l1, l2 : float
        Link lengths.
    elbow : {"up", "down"}

    Returns
    -------
    numpy.ndarray, same shape as ``p``

    Raises
    ------
    ParameterError
        If a point is out of reach, on the base axis, or ``elbow`` is unknown.
    """
    if elbow not in ("up", "down"):
        raise ParameterError(f"elbow = {elbow!r}; valid: 'up', 'down'")
    p = np.asarray(p, dtype=float)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    rho = np.hypot(x, y)
    if np.any(rho < 1e-9):
        raise ParameterError("inverse_kinematics: a point lies on the base axis (theta1 undefined)")
    distance2 = rho**2 + z**2
    cos_rel = (distance2 - l1**2 - l2**2) / (2.0 * l1 * l2)
    if np.any(np.abs(cos_rel) > 1.0 + 1e-12):
        raise ParameterError(
            f"inverse_kinematics: a point is out of reach (|p| must be in [{abs(l1 - l2):g}, {l1 + l2:g}] m)")
    relative = np.arccos(np.clip(cos_rel, -1.0, 1.0))  # theta3 - theta2 up to sign
    if elbow == "up":
        relative = -relative
    th2 = np.arctan2(z, rho) - np.arctan2(l2 * np.sin(relative), l1 + l2 * np.cos(relative))
    th1 = np.arctan2(y, x)
    if th1.ndim:
        th1 = np.unwrap(th1)
    return np.stack([th1, th2, th2 + relative], axis=-1)


# (D11, D22, D23, D33, a2, a3, b, G2, G3): see RevoluteArm.dynamics_terms
DynamicsTerms = tuple[float, float, float, float, float, float, float, float, float]


class RevoluteArm(Plant):
    """Torque-driven 3-joint revolute arm of 003 ch. 2 with the ch. 5 parameters.

    Inputs ``tau[i]`` are limited to ``+-tau_max``; ``saturated[i]`` reports it.
    """

    name = "revolute"
    description = ("3-joint revolute arm of seed 003 (ch. 2 Lagrangian, ch. 5 set-up), "
                   "torque-driven, actuator range +-tau_max")
    physical_parameters: tuple[Parameter, ...] = (
        Parameter("J", 0.5, "kg.m2", "rotational inertia of the base about the vertical", min=0.0),
        Parameter("m1", 10.0, "kg", "point mass at the end of link 1 (M1)", min=0.0),
        Parameter("m2", 10.0, "kg", "point mass with payload at the end of link 2 (M2, ch. 5: 5-20 kg)",
                  min=5.0, max=20.0),
        Parameter("l1", LINKS_CH5[0], "m", "length of link 1 (ch. 5: 0.6; ch. 2 prints 0.8)", min=1e-3),
        Parameter("l2", LINKS_CH5[1], "m", "length of link 2 (ch. 5: 0.8; ch. 2 prints 0.6)", min=1e-3),
        Parameter("g", 9.8, "m/s2", "gravitational acceleration", min=0.0),
        Parameter("fv", (10.0, 10.0, 10.0), "N.m.s/rad", "viscous friction coefficient per joint",
                  min=0.0),
    )
    parameters = physical_parameters + (
        Parameter("tau_max", 1000.0, "N.m", "actuator output torque limit (ch. 5: +-1000 N.m)",
                  min=0.0),
        Parameter("q0", (0.0, 0.0, 0.0), RAD3, "initial joint angles (theta3 absolute)",
                  group="initial"),
        Parameter("qd0", (0.0, 0.0, 0.0), RATE3, "initial joint velocities", group="initial"),
    ) + _integration_parameters("trapezoidal")
    inputs = (
        Port("tau", 3, TORQUE3, "commanded joint torque"),
        Port("tau_dist", 3, TORQUE3, "external disturbance torque"),
    )
    outputs = (
        Port("q", 3, RAD3, "joint angle (theta3 absolute elevation of link 2)"),
        Port("qd", 3, RATE3, "joint velocity"),
        Port("saturated", 3, "", "1 if the command of joint i was limited in the last step"),
    )
    states = (
        Port("q", 3, RAD3, "joint angle"),
        Port("qd", 3, RATE3, "joint velocity"),
    )
    state_attributes = ("x", "saturation")

    def setup(self) -> None:
        super().setup()
        p = self.p
        self._l1, self._l2 = p.l1, p.l2
        self._m12_l1sq = (p.m1 + p.m2) * p.l1**2
        self._m2_l2sq = p.m2 * p.l2**2
        self._m2_l1l2 = p.m2 * p.l1 * p.l2
        self._g2 = (p.m1 + p.m2) * p.g * p.l1
        self._g3 = p.m2 * p.g * p.l2
        self._fv = np.array(p.fv, dtype=object if ops.TRACING else float)
        self._fv_terms = self._fv.tolist()
        self._tau_max = getattr(p, "tau_max", math.inf)  # the DC-motor arm limits voltages instead
        self._tau_dist = self.input["tau_dist"]

    def reset(self, t0: float) -> None:
        super().reset(t0)
        self.saturation = np.zeros(3)

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.p.q0, self.p.qd0])

    # -- dynamics terms (also used by controllers holding a nominal copy) ---------------------
    #
    # D, C and G element by element, in one function that evaluates each sine and cosine
    # once; the matrix forms below and the scalar hot path (bias_force, inverse_dynamics,
    # joint_acceleration) are both built from it.

    def dynamics_terms(self, q: Sequence[float]) -> DynamicsTerms:
        """The elements of D(q), C(q, q') and G(q): ``(D11, D22, D23, D33, a2, a3, b, G2, G3)``.

        ``D12 = D13 = 0`` and ``G1 = 0``. C(q, q') is linear in ``w = q'`` with
        ``a2 = dD11/dth2``, ``a3 = dD11/dth3`` and ``b = m2 l1 l2 sin(th2 - th3)``:
        ``C = [[(a2 w2 + a3 w3)/2, a2 w1/2, a3 w1/2], [-a2 w1/2, 0, b w3], [-a3 w1/2, -b w2, 0]]``.
        G = dP/dq.
        """
        p = self.p
        c2, s2, c3, s3 = ops.cos(q[1]), ops.sin(q[1]), ops.cos(q[2]), ops.sin(q[2])
        r1 = self._l1 * c2
        reach = r1 + self._l2 * c3
        d11 = p.J + p.m1 * r1 * r1 + p.m2 * reach * reach
        d23 = self._m2_l1l2 * ops.cos(q[1] - q[2])
        a2 = -2.0 * self._l1 * s2 * (p.m1 * self._l1 * c2 + p.m2 * reach)
        a3 = -2.0 * p.m2 * reach * self._l2 * s3
        b = self._m2_l1l2 * ops.sin(q[1] - q[2])
        return d11, self._m12_l1sq, d23, self._m2_l2sq, a2, a3, b, self._g2 * c2, self._g3 * c3

    def inertia_terms(self, q: Sequence[float]) -> tuple[float, float, float, float]:
        """The non-zero elements ``(D11, D22, D23, D33)`` of D(q)."""
        return self.dynamics_terms(q)[:4]

    def coriolis_terms(self, q: Sequence[float]) -> tuple[float, float, float]:
        """``(a2, a3, b)``: C(q, q') is linear in q' with these (see :meth:`dynamics_terms`)."""
        return self.dynamics_terms(q)[4:7]

    def gravity_terms(self, q: Sequence[float]) -> tuple[float, float]:
        """The non-zero elements ``(G2, G3)`` of G(q) = dP/dq."""
        return self.dynamics_terms(q)[7:]

    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """Inertia matrix D(q), symmetric positive definite (D12 = D13 = 0)."""
        d11, d22, d23, d33 = self.inertia_terms(q)
        return np.array([[d11, 0.0, 0.0], [0.0, d22, d23], [0.0, d23, d33]])

    def coriolis(self, q: Sequence[float], qd: Sequence[float]) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, q') from the Christoffel symbols of D."""
        a2, a3, b = self.coriolis_terms(q)
        w1, w2, w3 = float(qd[0]), float(qd[1]), float(qd[2])
        return np.array([
            [0.5 * (a2 * w2 + a3 * w3), 0.5 * a2 * w1, 0.5 * a3 * w1],
            [-0.5 * a2 * w1, 0.0, b * w3],
            [-0.5 * a3 * w1, -b * w2, 0.0],
        ])

    def gravity(self, q: Sequence[float]) -> np.ndarray:
        """Gravity vector G(q) = dP/dq."""
        return np.array([0.0, *self.gravity_terms(q)])

    def friction(self, qd: Sequence[float]) -> np.ndarray:
        """Viscous friction torque Fv q'."""
        return self._fv * np.asarray(qd, dtype=float)

    def _bias(self, terms: DynamicsTerms, qd: Sequence[float]) -> list[float]:
        """``C q' + G + Fv q'`` from :meth:`dynamics_terms`' ``terms``."""
        a2, a3, b, g2, g3 = terms[4:]
        w1, w2, w3 = qd
        fv1, fv2, fv3 = self._fv_terms
        return [(a2 * w2 + a3 * w3) * w1 + fv1 * w1,
                -0.5 * a2 * w1 * w1 + b * w3 * w3 + g2 + fv2 * w2,
                -0.5 * a3 * w1 * w1 - b * w2 * w2 + g3 + fv3 * w3]

    def bias_force(self, q: Sequence[float], qd: Sequence[float]) -> list[float]:
        """``C(q, q') q' + G(q) + Fv q'``: the joint torque at zero acceleration."""
        return self._bias(self.dynamics_terms(q), qd)

    def inverse_dynamics(self, q: Sequence[float], qd: Sequence[float],
                         qdd: Sequence[float]) -> list[float]:
        """``tau = D(q) q'' + C(q, q') q' + G(q) + Fv q'``."""
        terms = self.dynamics_terms(q)
        d11, d22, d23, d33 = terms[:4]
        b1, b2, b3 = self._bias(terms, qd)
        a1, a2, a3 = qdd
        return [d11 * a1 + b1, d22 * a2 + d23 * a3 + b2, d23 * a2 + d33 * a3 + b3]

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def potential_energy(self, q: np.ndarray) -> float:
        return float(self._g2 * math.sin(q[1]) + self._g3 * math.sin(q[2]))

    def energy(self, x: np.ndarray) -> float:
        """Mechanical energy K + P of the state ``x = (q, q', ...)`` (P = 0 at th2 = th3 = 0)."""
        return self.kinetic_energy(x[:3], x[3:6]) + self.potential_energy(x[:3])

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """Tip position (x, y, z); see :func:`forward_kinematics`."""
        return forward_kinematics(q, self._l1, self._l2)

    # -- state equation ------------------------------------------------------------------------

    def joint_acceleration(self, q: Sequence[float], qd: Sequence[float],
                           torque: Sequence[float]) -> list[float]:
        """q'' from ``D q'' = torque - C q' - G - Fv q'`` (D is block diagonal: 1 + 2x2)."""
        terms = self.dynamics_terms(q)
        d11, d22, d23, d33 = terms[:4]
        b1, b2, b3 = self._bias(terms, qd)
        f1, f2, f3 = torque[0] - b1, torque[1] - b2, torque[2] - b3
        det = d22 * d33 - d23 * d23
        return [f1 / d11, (d33 * f2 - d23 * f3) / det, (d22 * f3 - d23 * f2) / det]

    def applied_torque(self) -> list[float]:
        """Joint torque the actuators deliver: the command ``tau`` limited to +-tau_max, plus
        the disturbance ``tau_dist``."""
        limit = self._tau_max
        tau1, tau2, tau3, dist1, dist2, dist3 = self.u.tolist()  # inputs: tau, then tau_dist
        clip = ops.clip
        return [clip(tau1, limit) + dist1, clip(tau2, limit) + dist2, clip(tau3, limit) + dist3]

    def derivatives(self, t: float, x: Sequence[float]) -> list[float]:
        q1, q2, q3, w1, w2, w3 = x
        qdd = self.joint_acceleration((q1, q2, q3), (w1, w2, w3), self.applied_torque())
        return [w1, w2, w3, *qdd]

    def evaluate(self, t: float) -> None:
        super().evaluate(t)
        self.output["saturated"][:] = self.saturation

    def advance(self, t: float, dt: float) -> None:
        limit = self._tau_max
        tau1, tau2, tau3 = self.u.tolist()[:3]  # the commands, read as applied_torque reads them
        self.saturation[:] = [ops.fabs(tau1) > limit, ops.fabs(tau2) > limit, ops.fabs(tau3) > limit]
        super().advance(t, dt)


class RevoluteArmDC(RevoluteArm):
    """The revolute arm driven by three geared DC motors (003 eqs. 2-20 ... 2-24).

    Inputs ``v[i]`` are motor voltages limited to ``+-Vmax``; the motor currents are
    states; the joint torque is ``n Kt i``; the back-EMF ``Kb th'`` uses the joint speed.
    """

    name = "revolute_dc"
    description = ("3-joint revolute arm of seed 003 driven by geared DC motors (eqs. 2-20...2-24), "
                   "voltage inputs limited to +-Vmax")
    motor_parameters: tuple[Parameter, ...] = (
        Parameter("R", 1.0, "Ohm", "armature resistance", min=1e-9),
        Parameter("L", 0.025, "H", "armature inductance", min=1e-9),
        Parameter("Kb", 3.12, "V.s/rad", "back-EMF constant referred to the joint speed (thesis Kv)",
                  min=0.0),
        Parameter("Kt", 0.178, "N.m/A", "motor torque constant", min=0.0),
        Parameter("n", 156.0, "1", "gear ratio (joint torque = n Kt i)", min=1e-9),
        Parameter("Vmax", 36.0, "V", "supply voltage: input limit +-Vmax", min=0.0),
    )
    parameters = RevoluteArm.physical_parameters + motor_parameters + (
        Parameter("q0", (0.0, 0.0, 0.0), RAD3, "initial joint angles (theta3 absolute)",
                  group="initial"),
        Parameter("qd0", (0.0, 0.0, 0.0), RATE3, "initial joint velocities", group="initial"),
        Parameter("i0", (0.0, 0.0, 0.0), "A", "initial motor currents", group="initial"),
    ) + _integration_parameters("trapezoidal")
    inputs = (
        Port("v", 3, "V", "motor voltage"),
        Port("tau_dist", 3, TORQUE3, "external disturbance torque"),
    )
    outputs = (
        Port("q", 3, RAD3, "joint angle (theta3 absolute elevation of link 2)"),
        Port("qd", 3, RATE3, "joint velocity"),
        Port("i", 3, "A", "motor current"),
        Port("tau_m", 3, TORQUE3, "joint torque of the motor, n Kt i"),
        Port("saturated", 3, "", "1 if the voltage of joint i was limited in the last step"),
    )
    states = RevoluteArm.states + (Port("i", 3, "A", "motor current"),)

    def setup(self) -> None:
        super().setup()
        p = self.p
        self._v = self.input["v"]
        self._torque_per_ampere = p.n * p.Kt

    @property
    def stall_torque(self) -> float:
        """Joint torque at standstill and full voltage, ``n Kt Vmax / R`` (eq. 2-30)."""
        p = self.p
        return p.n * p.Kt * p.Vmax / p.R

    @property
    def electrical_time_constant(self) -> float:
        """``L / R`` (eq. 2-23)."""
        return self.p.L / self.p.R

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.p.q0, self.p.qd0, self.p.i0])

    def applied_voltage(self) -> list[float]:
        """Motor voltages: the command ``v`` limited to +-Vmax."""
        limit = self.p.Vmax
        clip = ops.clip
        return [clip(v, limit) for v in self._v.tolist()]

    def applied_torque(self) -> list[float]:
        """Not an input here: the motors' torque ``n Kt i`` depends on the currents, which are
        states (see :meth:`derivatives`)."""
        raise TypeError(f"{self.name} is driven by voltages; its joint torque n Kt i is a state")

    def derivatives(self, t: float, x: Sequence[float]) -> list[float]:
        p = self.p
        q1, q2, q3, w1, w2, w3, i1, i2, i3 = x
        n_kt = self._torque_per_ampere
        d1, d2, d3 = self._tau_dist.tolist()
        qdd = self.joint_acceleration((q1, q2, q3), (w1, w2, w3),
                                      (n_kt * i1 + d1, n_kt * i2 + d2, n_kt * i3 + d3))
        v1, v2, v3 = self.applied_voltage()
        R, L, Kb = p.R, p.L, p.Kb
        return [w1, w2, w3, *qdd,
                (v1 - R * i1 - Kb * w1) / L, (v2 - R * i2 - Kb * w2) / L, (v3 - R * i3 - Kb * w3) / L]

    def evaluate(self, t: float) -> None:
        x = self.x
        self.output["q"][:] = x[:3]
        self.output["qd"][:] = x[3:6]
        self.output["i"][:] = x[6:9]
        n_kt = self._torque_per_ampere
        self.output["tau_m"][:] = [n_kt * i for i in x[6:9].tolist()]  # element by element: also on symbols
        self.output["saturated"][:] = self.saturation

    def advance(self, t: float, dt: float) -> None:
        limit = self.p.Vmax
        self.saturation[:] = [ops.fabs(v) > limit for v in self._v.tolist()]
        Plant.advance(self, t, dt)
