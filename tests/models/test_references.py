"""Reference profiles: boundary conditions and derivatives consistent with positions."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controller_models.references import JointReference3
from plant_models.base import ParameterError


def sample(ref, times):
    out = []
    for t in times:
        ref.evaluate(t)
        out.append(ref.y.copy())
    return np.array(out)


def test_quintic_is_rest_to_rest_with_continuous_acceleration():
    ref = JointReference3(profile="quintic", q0=[0.0, 1.0, 0.1], q1=[1.0, -1.0, 0.3], t0=0.5, T=2.0)
    y = sample(ref, [0.0, 0.5, 1.5, 2.5, 3.0])
    np.testing.assert_allclose(y[:2, :3], [[0.0, 1.0, 0.1]] * 2)
    np.testing.assert_allclose(y[3:, :3], [[1.0, -1.0, 0.3]] * 2)
    np.testing.assert_allclose(y[2, :3], [0.5, 0.0, 0.2])           # symmetric: midpoint at mid-time
    np.testing.assert_allclose(y[2, 3:6], [1.875 / 2, -1.875, 0.1 * 1.875 / 2 * 2])  # peak speed 15/8 span/T
    np.testing.assert_allclose(y[[0, 1, 3, 4], 3:], 0.0, atol=1e-12)  # velocity and acceleration vanish


@pytest.mark.parametrize("profile", ["quintic", "sinusoid"])
def test_velocity_and_acceleration_are_derivatives_of_position(profile):
    ref = JointReference3(profile=profile, q0=[0.2, 0.0, 0.05], q1=[1.0, 2.0, 0.0], A=[0.5, 1.0, 0.02],
                          omega=[2.0, 3.0, 5.0], phi=[0.3, -math.pi / 2, 1.0], t0=0.1, T=1.5)
    h = 1e-6
    for t in np.linspace(0.15, 1.5, 17):
        lo, mid, hi = sample(ref, [t - h, t, t + h])
        np.testing.assert_allclose(mid[3:6], (hi[:3] - lo[:3]) / (2 * h), rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(mid[6:9], (hi[3:6] - lo[3:6]) / (2 * h), rtol=1e-5, atol=1e-5)


def test_step_and_one_minus_cosine():
    ref = JointReference3(profile=["step", "sinusoid", "step"], q0=[0.0, 0.5, 0.0], q1=[1.0, 0.0, 2.0],
                          t0=[1.0, 0.0, 0.0], A=[0.0, 0.5, 0.0], omega=2 * math.pi / 5, phi=-math.pi / 2)
    before, after = sample(ref, [0.999, 1.0])
    assert before[0] == 0.0 and after[0] == 1.0 and after[2] == 2.0
    start, half = sample(ref, [0.0, 2.5])
    assert start[1] == pytest.approx(0.0, abs=1e-15) and start[4] == pytest.approx(0.0, abs=1e-15)
    assert half[1] == pytest.approx(1.0)


def test_bad_profile_is_a_clear_error():
    with pytest.raises(ParameterError, match=r"profile\[2\] = 'ramp' is not a profile; valid: step, quintic, sinusoid"):
        JointReference3(profile=["step", "ramp", "step"])
    with pytest.raises(ParameterError, match=r"T\[1\] must be positive"):
        JointReference3(profile="quintic", T=0.0)
