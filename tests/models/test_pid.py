"""Decentralised PID (003 eq. 2-31): the control law, integration, saturation, anti-windup."""
from __future__ import annotations

import numpy as np
import pytest

from controller_models.pid import ScaraPID


def set_inputs(ctl, q_ref, q, qd_ref=(0, 0, 0), qd=(0, 0, 0)):
    ctl.input["q_ref"][:] = q_ref
    ctl.input["q"][:] = q
    ctl.input["qd_ref"][:] = qd_ref
    ctl.input["qd"][:] = qd


def test_law_and_forward_euler_integral():
    ctl = ScaraPID(Kp=[2.0, 3.0, 4.0], Kd=[0.5, 0.5, 0.5], Ki=[10.0, 0.0, 1.0])
    set_inputs(ctl, q_ref=[1.0, 1.0, 1.0], q=[0.5, 0.0, 2.0], qd_ref=[0.0, 1.0, 0.0], qd=[0.2, 0.0, 0.0])
    ctl.evaluate(0.0)
    np.testing.assert_allclose(ctl.output["tau"], [2 * 0.5 - 0.5 * 0.2, 3 * 1 + 0.5 * 1, 4 * -1.0])
    for k in range(10):
        ctl.evaluate(k * 0.01)
        ctl.advance(k * 0.01, 0.01)
    ctl.evaluate(0.1)
    np.testing.assert_allclose(ctl.integral, [0.5 * 0.1, 1.0 * 0.1, -1.0 * 0.1])
    np.testing.assert_allclose(ctl.output["tau"][0], 1.0 - 0.1 + 10 * 0.05)


def test_saturation_is_flagged_and_stops_windup():
    ctl = ScaraPID(Kp=100.0, Kd=0.0, Ki=50.0, saturate=True, u_max=10.0)
    set_inputs(ctl, q_ref=[1.0, 0.05, -1.0], q=[0.0, 0.0, 0.0])
    for k in range(100):
        ctl.evaluate(k * 0.01)
        ctl.advance(k * 0.01, 0.01)
    ctl.evaluate(1.0)
    np.testing.assert_allclose(ctl.output["tau"], [10.0, 100 * 0.05 + 50 * (0.05 * 1.0), -10.0])
    np.testing.assert_array_equal(ctl.output["saturated"], [1.0, 0.0, 1.0])
    assert ctl.integral[0] == 0.0 and ctl.integral[2] == 0.0  # conditional integration
    assert ctl.integral[1] == pytest.approx(0.05)


def test_state_round_trip():
    ctl = ScaraPID(Ki=1.0)
    ctl.integral[:] = [1.0, 2.0, 3.0]
    state = ctl.get_state()
    other = ScaraPID(Ki=1.0)
    other.set_state(state)
    np.testing.assert_array_equal(other.integral, [1.0, 2.0, 3.0])
