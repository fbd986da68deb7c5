"""Computed-torque control (feedback linearisation), seed 004 eq. (2).

    tau = D^(q) (q''_d + Kd e' + Kp e) + H^(q, q'),    e = q_d - q,
    H^(q, q') = C^(q, q') q' + G^(q) + Fv^ q'

``D^``, ``C^``, ``G^`` and ``Fv^`` come from a *nominal copy* of the plant class, built from
the controller's own parameters (same names as the plant's physical parameters), so a
scenario can give the controller a model that differs from the plant it drives. The
paper's H^ has no friction term; the nominal ``fv`` defaults to zero, which is that.
``tau`` is the nominal model's ``inverse_dynamics(q, q', outer loop)``: the plant class
provides ``inverse_dynamics`` and ``bias_force`` (``H^``) besides ``mass_matrix`` etc.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

from controller_models.base import Controller, joint_ports, nominal_model, nominal_parameters
from plant_models.base import Parameter, Plant
from plant_models.scara import Scara


def gain_parameters(n: int, kp: float, kd: float) -> tuple[Parameter, ...]:
    """``Kp[i]`` and ``Kd[i]`` per joint (diagonal gain matrices)."""
    return (
        Parameter("Kp", (kp,) * n, "1/s2", "proportional gain per joint (diagonal of Kp)",
                  min=0.0, group="control"),
        Parameter("Kd", (kd,) * n, "1/s", "derivative gain per joint (diagonal of Kd)",
                  min=0.0, group="control"),
    )


class ComputedTorque(Controller):
    """Feedback linearisation around a nominal model of ``plant`` (004 eq. 2).

    Subclasses set ``plant`` and declare ``parameters`` with :func:`gain_parameters` and
    :func:`~controller_models.base.nominal_parameters`.
    """

    plant: ClassVar[type[Plant]]

    def setup(self) -> None:
        self.model = nominal_model(self, self.plant)
        self._q_ref, self._qd_ref, self._qdd_ref = (self.input[k] for k in ("q_ref", "qd_ref", "qdd_ref"))
        self._q, self._qd = self.input["q"], self.input["qd"]
        self._tau = self.output["tau"]
        self._kp, self._kd = self.p.Kp.tolist(), self.p.Kd.tolist()

    def outer_loop(self) -> list[float]:
        """The commanded acceleration ``q''_d + Kd e' + Kp e``."""
        return [a + kd * (vr - v) + kp * (r - x) for a, kd, vr, v, kp, r, x in zip(
            self._qdd_ref.tolist(), self._kd, self._qd_ref.tolist(), self._qd.tolist(),
            self._kp, self._q_ref.tolist(), self._q.tolist())]

    def nonlinear_terms(self, q: Sequence[float], qd: Sequence[float]) -> list[float]:
        """``H^(q, q') = C^ q' + G^ + Fv^ q'`` of the nominal model."""
        return self.model.bias_force(q, qd)

    def evaluate(self, t: float) -> None:
        # tau = D^ (outer loop) + H^: the nominal model's inverse dynamics
        self._tau[:] = self.model.inverse_dynamics(self._q.tolist(), self._qd.tolist(), self.outer_loop())


_SCARA_INPUTS, _SCARA_TAU = joint_ports(Scara)


class ScaraComputedTorque(ComputedTorque):
    """Computed-torque controller of 004 eq. (2) for the SCARA, Kp = 200, Kd = 20."""

    name = "scara_computed_torque"
    description = "feedback linearisation (004 eq. 2) with a nominal SCARA model"
    plant = Scara
    parameters = gain_parameters(3, 200.0, 20.0) + nominal_parameters(Scara)
    inputs = _SCARA_INPUTS
    outputs = (_SCARA_TAU,)
