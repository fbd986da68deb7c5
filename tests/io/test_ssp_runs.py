"""SSPs as runs: `robocosim run FILE.ssp`, a scenario whose system is an SSP, the round trip
export -> run, and third-party FMUs in a loop (feedthrough declared, or a loop broken with a
warning; Jacobi never refuses)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from helpers.third_party_fmus import (
    PD_DEFAULTS,
    PENDULUM_DEFAULTS,
    build_third_party_fmus,
    pd_torque,
    pendulum_derivatives,
    write_pendulum_ssp,
)
from scipy.integrate import solve_ivp

import robocosim
from cosim.cli import main
from cosim.core.errors import ConfigurationError

PLANT = {"theta0": 0.6, "d": 0.1, "l": 0.5}
CONTROLLER = {"Kp": 20.0, "Kd": 4.0, "theta_ref": 0.2}
STEP, STEPS = 0.01, 100


@pytest.fixture(scope="module")
def third_party(tmp_path_factory):
    return build_third_party_fmus(tmp_path_factory.mktemp("third_party"))


@pytest.fixture()
def pendulum_ssp(third_party, tmp_path):
    return write_pendulum_ssp(tmp_path / "pendulum.ssp", third_party, step=STEP, stop_time=STEPS * STEP,
                              plant=PLANT, controller=CONTROLLER)


def sampled_loop(delay: int) -> np.ndarray:
    """The pendulum integrated by scipy over each step, torque held; the PD law sampled with
    ``delay`` steps of delay (0: Gauss-Seidel, 1: Jacobi from a consistent start)."""
    plant = {**PENDULUM_DEFAULTS, **PLANT}
    gains = {**PD_DEFAULTS, **CONTROLLER}
    physical = {k: plant[k] for k in ("m", "l", "g", "d")}
    y = np.zeros((STEPS + 1, 2))
    y[0] = plant["theta0"], plant["omega0"]
    for k in range(STEPS):
        tau = pd_torque(*y[max(k - delay, 0)], **gains)
        solution = solve_ivp(lambda t, x: pendulum_derivatives(x[0], x[1], tau, **physical), (0.0, STEP), y[k],
                             method="DOP853", rtol=1e-12, atol=1e-12)
        y[k + 1] = solution.y[:, -1]
    return y


def trajectory(result) -> np.ndarray:
    return result.timeseries[["pendulum.theta", "pendulum.omega"]].to_numpy()


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_run_a_hand_written_ssp_under_jacobi(pendulum_ssp, tmp_path, capsys):
    code, out, err = run_cli(capsys, "run", pendulum_ssp, "--out", tmp_path / "r", "--quiet")
    assert code == 0, err
    result = robocosim.load_result(tmp_path / "r")["run"]
    assert result.metadata["algorithm"] == "jacobi"  # an SSP without our annotation: Jacobi
    np.testing.assert_allclose(trajectory(result), sampled_loop(delay=1), rtol=0, atol=1e-9)


def test_gauss_seidel_with_the_plant_declared_not_feedthrough(pendulum_ssp, tmp_path, capsys):
    scenario = tmp_path / "loop.toml"
    scenario.write_text(f'''
system = "{pendulum_ssp.name}"
[experiment]
algorithm = "gauss-seidel"
[components.pendulum]
feedthrough = false
''')
    code, out, err = run_cli(capsys, "run", scenario, "--out", tmp_path / "r", "--quiet")
    assert code == 0, err
    assert "warning" not in err
    result = robocosim.load_result(tmp_path / "r")["run"]
    assert result.metadata["warnings"] == []
    np.testing.assert_allclose(trajectory(result), sampled_loop(delay=0), rtol=0, atol=1e-9)


def test_a_loop_of_unknown_feedthrough_is_broken_with_a_warning(pendulum_ssp, tmp_path, capsys):
    """Neither FMU declares its dependencies: under Gauss-Seidel the loop is broken at the
    first of them (the pendulum, as it should be here), the user is told how to declare it,
    and result.json keeps the warning."""
    code, out, err = run_cli(capsys, "run", pendulum_ssp, "--algorithm", "gauss-seidel", "--out", tmp_path / "r",
                             "--quiet")
    assert code == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("robocosim: warning:")]
    assert len(warnings) == 1 and "pendulum" in warnings[0] and "feedthrough = false" in warnings[0]
    result = robocosim.load_result(tmp_path / "r")["run"]
    assert result.metadata["warnings"] and "pendulum" in result.metadata["warnings"][0]
    np.testing.assert_allclose(trajectory(result), sampled_loop(delay=0), rtol=0, atol=1e-9)


def test_a_declared_loop_is_an_error_under_gauss_seidel_only(pendulum_ssp, tmp_path):
    scenario = tmp_path / "loop.toml"
    scenario.write_text(f'system = "{pendulum_ssp.name}"\n[experiment]\nalgorithm = "gauss-seidel"\n'
                        "[components.pendulum]\nfeedthrough = true\n[components.pd]\nfeedthrough = true\n")
    with pytest.raises(ConfigurationError, match="algebraic loop between direct-feedthrough components"):
        robocosim.load_scenario(scenario)
    jacobi = robocosim.run(scenario, algorithm="jacobi", out=tmp_path / "r")
    np.testing.assert_allclose(trajectory(jacobi["run"]), sampled_loop(delay=1), rtol=0, atol=1e-9)


def test_export_then_run_is_the_scenario_case(fmu_dir, tmp_path, capsys):
    """Round trip: export-ssp then run FILE.ssp gives the timeseries of the case run directly."""
    path = tmp_path / "sim3.ssp"
    code, out, err = run_cli(capsys, "export-ssp", "seed004_scara", "--case", "sim3", "--stop-time", "0.5",
                             "--fmu-dir", fmu_dir, "-o", path)
    assert code == 0, err
    for algorithm in ("gauss-seidel", "jacobi"):
        code, out, err = run_cli(capsys, "run", path, "--algorithm", algorithm, "--fmu-dir", fmu_dir,
                                 "--out", tmp_path / algorithm, "--quiet")
        assert code == 0, err
        imported = robocosim.load_result(tmp_path / algorithm)["run"].timeseries
        direct = robocosim.run("seed004_scara", cases=["sim3"], stop_time=0.5, algorithm=algorithm,
                               fmu_dir=fmu_dir)["sim3"].timeseries
        assert list(imported.columns) == list(direct.columns)
        np.testing.assert_array_equal(imported.to_numpy(), direct.to_numpy())


def test_a_scenario_adds_tracking_and_paper_figures_to_an_ssp(fmu_dir, tmp_path):
    path = tmp_path / "sim1.ssp"
    robocosim.export_ssp("seed004_scara", "sim1", out=path, stop_time=1.0, fmu_dir=fmu_dir)
    scenario = tmp_path / "on_top.toml"
    scenario.write_text(f'''
title = "seed 004 simulation 1, from its SSP"
system = "sim1.ssp"
[experiment]
algorithm = "gauss-seidel"
[[tracking]]
signal = "plant.q"
reference = "ref.q_ref"
units = ["deg", "deg", "mm"]
labels = ["joint 1", "joint 2", "joint 3"]
[paper]
"*" = {{ max_abs_error = "< 1e-3" }}
''')
    results = robocosim.run(scenario, fmu_dir=fmu_dir, out=tmp_path / "r")
    table = results.comparison()
    assert list(table["verdict"]) == ["holds"] * 3
    direct = robocosim.run("seed004_scara", cases=["sim1"], stop_time=1.0, fmu_dir=fmu_dir)["sim1"]
    np.testing.assert_array_equal(results["run"].metrics["max_abs_error"].to_numpy(),
                                  direct.metrics["max_abs_error"].to_numpy())
    saved = json.loads((tmp_path / "r" / "resultset.json").read_text())
    assert saved["paper"]["run"]["*"]["max_abs_error"] == "< 1e-3"
