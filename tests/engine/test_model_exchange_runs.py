"""Model exchange through the public path: every paper scenario with `--interface me` gives
the co-simulation figures; a scenario that names an external FMI 3.0 ME FMU by path; the
bad inputs of the interface and solver settings."""
from __future__ import annotations

import numpy as np
import pytest
from test_fmi3 import KD, KI, KP, external_fmus, pendulum_sampled_loop  # noqa: F401  (fixture)

import robocosim
from cosim.cli import main
from cosim.fmu.build import ensure_fmus
from cosim.study.scenario import scenario_names

PAPERS = [name for name in scenario_names() if name.startswith("seed")]
# short runs: enough steps for the plants to move and the controllers to act
SHORT = {"seed004_scara": 0.3, "seed003_table5_1": 0.05, "seed003_table5_2": 0.05, "seed003_table5_3": 0.05,
         "seed003_table5_5": 0.05, "seed001_continuum": 0.2, "seed000_continuum": 0.2}


@pytest.mark.parametrize("scenario", PAPERS)
def test_every_paper_scenario_runs_with_model_exchange_plants(scenario, fmu_dir):
    """Each case of each paper scenario, its plant as FMI 3.0 ME integrated by the master's
    RK4, against the same case with the FMI 2.0 CS plant: the same trajectories (to round-off
    where the CS plant integrates with RK4 too; seed 003's plants use the trapezoidal rule,
    a different second-order method: within 1e-7 rad over these runs) and the same verdicts."""
    cs = robocosim.run(scenario, stop_time=SHORT[scenario], fmu_dir=fmu_dir)
    me = robocosim.run(scenario, stop_time=SHORT[scenario], fmu_dir=fmu_dir, interface="me")
    assert list(me) == list(cs)
    trapezoidal = scenario.startswith("seed003")
    for case in cs:
        assert me[case].metadata["components"]["plant"]["interface"] == "me"
        columns = [c for c in cs[case].timeseries.columns if c.startswith("plant.")]
        difference = np.abs(me[case].timeseries[columns].to_numpy() - cs[case].timeseries[columns].to_numpy()).max()
        assert difference <= (1e-7 if trapezoidal else 1e-12), (case, difference)
    assert list(me.comparison()["verdict"]) == list(cs.comparison()["verdict"])


def test_cvode_against_rk4_through_the_command_line(fmu_dir, tmp_path, capsys):
    args = ["run", "seed004_scara", "--case", "sim3", "--stop-time", "0.5", "--fmu-dir", str(fmu_dir), "--quiet",
            "--interface", "me"]
    assert main(args + ["--out", str(tmp_path / "rk4")]) == 0
    assert main(args + ["--solver", "cvode", "--rtol", "1e-10", "--atol", "1e-10", "--max-step", "1e-3",
                        "--out", str(tmp_path / "cvode")]) == 0
    capsys.readouterr()
    rk4 = robocosim.load_result(tmp_path / "rk4")["sim3"]
    cvode = robocosim.load_result(tmp_path / "cvode")["sim3"]
    assert cvode.metadata["solver"] == "cvode" and rk4.metadata["solver"] == "rk4"
    q = [f"plant.q[{i}]" for i in (1, 2, 3)]
    difference = np.abs(rk4.timeseries[q].to_numpy() - cvode.timeseries[q].to_numpy()).max()
    assert 0 < difference < 1e-6


def test_a_scenario_with_an_external_fmi3_me_plant_by_path(external_fmus, fmu_dir, tmp_path):
    """A damped pendulum written with pythonfmu3 (not ours), named by path with interface =
    "me", under one of our PID controllers: the sampled loop solved by scipy."""
    scenario = tmp_path / "pendulum.toml"
    scenario.write_text(f'''
[experiment]
step = 0.01
stop_time = 1.0
substeps = 10                 # the master's RK4 steps per communication step
[components.pend]
fmu = "{external_fmus["pendulum"]}"
interface = "me"
[components.ctl]
model = "scara_pid"
parameters = {{ Kp = [{KP}, 0.0, 0.0], Kd = [{KD}, 0.0, 0.0], Ki = [{KI}, 0.0, 0.0] }}
[connections]
"pend.theta" = "ctl.q[1]"
"pend.omega" = "ctl.qd[1]"
"ctl.tau[1]" = "pend.tau"
''')
    result = robocosim.run(scenario, fmu_dir=fmu_dir)["run"]
    expected = pendulum_sampled_loop(0.01, 100)
    np.testing.assert_allclose(result.timeseries[["pend.theta", "pend.omega"]].to_numpy(), expected,
                               rtol=0, atol=1e-9)


def test_an_fmu_without_model_exchange_is_refused_at_load(fmu_dir, tmp_path, capsys):
    path = ensure_fmus(["scara_computed_torque"], fmu_dir, fmi_version=3)["scara_computed_torque"]
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'[experiment]\nstep = 0.01\nstop_time = 0.1\n[components.ctl]\nfmu = "{path}"\n'
                        'interface = "me"\n')
    code = main(["run", str(scenario), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().count("\n") == 0 and "has no ModelExchange interface" in err
    assert not (tmp_path / "o").exists()
