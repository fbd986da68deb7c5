"""What an FMI entry point returns when the model under it has failed: one set for both slaves.

Each takes the slave and the entry point's arguments, as the slaves' guards call them.
"""
from __future__ import annotations

import math
from typing import Any

__all__ = ["nothing", "refused", "nan_values", "zeros", "falses", "empty_strings", "empty_state",
           "nan_states", "unit_nominals"]


def nothing(slave: Any, *args: Any) -> None:
    return None


def refused(slave: Any, *args: Any) -> bool:
    return False


def nan_values(slave: Any, vrs: list[int]) -> list[float]:
    return [math.nan] * len(vrs)


def zeros(slave: Any, vrs: list[int]) -> list[int]:
    return [0] * len(vrs)


def falses(slave: Any, vrs: list[int]) -> list[bool]:
    return [False] * len(vrs)


def empty_strings(slave: Any, vrs: list[int]) -> list[str]:
    return [""] * len(vrs)


def empty_state(slave: Any, *args: Any) -> dict[str, Any]:
    return {}


def nan_states(slave: Any, *args: Any) -> list[float]:
    """NaN for every continuous state (the slave's ``_n_states``)."""
    return [math.nan] * slave._n_states


def unit_nominals(slave: Any, n: int) -> list[float]:
    return [1.0] * n
