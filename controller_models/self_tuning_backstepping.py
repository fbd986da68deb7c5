"""Self-tuning PI-like fuzzy backstepping control of the continuum robot, seed 000.

Three parts, each a reconstruction of 000's section 3 (docs/fidelity.md gives the reasons):

1. Backstepping law (000 eqs. 31-33, with eq. 33 in the order that the backstepping steps
   of eqs. 6-10 give)::

       U = D^ (I + f^) + C^ q' + G^ + B^ q',     F = F_coeff^-1 U
       I = q''_d + (K1 + K2) e' + K1 K2 e,       e = q_d - q

2. Adaptive fuzzy estimate of what the nominal equivalent part misses (eqs. 34-38): one
   SISO fuzzy system per coordinate ``j`` with seven triangular basis functions
   ``eps(q_j)`` over the working range of ``q_j`` (they sum to one)::

       f^_j = theta_j^T eps(q_j),      theta_j' = -Gamma_j s_j eps(q_j)      (eq. 38)
       s_j = -(e'_j + K1_j e_j)        (= q~' + K1 q~ with q~ = q - q_d; minus the
                                         backstepping's second error variable Z2)

   ``f^`` is an acceleration (scaled by ``D^`` like ``I``), so ``Gamma`` (1/s2) is the same
   for every coordinate; with exact inertia the error obeys
   ``(s + K1)(s^2 + K2 s + Gamma) e = 0`` near the target. Each ``theta`` is kept in
   ``[-theta_bound, theta_bound]`` (projection; the paper has no bound).

3. PI-like fuzzy tuning of K1, K2 (table 1, Fig. 7): the PD-like fuzzy controller of table 1
   (inputs in the table's sign convention, error = output minus set point) gives ``u_j``;
   integrating its output -- the "new type PI-like" controller of Fig. 7 -- gives the
   signed PI-like output ``nu_j``, whose magnitude scales both gains::

       u_j = Mamdani(GE (q_j - q_dj), GC (q'_j - q'_dj))    (~ GE e_j + GC e'_j, bounded)
       nu_j' = GI u_j,          |nu_j| <= sigma_max - 1
       K1_j = K1[j] (1 + |nu_j|),   K2_j = K2[j] (1 + |nu_j|)

   ``nu_j`` is a fuzzy PI action on the error (``~ GI (GE int e + GC e)``): the gains grow
   while an error of one sign persists (a steady-state error) and relax when the error
   integral returns towards zero.

State (``state_attributes``): ``nu`` (6) and ``theta`` (6 x 7).
"""
from __future__ import annotations

import numpy as np

from controller_models.backstepping import ContinuumBacksteppingLaw, backstepping_gains
from controller_models.base import joint_ports, nominal_parameters
from controller_models.fuzzy import evenly_spaced
from controller_models.fuzzy.rules_000 import LABELS
from controller_models.fuzzy_backstepping import fuzzy_scale_parameters, pd_like_engine
from plant_models.base import Parameter, Port
from plant_models.continuum import FORCE_UNITS, Continuum

__all__ = ["ContinuumSelfTuningBackstepping", "BASIS_SIZE"]

_INPUTS, _F = joint_ports(Continuum, "F")
BASIS_SIZE = len(LABELS)
"""Seven basis functions per coordinate (one per label NB ... PB)."""

TUNER_GE = (1 / 0.03,) * 3 + (1 / 0.3,) * 3
"""Tuner input scale: an error of 0.03 m (s_i) or 0.3 rad (th_i) -- the default step -- is PB."""
TUNER_GC = tuple(g / 6.85 for g in TUNER_GE)
"""Tuner change-of-error scale: GE / 6.85 1/s."""

SELF_TUNING_GAIN = 5.0
"""K1 = K2 before tuning (double pole at -5 1/s); the tuning raises them by up to sigma_max."""


class ContinuumSelfTuningBackstepping(ContinuumBacksteppingLaw):
    """Self-tuning PI-like fuzzy backstepping controller of 000 for the continuum robot."""

    name = "continuum_self_tuning_backstepping"
    description = ("self-tuning PI-like fuzzy backstepping (000): table-1 PI-like tuning of K1, K2 "
                   "and an adaptive fuzzy estimate of the equivalent part (eq. 38)")
    parameters = (
        backstepping_gains(6, SELF_TUNING_GAIN, SELF_TUNING_GAIN, ("K1", "K2"))
        + fuzzy_scale_parameters(TUNER_GE, TUNER_GC, None)
        + (
            Parameter("GI", 2.0, "1/s", "integration gain of the PI-like fuzzy output (Fig. 7)",
                      min=0.0, group="control"),
            Parameter("sigma_max", 2.0, "1", "largest gain scale 1 + |nu|", min=1.0, group="control"),
            Parameter("Gamma", (12.0,) * 6, "1/s2", "adaptation gain Gamma_j of eq. (38)", min=0.0,
                      group="control"),
            Parameter("theta_bound", (5.0,) * 3 + (50.0,) * 3, ("m/s2",) * 3 + ("rad/s2",) * 3,
                      "bound on each adapted parameter theta (projection)", min=0.0, group="control"),
        )
        + nominal_parameters(Continuum)
    )
    inputs = _INPUTS
    outputs = (
        _F,
        Port("gain_scale", 6, "1", "tuned gain scale 1 + |nu_j| (K1_j = K1[j] (1 + |nu_j|))"),
        Port("f_hat", 6, FORCE_UNITS, "adaptive fuzzy compensation D^ f^ (generalized force)"),
    )
    state_attributes = ("nu", "theta")

    def setup(self) -> None:
        super().setup()
        p = self.p
        model = self.model
        self._range_lo = np.concatenate([model.p.s_min, -model.p.theta_max])
        self._range_hi = np.concatenate([model.p.s_max, model.p.theta_max])
        self.basis_variable = evenly_spaced("q", (-1.0, 1.0), LABELS)
        self.engine = pd_like_engine(p.rules)
        self._gain_scale = self.output["gain_scale"]
        self._f_hat_out = self.output["f_hat"]
        # Quantities of the last evaluation that advance() integrates (not state).
        self._u_tune = np.zeros(6)
        self._s = np.zeros(6)
        self._eps = np.zeros((6, BASIS_SIZE))

    def reset(self, t0: float) -> None:
        self.nu = np.zeros(6)
        self.theta = np.zeros((6, BASIS_SIZE))

    def basis(self, q: np.ndarray) -> np.ndarray:
        """Basis functions ``eps(q_j)`` per coordinate, shape (6, 7), rows sum to one."""
        x = (2.0 * q - (self._range_lo + self._range_hi)) / (self._range_hi - self._range_lo)
        return self.basis_variable.normalised_memberships(x)

    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        """The tuned gains ``K1 (1 + |nu|)`` and ``K2 (1 + |nu|)``."""
        scale = 1.0 + np.abs(self.nu)
        return self.p.K1 * scale, self.p.K2 * scale

    def outer_loop(self) -> list[float]:
        e, ed = (np.array(v) for v in self.errors())
        p = self.p
        k1, k2 = self.gains()
        self._s[:] = -(ed + k1 * e)
        self._eps[:] = self.basis(self._q)
        f_hat = np.einsum("jk,jk->j", self.theta, self._eps)
        self._u_tune[:] = self.engine.infer(-p.GE * e, -p.GC * ed)
        self._gain_scale[:] = 1.0 + np.abs(self.nu)
        self._f_hat_out[:] = self.model.mass_matrix(self._q.tolist()) @ f_hat
        return (self._qdd_ref + (k1 + k2) * ed + (k1 * k2) * e + f_hat).tolist()

    def advance(self, t: float, dt: float) -> None:
        p = self.p
        self.nu += dt * p.GI * self._u_tune
        np.clip(self.nu, 1.0 - p.sigma_max, p.sigma_max - 1.0, out=self.nu)
        self.theta -= dt * (p.Gamma * self._s)[:, None] * self._eps
        np.clip(self.theta, -p.theta_bound[:, None], p.theta_bound[:, None], out=self.theta)
