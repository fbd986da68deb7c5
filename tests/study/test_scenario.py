"""Every shipped scenario loads and every case validates; a textbook property of the PID one."""
from __future__ import annotations

import pytest

import robocosim
from cosim.io.system_file import system_from_dict
from cosim.study.scenario import load_scenario, scenario_from_dict, scenario_names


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


def test_a_case_overrides_what_the_base_sets():
    """case-overrides-under-base. The base says stop at 1 s with k = 1; case b says 0.5 s and
    k = 4: case b's values win (cases are deep-merged *over* the base), case a keeps the base's."""
    scenario = scenario_from_dict({
        "experiment": {"step": 0.01, "stop_time": 1.0},
        "components": {"plant": {"model": "mass_spring_damper_1", "parameters": {"k": 1.0, "m": 2.0}}},
        "cases": {"a": {}, "b": {"experiment": {"stop_time": 0.5},
                                 "components": {"plant": {"parameters": {"k": 4.0}}}}},
    })
    a, b = scenario.cases["a"].system, scenario.cases["b"].system
    assert (a.stop_time, b.stop_time) == (1.0, 0.5)
    assert a.components["plant"].parameters["k[1]"] == 1.0
    assert dict(b.components["plant"].parameters) == {"k[1]": 4.0, "m[1]": 2.0}


def test_set_adds_to_what_each_case_gives_a_component():
    """set-replaces-parameters. --set ctl.Kp=150 changes Kp in every case and nothing else:
    sim2's 90 % nominal model (l1 = 0.36 ...) stays."""
    plain = load_scenario("seed004_scara", cases=["sim2"]).cases["sim2"].system.components["ctl"].parameters
    assert plain["l1"] == 0.36 and plain["m1"] == 9.0
    changed = load_scenario("seed004_scara", assignments=["ctl.Kp=150"],
                            cases=["sim2"]).cases["sim2"].system.components["ctl"].parameters
    assert [changed[f"Kp[{i}]"] for i in (1, 2, 3)] == [150, 150, 150]
    assert {k: v for k, v in changed.items() if not k.startswith("Kp")} == \
        {k: v for k, v in plain.items() if not k.startswith("Kp")}
