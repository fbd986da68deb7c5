"""Control-performance figures of tracked signals, as a pandas DataFrame.

For each tracked signal ``y`` with reference ``r`` (both in the display unit the scenario
asks for) and error ``e = r - y``:

Step figures (NaN unless the reference is a step: constant, or constant with one jump)
    The step starts at ``t_s`` (the jump, or the first sample) from the *explicit initial
    value* ``y0 = y(t_s)`` towards the setpoint ``r_f`` (the reference's final value);
    the step size is ``d = r_f - y0``.

    ``overshoot_pct``      ``100 * max(0, max_t sign(d) (y - r_f)) / |d|``
    ``rise_time_s``        time from the first crossing of ``y0 + 0.1 d`` to the first
                           crossing of ``y0 + 0.9 d``, crossings linearly interpolated
    ``settling_time_s``    from ``t_s`` until ``y`` last enters the band ``|y - r_f| <= 0.02 |d|``
                           for good (crossing interpolated); NaN if it ends outside
    ``steady_state_error`` mean of ``e`` over the steady-state window, by default the last
                           5 % of the run (the final value, robust to measurement noise)
    ``steady_state_std``   standard deviation of ``e`` over that window: how much the
                           signal fluctuates about its final value (under noise, say)

Figures of every reference
    ``rms_error`` (``sqrt(mean e^2)``), ``max_abs_error``, ``mean_error`` (m of seed
    003's tables), ``mean_abs_error`` (|m|), ``iae`` (integral of ``|e|``), ``ise``
    (integral of ``e^2``), ``itae`` (integral of ``(t - t0) |e|``) -- integrals by the
    trapezoidal rule.

Figures of the control signal ``u`` (NaN when the scenario names none), in its own unit
    ``control_effort``     integral of ``u^2``, summed as the zero-order hold it is
                           (``h * sum u_k^2`` over the steps)
    ``control_peak``       ``max |u|``
    ``control_variation``  total variation per second, ``sum |u_k+1 - u_k| / (t_end - t0)``:
                           independent of the step for a smooth command, large for an
                           oscillating or chattering one
    ``saturation_pct``     percentage of samples in which the actuator's saturation flag
                           (a 0/1 signal the scenario names) is set
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["METRIC_COLUMNS", "STEP_METRICS", "signal_metrics", "metrics_frame", "TrackedSignal"]

SETTLING_BAND = 0.02
RISE_LIMITS = (0.1, 0.9)
STEADY_STATE_WINDOW = 0.05

STEP_METRICS = ("overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error", "steady_state_std")
METRIC_COLUMNS = STEP_METRICS + (
    "rms_error", "max_abs_error", "mean_error", "mean_abs_error", "iae", "ise", "itae",
    "control_effort", "control_peak", "control_variation", "saturation_pct",
)


@dataclass(frozen=True)
class TrackedSignal:
    """One row of the metrics table: a signal, its reference and (optionally) its control."""

    label: str
    unit: str
    time: np.ndarray
    signal: np.ndarray
    reference: np.ndarray
    control: np.ndarray | None = None
    saturation: np.ndarray | None = None
    steady_state_window: float = STEADY_STATE_WINDOW


def _step_start(time: np.ndarray, reference: np.ndarray) -> int | None:
    """Index where a step reference takes its final value, or None if it is no step."""
    scale = max(1.0, float(np.max(np.abs(reference))))
    changes = np.flatnonzero(np.abs(np.diff(reference)) > 1e-12 * scale)
    if len(changes) == 0:
        return 0
    if len(changes) == 1:
        return int(changes[0]) + 1
    return None


def _first_crossing(time: np.ndarray, progress: np.ndarray, level: float) -> float:
    """First time ``progress`` (rising from 0 towards 1) reaches ``level``, interpolated."""
    above = np.flatnonzero(progress >= level)
    if len(above) == 0:
        return math.nan
    i = int(above[0])
    if i == 0:
        return float(time[0])
    p0, p1 = progress[i - 1], progress[i]
    return float(time[i - 1] + (level - p0) / (p1 - p0) * (time[i] - time[i - 1]))


def _settling_time(time: np.ndarray, deviation: np.ndarray, band: float) -> float:
    """Time from ``time[0]`` after which ``|deviation| <= band`` holds to the end."""
    outside = np.flatnonzero(np.abs(deviation) > band)
    if len(outside) == 0:
        return 0.0
    i = int(outside[-1])
    if i == len(time) - 1:
        return math.nan
    d0, d1 = abs(deviation[i]), abs(deviation[i + 1])
    crossing = time[i] + (d0 - band) / (d0 - d1) * (time[i + 1] - time[i])
    return float(crossing - time[0])


def signal_metrics(signal: TrackedSignal) -> dict[str, float]:
    """All figures of :data:`METRIC_COLUMNS` for one tracked signal."""
    t, y, r = signal.time, signal.signal, signal.reference
    e = r - y
    out: dict[str, float] = {name: math.nan for name in METRIC_COLUMNS}
    start = _step_start(t, r)
    if start is not None and start < len(t) - 1:
        ts, ys = t[start:], y[start:]
        final = float(r[-1])
        size = final - float(ys[0])
        if abs(size) > 1e-12 * max(1.0, abs(final)):
            direction = math.copysign(1.0, size)
            progress = (ys - ys[0]) / size
            out["overshoot_pct"] = 100.0 * max(0.0, float(np.max(direction * (ys - final)))) / abs(size)
            out["rise_time_s"] = (_first_crossing(ts, progress, RISE_LIMITS[1])
                                  - _first_crossing(ts, progress, RISE_LIMITS[0]))
            out["settling_time_s"] = _settling_time(ts, ys - final, SETTLING_BAND * abs(size))
            window = max(1, int(math.ceil(signal.steady_state_window * len(t))))
            out["steady_state_error"] = float(np.mean(e[-window:]))
            out["steady_state_std"] = float(np.std(e[-window:]))
    abs_e = np.abs(e)
    out["rms_error"] = float(np.sqrt(np.mean(e * e)))
    out["max_abs_error"] = float(np.max(abs_e))
    out["mean_error"] = float(np.mean(e))
    out["mean_abs_error"] = float(np.mean(abs_e))
    out["iae"] = float(np.trapezoid(abs_e, t))
    out["ise"] = float(np.trapezoid(e * e, t))
    out["itae"] = float(np.trapezoid((t - t[0]) * abs_e, t))
    if signal.control is not None and len(t) > 1:
        u = signal.control
        out["control_effort"] = float(np.sum(u[:-1] ** 2 * np.diff(t)))
        out["control_peak"] = float(np.max(np.abs(u)))
        out["control_variation"] = float(np.sum(np.abs(np.diff(u))) / (t[-1] - t[0]))
    if signal.saturation is not None and len(t):
        out["saturation_pct"] = 100.0 * float(np.mean(signal.saturation > 0.5))
    return out


def metrics_frame(signals: list[TrackedSignal]) -> pd.DataFrame:
    """Metrics table: one row per signal (index ``signal``), a ``unit`` column, then figures."""
    rows = []
    for s in signals:
        rows.append({"signal": s.label, "unit": s.unit, **signal_metrics(s)})
    frame = pd.DataFrame(rows, columns=["signal", "unit", *METRIC_COLUMNS])
    return frame.set_index("signal")
