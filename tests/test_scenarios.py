"""Every shipped scenario loads and every case validates; a textbook property of the PID one."""
from __future__ import annotations

import pytest

import robocosim
from cosim.io.system_file import system_from_dict
from cosim.study.scenario import load_scenario, scenario_names


@pytest.mark.parametrize("name", scenario_names())
def test_every_case_of_every_scenario_validates(name):
    scenario = load_scenario(name)
    assert scenario.title and scenario.source and scenario.tracking
    for case in scenario.case_order():
        system = system_from_dict(scenario.cases[case].data, f"{name}/{case}")
        assert system.steps > 0


def test_pid_integral_action_removes_the_gravity_offset():
    """A constant load (gravity on the prismatic joint) leaves no steady-state error under
    integral action, whatever the gains (final-value theorem); without Ki it leaves G/Kp."""
    with_integral = robocosim.run("scara_pid_step", backend="native")["run"].metrics
    assert abs(with_integral.loc["joint 3", "steady_state_error"]) < 1e-3  # mm
    without = robocosim.run("scara_pid_step", backend="native", assignments=["ctl.Ki=0"])["run"].metrics
    kp3, gravity = 6142.5, 3.9 * 9.81
    assert without.loc["joint 3", "steady_state_error"] == pytest.approx(-1000 * gravity / kp3, rel=1e-3)
