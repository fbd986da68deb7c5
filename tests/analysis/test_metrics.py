"""Control-performance figures against textbook closed forms and python-control."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from cosim.analysis.metrics import METRIC_COLUMNS, TrackedSignal, metrics_frame, signal_metrics

ZETA, OMEGA = 0.3, 2.0
OMEGA_D = OMEGA * math.sqrt(1 - ZETA**2)


def second_order_step(t):
    """Unit step response of w^2 / (s^2 + 2 zeta w s + w^2) (closed form)."""
    return 1 - np.exp(-ZETA * OMEGA * t) / math.sqrt(1 - ZETA**2) * np.sin(OMEGA_D * t + math.acos(ZETA))


@pytest.fixture(scope="module")
def step_metrics():
    t = np.linspace(0.0, 12.0, 12001)
    y = second_order_step(t)
    return t, y, signal_metrics(TrackedSignal("y", "", t, y, np.ones_like(t)))


def test_textbook_overshoot(step_metrics):
    _, _, m = step_metrics
    expected = 100 * math.exp(-math.pi * ZETA / math.sqrt(1 - ZETA**2))
    assert expected == pytest.approx(37.23, abs=0.005)
    assert m["overshoot_pct"] == pytest.approx(expected, abs=1e-3)


def test_rise_and_settling_time_match_the_closed_form(step_metrics):
    _, _, m = step_metrics
    peak = math.pi / OMEGA_D
    t10 = brentq(lambda t: second_order_step(t) - 0.1, 1e-9, peak)
    t90 = brentq(lambda t: second_order_step(t) - 0.9, 1e-9, peak)
    assert m["rise_time_s"] == pytest.approx(t90 - t10, abs=1e-5)
    # settling: the last time |y - 1| = 0.02, bracketed on a fine grid, refined by brentq
    grid = np.linspace(0.0, 12.0, 200001)
    dev = np.abs(second_order_step(grid) - 1) - 0.02
    last = np.flatnonzero(dev > 0)[-1]
    ts = brentq(lambda t: abs(second_order_step(t) - 1) - 0.02, grid[last], grid[last + 1])
    assert m["settling_time_s"] == pytest.approx(ts, abs=1e-4)


def test_agrees_with_python_control_step_info(step_metrics):
    control = pytest.importorskip("control")
    t, y, m = step_metrics
    info = control.step_info(y, timepts=t, final_output=1.0)
    dt = t[1] - t[0]
    assert m["overshoot_pct"] == pytest.approx(info["Overshoot"], abs=1e-6)
    # python-control takes sample times of the crossings; ours interpolates between samples
    assert m["rise_time_s"] == pytest.approx(info["RiseTime"], abs=dt)
    assert m["settling_time_s"] == pytest.approx(info["SettlingTime"], abs=dt)


def test_step_from_a_non_zero_initial_value_and_downward():
    t = np.linspace(0.0, 30.0, 30001)
    y = 5.0 - 3.0 * second_order_step(t)  # from 5 down to 2; residual at 28.5 s below 1e-7
    m = signal_metrics(TrackedSignal("y", "", t, y, np.full_like(t, 2.0)))
    assert m["overshoot_pct"] == pytest.approx(37.2326, abs=1e-3)
    assert m["steady_state_error"] == pytest.approx(0.0, abs=1e-6)
    biased = signal_metrics(TrackedSignal("y", "", t, y + 0.05, np.full_like(t, 2.0)))
    assert biased["steady_state_error"] == pytest.approx(-0.05, abs=1e-6)
    assert biased["steady_state_std"] == pytest.approx(0.0, abs=1e-6)


def test_steady_state_fluctuation_of_a_known_oscillation():
    t = np.linspace(0.0, 10.0, 100001)
    y = 1.0 - np.exp(-10 * t) + 0.1 * np.sin(2 * np.pi * 5 * t) * (t > 5)  # settles, then oscillates
    m = signal_metrics(TrackedSignal("y", "", t, y, np.ones_like(t), steady_state_window=0.4))
    assert m["steady_state_error"] == pytest.approx(0.0, abs=1e-4)
    assert m["steady_state_std"] == pytest.approx(0.1 / np.sqrt(2), rel=1e-3)


def test_step_with_a_delayed_jump_measures_from_the_jump():
    t = np.linspace(0.0, 13.0, 13001)
    r = np.where(t >= 1.0, 1.0, 0.0)
    y = np.where(t >= 1.0, second_order_step(np.maximum(t - 1.0, 0.0)), 0.0)
    delayed = signal_metrics(TrackedSignal("y", "", t, y, r))
    _, _, direct = signal_metrics_at_zero()
    assert delayed["rise_time_s"] == pytest.approx(direct["rise_time_s"], abs=1e-4)
    assert delayed["overshoot_pct"] == pytest.approx(direct["overshoot_pct"], abs=1e-6)


def signal_metrics_at_zero():
    t = np.linspace(0.0, 12.0, 12001)
    y = second_order_step(t)
    return t, y, signal_metrics(TrackedSignal("y", "", t, y, np.ones_like(t)))


def test_integral_figures_of_a_known_error():
    t = np.linspace(0.0, 2.0, 2001)
    r = np.sin(t)               # not a step: step figures are NaN, not errors
    y = r - 0.5                 # constant error e = 0.5
    u = np.full_like(t, 3.0)
    m = signal_metrics(TrackedSignal("y", "", t, y, r, control=u))
    for name in ("overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error"):
        assert math.isnan(m[name])
    assert m["rms_error"] == pytest.approx(0.5)
    assert m["max_abs_error"] == pytest.approx(0.5)
    assert m["mean_error"] == pytest.approx(0.5)
    assert m["mean_abs_error"] == pytest.approx(0.5)
    assert m["iae"] == pytest.approx(1.0)
    assert m["ise"] == pytest.approx(0.5)
    assert m["itae"] == pytest.approx(0.5 * 2.0**2 / 2)
    assert m["control_effort"] == pytest.approx(9.0 * 2.0)
    assert m["control_peak"] == 3.0 and m["control_variation"] == 0.0
    assert math.isnan(m["saturation_pct"])


def test_control_variation_and_saturation():
    t = np.linspace(0.0, 2.0, 2001)
    u = np.sin(2 * np.pi * t)             # two periods: total variation 8, per second 4
    flags = (np.abs(u) > 0.9).astype(float)
    m = signal_metrics(TrackedSignal("y", "", t, np.zeros_like(t), np.zeros_like(t), control=u, saturation=flags))
    assert m["control_variation"] == pytest.approx(4.0, rel=1e-5)
    assert m["control_peak"] == pytest.approx(1.0, abs=1e-5)
    expected = 100 * (1 - 2 * np.arcsin(0.9) / np.pi)  # fraction of time |sin| > 0.9
    assert m["saturation_pct"] == pytest.approx(expected, abs=0.2)


def test_a_response_that_never_settles_has_no_settling_time():
    t = np.linspace(0.0, 1.0, 101)
    y = 0.5 * t  # never reaches 90 %
    m = signal_metrics(TrackedSignal("y", "", t, y, np.ones_like(t)))
    assert math.isnan(m["rise_time_s"]) and math.isnan(m["settling_time_s"])
    assert m["overshoot_pct"] == 0.0


def test_metrics_frame_layout():
    t = np.linspace(0.0, 1.0, 11)
    frame = metrics_frame([TrackedSignal("joint 1", "deg", t, t, t), TrackedSignal("joint 2", "mm", t, t, t)])
    assert list(frame.index) == ["joint 1", "joint 2"]
    assert list(frame.columns) == ["unit", *METRIC_COLUMNS]
    assert frame.loc["joint 2", "unit"] == "mm"


def test_itae_weights_the_error_by_the_time_since_the_start():
    """metrics-itae-absolute-time. A constant error 1 over [t0, t0 + T] has
    ITAE = int_0^T tau dtau = T^2 / 2 whatever t0 (the trapezoidal rule is exact on the ramp)."""
    for t0 in (0.0, 2.0, 100.0):
        t = t0 + np.linspace(0.0, 3.0, 31)
        m = signal_metrics(TrackedSignal("y", "", t, np.zeros_like(t), np.ones_like(t)))
        assert m["itae"] == pytest.approx(4.5, rel=1e-12), t0


def test_control_effort_is_the_zero_order_hold_integral():
    """metrics-effort-right-value. u = t on a grid of h = 0.1 over [0, 1], each sample held for
    one step: h sum_{k=0}^{9} (k h)^2 = h^3 * 285 = 0.285 (the last sample is held past the end
    of the run, so it is not counted)."""
    t = np.linspace(0.0, 1.0, 11)
    m = signal_metrics(TrackedSignal("y", "", t, np.zeros_like(t), np.zeros_like(t), control=t.copy()))
    assert m["control_effort"] == pytest.approx(0.285, rel=1e-12)


def test_iae_integrates_the_magnitude_of_a_sign_changing_error():
    """metrics-iae-signed. e = sin t over one period: int |sin t| dt = 4 (the signed integral is 0)."""
    t = np.linspace(0.0, 2.0 * math.pi, 20001)
    m = signal_metrics(TrackedSignal("y", "", t, np.zeros_like(t), np.sin(t)))
    assert m["iae"] == pytest.approx(4.0, abs=1e-6)
    assert m["mean_error"] == pytest.approx(0.0, abs=1e-9)


def test_settling_time_of_a_delayed_first_order_step_counts_from_the_jump():
    """metrics-step-start. Reference 0 -> 1 at t = 1 s (sampled every 0.1 s), response
    1 - exp(-(t - 1)): it enters the 2 % band for good ln(50) s after the jump (crossing
    interpolated between samples: error ~1e-3 s here, far below one sample)."""
    t = np.round(np.arange(0.0, 10.0001, 0.1), 12)
    r = np.where(t >= 1.0, 1.0, 0.0)
    y = np.where(t >= 1.0, 1.0 - np.exp(-(t - 1.0)), 0.0)
    m = signal_metrics(TrackedSignal("y", "", t, y, r))
    assert m["settling_time_s"] == pytest.approx(math.log(50.0), abs=2e-3)
