"""Three-link SCARA manipulator of seed 004 (revolute, revolute, prismatic).

Model (004 eq. 25 with friction and disturbance, as in eq. 1)::

    D(q) q'' + C(q, q') q' + G(q) + Fv q' = tau + tau_dist

Links 1 and 2 are uniform rods of mass ``m_i`` and length ``l_i`` rotating about vertical
axes, each with an additional rotational inertia ``I_i`` about the vertical; link 3 is a
point mass ``m3`` at the tip of link 2 that slides along the vertical (``q3`` positive
downwards, so gravity pulls in ``+q3``) and rotates with link 2 with inertia ``I3``.
D, C and G all come from the one Lagrangian below, so that ``dD/dt - 2C`` is
skew-symmetric. The printed D12 and D22 of 004 carry sign errors; see docs/fidelity.md.

Kinetic and potential energy::

    T = 1/2 q'^T D(q) q'
    V = -g m3 q3
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from plant_models import ops
from plant_models.base import INTEGRATION_PARAMETERS, Parameter, Plant, Port

JOINT_UNITS = ("rad", "rad", "m")
TORQUE_UNITS = ("N.m", "N.m", "N")


class Scara(Plant):
    """SCARA arm of 004 (table 2 parameters), joints RRP, viscous friction per joint."""

    name = "scara"
    description = "3-link SCARA (RRP) of seed 004, eq. (25), table 2 parameters"
    parameters = (
        Parameter("l1", 0.4, "m", "length of link 1", min=0.0),
        Parameter("l2", 0.4, "m", "length of link 2", min=0.0),
        Parameter("l3", 0.3, "m", "length (stroke) of link 3; kinematics only", min=0.0),
        Parameter("m1", 10.0, "kg", "mass of link 1 (uniform rod)", min=0.0),
        Parameter("m2", 10.0, "kg", "mass of link 2 (uniform rod)", min=0.0),
        Parameter("m3", 3.9, "kg", "mass of link 3 (point mass at the tip of link 2)", min=0.0),
        Parameter("I1", 0.88, "kg.m2", "additional inertia of link 1 about the vertical", min=0.0),
        Parameter("I2", 0.58, "kg.m2", "additional inertia of link 2 about the vertical", min=0.0),
        Parameter("I3", 0.15, "kg.m2", "inertia of link 3 about the vertical", min=0.0),
        Parameter("g", 9.81, "m/s2", "gravitational acceleration (along +q3)"),
        Parameter("fv", (0.0, 0.0, 0.0), ("N.m.s/rad", "N.m.s/rad", "N.s/m"),
                  "viscous friction coefficient per joint", min=0.0),
        Parameter("q0", (0.0, 0.0, 0.0), JOINT_UNITS, "initial joint position", group="initial"),
        Parameter("qd0", (0.0, 0.0, 0.0), ("rad/s", "rad/s", "m/s"), "initial joint velocity",
                  group="initial"),
    ) + INTEGRATION_PARAMETERS
    inputs = (
        Port("tau", 3, TORQUE_UNITS, "joint torque (joints 1, 2) and force (joint 3)"),
        Port("tau_dist", 3, TORQUE_UNITS, "external disturbance torque/force"),
    )
    outputs = (
        Port("q", 3, JOINT_UNITS, "joint position"),
        Port("qd", 3, ("rad/s", "rad/s", "m/s"), "joint velocity"),
    )
    states = (
        Port("q", 3, JOINT_UNITS, "joint position"),
        Port("qd", 3, ("rad/s", "rad/s", "m/s"), "joint velocity"),
    )

    def setup(self) -> None:
        super().setup()
        p = self.p
        # Constant coefficients of D: D11 = a + 2b cos q2, D12 = c + b cos q2, D22 = c.
        self._a = ((p.m1 / 3 + p.m2 + p.m3) * p.l1**2 + (p.m2 / 3 + p.m3) * p.l2**2
                   + p.I1 + p.I2 + p.I3)
        self._b = (p.m2 / 2 + p.m3) * p.l1 * p.l2
        self._c = (p.m2 / 3 + p.m3) * p.l2**2 + p.I2 + p.I3
        self._g3 = -p.g * p.m3
        self._fv = p.fv.tolist()

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.p.q0, self.p.qd0])

    # -- dynamics terms (also used by controllers holding a nominal copy) ---------------------
    #
    # D, C and G element by element; the matrix forms below and the scalar hot path
    # (bias_force, inverse_dynamics, joint_acceleration) are both built from these.

    def inertia_terms(self, q2: float) -> tuple[float, float, float, float]:
        """The non-zero elements ``(D11, D12, D22, D33)`` of D(q); ``D13 = D23 = 0``."""
        cos2 = ops.cos(q2)
        return self._a + 2.0 * self._b * cos2, self._c + self._b * cos2, self._c, self.p.m3

    def coriolis_terms(self, q2: float, qd1: float, qd2: float) -> tuple[float, float, float]:
        """The non-zero elements ``(C11, C12, C21)`` of C(q, q'), from the Christoffel symbols of D."""
        h = self._b * ops.sin(q2)
        return -h * qd2, -h * (qd1 + qd2), h * qd1

    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """Inertia matrix D(q), symmetric positive definite."""
        d11, d12, d22, d33 = self.inertia_terms(float(q[1]))
        return np.array([[d11, d12, 0.0], [d12, d22, 0.0], [0.0, 0.0, d33]])

    def coriolis(self, q: Sequence[float], qd: Sequence[float]) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, q') from the Christoffel symbols of D."""
        c11, c12, c21 = self.coriolis_terms(float(q[1]), float(qd[0]), float(qd[1]))
        return np.array([[c11, c12, 0.0], [c21, 0.0, 0.0], [0.0, 0.0, 0.0]])

    def gravity(self, q: Sequence[float]) -> np.ndarray:
        """Gravity vector G(q) = dV/dq."""
        return np.array([0.0, 0.0, self._g3])

    def friction(self, qd: Sequence[float]) -> np.ndarray:
        """Viscous friction torque Fv q'."""
        return self.p.fv * np.asarray(qd, dtype=float)

    def bias_force(self, q: Sequence[float], qd: Sequence[float]) -> list[float]:
        """``C(q, q') q' + G(q) + Fv q'``: the generalized force at zero acceleration."""
        w1, w2, w3 = qd
        c11, c12, c21 = self.coriolis_terms(q[1], w1, w2)
        fv1, fv2, fv3 = self._fv
        return [c11 * w1 + c12 * w2 + fv1 * w1,
                c21 * w1 + fv2 * w2,
                self._g3 + fv3 * w3]

    def inverse_dynamics(self, q: Sequence[float], qd: Sequence[float],
                         qdd: Sequence[float]) -> list[float]:
        """``tau = D(q) q'' + C(q, q') q' + G(q) + Fv q'`` (eq. 25 without disturbance)."""
        a1, a2, a3 = qdd
        d11, d12, d22, d33 = self.inertia_terms(q[1])
        b1, b2, b3 = self.bias_force(q, qd)
        return [d11 * a1 + d12 * a2 + b1, d12 * a1 + d22 * a2 + b2, d33 * a3 + b3]

    def joint_acceleration(self, q: Sequence[float], qd: Sequence[float],
                           force: Sequence[float]) -> list[float]:
        """``q''`` from ``D(q) q'' = force - C(q, q') q' - G(q) - Fv q'`` in closed form.

        D is a 2 x 2 block (the revolute joints) and the prismatic joint's ``m3``.
        """
        d11, d12, d22, d33 = self.inertia_terms(q[1])
        b1, b2, b3 = self.bias_force(q, qd)
        f1, f2, f3 = force[0] - b1, force[1] - b2, force[2] - b3
        det = d11 * d22 - d12 * d12
        return [(d22 * f1 - d12 * f2) / det, (d11 * f2 - d12 * f1) / det, f3 / d33]

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def potential_energy(self, q: np.ndarray) -> float:
        return -self.p.g * self.p.m3 * float(q[2])

    def energy(self, x: np.ndarray) -> float:
        """Total mechanical energy T + V of the state ``x = (q, q')``."""
        return self.kinetic_energy(x[:3], x[3:]) + self.potential_energy(x[:3])

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """Tool position (x, y, z) in the base frame, z up, with q3 = 0 at the base height."""
        p = self.p
        return np.array([
            p.l1 * ops.cos(q[0]) + p.l2 * ops.cos(q[0] + q[1]),
            p.l1 * ops.sin(q[0]) + p.l2 * ops.sin(q[0] + q[1]),
            -float(q[2]),
        ])

    # -- state equation ----------------------------------------------------------------------

    def derivatives(self, t: float, x: Sequence[float]) -> list[float]:
        q1, q2, q3, w1, w2, w3 = x
        tau1, tau2, tau3, dist1, dist2, dist3 = self.u.tolist()  # inputs: tau, then tau_dist
        qdd = self.joint_acceleration((q1, q2, q3), (w1, w2, w3),
                                      (tau1 + dist1, tau2 + dist2, tau3 + dist3))
        return [w1, w2, w3, *qdd]
