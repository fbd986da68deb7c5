"""How the engine runs a system: its algorithms, the interfaces a component runs as, and how
model-exchange components are integrated (:class:`SolverSettings`). One home for each name:
the system description, the scenario schema, the components and the CLI take them from here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from cosim.core.errors import ConfigurationError

__all__ = ["ALGORITHMS", "INTERFACES", "SOLVERS", "SolverSettings"]

ALGORITHMS = ("gauss-seidel", "jacobi")
INTERFACES = ("cs", "me")
SOLVERS = ("rk4", "cvode")


def _positive(value: Any, name: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ConfigurationError(f"{where}{name} must be a positive number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class SolverSettings:
    """How the master integrates model-exchange components, validated on construction.

    Parameters
    ----------
    solver : {"rk4", "cvode"}
        Fixed-step classical Runge-Kutta, or SUNDIALS CVODE (BDF, variable step).
    substeps : int, optional
        RK4 steps per communication interval. Default: the FMU's own ``substeps``
        parameter (every robocosim plant has one), else 1.
    rtol, atol : float
        CVODE's relative tolerance and absolute tolerance (the latter scaled by each
        state's nominal value).
    max_step : float, optional
        CVODE's largest internal step (s); default unlimited.
    where : str
        Prefix of error messages (``"scenario.toml: "``).
    """

    solver: str = "rk4"
    substeps: int | None = None
    rtol: float = 1e-6
    atol: float = 1e-6
    max_step: float | None = None

    def __post_init__(self) -> None:
        self.check()

    def check(self, where: str = "") -> None:
        """Raise a one-line ConfigurationError for an invalid setting."""
        if self.solver not in SOLVERS:
            raise ConfigurationError(f"{where}unknown solver {self.solver!r}; valid: {', '.join(SOLVERS)}")
        if self.substeps is not None and (isinstance(self.substeps, bool) or not isinstance(self.substeps, int)
                                          or self.substeps < 1):
            raise ConfigurationError(f"{where}substeps must be a positive integer, got {self.substeps!r}")
        _positive(self.rtol, "rtol", where)
        _positive(self.atol, "atol", where)
        if self.max_step is not None:
            _positive(self.max_step, "max_step", where)
