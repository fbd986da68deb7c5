"""Decentralised PID control per joint, seed 003 eq. (2-31).

    tau_i = Kp_i e_i + Kd_i e'_i + Ki_i integral(e_i dt),    e = q_d - q

The derivative acts on the velocity error ``q'_d - q'`` (both measured), so no numerical
differentiation is needed. With ``saturate`` the command is limited to ``+-u_max`` and the
integrator stops integrating while the command is saturated and the error would drive it
further (conditional integration, the usual anti-windup); the ``saturated[i]`` outputs are
1 while joint i is limited, so a run can report how often that happened.
"""
from __future__ import annotations

import numpy as np

from controller_models.base import Controller, joint_ports
from plant_models import ops
from plant_models.base import Parameter, Port
from plant_models.scara import Scara


class JointPID(Controller):
    """Independent PID loops, one per joint, with optional output saturation."""

    state_attributes = ("integral",)

    def setup(self) -> None:
        p = self.p
        self._gains = list(zip(p.Kp.tolist(), p.Kd.tolist(), p.Ki.tolist(), p.u_max.tolist()))
        self._e = [0.0] * len(self._gains)
        self._unsaturated = [0.0] * len(self._gains)
        self._q_ref, self._qd_ref, self._q, self._qd = (self.input[k] for k in ("q_ref", "qd_ref", "q", "qd"))
        self._tau, self._saturated = self.output["tau"], self.output["saturated"]

    def reset(self, t0: float) -> None:
        self.integral = np.zeros(len(self.p.Kp))

    def evaluate(self, t: float) -> None:
        saturate = self.p.saturate
        for i, ((kp, kd, ki, limit), r, x, vr, v, integral) in enumerate(zip(
                self._gains, self._q_ref.tolist(), self._q.tolist(), self._qd_ref.tolist(), self._qd.tolist(),
                self.integral.tolist())):
            e = r - x
            command = kp * e + kd * (vr - v) + ki * integral
            self._e[i] = e
            self._unsaturated[i] = command
            if saturate:
                limited = ops.if_else(command > limit, limit, ops.if_else(command < -limit, -limit, command))
                self._saturated[i] = limited != command
                command = limited
            self._tau[i] = command

    def advance(self, t: float, dt: float) -> None:
        saturate = self.p.saturate
        for i, ((kp, kd, ki, limit), e, command) in enumerate(zip(self._gains, self._e, self._unsaturated)):
            increment = e * dt
            if saturate:  # conditional integration: not while the command is limited and e drives it further
                winding_up = ops.logic_and(ops.fabs(command) > limit, ops.sign(e) == ops.sign(command))
                increment = ops.if_else(winding_up, 0.0, increment)
            self.integral[i] = self.integral[i] + increment


_INPUTS, _TAU = joint_ports(Scara)


class ScaraPID(JointPID):
    """PID per joint (003 eq. 2-31) sized and unit-labelled for the SCARA."""

    name = "scara_pid"
    description = "decentralised PID per joint (003 eq. 2-31) for the SCARA, optional saturation"
    parameters = (
        Parameter("Kp", (400.0, 200.0, 2000.0), ("N.m/rad", "N.m/rad", "N/m"),
                  "proportional gain per joint", min=0.0, group="control"),
        Parameter("Kd", (80.0, 30.0, 300.0), ("N.m.s/rad", "N.m.s/rad", "N.s/m"),
                  "derivative gain per joint", min=0.0, group="control"),
        Parameter("Ki", (0.0, 0.0, 0.0), ("N.m/(rad.s)", "N.m/(rad.s)", "N/(m.s)"),
                  "integral gain per joint", min=0.0, group="control"),
        Parameter("saturate", False, "", "limit the command to +-u_max", group="control"),
        Parameter("u_max", (100.0, 100.0, 100.0), ("N.m", "N.m", "N"),
                  "command limit per joint when saturate is true", min=0.0, group="control"),
    )
    inputs = _INPUTS
    outputs = (_TAU, Port("saturated", 3, "", "1 while the command of joint i is limited"))
