"""Backstepping control of the continuum robot, seed 001 eqs. (18)-(25) and (26)-(61).

Backstepping (BSC), 001 eqs. (18)-(25). With ``e = q_d - q`` the first step asks for
``Z1' = -Kp Z1`` (``Z1 = e``) through the fictitious velocity ``X2d = q'_d + Kp e``; the
second step asks for ``Z2' = -Kd Z2`` with ``Z2 = X2d - q' = e' + Kp e``. Together::

    e'' + (Kp + Kd) e' + Kp Kd e = 0                       (closed loop, exact model)
    y = q''_d + (Kp + Kd) e' + Kp Kd e                      (eq. 25)
    tau = D^(q) y + C^(q, q') q' + G^(q) + B^ q'            (eq. 24, damping written out)
    F = F_coeff^(q)^-1 tau                                  (eqs. 13-14)

``D^``, ``C^``, ``G^``, ``B^`` and ``F_coeff^`` are those of a nominal copy of
:class:`~plant_models.continuum.Continuum` built from the controller's own physical
parameters, so a scenario can give the controller a model that differs from the plant.

Robust backstepping, 001 eqs. (26)-(61): the Lyapunov redesign adds ``w`` to ``y``::

    xi = (e, e'),   F~ = [[0, I], [-Kp Kd, -(Kp + Kd)]],   F~^T Q + Q F~ = -P   (eq. 53)
    z = B^T Q xi   (B = [0; I], the paper's [D] of eq. 34),   w = rho z / ||z||  (eq. 55)

with a boundary layer: ``z / ||z||`` is replaced by ``z / max(||z||, epsilon)`` so the
unit vector does not switch at the sampling rate when ``||z||`` is near zero.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from controller_models.base import Controller, joint_ports, nominal_model, nominal_parameters
from plant_models.base import Parameter, ParameterError
from plant_models.continuum import Continuum

__all__ = [
    "ContinuumBacksteppingLaw",
    "ContinuumBackstepping",
    "ContinuumRobustBackstepping",
    "backstepping_gains",
    "rise_time_double_pole",
]

DOUBLE_POLE_RISE_FACTOR = 3.357908561
"""10-90 % rise time of ``1 - (1 + a t) exp(-a t)`` is this number divided by ``a``."""


def rise_time_double_pole(a: float) -> float:
    """10-90 % rise time (s) of the step response of ``e'' + 2a e' + a^2 e = 0`` (Kp = Kd = a)."""
    return DOUBLE_POLE_RISE_FACTOR / a


def backstepping_gains(n: int, kp: float, kd: float, names: tuple[str, str] = ("Kp", "Kd"),
                       ) -> tuple[Parameter, ...]:
    """The two backstepping gains per coordinate (diagonals), poles of the error at -Kp, -Kd."""
    first, second = names
    return (
        Parameter(first, (kp,) * n, "1/s", f"first backstepping gain per coordinate ({first}, "
                  "position error -> fictitious velocity)", min=0.0, group="control"),
        Parameter(second, (kd,) * n, "1/s", f"second backstepping gain per coordinate ({second}, "
                  "velocity error)", min=0.0, group="control"),
    )


_INPUTS, _F = joint_ports(Continuum, "F")
DEFAULT_GAIN = 6.85
"""Kp = Kd = 6.85 1/s: double pole at -6.85, 10-90 % rise time 3.358/6.85 = 0.490 s (001: 0.49 s)."""


class ContinuumBacksteppingLaw(Controller):
    """Shared machinery of the continuum-robot backstepping controllers.

    Subclasses declare the gains and implement :meth:`outer_loop`, the commanded
    acceleration ``y``; the generalized force is ``D^ y + C^ q' + G^ + B^ q'`` and the
    actuator forces ``F_coeff^-1`` of it.
    """

    plant: ClassVar[type[Continuum]] = Continuum

    def setup(self) -> None:
        # The nominal copy never integrates; start it mid-range so that only the physical
        # parameters (not the plant's default q0) are checked against its working range.
        middle = 0.5 * (np.asarray(self.p.s_min) + np.asarray(self.p.s_max))
        self.model = nominal_model(self, self.plant, q0=tuple(middle) + (0.0, 0.0, 0.0))
        inp = self.input
        self._q_ref, self._qd_ref, self._qdd_ref = inp["q_ref"], inp["qd_ref"], inp["qdd_ref"]
        self._q, self._qd = inp["q"], inp["qd"]
        self._F = self.output["F"]
        self.tau = np.zeros(6)
        """Generalized force commanded at the last evaluation (diagnostic, not state)."""

    def check_reference(self) -> None:
        """Raise ParameterError if the reference position leaves the working range."""
        self.model.check_working_range(self._q_ref, f"{self.name}: reference q_ref")

    def errors(self) -> tuple[list[float], list[float]]:
        """Position and velocity errors ``e = q_d - q`` and ``e'``."""
        return ([r - x for r, x in zip(self._q_ref.tolist(), self._q.tolist())],
                [r - v for r, v in zip(self._qd_ref.tolist(), self._qd.tolist())])

    def outer_loop(self) -> list[float]:
        """The commanded acceleration ``y``."""
        raise NotImplementedError

    def equivalent_force(self, q: Sequence[float], qd: Sequence[float]) -> list[float]:
        """Nominal nonlinear equivalent part ``C^ q' + G^ + B^ q'`` (001 eq. 44)."""
        return self.model.bias_force(q, qd)

    def evaluate(self, t: float) -> None:
        self.check_reference()
        q, qd = self._q.tolist(), self._qd.tolist()
        # tau = D^ y + C^ q' + G^ + B^ q': the nominal model's inverse dynamics
        self.tau[:] = tau = self.model.inverse_dynamics(q, qd, self.outer_loop())
        self._F[:] = self.model.actuator_forces(q, tau)


class ContinuumBackstepping(ContinuumBacksteppingLaw):
    """Backstepping controller (BSC) of 001 eqs. (18)-(25) for the continuum robot."""

    name = "continuum_backstepping"
    description = "backstepping (001 eqs. 18-25) with a nominal continuum model, actuator forces F"
    parameters = backstepping_gains(6, DEFAULT_GAIN, DEFAULT_GAIN) + nominal_parameters(Continuum)
    inputs = _INPUTS
    outputs = (_F,)

    def setup(self) -> None:
        super().setup()
        kp, kd = self.p.Kp.tolist(), self.p.Kd.tolist()
        self._gains = [(a + b, a * b) for a, b in zip(kp, kd)]

    def outer_loop(self) -> list[float]:
        e, ed = self.errors()
        return [a + k_sum * v + k_product * x
                for a, (k_sum, k_product), v, x in zip(self._qdd_ref.tolist(), self._gains, ed, e)]


def lyapunov_weight(kp: np.ndarray, kd: np.ndarray, p_diag: np.ndarray) -> np.ndarray:
    """Rows of ``B^T Q`` (shape (n, 2n)): ``z = B^T Q xi`` with ``F~^T Q + Q F~ = -P``.

    ``F~`` is the closed-loop error matrix of eq. (50) for the gains ``kp``, ``kd``;
    ``P = diag(p_diag)``.
    """
    n = len(kp)
    closed_loop = np.block([
        [np.zeros((n, n)), np.eye(n)],
        [-np.diag(kp * kd), -np.diag(kp + kd)],
    ])
    q = solve_continuous_lyapunov(closed_loop.T, -np.diag(p_diag))
    return 0.5 * (q + q.T)[n:, :]


ROBUST_GAIN = 4.75
"""Kp = Kd of the robust BSC: with rho = 2 the 10-90 % rise time of the default step is 0.49-0.51 s."""
ROBUST_POSITION_WEIGHT = 2.0 * ROBUST_GAIN**2
ROBUST_VELOCITY_WEIGHT = 0.01
"""Default P: with position weight 2 Kp Kd and a small velocity weight the Lyapunov solution
gives ``z_j = e_j + (1 + 0.005) e'_j / (Kp + Kd)`` (closed form for diagonal gains), a
filtered position error in the units of ``e``; ``epsilon`` is then a position tolerance
(m or rad) and ``rho / epsilon`` the stiffness of the robust term inside the layer."""


class ContinuumRobustBackstepping(ContinuumBacksteppingLaw):
    """Robust backstepping of 001 eqs. (26)-(61) with a boundary layer on ``z / ||z||``."""

    name = "continuum_robust_backstepping"
    description = ("robust backstepping (001 eqs. 26-61): BSC plus w = rho z/max(|z|, epsilon), "
                   "z = B^T Q xi")
    parameters = backstepping_gains(6, ROBUST_GAIN, ROBUST_GAIN) + (
        Parameter("rho", 2.0, "", "bound rho on the uncertainty |eta| (eq. 58), in the units "
                  "of y (m/s2 for s_i, rad/s2 for th_i)", min=0.0, group="control"),
        Parameter("epsilon", 1e-3, "", "boundary-layer width on |z|: w = rho z / max(|z|, epsilon)",
                  min=0.0, group="control"),
        Parameter("P", (ROBUST_POSITION_WEIGHT,) * 6 + (ROBUST_VELOCITY_WEIGHT,) * 6, "",
                  "diagonal of the Lyapunov matrix P of eq. (53): six position-error then six "
                  "velocity-error weights", min=0.0, group="control"),
    ) + nominal_parameters(Continuum)
    inputs = _INPUTS
    outputs = (_F,)

    def setup(self) -> None:
        super().setup()
        p = self.p
        if np.any(p.Kp <= 0.0) or np.any(p.Kd <= 0.0):
            raise ParameterError(f"{self.name}: Kp and Kd must be positive (F~ must be Hurwitz "
                                 "for the Lyapunov equation of eq. 53)")
        if np.any(p.P <= 0.0):
            raise ParameterError(f"{self.name}.P must be positive (a positive definite matrix)")
        if p.epsilon <= 0.0:
            raise ParameterError(f"{self.name}.epsilon = {p.epsilon:g} must be positive "
                                 "(boundary layer; epsilon = 0 is the discontinuous law)")
        self._weight = lyapunov_weight(p.Kp, p.Kd, p.P)
        self._xi = np.zeros(12)
        self.w = np.zeros(6)
        """Robust term of the last evaluation (diagnostic, not state)."""

    def robust_term(self, e: Sequence[float], ed: Sequence[float]) -> np.ndarray:
        """``w = rho z / max(||z||, epsilon)`` with ``z = B^T Q (e, e')``."""
        self._xi[:6] = e
        self._xi[6:] = ed
        z = self._weight @ self._xi
        return (self.p.rho / max(float(np.linalg.norm(z)), self.p.epsilon)) * z

    def outer_loop(self) -> list[float]:
        e, ed = self.errors()
        p = self.p
        self.w[:] = self.robust_term(e, ed)
        return (self._qdd_ref + (p.Kp + p.Kd) * np.array(ed) + (p.Kp * p.Kd) * np.array(e) + self.w).tolist()
