"""State events of model-exchange FMUs: when an event indicator changes sign, and where.

FMI (2.0 section 3.1, 3.0 section 3.1) defines a state event by the domain of each event
indicator, not by a direction: an event occurs when an indicator moves between ``z > 0``
and ``z <= 0``, rising or falling. The FMU acts on the new domain (a ball rebounds where
``h <= 0``), so Event Mode must be entered at a time where the sign has already changed --
the first point *past* the crossing: entered just before it, the FMU sees nothing to do and
the integrator finds the same crossing again.

:func:`crossed`
    The indicators whose domain differs between two evaluations.
:func:`locate_crossing`
    The earliest crossing inside a step, to a time tolerance (1e-12 s by default), found by
    the Illinois variant of regula falsi (with bisection when it stalls) on a function that
    gives the indicators at any time of the step: the master's RK4 re-integrates from the
    step's start to each trial time, so the located time is where the integrator's own
    solution crosses. Returns the bracket's right end, where the sign has changed.
:class:`EventStorm`
    The guard against a chain of events that does not settle (a Zeno ball): 100 state events
    within 1 microsecond is an error, not an endless loop.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cosim.core.errors import SimulationError

__all__ = ["LOCATION_TOLERANCE", "Crossing", "EventStorm", "crossed", "locate_crossing"]

LOCATION_TOLERANCE = 1e-12
"""Width (s) of the bracket a located crossing lies in: [before, time]."""


def crossed(before: Sequence[float], after: Sequence[float]) -> list[int]:
    """Indices of the indicators whose domain (``z > 0`` or ``z <= 0``) differs between
    ``before`` and ``after``."""
    return [i for i, (a, b) in enumerate(zip(before, after)) if (a > 0) != (b > 0)]


@dataclass(frozen=True)
class Crossing:
    """A located state event.

    Attributes
    ----------
    time : float
        The first point past the crossing: where the indicators in ``indicators`` have
        changed domain with respect to the step's start.
    before : float
        The bracket's left end: no indicator has changed domain there yet
        (``time - before <= tolerance``, or the two are adjacent floats).
    values : numpy.ndarray
        The indicators at ``time``.
    indicators : list of int
        The indicators that changed domain at ``time``.
    evaluations : int
        How many times the indicator function was called.
    """

    time: float
    before: float
    values: np.ndarray
    indicators: list[int]
    evaluations: int


def locate_crossing(indicators_at: Callable[[float], Sequence[float]], start: float, end: float,
                    at_start: Sequence[float], at_end: Sequence[float],
                    tolerance: float = LOCATION_TOLERANCE, max_evaluations: int = 200) -> Crossing:
    """Locate the earliest sign change of any indicator inside ``(start, end]``.

    Parameters
    ----------
    indicators_at : callable
        ``indicators_at(t)`` -> the indicators at ``t`` (``start < t < end``), e.g. after
        re-integrating from the step's start to ``t``.
    start, end : float
        The step; ``at_start`` and ``at_end`` are the indicators there, and at least one
        must have changed domain between them (:func:`crossed`).
    tolerance : float
        Width of the final bracket (s).
    max_evaluations : int
        Bound on calls of ``indicators_at``.

    Returns
    -------
    Crossing
        ``time`` is the bracket's right end (sign changed there), ``before`` its left.

    Raises
    ------
    ValueError
        No indicator changed domain between ``start`` and ``end``, or ``end <= start``.
    """
    reference = np.asarray(at_start, dtype=float)
    lo, hi = float(start), float(end)
    z_lo, z_hi = reference.copy(), np.asarray(at_end, dtype=float)
    if not hi > lo:
        raise ValueError(f"the step must have end > start, got [{start!r}, {end!r}]")
    changed = crossed(reference, z_hi)
    if not changed:
        raise ValueError("no event indicator changed sign over the step")
    alpha = 1.0  # Illinois weight of the retained end's value (as in CVODE's root finder)
    last_side = 0
    evaluations = 0
    stalled = 0
    while hi - lo > tolerance and evaluations < max_evaluations:
        width = hi - lo
        if stalled >= 2:  # regula falsi did not halve the bracket twice running: bisect once
            trial = lo + 0.5 * width
            stalled = 0
        else:
            trial = hi
            for i in changed:  # the earliest secant estimate among the indicators that changed
                denominator = z_hi[i] - alpha * z_lo[i]
                if denominator != 0:
                    trial = min(trial, hi - width * z_hi[i] / denominator)
            margin = 0.5 * tolerance
            trial = min(max(trial, lo + margin), hi - margin)
        if not lo < trial < hi:  # the margin is below the float spacing here: bisect
            trial = lo + 0.5 * width
            if not lo < trial < hi:  # the bracket is down to adjacent floats
                break
        values = np.asarray(indicators_at(trial), dtype=float)
        evaluations += 1
        now_changed = crossed(reference, values)
        previous_width = width
        if now_changed:
            hi, z_hi, changed = trial, values, now_changed
            side = 2
        else:
            lo, z_lo = trial, values
            side = 1
        if side == last_side:
            alpha = alpha * 2.0 if side == 1 else alpha * 0.5
        else:
            alpha = 1.0
        last_side = side
        stalled = stalled + 1 if hi - lo > 0.5 * previous_width else 0
    return Crossing(time=float(hi), before=float(lo), values=z_hi, indicators=changed, evaluations=evaluations)


class EventStorm:
    """Counts state events crowding into a short time: a chain that does not settle.

    Parameters
    ----------
    name : str
        The component, for the message.
    max_events : int
        How many state events within ``window`` make a storm.
    window : float
        Width (s) of the window.

    Raises
    ------
    SimulationError
        From :meth:`note`, one line: the events do not settle.
    """

    def __init__(self, name: str, max_events: int = 100, window: float = 1e-6) -> None:
        self.name = name
        self.max_events = max_events
        self.window = window
        self._times: deque[float] = deque(maxlen=max_events)

    def note(self, t: float) -> None:
        """Record a state event at ``t``; raise once ``max_events`` fall within ``window``."""
        self._times.append(t)
        if len(self._times) == self.max_events and t - self._times[0] < self.window:
            raise SimulationError(
                f"{self.name}: event storm: {self.max_events} state events between t = {self._times[0]:.12g} s "
                f"and {t:.12g} s (less than {self.window:g} s): the events do not settle "
                "(a Zeno solution, e.g. a ball bouncing to rest without a minimum rebound speed)")
