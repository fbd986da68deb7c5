"""Three-module planar continuum robot of seeds 001 and 000 (001 eqs. 1-16).

Each module ``i`` has two antagonistic actuators (spring ``k1[i]``/``k2[i]``, damper
``c1[i]``/``c2[i]``, force ``F1i``/``F2i``) a distance ``l`` apart, joined at the top by a
rigid rod of inertia ``I_i``; the module's mass ``m_i`` sits at the rod's centre.
Generalized coordinates ``q = (s1, s2, s3, th1, th2, th3)``: extension ``s_i`` of module
``i`` along its own axis and rotation ``th_i`` of its rod relative to the previous one.
Under the paper's small-angle assumption the two actuators of module ``i`` have lengths
``s_i + (l/2) th_i`` and ``s_i - (l/2) th_i``.

Positions in the base frame (``x`` along n1, ``z`` along n3, gravity along ``+z``, so the
arm hangs from its base; 001 eqs. 1-2 and their continuation for m3)::

    p1 = (0, s1)
    p2 = p1 + s2 (sin th1, cos th1)
    p3 = p2 + s3 (sin(th1 + th2), cos(th1 + th2))

Energies (001 eqs. 4-6, reconstructed; see docs/fidelity.md)::

    T = 1/2 sum_i m_i |p_i'|^2 + 1/2 I1 th1'^2 + 1/2 I2 (th1' + th2')^2
        + 1/2 I3 (th1' + th2' + th3')^2
    V = -g (m1 z1 + m2 z2 + m3 z3)
        + sum_i 1/2 k1[i] (s_i + l/2 th_i - s0[i])^2 + 1/2 k2[i] (s_i - l/2 th_i - s0[i])^2
    R = sum_i 1/2 c1[i] (s_i' + l/2 th_i')^2 + 1/2 c2[i] (s_i' - l/2 th_i')^2

Equations of motion (001 eq. 13 with the damping written separately and a disturbance
on the generalized forces)::

    D(q) q'' + C(q, q') q' + G(q) + B q' = F_coeff(q) F + tau_dist

with ``D = d2T/dq'2``, ``C`` from the Christoffel symbols of ``D`` (so ``dD/dt - 2C`` is
skew-symmetric), ``G = dV/dq`` (gravity and actuator springs, eq. 16), ``B = d2R/dq'2``
and ``F_coeff`` of eq. 14. ``det F_coeff = l^3``: the actuator matrix is invertible in
every configuration as long as ``l > 0``.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.linalg.lapack import dposv

from plant_models.base import INTEGRATION_PARAMETERS, Parameter, ParameterError, Plant, Port

__all__ = ["Continuum", "JOINT_UNITS", "FORCE_UNITS", "check_working_range"]

JOINT_UNITS = ("m", "m", "m", "rad", "rad", "rad")
RATE_UNITS = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
FORCE_UNITS = ("N", "N", "N", "N.m", "N.m", "N.m")
ACTUATOR_NAMES = ("F11", "F21", "F12", "F22", "F13", "F23")


def check_working_range(q: np.ndarray, s_min: np.ndarray, s_max: np.ndarray,
                        theta_max: np.ndarray, label: str = "q") -> None:
    """Raise ParameterError unless ``q = (s1, s2, s3, th1, th2, th3)`` is in the working range.

    Parameters
    ----------
    q : array_like, shape (6,)
        Configuration to check.
    s_min, s_max : array_like, shape (3,)
        Inclusive limits of the module extensions ``s_i`` (m).
    theta_max : array_like, shape (3,)
        Limit of ``|th_i|`` (rad).
    label : str
        What ``q`` is, for the message (``"q0"``, ``"step target q1"``).
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (6,):
        raise ParameterError(f"{label} must have 6 elements (s1, s2, s3, th1, th2, th3), got shape {q.shape}")
    values = q.tolist()
    for i in range(3):
        s, th = values[i], values[3 + i]
        if not s_min[i] <= s <= s_max[i]:
            raise ParameterError(
                f"{label}[{i + 1}] = s{i + 1} = {s:g} m is outside the working range "
                f"[{s_min[i]:g}, {s_max[i]:g}] m")
        if not abs(th) <= theta_max[i]:
            raise ParameterError(
                f"{label}[{i + 4}] = th{i + 1} = {th:g} rad is outside the working range "
                f"[-{theta_max[i]:g}, {theta_max[i]:g}] rad")


class Continuum(Plant):
    """Three-module continuum robot of 001 (lumped masses, antagonistic actuator pairs).

    Inputs are the six actuator forces ``F = (F11, F21, F12, F22, F13, F23)`` (positive
    extends the actuator, i.e. pushes along the module axis, the direction of gravity for
    the hanging arm) and a disturbance ``tau_dist`` on the six generalized forces. The
    default parameters are not the paper's (it prints none): modules of 0.19-0.25 m rest
    length and 0.3-0.6 kg on soft actuators (100-200 N/m), which sag 1.5-3.3 cm under
    gravity and have natural frequencies of 1-7 Hz; see docs/fidelity.md.

    The working range (``s_min``, ``s_max``, ``theta_max``) bounds where the small-angle
    model holds and the actuators have positive length; the initial state and, through
    the controllers, the reference must lie in it (:meth:`check_working_range`,
    :meth:`validate_target`).
    """

    name = "continuum"
    description = "3-module continuum robot of seeds 001/000 (eqs. 1-16), actuator forces F"
    parameters = (
        Parameter("l", 0.08, "m", "distance between the two actuators of a module (rod length)",
                  min=0.0),
        Parameter("m1", 0.6, "kg", "mass of module 1 (point at the centre of rod 1)", min=0.0),
        Parameter("m2", 0.45, "kg", "mass of module 2 (point at the centre of rod 2)", min=0.0),
        Parameter("m3", 0.3, "kg", "mass of module 3 (point at the centre of rod 3)", min=0.0),
        Parameter("I1", 9.6e-4, "kg.m2", "moment of inertia of rod 1 about its centre (m1 (l/2)^2)", min=0.0),
        Parameter("I2", 7.2e-4, "kg.m2", "moment of inertia of rod 2 about its centre (m2 (l/2)^2)", min=0.0),
        Parameter("I3", 4.8e-4, "kg.m2", "moment of inertia of rod 3 about its centre (m3 (l/2)^2)", min=0.0),
        Parameter("k1", (200.0, 150.0, 100.0), "N/m", "spring constant k_1,i of actuator 1 of module i",
                  min=0.0),
        Parameter("k2", (200.0, 150.0, 100.0), "N/m", "spring constant k_2,i of actuator 2 of module i",
                  min=0.0),
        Parameter("c1", (4.0, 3.0, 2.0), "N.s/m", "damping coefficient c_1,i of actuator 1 of module i",
                  min=0.0),
        Parameter("c2", (4.0, 3.0, 2.0), "N.s/m", "damping coefficient c_2,i of actuator 2 of module i",
                  min=0.0),
        Parameter("s0", (0.25, 0.22, 0.19), "m", "rest length s_0i of the actuators of module i",
                  min=0.0),
        Parameter("g", 9.81, "m/s2", "gravitational acceleration (along +n3, the arm hangs)"),
        Parameter("s_min", (0.18, 0.16, 0.14), "m", "working range: smallest extension s_i"),
        Parameter("s_max", (0.34, 0.30, 0.26), "m", "working range: largest extension s_i"),
        Parameter("theta_max", (0.5, 0.5, 0.5), "rad", "working range: largest |th_i| (small angles)"),
        Parameter("q0", (0.25, 0.22, 0.19, 0.0, 0.0, 0.0), JOINT_UNITS,
                  "initial configuration (s1, s2, s3, th1, th2, th3)", group="initial"),
        Parameter("qd0", (0.0,) * 6, RATE_UNITS, "initial velocity", group="initial"),
    ) + INTEGRATION_PARAMETERS
    inputs = (
        Port("F", 6, "N", "actuator forces (F11, F21, F12, F22, F13, F23)"),
        Port("tau_dist", 6, FORCE_UNITS, "external disturbance on the generalized forces"),
    )
    outputs = (
        Port("q", 6, JOINT_UNITS, "generalized coordinates (s1, s2, s3, th1, th2, th3)"),
        Port("qd", 6, RATE_UNITS, "generalized velocities"),
    )
    states = outputs

    def setup(self) -> None:
        super().setup()
        p = self.p
        for name in ("m1", "m2", "m3", "I1", "I2", "I3"):
            if getattr(p, name) <= 0.0:
                raise ParameterError(
                    f"{self.name}.{name} = {getattr(p, name):g} must be positive "
                    "(D(q) is singular otherwise)")
        if p.l <= 0.0:
            raise ParameterError(
                f"{self.name}.l = {p.l:g} must be positive: det F_coeff = l^3, so the "
                "actuator forces cannot produce every generalized force otherwise")
        for i in range(3):
            if not 0.0 < p.s_min[i] < p.s_max[i]:
                raise ParameterError(
                    f"{self.name}.s_min[{i + 1}] = {p.s_min[i]:g} and s_max[{i + 1}] = "
                    f"{p.s_max[i]:g} must satisfy 0 < s_min < s_max")
            if not 0.0 < p.theta_max[i] <= math.pi / 2:
                raise ParameterError(
                    f"{self.name}.theta_max[{i + 1}] = {p.theta_max[i]:g} must be in (0, pi/2]")
            if p.s_min[i] - 0.5 * p.l * p.theta_max[i] <= 0.0:
                raise ParameterError(
                    f"{self.name}: s_min[{i + 1}] - l/2 theta_max[{i + 1}] = "
                    f"{p.s_min[i] - 0.5 * p.l * p.theta_max[i]:g} m; an actuator length would "
                    "be non-positive inside the working range (raise s_min or lower theta_max)")
        check_working_range(p.q0, p.s_min, p.s_max, p.theta_max, f"{self.name}.q0")
        half = 0.5 * p.l
        self._half_l = half
        self._mass_sum = (p.m1 + p.m2 + p.m3, p.m2 + p.m3, p.m3)
        self._damping = self._rayleigh_matrix(p.c1, p.c2)
        # B is block diagonal per module: ((B[i,i], B[i,3+i]), (B[3+i,i], B[3+i,3+i]))
        self._damping_blocks = [(float(self._damping[i, i]), float(self._damping[i, 3 + i]),
                                 float(self._damping[3 + i, 3 + i])) for i in range(3)]
        self._springs = list(zip(p.k1.tolist(), p.k2.tolist(), p.s0.tolist()))
        self._limits = (p.s_min.tolist(), p.s_max.tolist(), p.theta_max.tolist())
        self._F = self.input["F"]
        self._tau_dist = self.input["tau_dist"]

    def _rayleigh_matrix(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``d2/dq'2`` of ``sum 1/2 a_i (s_i' + l/2 th_i')^2 + 1/2 b_i (s_i' - l/2 th_i')^2``."""
        half = self._half_l
        matrix = np.zeros((6, 6))
        for i in range(3):
            matrix[i, i] = a[i] + b[i]
            matrix[i, 3 + i] = matrix[3 + i, i] = half * (a[i] - b[i])
            matrix[3 + i, 3 + i] = half * half * (a[i] + b[i])
        return matrix

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.p.q0, self.p.qd0])

    # -- working range ------------------------------------------------------------------------

    def check_working_range(self, q: np.ndarray, label: str = "q") -> None:
        """Raise ParameterError unless ``q`` lies in this robot's working range."""
        check_working_range(q, *self._limits, label)

    @classmethod
    def validate_target(cls, q: np.ndarray, label: str = "step target", **parameters: Any) -> None:
        """Check a target configuration against the working range of a robot with ``parameters``.

        For the scenario layer: ``Continuum.validate_target(q1, s_max=...)`` raises
        ParameterError (one line, naming the coordinate and the range) when ``q1`` is
        outside the working range.
        """
        cls(**parameters).check_working_range(q, label)

    # -- dynamics terms (also used by controllers holding a nominal copy) ---------------------
    #
    # D, C, G, B and F_coeff element by element; the matrix forms and the hot path
    # (bias_force, inverse_dynamics, joint_acceleration, actuator_force) are built from these.

    def inertia_rows(self, q: Sequence[float]) -> tuple[tuple[float, ...], ...]:
        """D(q) (001 eq. 15, corrected) element by element, as six rows (it is symmetric)."""
        p = self.p
        s2, s3, th1, th2 = q[1], q[2], q[3], q[4]
        s1_, c1_ = math.sin(th1), math.cos(th1)
        s2_, c2_ = math.sin(th2), math.cos(th2)
        s12, c12 = math.sin(th1 + th2), math.cos(th1 + th2)
        m3, m23, I3 = p.m3, p.m2 + p.m3, p.I3
        d00 = p.m1 + m23
        d01 = m23 * c1_
        d02 = m3 * c12
        d03 = -m23 * s2 * s1_ - m3 * s3 * s12
        d04 = -m3 * s3 * s12
        d11 = m23
        d12 = m3 * c2_
        d13 = -m3 * s3 * s2_
        d14 = -m3 * s3 * s2_
        d22 = m3
        d23 = m3 * s2 * s2_
        inertia = p.I2 + I3 + m3 * s3 * (s3 + s2 * c2_)
        d33 = p.I1 + inertia + m23 * s2 * s2 + m3 * s3 * s2 * c2_
        d34 = inertia
        d44 = p.I2 + I3 + m3 * s3 * s3
        return ((d00, d01, d02, d03, d04, 0.0),
                (d01, d11, d12, d13, d14, 0.0),
                (d02, d12, d22, d23, 0.0, 0.0),
                (d03, d13, d23, d33, d34, I3),
                (d04, d14, 0.0, d34, d44, I3),
                (0.0, 0.0, 0.0, I3, I3, I3))

    def coriolis_rows(self, q: Sequence[float], qd: Sequence[float]) -> tuple[tuple[float, ...], ...]:
        """C(q, q') from the Christoffel symbols of D, element by element, as six rows."""
        p = self.p
        m3, m23 = p.m3, p.m2 + p.m3
        s2, s3, th1, th2 = q[1], q[2], q[3], q[4]
        ds2, ds3, dt1, dt2 = qd[1], qd[2], qd[3], qd[4]
        S1, C1 = math.sin(th1), math.cos(th1)
        S2, C2 = math.sin(th2), math.cos(th2)
        S12, C12 = math.sin(th1 + th2), math.cos(th1 + th2)
        dt12 = dt1 + dt2
        c01 = -m23 * S1 * dt1
        c02 = -m3 * S12 * dt12
        c04 = -m3 * (C12 * s3 * dt12 + S12 * ds3)
        c03 = -m23 * (C1 * s2 * dt1 + S1 * ds2) + c04
        c12 = -m3 * S2 * dt12
        c14 = -m3 * (C2 * s3 * dt12 + S2 * ds3)
        c13 = -m23 * s2 * dt1 + c14
        c21 = m3 * S2 * dt1
        c23 = -m3 * (C2 * s2 * dt1 - S2 * ds2 + s3 * dt12)
        c24 = -m3 * s3 * dt12
        c31 = (m23 * s2 + m3 * C2 * s3) * dt1
        c32 = m3 * (C2 * s2 + s3) * dt12
        c33 = (m23 * s2 + m3 * C2 * s3) * ds2 + m3 * ((C2 * s2 + s3) * ds3 - S2 * s2 * s3 * dt2)
        c34 = m3 * ((C2 * s2 + s3) * ds3 - S2 * s2 * s3 * dt12)
        c41 = m3 * C2 * s3 * dt1
        c42 = m3 * s3 * dt12
        c43 = m3 * s3 * (C2 * ds2 + S2 * s2 * dt1 + ds3)
        c44 = m3 * s3 * ds3
        return ((0.0, c01, c02, c03, c04, 0.0),
                (0.0, 0.0, c12, c13, c14, 0.0),
                (0.0, c21, 0.0, c23, c24, 0.0),
                (0.0, c31, c32, c33, c34, 0.0),
                (0.0, c41, c42, c43, c44, 0.0),
                (0.0, 0.0, 0.0, 0.0, 0.0, 0.0))

    def gravity_terms(self, q: Sequence[float]) -> list[float]:
        """Gravitational part of G(q), element by element: gradient of ``-g (m1 z1 + m2 z2 + m3 z3)``."""
        g = self.p.g
        s2, s3, th1, th2 = q[1], q[2], q[3], q[4]
        s12 = math.sin(th1 + th2)
        total, m23, m3 = self._mass_sum
        return [-g * total, -g * m23 * math.cos(th1), -g * m3 * math.cos(th1 + th2),
                g * (m23 * s2 * math.sin(th1) + m3 * s3 * s12), g * m3 * s3 * s12, 0.0]

    def spring_terms(self, q: Sequence[float]) -> list[float]:
        """Actuator-spring part of G(q), element by element: gradient of the spring energy."""
        half = self._half_l
        extension, bending = [], []
        for (k1, k2, s0), s, th in zip(self._springs, q[:3], q[3:]):
            f1 = k1 * (s + half * th - s0)
            f2 = k2 * (s - half * th - s0)
            extension.append(f1 + f2)
            bending.append(half * (f1 - f2))
        return extension + bending

    def damping_terms(self, qd: Sequence[float]) -> list[float]:
        """``B q'``, element by element (B is block diagonal per module, see :attr:`damping_matrix`)."""
        extension, bending = [], []
        for (b_ss, b_st, b_tt), ds, dth in zip(self._damping_blocks, qd[:3], qd[3:]):
            extension.append(b_ss * ds + b_st * dth)
            bending.append(b_st * ds + b_tt * dth)
        return extension + bending

    def actuator_terms(self, q: Sequence[float]) -> tuple[float, float, float, float, float]:
        """The configuration-dependent elements of F_coeff(q) (001 eq. 14):
        ``(cos th1, cos th2, cos(th1 + th2), s2 sin th2, l/2)``; see :meth:`actuator_matrix`."""
        return (math.cos(q[3]), math.cos(q[4]), math.cos(q[3] + q[4]), q[1] * math.sin(q[4]),
                self._half_l)

    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """Inertia matrix D(q) (001 eq. 15, corrected), symmetric positive definite."""
        return np.array(self.inertia_rows(q))

    def coriolis(self, q: Sequence[float], qd: Sequence[float]) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, q') from the Christoffel symbols of D."""
        return np.array(self.coriolis_rows(q, qd))

    def gravity_force(self, q: Sequence[float]) -> np.ndarray:
        """Gravitational part of G(q): gradient of ``-g (m1 z1 + m2 z2 + m3 z3)``."""
        return np.array(self.gravity_terms(q))

    def spring_force(self, q: Sequence[float]) -> np.ndarray:
        """Actuator-spring part of G(q): gradient of the spring energy."""
        return np.array(self.spring_terms(q))

    def gravity(self, q: Sequence[float]) -> np.ndarray:
        """G(q) = dV/dq of 001 eq. (16): gravity and actuator springs."""
        return self.gravity_force(q) + self.spring_force(q)

    @property
    def damping_matrix(self) -> np.ndarray:
        """Constant Rayleigh damping matrix B = d2R/dq'2 (a copy)."""
        return self._damping.copy()

    def friction(self, qd: Sequence[float]) -> np.ndarray:
        """Dissipative generalized force B q' of the actuator dampers (001 eq. 6).

        Named like :meth:`plant_models.scara.Scara.friction` so that controllers treat
        every plant's dissipative term alike.
        """
        return np.array(self.damping_terms(qd))

    def actuator_matrix(self, q: Sequence[float]) -> np.ndarray:
        """Force coefficient matrix F_coeff(q) of 001 eq. (14): generalized force = F_coeff F."""
        c1_, c2_, c12, lever, half = self.actuator_terms(q)
        return np.array([
            [1.0, 1.0, c1_, c1_, c12, c12],
            [0.0, 0.0, 1.0, 1.0, c2_, c2_],
            [0.0, 0.0, 0.0, 0.0, 1.0, 1.0],
            [half, -half, half, -half, half + lever, -half + lever],
            [0.0, 0.0, half, -half, half, -half],
            [0.0, 0.0, 0.0, 0.0, half, -half],
        ])

    def actuator_force(self, q: Sequence[float], forces: Sequence[float]) -> list[float]:
        """``F_coeff(q) F``: the generalized force of the actuator forces ``F``.

        With the sums ``S_i = F1i + F2i`` and differences ``P_i = F1i - F2i`` of each
        module's pair, the rows of F_coeff read ``S1 + c1 S2 + c12 S3``, ``S2 + c2 S3``,
        ``S3``, ``l/2 (P1 + P2 + P3) + s2 sin(th2) S3``, ``l/2 (P2 + P3)``, ``l/2 P3``.
        """
        c1_, c2_, c12, lever, half = self.actuator_terms(q)
        f11, f21, f12, f22, f13, f23 = forces
        sum1, sum2, sum3 = f11 + f21, f12 + f22, f13 + f23
        diff1, diff2, diff3 = f11 - f21, f12 - f22, f13 - f23
        return [sum1 + c1_ * sum2 + c12 * sum3, sum2 + c2_ * sum3, sum3,
                half * (diff1 + diff2 + diff3) + lever * sum3, half * (diff2 + diff3), half * diff3]

    def actuator_forces(self, q: Sequence[float], generalized_force: Sequence[float]) -> list[float]:
        """Actuator forces F with ``F_coeff(q) F = generalized_force``, in closed form.

        F_coeff in the sums and differences of :meth:`actuator_force` is triangular: back
        substitution gives ``S3, S2, S1`` and ``P3, P2, P1`` (``det F_coeff = l^3``).
        """
        c1_, c2_, c12, lever, half = self.actuator_terms(q)
        t1, t2, t3, t4, t5, t6 = generalized_force
        sum3 = t3
        sum2 = t2 - c2_ * sum3
        sum1 = t1 - c1_ * sum2 - c12 * sum3
        diff3 = t6 / half
        diff2 = t5 / half - diff3
        diff1 = (t4 - lever * sum3) / half - diff2 - diff3
        return [0.5 * (sum1 + diff1), 0.5 * (sum1 - diff1), 0.5 * (sum2 + diff2),
                0.5 * (sum2 - diff2), 0.5 * (sum3 + diff3), 0.5 * (sum3 - diff3)]

    def bias_force(self, q: Sequence[float], qd: Sequence[float]) -> list[float]:
        """``C(q, q') q' + G(q) + B q'``: the generalized force at zero acceleration."""
        w0, w1, w2, w3, w4, w5 = qd
        coriolis = [a * w0 + b * w1 + c * w2 + d * w3 + e * w4 + f * w5
                    for a, b, c, d, e, f in self.coriolis_rows(q, qd)]
        return [c + g + s + b for c, g, s, b in zip(
            coriolis, self.gravity_terms(q), self.spring_terms(q), self.damping_terms(qd))]

    def inverse_dynamics(self, q: Sequence[float], qd: Sequence[float],
                         qdd: Sequence[float]) -> list[float]:
        """Generalized force ``D(q) q'' + C(q, q') q' + G(q) + B q'``."""
        a0, a1, a2, a3, a4, a5 = qdd
        return [r0 * a0 + r1 * a1 + r2 * a2 + r3 * a3 + r4 * a4 + r5 * a5 + b
                for (r0, r1, r2, r3, r4, r5), b in zip(self.inertia_rows(q), self.bias_force(q, qd))]

    def joint_acceleration(self, q: Sequence[float], qd: Sequence[float],
                           force: Sequence[float]) -> list[float]:
        """``q''`` from ``D(q) q'' = force - C(q, q') q' - G(q) - B q'``.

        D is dense, so LAPACK's Cholesky solver (``dposv``, through
        ``scipy.linalg.lapack``) does it: on a 6 x 6 system it costs a fifth of
        ``numpy.linalg.solve``, whose general machinery dominates at this size.
        """
        rhs = [f - b for f, b in zip(force, self.bias_force(q, qd))]
        _, qdd, info = dposv(np.array(self.inertia_rows(q)), rhs)
        if info != 0:
            raise ParameterError(f"{self.name}: D(q) is not positive definite at q = {list(q)}")
        return qdd.tolist()

    # -- kinematics and energy ----------------------------------------------------------------

    def mass_positions(self, q: np.ndarray) -> np.ndarray:
        """Positions (x, z) of the mass points m1, m2, m3 in the base frame, shape (3, 2)."""
        s1, s2, s3, th1, th2 = q[0], q[1], q[2], q[3], q[4]
        p1 = np.array([0.0, s1])
        p2 = p1 + s2 * np.array([math.sin(th1), math.cos(th1)])
        p3 = p2 + s3 * np.array([math.sin(th1 + th2), math.cos(th1 + th2)])
        return np.array([p1, p2, p3])

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational plus spring energy V(q) (001 eq. 5)."""
        p = self.p
        z = self.mass_positions(q)[:, 1]
        gravity = -p.g * (p.m1 * z[0] + p.m2 * z[1] + p.m3 * z[2])
        half = self._half_l
        stretch1 = q[:3] + half * q[3:] - p.s0
        stretch2 = q[:3] - half * q[3:] - p.s0
        springs = 0.5 * float(p.k1 @ stretch1**2 + p.k2 @ stretch2**2)
        return float(gravity) + springs

    def energy(self, x: np.ndarray) -> float:
        """Total mechanical energy T + V of the state ``x = (q, q')``."""
        return self.kinetic_energy(x[:6], x[6:]) + self.potential_energy(x[:6])

    # -- state equation -----------------------------------------------------------------------

    def derivatives(self, t: float, x: Sequence[float]) -> list[float]:
        q, qd = x[:6], x[6:]
        force = [a + d for a, d in zip(self.actuator_force(q, self._F.tolist()), self._tau_dist.tolist())]
        return [*qd, *self.joint_acceleration(q, qd, force)]
