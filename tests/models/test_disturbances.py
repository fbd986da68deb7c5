"""Disturbance sources: square pulse at known instants, white noise statistics and determinism."""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal
import scipy.stats

from plant_models.base import ParameterError
from plant_models.disturbances import (
    NOISE_BLOCK,
    BandLimitedWhiteNoise3,
    BandLimitedWhiteNoise3R,
    BandLimitedWhiteNoise6,
    SquarePulse3,
    SquarePulse3R,
    SquarePulse6,
)


def values(source, times):
    out = []
    for t in times:
        source.evaluate(float(t))
        out.append(source.output["tau_dist"].copy())
    return np.array(out)


# -- square pulse ---------------------------------------------------------------------------


def test_square_pulse_defaults_are_seed_004_simulation_3():
    # amplitude 1, period 5 s, 50 % pulse width, first rising edge at t = 0
    source = SquarePulse3()
    times = [0.0, 1.0, 2.49, 2.5, 4.99, 5000 * 0.001, 7.49, 7.5, 9.999, 10.0]
    expected = [1, 1, 1, 0, 0, 1, 1, 0, 0, 1]
    np.testing.assert_array_equal(values(source, times), np.repeat(np.array(expected, float)[:, None], 3, 1))


def test_square_pulse_parameters_per_channel():
    source = SquarePulse3R(amplitude=(2.0, 1.0, -3.0), period=(2.0, 1.0, 4.0), duty=(0.2, 0.75, 1.0),
                           delay=(1.0, 0.0, 0.6), offset=(-0.5, 0.0, 1.0))
    got = values(source, [0.5, 1.0, 1.39, 1.4, 3.0, 3.8])
    np.testing.assert_allclose(got[:, 0], [-0.5, 1.5, 1.5, -0.5, 1.5, -0.5])  # delay 1, width 0.4 s
    np.testing.assert_allclose(got[:, 1], [1.0, 1.0, 1.0, 1.0, 1.0, 0.0])    # width 0.75 s of 1 s
    np.testing.assert_allclose(got[:, 2], [1.0, -2.0, -2.0, -2.0, -2.0, -2.0])  # duty 1: on after the delay


def test_square_pulse_agrees_with_scipy_square_wave():
    period, duty, delay = 0.7, 0.3, 0.2
    source = SquarePulse6(period=period, duty=duty, delay=delay, amplitude=1.0)
    times = np.linspace(delay + 1e-4, 6.0, 4001)
    times = times[np.abs(((times - delay) / period + 1e-6) % 1.0 - duty) > 1e-5]  # not on a falling edge
    times = times[((times - delay) / period) % 1.0 > 1e-5]                         # nor on a rising edge
    expected = (1.0 + scipy.signal.square(2 * np.pi * (times - delay) / period, duty)) / 2
    np.testing.assert_array_equal(values(source, times)[:, 0], expected)


def test_square_pulse_bad_parameters():
    with pytest.raises(ParameterError, match=r"period\[2\] = 0 must be > 0"):
        SquarePulse3(period=(5.0, 0.0, 5.0))
    with pytest.raises(ParameterError, match="above its maximum"):
        SquarePulse3(duty=1.5)


# -- band-limited white noise -----------------------------------------------------------------


def test_noise_sample_statistics_match_power_over_ts():
    # Samples are i.i.d. N(0, power/Ts). With n samples: (n-1) s^2 / sigma^2 ~ chi^2(n-1);
    # the mean is N(0, sigma^2/n); the lag-1 autocorrelation is ~ N(0, 1/n). Each check at a
    # two-sided level of 1e-4, so a correct generator fails one with probability < 1e-3.
    power, ts, n = (0.4, 0.05, 2.0), 0.01, 20000
    source = BandLimitedWhiteNoise3(power=power, Ts=ts, seed=12345)
    samples = values(source, np.arange(n) * ts)
    alpha = 1e-4
    lo, hi = scipy.stats.chi2.ppf([alpha / 2, 1 - alpha / 2], n - 1)
    z = scipy.stats.norm.ppf(1 - alpha / 2)
    for i, p in enumerate(power):
        sigma2 = p / ts
        x = samples[:, i]
        assert lo < (n - 1) * x.var(ddof=1) / sigma2 < hi
        assert abs(x.mean()) < z * math.sqrt(sigma2 / n)
        r1 = np.corrcoef(x[:-1], x[1:])[0, 1]
        assert abs(r1) < z / math.sqrt(n)
    assert abs(np.corrcoef(samples[:, 0], samples[:, 1])[0, 1]) < z / math.sqrt(n)  # channels independent


def test_noise_is_reproducible_and_seed_dependent():
    times = np.arange(0.0, 3.0, 0.01)
    a = values(BandLimitedWhiteNoise6(Ts=0.01, seed=7), times)
    b = values(BandLimitedWhiteNoise6(Ts=0.01, seed=7), times)
    c = values(BandLimitedWhiteNoise6(Ts=0.01, seed=8), times)
    np.testing.assert_array_equal(a, b)
    assert not np.any(a == c)
    # channel i has the same sequence in every variant
    three = values(BandLimitedWhiteNoise3R(Ts=0.01, seed=7), times)
    np.testing.assert_array_equal(three, a[:, :3])


def test_noise_is_zero_order_held_between_samples():
    ts, h = 0.02, 0.001
    source = BandLimitedWhiteNoise3(Ts=ts, seed=3)
    fine = values(source, np.arange(400) * h)          # 20 communication steps per sample
    held = fine.reshape(20, 20, 3)
    np.testing.assert_array_equal(held, np.repeat(held[:, :1, :], 20, axis=1))
    assert np.all(held[1:, 0, :] != held[:-1, 0, :])
    np.testing.assert_array_equal(held[:, 0, :], values(source, np.arange(20) * ts))


def test_noise_is_a_pure_function_of_time():
    # crosses several generator blocks; any order, repeated calls, any communication step
    ts = 0.001
    source = BandLimitedWhiteNoise3(Ts=ts, seed=99)
    times = np.arange(3 * NOISE_BLOCK + 10) * ts
    forward = values(source, times)
    order = np.random.default_rng(0).permutation(len(times))
    shuffled = np.empty_like(forward)
    shuffled[order] = values(source, times[order])
    np.testing.assert_array_equal(shuffled, forward)
    np.testing.assert_array_equal(values(source, times[::-1])[::-1], forward)
    np.testing.assert_array_equal(values(BandLimitedWhiteNoise3(Ts=ts, seed=99), times[::7]), forward[::7])
    np.testing.assert_array_equal(forward[:5, 0], source.samples(0, 0, 5) * math.sqrt(0.1 / ts))


def test_noise_bad_parameters():
    with pytest.raises(ParameterError, match="Ts = 0 must be > 0"):
        BandLimitedWhiteNoise3(Ts=0.0)
    with pytest.raises(ParameterError, match="below its minimum"):
        BandLimitedWhiteNoise3(seed=-1)
    with pytest.raises(ParameterError, match="below its minimum"):
        BandLimitedWhiteNoise6(power=-1.0)
