"""Basic fuzzy logic controller of seed 003 (thesis 4.1), one SISO FLC per joint.

Per joint, at every sample k (eqs. 4-1, 4-6, 5-3)::

    e(k)  = GE (theta_d(k) - theta(k))          scaled to the levels -6 ... 6
    ec(k) = GC (theta_d'(k) - theta'(k))
    dU(k) = f(e(k), ec(k)) / GU                 Mamdani (min, max), centre of area
    U(k)  = r U(k-1) + dU(k)                    resetting coefficient r

``f`` is the 13 x 13 rule table (default: the rebuilt table 4-1, see
:mod:`controller_models.fuzzy.rules_003`) over 13 evenly spaced triangular sets
NE ... PE on [-6, 6] for e, ec and the output, with shoulders at the ends; inputs beyond
the universe saturate. ``r = 0`` is the absolute (PD-type) FLC ``U = f/GU``, ``r = 1`` the
incremental (PI-type) FLC ``U(k) = U(k-1) + f/GU`` (thesis eqs. 3-6, 3-7). ``dU`` is what
ch. 5 scales with GU: "(dUmax - dUmin) = 100 - (-100) = 200 Nm", GU = 12/200.

Scaling: the thesis gives GE = 12/14 per deg, GC = 12/100 per deg/s and GU = 12/200 per
N.m (ranges +-7 deg, +-50 deg/s, +-100 N.m, 13 levels). The controller works in SI units:
GE and GC are declared per rad and per rad/s (12/14 * 180/pi and 12/100 * 180/pi).

The output is the joint torque U (N.m), as the thesis reports it ("it gives more straight
view of the system behavior if we use the torques applied to the joints ... as the control
actions"); ``revolute_flc_voltage`` gives the same law as motor voltages ``v = U R / (n Kt)``
(the voltage that gives torque U at standstill) for the DC-motor arm.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import ClassVar

import numpy as np

from controller_models.base import Controller, tracking_inputs
from controller_models.fuzzy import Mamdani, parse_rule_table, thirteen_levels
from controller_models.fuzzy.rules_003 import LABELS, TABLE_4_1, resolve_rule_base
from plant_models.base import Parameter, Port

__all__ = ["FuzzyJointController", "RevoluteFLC", "RevoluteFLCVoltage", "scaling_parameters",
           "command_ports", "GE_PER_DEG", "GC_PER_DEG_S", "GU_PER_NM"]

GE_PER_DEG = 12.0 / 14.0
"""Thesis ch. 5: GE = (13 - 1) / (7 - (-7)) per deg."""
GC_PER_DEG_S = 12.0 / 100.0
"""Thesis ch. 5: GC = (13 - 1) / (50 - (-50)) per deg/s."""
GU_PER_NM = 12.0 / 200.0
"""Thesis ch. 5: GU = (13 - 1) / (100 - (-100)) per N.m."""

DEG = 180.0 / math.pi
JOINTS = 3


def scaling_parameters(n: int = JOINTS) -> tuple[Parameter, ...]:
    """GE, GC, GU per joint and the resetting coefficient r, with the thesis' defaults."""
    return (
        Parameter("GE", (GE_PER_DEG * DEG,) * n, "1/rad",
                  "error scaling per joint (thesis: 12/14 per deg)", min=0.0, group="control"),
        Parameter("GC", (GC_PER_DEG_S * DEG,) * n, "s/rad",
                  "error-change scaling per joint (thesis: 12/100 per deg/s)", min=0.0, group="control"),
        Parameter("GU", (GU_PER_NM,) * n, "1/(N.m)",
                  "output scaling per joint: dU = f / GU (thesis: 12/200 per N.m)", min=1e-12,
                  group="control"),
        Parameter("r", 0.2, "1", "resetting coefficient: U(k) = r U(k-1) + dU(k) (0 PD, 1 PI)",
                  min=0.0, max=1.0, group="control"),
        Parameter("U0", (0.0,) * n, "N.m", "U(-1), the control before the first sample",
                  group="initial"),
    )


class FuzzyJointController(Controller):
    """Independent two-input FLCs (e, ec) -> dU per joint with the resetting PI form.

    Subclasses declare the parameters (:func:`scaling_parameters` plus ``rules``) and
    the command port; :meth:`fuzzy_output` may be overridden (the self-learning FLC infers
    with numeric consequents).
    """

    command: ClassVar[str] = "tau"
    state_attributes = ("U_prev",)

    def setup(self) -> None:
        p = self.p
        self.engine = Mamdani(thirteen_levels("e"), thirteen_levels("ec"), thirteen_levels("U"))
        self.setup_rules()
        self._GE, self._GC, self._GU = (np.array(v, dtype=float) for v in (p.GE, p.GC, p.GU))
        self._ge, self._gc, self._gu = self._GE.tolist(), self._GC.tolist(), self._GU.tolist()
        self._q_ref, self._qd_ref = self.input["q_ref"], self.input["qd_ref"]
        self._q, self._qd = self.input["q"], self.input["qd"]
        self._command = self.output[self.command]
        self._dU = self.output["dU"]
        self.e = np.zeros(JOINTS)
        self.ec = np.zeros(JOINTS)
        self.U = np.zeros(JOINTS)

    def setup_rules(self) -> None:
        """Parse the ``rules`` parameter (a label table) into the engine."""
        what = f"{self.name}.rules"
        self.engine.set_rules(parse_rule_table(resolve_rule_base(self.p.rules, what), LABELS, (13, 13), what=what))

    def reset(self, t0: float) -> None:
        self.U_prev = np.array(self.p.U0, dtype=float)

    def fuzzy_output(self, e: Sequence[float], ec: Sequence[float]) -> np.ndarray:
        """Defuzzified output level f(e, ec) per joint, in [-6, 6]."""
        return self.engine.infer(e, ec)

    def command_from_torque(self, U: np.ndarray) -> np.ndarray:
        """The command written to the output from the control U (N.m)."""
        return U

    def evaluate(self, t: float) -> None:
        # three joints: arithmetic on floats, numpy only for the fuzzy inference
        self.e[:] = e = [g * (r - x) for g, r, x in zip(self._ge, self._q_ref.tolist(), self._q.tolist())]
        self.ec[:] = ec = [g * (r - v) for g, r, v in zip(self._gc, self._qd_ref.tolist(), self._qd.tolist())]
        self._dU[:] = dU = [f / g for f, g in zip(self.fuzzy_output(e, ec).tolist(), self._gu)]
        r = self.p.r
        self.U[:] = [r * previous + d for previous, d in zip(self.U_prev.tolist(), dU)]
        self._command[:] = self.command_from_torque(self.U)

    def advance(self, t: float, dt: float) -> None:
        self.U_prev[:] = self.U


def command_ports(command: Port) -> tuple[Port, ...]:
    """The command port followed by the ``dU`` output (the fuzzy increment per joint)."""
    return (command, Port("dU", JOINTS, ("N.m",) * JOINTS, "fuzzy increment dU(k) = f(e, ec) / GU"))


class RevoluteFLC(FuzzyJointController):
    """Basic FLC of 003 (rule table 4-1, COA, resetting PI form) commanding joint torques."""

    name = "revolute_flc"
    description = ("basic fuzzy logic controller of seed 003 (13x13 rule table 4-1, COA, "
                   "U(k) = r U(k-1) + dU(k)) per joint, torque output")
    parameters = scaling_parameters() + (
        Parameter("rules", TABLE_4_1, "",
                  "13x13 rule table, rows e = NE..PE, columns ec = NE..PE, rows ';' cells ' ' "
                  "(default: rebuilt table 4-1), or a name: 'table 4-1', 'table 4-1 as printed', "
                  "'table 5-4 ZR|PZ|PE'", group="control"),
    )
    inputs = tracking_inputs(JOINTS, "rad")
    outputs = command_ports(Port("tau", JOINTS, ("N.m",) * JOINTS, "commanded joint torque U(k)"))


class RevoluteFLCVoltage(RevoluteFLC):
    """The basic FLC of 003 commanding motor voltages ``v = U R / (n Kt)`` for ``revolute_dc``."""

    name = "revolute_flc_voltage"
    description = ("basic fuzzy logic controller of seed 003 for the DC-motor arm: the torque law "
                   "of revolute_flc as voltages v = U R / (n Kt)")
    command = "v"
    parameters = RevoluteFLC.parameters + (
        Parameter("R", 1.0, "Ohm", "nominal armature resistance", min=1e-9),
        Parameter("Kt", 0.178, "N.m/A", "nominal motor torque constant", min=1e-9),
        Parameter("n", 156.0, "1", "nominal gear ratio", min=1e-9),
    )
    outputs = command_ports(Port("v", JOINTS, ("V",) * JOINTS, "commanded motor voltage U R / (n Kt)"))

    def setup(self) -> None:
        super().setup()
        self._volts_per_newton_metre = self.p.R / (self.p.n * self.p.Kt)

    def command_from_torque(self, U: np.ndarray) -> np.ndarray:
        return U * self._volts_per_newton_metre
