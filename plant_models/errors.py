"""Errors raised by the model packages, in a module every other one can import without cycles.

``plant_models.base`` re-exports :class:`ParameterError`, so ``from plant_models.base import
ParameterError`` keeps working.
"""
from __future__ import annotations

__all__ = ["ParameterError"]


class ParameterError(ValueError):
    """A parameter value (or combination of values) that the model cannot accept."""
