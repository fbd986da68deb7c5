"""Self-learning fuzzy logic controller of seed 003 (thesis 4.2): rule-base modification.

The lower level is the basic FLC of :mod:`controller_models.fuzzy_pid` with numeric
consequent centres ``R[j]`` (one 13 x 13 rule base per joint, in output levels); the
upper level modifies the rules that produced the control ``d`` samples ago according to
the motion of the state on the (e, ec) plane (eqs. 4-7 ... 4-13). The thesis' Fig. 4-5
and eqs. 4-8, 4-11, 4-13 are missing or illegible; the scheme below is designed from the
text (docs/fidelity.md has the reasoning and the thesis' words).

State plane and desired motion (our Fig. 4-5). In levels, ``de/dt = k ec`` exactly with
``k = GE/GC`` (e is the integral of the velocity error), so only the vertical component
``dec/dt`` of the state motion depends on the control. The switching line ``s = e + ec
= 0`` is the "equilibrium curve" on which every rule of table 4-1 is ZR. The desired
motion approaches the line at the rate ``lambda = reach * k`` and then slides along it::

    dec/dt desired = -lambda s - k ec          slope t_d = -1 - (lambda/k) s / ec

(on the line ``t_d = -1``; in quadrants I and III it turns the state back towards the
vertical axis; in II(a)/IV(a), where the approach is "too slow", it is steeper than the
line, in II(b)/IV(b), where it is "too fast", flatter: the regions of the thesis' text).
The actual motion is measured over a sliding window of ``window`` samples ("a sliding
window is used as a low pass filter"). Deviation, tolerance band ``b`` (eq. 4-10)::

    delta = (dec/dt actual - dec/dt desired) / (k (|e| + |ec|))
          = (t_a - t_d) ec / (|e| + |ec|)
    C = 0 if |delta| <= b/2, else sgn(delta)            (more ec than desired: more U)
    m_rate = min(|delta|, 1)

Credit assignment (eqs. 4-12, 4-13): every rule ``(i, j)`` active ``d`` samples ago, in
proportion to its activation ``W_ij = min(mu_i(e(t-d)), mu_j(ec(t-d)))``::

    dR'_ij = learn_rate * C * m_rate * W_ij,     dR_ij = clip(dR'_ij, -dR_max, dR_max)
    R_ij  <- clip(R_ij + dR_ij, -6, 6)

No learning while the state is in the origin region ``|e| < e_origin`` and ``|ec| < ec_origin``
(levels), where "the state motion does not provide accurate information".

Rule bases travel as text: the ``rules`` parameter takes one 13 x 13 table (labels or
numbers, used for every joint) or three separated by ``|``; the text output
``rule_base_out`` holds the current three as numbers (exact round trip), so a learned rule
base can be the next run's ``rules``.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controller_models.fuzzy import format_centres, parse_centres
from controller_models.fuzzy.rules_003 import LABELS, TABLE_4_1, resolve_rule_base
from controller_models.fuzzy_pid import (
    JOINTS, FuzzyJointController, command_ports, scaling_parameters,
)
from controller_models.base import tracking_inputs
from plant_models.base import Parameter, ParameterError, Port, TextOutput

__all__ = ["RevoluteSelfLearningFLC", "parse_rule_bases", "format_rule_bases"]

LEVEL_LIMIT = 6.0
RULE_BASE_SEPARATOR = "|"


def parse_rule_bases(text: str, joints: int = JOINTS, what: str = "rules") -> np.ndarray:
    """Rule bases (joints, 13, 13) from one table (for every joint) or ``joints`` tables.

    Cells are numbers (output levels) or labels NE ... PE (their centres -6 ... 6).
    """
    parts = text.split(RULE_BASE_SEPARATOR)
    if len(parts) not in (1, joints):
        raise ParameterError(
            f"{what}: expected 1 or {joints} rule tables separated by "
            f"'{RULE_BASE_SEPARATOR}', got {len(parts)}")
    centre_of = {label: float(k - len(LABELS) // 2) for k, label in enumerate(LABELS)}
    tables = [parse_centres(part, (13, 13), centre_of, what=f"{what} table {k + 1}")
              for k, part in enumerate(parts)]
    bases = np.array(tables * joints if len(tables) == 1 else tables, dtype=float)
    if np.any(np.abs(bases) > LEVEL_LIMIT):
        raise ParameterError(f"{what}: consequent centres must lie in [-6, 6]")
    return bases


def format_rule_bases(bases: np.ndarray) -> str:
    """Inverse of :func:`parse_rule_bases` (numbers, exact round trip)."""
    return f" {RULE_BASE_SEPARATOR} ".join(format_centres(table) for table in bases)


class RevoluteSelfLearningFLC(FuzzyJointController):
    """Self-learning FLC of 003 (4.2): the basic FLC whose rule bases learn from the state motion."""

    name = "revolute_self_learning_flc"
    description = ("self-learning fuzzy logic controller of seed 003 (4.2): basic FLC per joint with "
                   "rule-base modification by credit assignment on the state plane, torque output")
    parameters = scaling_parameters() + (
        Parameter("rules", TABLE_4_1, "",
                  "initial rule base(s): one 13x13 table for all joints or three separated by '|'; "
                  "rows e, columns ec (NE..PE); labels or numbers; or a name: 'table 4-1', "
                  "'table 5-4 ZR|PZ|PE'", group="control"),
        Parameter("learn", True, "", "modify the rule base (false: the basic FLC)", group="control"),
        Parameter("learn_rate", 0.02, "1", "reinforcement: rule change per sample at full credit (levels)",
                  min=0.0, group="control"),
        Parameter("dR_max", 0.01, "1", "largest change of one rule per sample (levels)", min=0.0,
                  group="control"),
        Parameter("b", 0.2, "1", "width of the tolerance band of the state-motion deviation",
                  min=0.0, group="control"),
        Parameter("reach", 1.0, "1", "desired approach rate to the switching line, in units of GE/GC",
                  min=0.0, group="control"),
        Parameter("d", 100, "", "delay (samples) between a control and the response it is credited for",
                  min=1, group="control"),
        Parameter("window", 20, "", "samples over which the state motion is measured", min=1,
                  group="control"),
        Parameter("e_origin", 1.0, "1", "no learning while |e| < e_origin and |ec| < ec_origin (levels)",
                  min=0.0, group="control"),
        Parameter("ec_origin", 1.0, "1", "see e_origin (levels)", min=0.0, group="control"),
    )
    inputs = tracking_inputs(JOINTS, "rad")
    outputs = command_ports(Port("tau", JOINTS, ("N.m",) * JOINTS, "commanded joint torque U(k)")) + (
        Port("learning", JOINTS, "", "1 if the rule base of joint i was modified in the last step"),
    )
    text_outputs = (TextOutput("rule_base_out", "current rule bases (three 13x13 tables of output "
                                                "levels separated by '|'): the next run's 'rules'"),)
    state_attributes = ("U_prev", "R", "activations", "ec_history", "steps", "modified")

    def setup_rules(self) -> None:
        what = f"{self.name}.rules"
        self.initial_rules = parse_rule_bases(resolve_rule_base(self.p.rules, what), what=what)

    def setup(self) -> None:
        super().setup()
        self._k = self._GE / self._GC
        self._activation = np.zeros((JOINTS, 13, 13))
        self._learning = self.output["learning"]

    def reset(self, t0: float) -> None:
        super().reset(t0)
        p = self.p
        self.R = self.initial_rules.copy()
        self.activations = np.zeros((p.d, JOINTS, 13, 13))
        self.ec_history = np.zeros((p.window, JOINTS))
        self.steps = 0
        self.modified = np.zeros(JOINTS)

    def fuzzy_output(self, e: Sequence[float], ec: Sequence[float]) -> np.ndarray:
        u, self._activation[:] = self.engine.infer(e, ec, self.R, return_activation=True)
        return u

    def evaluate(self, t: float) -> None:
        super().evaluate(t)
        self._learning[:] = self.modified

    def text(self, name: str) -> str:
        if name == "rule_base_out":
            return format_rule_bases(self.R)
        return super().text(name)

    def motion_deviation(self, e: np.ndarray, ec: np.ndarray, ec_rate: np.ndarray) -> np.ndarray:
        """Normalised deviation ``delta`` of the actual from the desired ``dec/dt`` (levels/s)."""
        k = self._k
        desired = -self.p.reach * k * (e + ec) - k * ec
        scale = k * (np.abs(e) + np.abs(ec))
        return np.divide(ec_rate - desired, scale, out=np.zeros(JOINTS), where=scale > 0.0)

    def rule_changes(self, e: np.ndarray, ec: np.ndarray, ec_rate: np.ndarray,
                     activation: np.ndarray) -> np.ndarray:
        """dR (joints, 13, 13) for the state (e, ec, dec/dt) and the activations of t - d."""
        p = self.p
        delta = self.motion_deviation(e, ec, ec_rate)
        credit = np.where(np.abs(delta) > 0.5 * p.b, np.sign(delta), 0.0) * np.minimum(np.abs(delta), 1.0)
        credit[(np.abs(e) < p.e_origin) & (np.abs(ec) < p.ec_origin)] = 0.0
        change = p.learn_rate * credit[:, None, None] * activation
        return np.clip(change, -p.dR_max, p.dR_max)

    def advance(self, t: float, dt: float) -> None:
        super().advance(t, dt)
        p = self.p
        n = self.steps
        slot = n % p.d
        delayed = self.activations[slot].copy()  # activations of sample n - d (zeros before)
        self.activations[slot] = self._activation
        ec_slot = n % p.window
        ec_then = self.ec_history[ec_slot].copy()  # ec of sample n - window
        self.ec_history[ec_slot] = self.ec
        self.steps = n + 1
        self.modified[:] = 0.0
        if not p.learn or n < max(p.d, p.window):
            return
        ec_rate = (self.ec - ec_then) / (p.window * dt)
        change = self.rule_changes(self.e, self.ec, ec_rate, delayed)
        self.modified[:] = np.any(change != 0.0, axis=(1, 2))
        self.R += change
        np.clip(self.R, -LEVEL_LIMIT, LEVEL_LIMIT, out=self.R)
