"""The FMUs in another co-simulation engine: ecos (C++, via its Python binding ecospy).

Skipped, with the reason, where ecos cannot load (cosim.core.ecos says what is missing).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.core import ecos
from cosim.fmu.build import fmu_path
from cosim.io.system_file import system_from_dict
from cosim.study.runner import simulate
from cosim.study.scenario import load_scenario


@pytest.fixture(scope="module")
def ecospy():
    reason = ecos.unavailable()
    if reason:
        pytest.skip(reason)
    return ecos.binding()


def test_seed004_simulation_1_runs_in_ecos(ecospy, fmu_dir):
    """The three FMUs wired in ecos by hand give the paper's < 1e-3 deg tracking and agree
    with our master to within the one-step differences of the two engines' exchange order."""
    structure = ecospy.EcosSimulationStructure()
    for instance, model in (("ref", "joint_reference_3"), ("ctl", "scara_computed_torque"), ("plant", "scara")):
        structure.add_model(instance, str(fmu_path(model, fmu_dir)))
    for i in (1, 2, 3):
        for variable in ("q_ref", "qd_ref", "qdd_ref"):
            structure.make_real_connection(f"ref::{variable}[{i}]", f"ctl::{variable}[{i}]")
        structure.make_real_connection(f"plant::q[{i}]", f"ctl::q[{i}]")
        structure.make_real_connection(f"plant::qd[{i}]", f"ctl::qd[{i}]")
        structure.make_real_connection(f"ctl::tau[{i}]", f"plant::tau[{i}]")
    parameters = {}
    for i, amplitude in enumerate((0.5, 0.5, 0.05), start=1):
        parameters.update({f"ref::profile[{i}]": "sinusoid", f"ref::A[{i}]": amplitude,
                           f"ref::q0[{i}]": amplitude, f"ref::omega[{i}]": 2 * math.pi / 5,
                           f"ref::phi[{i}]": -math.pi / 2})
    structure.add_parameter_set("seed004", parameters)
    steps = 3000
    q = np.zeros((steps + 1, 3))
    q_ref = np.zeros((steps + 1, 3))
    with ecospy.EcosSimulation(structure=structure, step_size=1e-3) as sim:
        sim.init(parameter_set="seed004")
        for k in range(steps + 1):
            q[k] = [sim.get_real(f"plant::q[{i}]") for i in (1, 2, 3)]
            q_ref[k] = [sim.get_real(f"ref::q_ref[{i}]") for i in (1, 2, 3)]
            if k < steps:
                sim.step()
        sim.terminate()
    error = np.abs(q_ref - q) * [180 / math.pi, 180 / math.pi, 1000]
    assert error.max() < 1e-3  # deg, deg, mm
    data = load_scenario("seed004_scara").cases["sim1"].data
    data["experiment"]["stop_time"] = 3.0
    ours = simulate(system_from_dict(data), backend="native")
    ours_q = ours.values[:, [ours.columns.index(f"plant.q[{i}]") for i in (1, 2, 3)]]
    np.testing.assert_allclose(q, ours_q, atol=1e-4)
