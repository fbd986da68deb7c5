"""Decoupled mass-spring-damper axes: a linear plant with closed-form responses.

Each axis ``i``::

    m_i q_i'' + c_i q_i' + k_i q_i = tau_i + tau_dist_i

Used to check the master against closed-form and exactly discretised solutions, and as
a simple plant for trying out controllers.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import numpy as np

from plant_models.base import INTEGRATION_PARAMETERS, Parameter, Plant, Port


class MassSpringDamper(Plant):
    """``n`` independent mass-spring-damper axes (subclasses fix ``n``)."""

    axes: ClassVar[int]

    def setup(self) -> None:
        super().setup()
        self._force = self.input["tau"]
        self._dist = self.input["tau_dist"]
        self._axes = list(zip(self.p.m.tolist(), self.p.c.tolist(), self.p.k.tolist()))

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.p.q0, self.p.qd0])

    def derivatives(self, t: float, x: Sequence[float]) -> list[float]:
        n = self.axes
        q, qd = x[:n], x[n:]
        qdd = [(f + d - c * v - k * position) / m for (m, c, k), f, d, position, v in zip(
            self._axes, self._force.tolist(), self._dist.tolist(), q, qd)]
        return [*qd, *qdd]

    def energy(self, x: np.ndarray) -> float:
        """Kinetic plus spring energy."""
        n = self.axes
        return float(0.5 * np.sum(self.p.m * x[n:] ** 2 + self.p.k * x[:n] ** 2))


def _mass_spring_damper(n: int) -> type[MassSpringDamper]:
    vec = lambda v: (v,) * n  # noqa: E731
    ports = (Port("q", n, "m", "position"), Port("qd", n, "m/s", "velocity"))
    return type(f"MassSpringDamper{n}", (MassSpringDamper,), {
        "__module__": __name__,
        "__doc__": f"{n} decoupled mass-spring-damper axes m q'' + c q' + k q = tau + tau_dist",
        "name": f"mass_spring_damper_{n}",
        "description": (f"{n} decoupled linear mass-spring-damper axes" if n > 1
                        else "a linear mass-spring-damper axis") + " (closed-form test plant)",
        "axes": n,
        "parameters": (
            Parameter("m", vec(1.0), "kg", "mass per axis", min=1e-12),
            Parameter("c", vec(0.0), "N.s/m", "viscous damping per axis", min=0.0),
            Parameter("k", vec(0.0), "N/m", "spring stiffness per axis", min=0.0),
            Parameter("q0", vec(0.0), "m", "initial position", group="initial"),
            Parameter("qd0", vec(0.0), "m/s", "initial velocity", group="initial"),
        ) + INTEGRATION_PARAMETERS,
        "inputs": (Port("tau", n, "N", "applied force"), Port("tau_dist", n, "N", "disturbance force")),
        "outputs": ports,
        "states": ports,
    })


MassSpringDamper1 = _mass_spring_damper(1)
MassSpringDamper3 = _mass_spring_damper(3)
