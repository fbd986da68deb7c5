"""Computed torque with the adaptive fuzzy compensator of seed 004 (eqs. 8-20), for the SCARA.

Control law (eq. 9)::

    tau = D^(q) (q''_d + Kd e' + Kp e + f^) + H^(q, q'),    e = q_d - q
    f^  = theta^T zeta(x),   x = (q1, q2, q3)                              (eqs. 7, 13)

``zeta`` are the 27 normalised fuzzy basis functions of three Gaussian sets N, Z, P per
joint position (centres ``-xc, 0, +xc``, standard deviation ``sigma``, product inference,
:class:`~controller_models.fuzzy.FuzzyBasis`); ``theta`` (27 x 3) is the adapted matrix of
consequent centres, in acceleration units like ``f^``.

Adaptation law and its sign
---------------------------
Substituting eq. (9) into the plant ``D q'' + H + F = tau`` gives (eq. 10)::

    e'' + Kd e' + Kp e = eta - f^,    eta = D^^-1 ((D - D^) q'' + (H - H^) + F)

so with ``X = (e, e')``, ``A = [[0, I], [-Kp, -Kd]]``, ``B = [0; I]``: ``X' = A X + B w``
with ``w = eta - f^``. If ``eta = theta*^T zeta + eps`` (eq. 11), then
``w = (theta* - theta^)^T zeta + eps`` (eq. 15). For
``V = 1/2 X^T P X + 1/(2 gamma) tr((theta* - theta^)^T (theta* - theta^))`` with
``A^T P + P A = -Q`` (eqs. 16-17)::

    V' = -1/2 X^T Q X + X^T P B eps
         + tr((theta* - theta^)^T (zeta X^T P B - theta^' / gamma))

and the bracket vanishes for

    theta^' = gamma * zeta(x) (X^T P B)          (27 x 1 times 1 x 3: 27 x 3)

which is eq. (20) with its factors ordered so that the shapes work, and with the printed
(positive) sign: ``f^`` then moves toward ``eta``, the uncertainty it must cancel (with a
disturbance torque ``d`` on a robot at rest, ``f^ -> -D^-1 d``). The law is integrated at
the controller's sample time with explicit Euler in :meth:`advance`:
``theta(t + h) = theta(t) + h gamma zeta(x(t)) X(t)^T P B``.

Units of the error in the adaptation law
----------------------------------------
``adaptation_scale`` (one factor per joint, default 1) multiplies joint i's ``e_i`` and
``e'_i`` in eq. (20) only: ``theta^' = gamma zeta(x) (S X)^T P B`` with
``S = diag(s, s)``, while ``f^``, the control law and everything else stay in SI.
``adaptation_scale = (180/pi, 180/pi, 1000)`` is the reading in which the paper fed its
adaptation the tracking error in deg, deg, mm (docs/fidelity.md, seed 004, readings of
simulation 3); with ``Q = I`` (P block-diagonal per joint) it acts as a per-joint adaptation
gain ``gamma s_i``.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from controller_models.computed_torque import ComputedTorque, gain_parameters
from controller_models.base import joint_ports, nominal_parameters
from controller_models.fuzzy import FuzzyBasis, gaussian_nzp
from plant_models.base import Parameter, ParameterError, Port
from plant_models.scara import JOINT_UNITS, Scara

__all__ = ["ScaraAdaptiveFuzzy", "lyapunov_matrix"]

N_JOINTS = 3
N_RULES = 3**N_JOINTS
_IDENTITY6 = tuple(tuple(1.0 if i == j else 0.0 for j in range(2 * N_JOINTS)) for i in range(2 * N_JOINTS))
_ZERO_THETA = tuple((0.0,) * N_JOINTS for _ in range(N_RULES))
_ACCELERATION_UNITS = ("rad/s2", "rad/s2", "m/s2")


def error_dynamics(kp: np.ndarray, kd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A = [[0, I], [-Kp, -Kd]]`` and ``B = [0; I]`` of the tracking error ``X = (e, e')`` (eq. 3)."""
    n = len(kp)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-np.diag(kp), -np.diag(kd)]])
    b = np.vstack([np.zeros((n, n)), np.eye(n)])
    return a, b


def lyapunov_matrix(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The solution ``P`` of ``A^T P + P A = -Q`` (eq. 17).

    scipy's ``solve_continuous_lyapunov(M, R)`` solves ``M X + X M^H = R``, so it is called
    with ``M = A^T`` and ``R = -Q``.
    """
    p = scipy.linalg.solve_continuous_lyapunov(a.T, -q)
    return 0.5 * (p + p.T)


_INPUTS, _TAU = joint_ports(Scara)


class ScaraAdaptiveFuzzy(ComputedTorque):
    """Feedback linearisation plus the adaptive fuzzy compensator of 004 for the SCARA."""

    name = "scara_adaptive_fuzzy"
    description = "computed torque with the adaptive fuzzy uncertainty compensator of seed 004 (eqs. 8-20)"
    plant = Scara
    parameters = gain_parameters(N_JOINTS, 200.0, 20.0) + (
        Parameter("xc", (5.0,) * N_JOINTS, JOINT_UNITS,
                  "centre of the P set (N at -xc, Z at 0) for each joint position input", group="control"),
        Parameter("sigma", (1.0,) * N_JOINTS, JOINT_UNITS,
                  "standard deviation of the Gaussian sets exp(-(x-c)^2/(2 sigma^2)) per input",
                  group="control"),
        Parameter("gamma", 8000.0, "", "adaptation gain of eq. (20)", min=0.0, group="control"),
        Parameter("adaptation_scale", (1.0,) * N_JOINTS, "",
                  "factor on joint i's error e_i, e'_i in the adaptation law (eq. 20) only, e.g. 180/pi, "
                  "180/pi, 1000 to adapt on deg, deg, mm; 1 = SI", group="control"),
        Parameter("Q", _IDENTITY6, "", "positive definite weight of the Lyapunov equation A^T P + P A = -Q",
                  group="control"),
        Parameter("theta0", _ZERO_THETA, "", "initial consequent centres theta^ (27 rules x 3 joints)",
                  group="initial"),
    ) + nominal_parameters(Scara)
    inputs = _INPUTS
    outputs = (
        _TAU,
        Port("f_hat", N_JOINTS, _ACCELERATION_UNITS, "fuzzy estimate f^ of the uncertainty (eq. 13)"),
    )
    state_attributes = ("theta",)

    def setup(self) -> None:
        super().setup()
        p = self.p
        for name in ("xc", "sigma", "adaptation_scale"):
            for i, value in enumerate(getattr(p, name), start=1):
                if not value > 0.0:
                    raise ParameterError(f"{self.name}.{name}[{i}] = {value:g} must be > 0")
        q_weight = np.asarray(p.Q, dtype=float)
        if not np.allclose(q_weight, q_weight.T, rtol=1e-12, atol=1e-12 * np.abs(q_weight).max()):
            raise ParameterError(f"{self.name}.Q must be symmetric positive definite; it is not symmetric")
        if np.linalg.eigvalsh(0.5 * (q_weight + q_weight.T)).min() <= 0.0:
            raise ParameterError(
                f"{self.name}.Q must be symmetric positive definite; its smallest eigenvalue is "
                f"{np.linalg.eigvalsh(q_weight).min():g}")
        if np.any(p.Kp <= 0.0) or np.any(p.Kd <= 0.0):
            raise ParameterError(f"{self.name}.Kp and Kd must be > 0 (A must be Hurwitz for eq. 17)")
        self.A, self.B = error_dynamics(p.Kp, p.Kd)
        self.P = lyapunov_matrix(self.A, q_weight)
        scale = np.tile(np.asarray(p.adaptation_scale, dtype=float), 2)  # S = diag(s, s) on X = (e, e')
        self._gain = p.gamma * (scale[:, None] * (self.P @ self.B))  # (S X)^T (gamma P B) = X^T (gamma S P B)
        self.basis = FuzzyBasis([gaussian_nzp(f"q{i + 1}", p.xc[i], p.sigma[i]) for i in range(N_JOINTS)])
        self._f_hat = self.output["f_hat"]
        self._error = np.empty(2 * N_JOINTS)
        self._zeta_at = np.full(N_JOINTS, np.nan)  # memo of zeta(q): not state, a function of q
        self._zeta = np.empty(N_RULES)

    def reset(self, t0: float) -> None:
        self.theta = np.array(self.p.theta0, dtype=float).reshape(N_RULES, N_JOINTS)

    def basis_functions(self) -> np.ndarray:
        """``zeta(q)`` at the current inputs (memoised for the ``q`` of the last call)."""
        if not np.array_equal(self._zeta_at, self._q):
            self._zeta = self.basis(self._q)
            self._zeta_at[:] = self._q
        return self._zeta

    def estimate(self) -> np.ndarray:
        """``f^ = theta^T zeta(q)`` at the current inputs."""
        return self.basis_functions() @ self.theta

    def evaluate(self, t: float) -> None:
        self._f_hat[:] = self.estimate()
        acceleration = [v + f for v, f in zip(self.outer_loop(), self._f_hat.tolist())]
        self._tau[:] = self.model.inverse_dynamics(self._q.tolist(), self._qd.tolist(), acceleration)

    def advance(self, t: float, dt: float) -> None:
        error = self._error
        np.subtract(self._q_ref, self._q, out=error[:N_JOINTS])
        np.subtract(self._qd_ref, self._qd, out=error[N_JOINTS:])
        self.theta += dt * np.outer(self.basis_functions(), error @ self._gain)
