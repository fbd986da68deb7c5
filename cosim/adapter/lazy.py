"""When a model's outputs are recomputed, stated once for the FMU slaves and the native backend."""
from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["LazyEvaluation"]


class LazyEvaluation:
    """When a model's outputs are recomputed: the one statement of that rule.

    DESIGN.md ("Master semantics"): outputs belong to the current communication point.
    They are computed by ``model.evaluate(t)`` only when read while stale, and they become
    stale when time advances (:meth:`step`) and, for a model with direct feedthrough, when
    its inputs change (:meth:`inputs_changed`). Inputs of a model without feedthrough do
    not make its outputs stale: they act during the next step only. :meth:`step` first
    brings the outputs to ``t`` (the model protocol calls ``advance(t, h)`` after
    ``evaluate(t)`` with the same inputs), then advances. A step that starts where the
    previous one ended continues from the current outputs even when the master computes
    its ``t`` differently (``t0 + k h`` against ``t_prev + h``: they differ by rounding).

    Used by the FMU adapters (:mod:`cosim.adapter.fmi2`, :mod:`cosim.adapter.fmi3`) and by the native backend, so both
    evaluate exactly as often and give identical numbers.

    Parameters
    ----------
    model : plant_models.base.Model
        A model that has been reset.
    time : float
        The model's current time.
    """

    __slots__ = ("model", "time", "stale", "feedthrough")

    def __init__(self, model: Any, time: float) -> None:
        self.model = model
        self.time = time
        self.stale = True
        self.feedthrough = bool(model.feedthrough)

    def inputs_changed(self) -> None:
        """The model's inputs ``model.u`` were written."""
        if self.feedthrough:
            self.stale = True

    def outputs(self) -> np.ndarray:
        """``model.y`` at the current time, evaluated if stale (the array itself, not a copy)."""
        if self.stale:
            self.model.evaluate(self.time)
            self.stale = False
        return self.model.y

    def step(self, t: float, h: float) -> None:
        """Advance the model from ``t`` to ``t + h``."""
        model = self.model
        if self.stale or abs(t - self.time) > 1e-12 * (abs(t) + h):
            self.time = t
            model.evaluate(t)
        model.advance(t, h)
        self.time = t + h
        self.stale = True
