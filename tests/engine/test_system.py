"""The system description (cosim/engine/system.py): bounds, parameters as given."""
from __future__ import annotations

import pytest

from cosim.core.errors import ConfigurationError
from cosim.io.system_file import system_from_dict
from cosim.study.scenario import load_scenario


def test_the_recorded_values_are_bounded_rows_times_columns():
    """system-recorded-size. 5e7 steps (within the step bound) of six outputs would record
    3e8 values, above the documented bound of 2e8: refused before anything runs."""
    data = {"experiment": {"step": 2e-5, "stop_time": 1000.0},
            "components": {"plant": {"model": "mass_spring_damper_3"}}}
    with pytest.raises(ConfigurationError, match="would record"):
        system_from_dict(data)
    data["components"]["plant"]["model"] = "mass_spring_damper_1"  # 1e8 values: allowed
    system_from_dict(data)


def test_a_scalar_given_for_a_vector_parameter_sets_every_element():
    """system-scalar-for-vector (README: '--set ...'; system.py: 'a scalar given for a vector
    parameter sets every element'), in a file and on the command line."""
    system = system_from_dict({"experiment": {"step": 0.01, "stop_time": 0.1},
                               "components": {"plant": {"model": "scara", "parameters": {"fv": 0.2}}}})
    assert dict(system.components["plant"].parameters) == {"fv[1]": 0.2, "fv[2]": 0.2, "fv[3]": 0.2}
    sim1 = load_scenario("seed004_scara", assignments=["plant.fv=0.3"], cases=["sim1"]).cases["sim1"]
    parameters = sim1.system.components["plant"].parameters
    assert [parameters[f"fv[{i}]"] for i in (1, 2, 3)] == [0.3, 0.3, 0.3]
