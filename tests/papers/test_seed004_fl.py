"""Seed 004, simulations 1 and 2, through the FMUs: the paper's figures and orderings."""
from __future__ import annotations

import numpy as np
import pytest

import robocosim


@pytest.fixture(scope="module")
def results(fmu_dir):
    return robocosim.run("seed004_scara", cases=["sim1", "sim2"], fmu_dir=fmu_dir)


def test_simulation_1_tracks_below_1e_3_deg_deg_mm(results):
    metrics = results["sim1"].metrics
    assert list(metrics["unit"]) == ["deg", "deg", "mm"]
    assert (metrics["max_abs_error"] < 1e-3).all()


def test_simulation_2_degrades_above_0_03_deg_in_joint_2(results):
    assert results["sim2"].metrics.loc["joint 2", "max_abs_error"] > 0.03


def test_paper_comparison_and_claims_hold(results):
    comparison = results.comparison()
    assert set(comparison["verdict"]) == {"holds"}
    assert len(comparison) == 4  # three joints of sim 1, joint 2 of sim 2
    assert set(results.claims()["verdict"]) == {"holds"}


def test_exact_model_error_obeys_the_designed_linear_dynamics(fmu_dir):
    """With the exact model, e'' + Kd e' + Kp e = 0 (up to the zero-order hold): from an
    initial error e0 the response is the closed form of that second-order system."""
    data = robocosim.load_scenario("seed004_scara").cases["sim1"].data
    data["components"]["ref"]["parameters"] = {"profile": "step", "q0": [0.01, 0.01, 0.001], "q1": [0.01, 0.01, 0.001]}
    data["experiment"].update(step=1e-4, stop_time=1.0)
    from cosim.io.system_file import system_from_dict
    from cosim.study.runner import simulate

    rec = simulate(system_from_dict(data), backend="native")
    t = rec.time
    kp, kd = 200.0, 20.0
    wn, zeta = np.sqrt(kp), kd / (2 * np.sqrt(kp))
    wd = wn * np.sqrt(1 - zeta**2)
    shape = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    for joint, e0 in enumerate([0.01, 0.01, 0.001], start=1):
        error = e0 - rec.values[:, rec.columns.index(f"plant.q[{joint}]")]
        np.testing.assert_allclose(error, e0 * shape, atol=2e-3 * e0)
