"""Running a scenario's cases (cosim/study/runner.py)."""
from __future__ import annotations

import pytest

from cosim.core.errors import SimulationError
from cosim.study.runner import run_scenario
from cosim.study.scenario import scenario_from_dict

PID_LOOP = {
    "experiment": {"step": 0.01, "stop_time": 0.5},
    "components": {
        "ref": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": [0.1, 0.1, 0.01]}},
        "ctl": {"model": "scara_pid"},
        "plant": {"model": "scara"},
    },
    "connections": {"ref.q_ref": "ctl.q_ref", "ref.qd_ref": "ctl.qd_ref", "plant.q": "ctl.q",
                    "plant.qd": "ctl.qd", "ctl.tau": "plant.tau"},
}


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_the_runner_stops_at_the_first_case_that_fails():
    """runner-continue-after-failure. Case 'diverges' (Kp = 1e9 at h = 10 ms) fails; case 'fine'
    after it never runs, and the run says which case failed."""
    scenario = scenario_from_dict({**PID_LOOP, "cases": {
        "diverges": {"components": {"ctl": {"parameters": {"Kp": 1e9, "Kd": 0.0}}}}, "fine": {}}})
    with pytest.raises(SimulationError, match="case diverges: non-finite value") as error:
        run_scenario(scenario, backend="native")
    assert list(error.value.result.results) == ["diverges"]
    assert error.value.result["diverges"].status == "failed"
