"""Model exchange with events, FMI 2.0 and 3.0, RK4 and CVODE, through scenario files: our C
test FMUs (tests/engine/fmus) against their closed forms and against fmpy's simulate_fmu."""
import json
import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from helpers.c_fmus import c_fmu

import robocosim
from cosim.cli import main
from cosim.core.errors import SimulationError

G, H0, E, V_MIN = 9.81, 1.0, 0.7, 0.1
STEP, STOP = 0.01, 3.0
VERSIONS_AND_SOLVERS = [(2, "rk4"), (2, "cvode"), (3, "rk4"), (3, "cvode")]
# RK4 integrates the parabola exactly, so only the location's 1e-12 s is left; CVODE at rtol 1e-10
EVENT_TIME_TOLERANCE = {"rk4": 1e-10, "cvode": 1e-7}


def ball_impacts(e=E, v_min=V_MIN):
    """Closed form: impact times and rebound speeds until the rebound is slower than v_min."""
    t1 = math.sqrt(2 * H0 / G)
    v1 = G * t1
    times, speeds = [t1], [e * v1]
    while speeds[-1] >= v_min:
        times.append(times[-1] + 2 * speeds[-1] / G)
        speeds.append(e * speeds[-1])
    return np.array(times), np.array(speeds)


def ball_state(t, times, speeds):
    """Closed-form h(t), v(t) (at rest after the last impact)."""
    if t < times[0]:
        return H0 - 0.5 * G * t * t, -G * t
    k = np.searchsorted(times, t, side="right") - 1
    if k == len(times) - 1:
        return 0.0, 0.0
    tau = t - times[k]
    return speeds[k] * tau - 0.5 * G * tau * tau, speeds[k] - G * tau


def run_scenario(tmp_path, model, version, solver, parameters="", stop_time=STOP):
    path = c_fmu(model, version)
    scenario = tmp_path / f"{model}_{version}_{solver}.toml"
    scenario.write_text(f'''
[experiment]
step = {STEP}
stop_time = {stop_time}
solver = "{solver}"
rtol = 1e-10
atol = 1e-10
[components.m]
fmu = "{path}"
interface = "me"
{parameters}
''')
    return robocosim.run(scenario, out=tmp_path / f"out_{model}_{version}_{solver}")["run"]


def fmpy_reference(model, version, stop_time=STOP):
    return simulate_fmu(str(c_fmu(model, version)), fmi_type="ModelExchange", solver="CVode",
                        relative_tolerance=1e-10, output_interval=STEP, stop_time=stop_time,
                        record_events=False)


@pytest.mark.parametrize("version, solver", VERSIONS_AND_SOLVERS)
def test_bouncing_ball_impacts_at_the_closed_form_times(tmp_path, version, solver):
    result = run_scenario(tmp_path, "bouncing_ball", version, solver)
    times, speeds = ball_impacts()
    series = result.timeseries
    # t_impact holds the time of the last impact: each impact once on the 10 ms grid
    impacts = np.unique(series["m.t_impact"].to_numpy()[series["m.t_impact"].to_numpy() > 0])
    assert len(impacts) == len(times) == 11
    assert np.max(np.abs(impacts[:10] - times[:10])) < EVENT_TIME_TOLERANCE[solver]
    assert abs(impacts[10] - times[10]) < 10 * EVENT_TIME_TOLERANCE[solver]
    assert result.metadata["events"] == {"m": {"time": 0, "state": 11, "step": 0, "input": 0}}
    # the grid is not moved by the events; the ball never sinks below the floor
    np.testing.assert_allclose(series.index.to_numpy(), np.arange(301) * STEP, rtol=0, atol=1e-12)
    assert series["m.h"].min() >= -1e-9
    expected = np.array([ball_state(t, times, speeds) for t in series.index])
    tolerance = 1e-9 if solver == "rk4" else 1e-6
    np.testing.assert_allclose(series[["m.h", "m.v"]].to_numpy(), expected, rtol=0, atol=tolerance)
    # fmiXCompletedIntegratorStep once per accepted step (RK4: one per 10 ms, CVODE: one per
    # return at a communication point), plus one for each step an event shortened; never after
    # the trial stages of a location (the FMU's state machine also refuses a call out of turn)
    assert series["m.completed_steps"].iloc[-1] == 300 + 11


@pytest.mark.parametrize("version, solver", VERSIONS_AND_SOLVERS)
def test_bouncing_ball_agrees_with_fmpy(tmp_path, version, solver):
    result = run_scenario(tmp_path, "bouncing_ball", version, solver)
    reference = fmpy_reference("bouncing_ball", version)
    assert len(reference) == len(result.timeseries)
    for name in ("h", "v", "t_impact"):
        np.testing.assert_allclose(result.timeseries[f"m.{name}"].to_numpy(), reference[name], rtol=0, atol=1e-6,
                                   err_msg=name)


def test_rk4_event_times_are_exact_where_fmpy_drifts(tmp_path):
    """RK4's parabola is exact, so our error stays at the location's 1e-12 s; fmpy's CVODE
    error grows bounce by bounce (1e-9 .. 1e-8 s over the first ten at rtol 1e-10)."""
    result = run_scenario(tmp_path, "bouncing_ball", 2, "rk4")
    ours = np.unique(result.timeseries["m.t_impact"].to_numpy())[1:]
    fmpy_times = np.unique(fmpy_reference("bouncing_ball", 2)["t_impact"])[1:]
    times, _ = ball_impacts()
    assert np.max(np.abs(ours - times)) < 1e-10
    assert np.max(np.abs(ours - times)) < np.max(np.abs(fmpy_times - times))


@pytest.mark.parametrize("version, solver", VERSIONS_AND_SOLVERS)
def test_stair_of_time_events_and_its_integral(tmp_path, version, solver):
    period = 0.25
    result = run_scenario(tmp_path, "stair", version, solver)
    t = result.timeseries.index.to_numpy()
    k = np.floor(t / period + 1e-9)
    np.testing.assert_array_equal(result.timeseries["m.y"].to_numpy(), k)
    x_exact = period * k * (k - 1) / 2 + k * (t - k * period)
    np.testing.assert_allclose(result.timeseries["m.x"].to_numpy(), x_exact, rtol=0,
                               atol=1e-12 if solver == "rk4" else 1e-7)
    assert result.metadata["events"]["m"] == {"time": 12, "state": 0, "step": 0, "input": 0}
    reference = fmpy_reference("stair", version)
    np.testing.assert_allclose(result.timeseries["m.x"].to_numpy(), reference["x"], rtol=0, atol=1e-7)


@pytest.mark.parametrize("version, solver", VERSIONS_AND_SOLVERS)
def test_two_indicators_one_rising_one_falling(tmp_path, version, solver):
    a, b = 0.5, 1.7
    result = run_scenario(tmp_path, "two_indicators", version, solver)
    final = result.timeseries.iloc[-1]
    t_rise = math.sqrt(2 * a)  # s = t^2 / 2 rises through a
    assert abs(final["m.t_rise"] - t_rise) < EVENT_TIME_TOLERANCE[solver]
    assert abs(final["m.t_fall"] - b) < EVENT_TIME_TOLERANCE[solver]  # p = t falls below b
    if solver == "rk4":  # exact solution: Event Mode past each true crossing (CVODE: past its own)
        assert final["m.t_rise"] >= t_rise and final["m.t_fall"] >= b
    assert result.metadata["events"]["m"]["state"] == 2
    t = result.timeseries.index.to_numpy()
    q_exact = np.clip(t - t_rise, 0, None) + 2 * np.clip(t - b, 0, None)  # rate 0, then 1, then 3
    np.testing.assert_allclose(result.timeseries["m.q"].to_numpy(), q_exact, rtol=0,
                               atol=1e-9 if solver == "rk4" else 1e-6)
    reference = fmpy_reference("two_indicators", version)
    np.testing.assert_allclose(result.timeseries["m.q"].to_numpy(), reference["q"], rtol=0, atol=1e-6)


@pytest.mark.parametrize("version, solver", [(2, "rk4"), (3, "cvode")])
def test_a_zeno_ball_ends_with_an_event_storm_and_the_runs_status(tmp_path, version, solver, capsys):
    """Without a minimum rebound speed the impacts pile up at t1 + 2 e v1 / (g (1 - e))."""
    path = c_fmu("bouncing_ball", version)
    scenario = tmp_path / "zeno.toml"
    scenario.write_text(f'[experiment]\nstep = {STEP}\nstop_time = {STOP}\nsolver = "{solver}"\n'
                        f'[components.ball]\nfmu = "{path}"\ninterface = "me"\nparameters = {{ v_min = 0.0 }}\n')
    out = tmp_path / "out"
    code = main(["run", str(scenario), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code != 0
    assert err.count("\n") == 0 and "ball: event storm: 100 state events" in err
    t1 = math.sqrt(2 * H0 / G)
    accumulation = t1 + 2 * E * G * t1 / (G * (1 - E))
    between = [float(x) for x in err.split("between t = ")[1].split(" s (less")[0].split(" s and ")]
    # RK4 follows the exact bounces into the pile-up; CVODE at its default rtol 1e-6 loses
    # the ball a few milliseconds before, where its rebounds stop making sense
    assert abs(between[1] - accumulation) < (1e-6 if solver == "rk4" else 1e-2)
    with pytest.raises(SimulationError):
        robocosim.run(scenario, out=tmp_path / "again")
    meta = json.loads((out / "run" / "result.json").read_text())
    assert meta["status"] == "failed" and "event storm" in meta["error"]


def test_the_run_summary_counts_the_events(tmp_path, capsys):
    path = c_fmu("bouncing_ball", 2)
    scenario = tmp_path / "ball.toml"
    scenario.write_text(f'[experiment]\nstep = {STEP}\nstop_time = {STOP}\n'
                        f'[components.ball]\nfmu = "{path}"\ninterface = "me"\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert "events: run: ball: 11 state" in capsys.readouterr().out
