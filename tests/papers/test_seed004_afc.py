"""Seed 004 simulation 3 through the FMUs: the adaptive fuzzy compensator against plain
feedback linearisation, its FMU state, and its bad inputs."""
from __future__ import annotations

import numpy as np
import pytest

import robocosim
from cosim.core.errors import ConfigurationError, SimulationError
from cosim.engine.components import FmuCache
from cosim.engine.fmi2 import Fmi2CoSimulationComponent
from cosim.engine.system import ComponentSpec, component_variables
from cosim.fmu.build import fmu_path
from cosim.io.system_file import system_from_dict
from cosim.study.runner import simulate


@pytest.fixture(scope="module")
def results(fmu_dir):
    return robocosim.run("seed004_scara", cases=["sim2", "sim3_fl", "sim3"], fmu_dir=fmu_dir)


def test_compensator_clearly_beats_plain_feedback_linearisation(results):
    afc = results["sim3"].metrics["max_abs_error"]
    fl = results["sim3_fl"].metrics["max_abs_error"]
    ratio = afc / fl
    assert (ratio < 0.7).all(), ratio.to_dict()
    claims = results.claims().set_index("claim")
    assert claims.loc[claims.index.str.startswith("the compensator tracks better"), "verdict"].item() == "holds"


def test_adaptation_is_what_helps(results):
    """With the compensator the estimate f^ is active (the plant is uncertain), and its
    RMS error is below plain FL's: the gain is not a coincidence of one peak."""
    afc, fl = results["sim3"], results["sim3_fl"]
    assert (afc.metrics["rms_error"] < fl.metrics["rms_error"]).all()
    f_hat = afc.timeseries[[f"ctl.f_hat[{i}]" for i in (1, 2, 3)]]
    assert (f_hat.abs().max() > 1e-3).all()


def test_fmu_reproduces_native_with_the_compensator(fmu_dir):
    data = robocosim.load_scenario("seed004_scara").cases["sim3"].data
    data["experiment"]["stop_time"] = 3.0
    system = system_from_dict(data)
    native = simulate(system, backend="native")
    fmu = simulate(system, backend="fmu", fmu_dir=fmu_dir)
    assert native.completed and fmu.completed
    np.testing.assert_allclose(fmu.values, native.values, rtol=0, atol=1e-9)


def test_adapted_theta_is_the_fmu_state(fmu_dir):
    """fmi2GetFMUstate / fmi2SetFMUstate (and their serialised form) carry theta^: after a
    restore the same inputs give the same outputs; a fresh instance does not."""
    variables = component_variables(ComponentSpec("ctl", model="scara_adaptive_fuzzy"))
    cache = FmuCache()
    ctl = Fmi2CoSimulationComponent("ctl", variables, fmu_path("scara_adaptive_fuzzy", fmu_dir), {}, cache)
    ctl.connect_inputs(["q_ref[1]", "q_ref[2]", "q_ref[3]"])
    try:
        ctl.start(0.0, 1.0)
        ctl.set_inputs(np.array([0.1, -0.2, 0.01]))
        fresh = ctl.get_outputs().copy()
        for k in range(50):
            ctl.do_step(k * 1e-3, 1e-3)
        adapted = ctl.get_outputs().copy()
        assert np.abs(adapted[3:6]).max() > 1e-3  # f_hat moved away from zero
        state = ctl.get_state()
        blob = ctl._fmu.serializeFMUstate(state)
        for k in range(50, 80):
            ctl.do_step(k * 1e-3, 1e-3)
        assert not np.allclose(ctl.get_outputs(), adapted)
        ctl.set_state(ctl._fmu.deSerializeFMUstate(blob))
        np.testing.assert_array_equal(ctl.get_outputs(), adapted)
        ctl.set_state(state)
        np.testing.assert_array_equal(ctl.get_outputs(), adapted)
        assert not np.allclose(adapted, fresh)
        ctl.free_state(state)
    finally:
        ctl.close()
        cache.cleanup()


@pytest.mark.parametrize("value, message", [
    ("ctl.sigma=0", r"sigma\[1\] = 0 must be > 0"),
    ("ctl.Q=[[1,0,0,0,0,0],[0,1,0,0,0,0],[0,0,-1,0,0,0],[0,0,0,1,0,0],[0,0,0,0,1,0],[0,0,0,0,0,1]]",
     "Q must be symmetric positive definite"),
])
def test_bad_compensator_parameters_are_clear_errors(value, message, fmu_dir):
    with pytest.raises(ConfigurationError, match=message):
        robocosim.run("seed004_scara", cases=["sim3"], assignments=[value], fmu_dir=fmu_dir)


def test_a_diverging_gamma_stops_the_run_naming_variable_and_time(tmp_path, fmu_dir):
    out = tmp_path / "diverged"
    with pytest.raises(SimulationError, match=r"non-finite value \(.*\) in ctl\.\w+\[\d\] at t = [0-9.]+ s") as caught:
        robocosim.run("seed004_scara", cases=["sim3"], assignments=["ctl.gamma=1e8"], fmu_dir=fmu_dir, out=out)
    partial = robocosim.load_result(out)["sim3"]
    assert partial.metadata["status"] == "failed"
    assert 10 < len(partial.timeseries) < 10001
    assert caught.value.result["sim3"].metadata["error"] == partial.metadata["error"]
