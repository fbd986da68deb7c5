"""Fuzzy backstepping control (FBSC) of the continuum robot, seed 001 eqs. (43)-(47).

The backstepping law of :mod:`controller_models.backstepping` (001 eqs. 24-25) with a
Mamdani fuzzy system added to the nonlinear equivalent part (eqs. 46-47)::

    U = U_eq,fuzzy + D^ I                                     (eq. 47)
    U_eq,fuzzy = C^ q' + G^ + B^ q' + D^ GU u_fz             (eq. 47, "+ sum theta^T zeta(x)")
    I = q''_d + (Kp + Kd) e' + Kp Kd e                        (eq. 25; eq. 45 is garbled)
    u_fz = Mamdani(GE (q - q_d), GC (q' - q'_d))              per coordinate, in [-1, 1]
    F = F_coeff^-1 U

The fuzzy system is 000's PD-like rule table 1 (seven triangular sets NB ... PB on
[-1, 1] for both inputs and the output; min AND, min implication, max aggregation, centre
of area), evaluated for the six coordinates as one batch with the shared engine of
:mod:`controller_models.fuzzy`. Its inputs follow the table's sign convention (error =
output minus set point), so its output pushes each coordinate towards its reference. The
paper states that the fuzzy system "estimates the nonlinear term"; a fixed rule base sees
the model only through the tracking error, so what it supplies is the part of the
equivalent force that the nominal model misses, as far as the error reveals it -- a
bounded nonlinear PD correction. The output is an acceleration, scaled by ``D^`` like
``I``, so ``GU`` has the units of ``y``. See docs/fidelity.md.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controller_models.backstepping import ContinuumBacksteppingLaw, backstepping_gains
from controller_models.base import joint_ports, nominal_parameters
from controller_models.fuzzy import Mamdani, parse_rule_table, seven_levels
from controller_models.fuzzy.rules_000 import LABELS, table_1
from plant_models.base import Parameter
from plant_models.continuum import Continuum

__all__ = ["ContinuumFuzzyBackstepping", "pd_like_engine", "fuzzy_scale_parameters", "DEFAULT_GE",
           "DEFAULT_GC", "DEFAULT_GU"]

_INPUTS, _F = joint_ports(Continuum, "F")

DEFAULT_GE = (1 / 0.003,) * 3 + (1 / 0.03,) * 3
"""Input scale: an error of 3 mm (s_i) or 0.03 rad (th_i), a tenth of the default step, is PB."""
DEFAULT_GC = tuple(g / 6.85 for g in DEFAULT_GE)
"""Change-of-error scale: GE / 6.85 1/s, the time constant of the BSC's closed loop."""
DEFAULT_GU = (0.5,) * 3 + (5.0,) * 3
"""Output scale (m/s2, rad/s2): above the acceleration error of a 1 % model error (about 0.1
m/s2 on s1 from gravity, 2 rad/s2 on th3 from the springs); see docs/fidelity.md."""


def pd_like_engine(rules: str) -> Mamdani:
    """Mamdani system of 000's PD-like controller: 7 sets on [-1, 1] for e, de and u."""
    universe = (-1.0, 1.0)
    return Mamdani(seven_levels("e", universe), seven_levels("de", universe),
                   seven_levels("u", universe), parse_rule_table(rules, LABELS, (7, 7)))


def fuzzy_scale_parameters(ge: tuple[float, ...], gc: tuple[float, ...],
                           gu: tuple[float, ...] | None) -> tuple[Parameter, ...]:
    """Scales ``GE``, ``GC`` (and ``GU`` unless None) per coordinate and the ``rules`` table."""
    coordinate_units = ("1/m",) * 3 + ("1/rad",) * 3
    rate_units = ("s/m",) * 3 + ("s/rad",) * 3
    params = (
        Parameter("GE", ge, coordinate_units, "fuzzy input scale of the error (universe [-1, 1])",
                  min=0.0, group="control"),
        Parameter("GC", gc, rate_units, "fuzzy input scale of the change of error (universe [-1, 1])",
                  min=0.0, group="control"),
    )
    if gu is not None:
        params += (Parameter("GU", gu, ("m/s2",) * 3 + ("rad/s2",) * 3,
                             "fuzzy output scale: acceleration for u_fz = 1 (COA of PB alone: 0.89)", min=0.0,
                             group="control"),)
    return params + (
        Parameter("rules", table_1(), "", "PD-like rule table (rows e, columns de, NB ... PB; "
                  "';' between rows): 000 table 1", group="control"),
    )


FBSC_GAIN = 6.85
"""Kp = Kd of FBSC: the BSC's gains; with the fuzzy term the rise time is 0.49-0.51 s (001: 0.5 s)."""


class ContinuumFuzzyBackstepping(ContinuumBacksteppingLaw):
    """Fuzzy backstepping controller (FBSC) of 001 eqs. (43)-(47) for the continuum robot."""

    name = "continuum_fuzzy_backstepping"
    description = ("fuzzy backstepping (001 eqs. 43-47): BSC plus a Mamdani PD-like fuzzy "
                   "correction (000 table 1) of the equivalent part")
    parameters = (backstepping_gains(6, FBSC_GAIN, FBSC_GAIN)
                  + fuzzy_scale_parameters(DEFAULT_GE, DEFAULT_GC, DEFAULT_GU)
                  + nominal_parameters(Continuum))
    inputs = _INPUTS
    outputs = (_F,)

    def setup(self) -> None:
        super().setup()
        self.engine = pd_like_engine(self.p.rules)
        p = self.p
        self._gains = [(a + b, a * b) for a, b in zip(p.Kp.tolist(), p.Kd.tolist())]
        self._ge, self._gc, self._gu = p.GE.tolist(), p.GC.tolist(), p.GU.tolist()
        self.u_fuzzy = np.zeros(6)
        """Fuzzy output of the last evaluation, in [-1, 1] (diagnostic, not state)."""

    def fuzzy_correction(self, e: Sequence[float], ed: Sequence[float]) -> list[float]:
        """``GU u_fz`` with the table's error convention (output minus set point)."""
        u = self.engine.infer([-g * x for g, x in zip(self._ge, e)], [-g * v for g, v in zip(self._gc, ed)])
        self.u_fuzzy[:] = u
        return [g * x for g, x in zip(self._gu, u.tolist())]

    def outer_loop(self) -> list[float]:
        e, ed = self.errors()
        return [a + k_sum * v + k_product * x + f for a, (k_sum, k_product), v, x, f in zip(
            self._qdd_ref.tolist(), self._gains, ed, e, self.fuzzy_correction(e, ed))]
