"""Seeds 001 and 000 (continuum robot, backstepping family) through the scenario runner.

Short runs only (the experiments themselves are `robocosim run seed001_continuum` and
`robocosim run seed000_continuum`): FMU against native for the four controllers with the
plant and the noise source, reproducibility of the noise, bad input, BSC's designed error
dynamics against its closed form through the master, the scenarios' set-up (target,
model error, the 40 %-power noise definition) and their claims on the papers' own numbers.
"""
from __future__ import annotations

import copy
import json
import math

import numpy as np
import pandas as pd
import pytest

import robocosim
from cosim.analysis.claims import ClaimSide, evaluate_claims
from cosim.analysis.metrics import METRIC_COLUMNS
from cosim.cli import main
from cosim.core.errors import ConfigurationError, SimulationError
from cosim.io.results import PaperFigure, Result, ResultSet
from cosim.io.system_file import system_from_dict
from cosim.study.runner import simulate
from cosim.study.scenario import load_scenario
from plant_models.base import ParameterError
from plant_models.continuum import Continuum

SCENARIOS = ("seed001_continuum", "seed000_continuum")
LABELS = ("s1", "s2", "s3", "th1", "th2", "th3")
HOME = np.array([0.25, 0.22, 0.19, 0.0, 0.0, 0.0])
TARGET = np.array([0.28, 0.25, 0.22, 0.3, 0.3, 0.3])
Q = [f"plant.q[{i}]" for i in range(1, 7)]
UNCERTAIN = ("m1", "m2", "m3", "I1", "I2", "I3", "k1", "k2", "c1", "c2")
NOISE_RATIO = 0.4       # "40% the power of input signal"
WEAK_RATIO = 0.002      # our sensitivity study


def case_system(scenario: str, case: str, stop_time: float) -> dict:
    data = copy.deepcopy(load_scenario(scenario).cases[case].data)
    data["experiment"]["stop_time"] = stop_time
    return data


def positions(result: Result) -> tuple[np.ndarray, np.ndarray]:
    frame = result.timeseries
    return frame.index.to_numpy(), frame[Q].to_numpy()


# -- FMU against native ------------------------------------------------------------------------

@pytest.mark.parametrize("scenario, case", [
    ("seed001_continuum", "bsc_noise"),
    ("seed001_continuum", "rbsc_noise"),
    ("seed001_continuum", "fbsc_noise"),
    ("seed000_continuum", "st_unc_noise"),
])
def test_fmu_reproduces_native_with_the_noise_source(scenario, case, fmu_dir):
    """0.2 s of the step under the 40 % noise: every recorded signal (reference, noise,
    actuator forces, coordinates, velocities; the self-tuning gain scales and f^) agrees."""
    system = system_from_dict(case_system(scenario, case, 0.2))
    native = simulate(system, backend="native")
    fmu = simulate(system, backend="fmu", fmu_dir=fmu_dir)
    assert native.completed and fmu.completed, (native.error, fmu.error)
    assert fmu.columns == native.columns and len(fmu.time) == 201
    assert {"dist.tau_dist[1]", "ctl.F[6]", "plant.qd[6]"} <= set(fmu.columns)
    np.testing.assert_allclose(fmu.values, native.values, rtol=0, atol=1e-9)
    frame = fmu.frame()
    assert frame[[f"dist.tau_dist[{i}]" for i in range(1, 7)]].abs().to_numpy().min(axis=0).max() > 0
    assert np.abs(frame[Q].to_numpy()[-1] - HOME).max() > 1e-3  # the arm moved


# -- the noise is reproducible ----------------------------------------------------------------------

def test_noise_is_reproducible_through_the_scenario_runner(fmu_dir):
    """Same seed: identical runs (noise and response); another seed: another noise and
    another response. The scenario states its seed (23341, Simulink's default)."""
    run = lambda *a: robocosim.run("seed001_continuum", cases=["bsc_noise"], stop_time=0.3,  # noqa: E731
                                   assignments=list(a), fmu_dir=fmu_dir)["bsc_noise"].timeseries
    first, second, other = run(), run(), run("dist.seed=24341")
    assert load_scenario("seed001_continuum").cases["bsc_noise"].data["components"]["dist"]["parameters"]["seed"] == 23341
    pd.testing.assert_frame_equal(first, second, check_exact=True)
    noise = [f"dist.tau_dist[{i}]" for i in range(1, 7)]
    assert np.abs(first[noise].to_numpy() - other[noise].to_numpy()).min(axis=0).max() > 0
    assert np.abs(first[noise].to_numpy() - other[noise].to_numpy()).max() > 0.5  # N: std 1.6 N
    assert np.abs(first[Q].to_numpy() - other[Q].to_numpy()).max() > 1e-4


# -- bad input --------------------------------------------------------------------------------------

@pytest.mark.parametrize("scenario, case", [("seed001_continuum", "bsc"), ("seed001_continuum", "fbsc_noise"),
                                            ("seed000_continuum", "st_unc")])
@pytest.mark.parametrize("assignment, message", [
    # det F_coeff = l^3 in every configuration: l = 0 is the only singular actuator map
    ("plant.l=0", r"plant: continuum\.l = 0 must be positive: det F_coeff = l\^3"),
    ("ctl.l=0", r"ctl: .*\(nominal model\): continuum\.l = 0 must be positive: det F_coeff = l\^3"),
    ("plant.k1=-100", r"plant: continuum\.k1\[1\] = -100 is below its minimum 0"),
    ("plant.c2=[4.0, -3.0, 2.0]", r"plant: continuum\.c2\[2\] = -3 is below its minimum 0"),
    ("ctl.k2=[200.0, 150.0, -1.0]", r"ctl: .*k2\[3\] = -1 is below its minimum 0"),
    ("ctl.c1=-4", r"ctl: .*c1\[1\] = -4 is below its minimum 0"),
])
def test_bad_parameters_are_one_clear_error(scenario, case, assignment, message, fmu_dir):
    with pytest.raises(ConfigurationError, match=message) as caught:
        robocosim.run(scenario, cases=[case], assignments=[assignment], fmu_dir=fmu_dir)
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("target, message", [
    ("[0.28, 0.25, 0.22, 0.6, 0.3, 0.3]", r"q_ref\[4\] = th1 = 0\.6 rad is outside the working range \[-0\.5, 0\.5\] rad"),
    ("[0.35, 0.25, 0.22, 0.3, 0.3, 0.3]", r"q_ref\[1\] = s1 = 0\.35 m is outside the working range \[0\.18, 0\.34\] m"),
])
@pytest.mark.parametrize("case", ["bsc", "rbsc", "fbsc"])
def test_a_step_target_outside_the_working_range_is_one_clear_error(target, message, case):
    """The controllers check their reference at every sample: the run stops at t = 0 with
    the coordinate and the range named (native backend; see the FMU test below)."""
    with pytest.raises(SimulationError, match=r"at t = 0 s: ParameterError: .*" + message) as caught:
        robocosim.run("seed001_continuum", cases=[case], assignments=[f"ref.q1={target}"], backend="native")
    assert "\n" not in str(caught.value)
    assert len(caught.value.result[case].timeseries) == 0
    with pytest.raises(ParameterError, match=message.replace("q_ref", "step target")):
        Continuum.validate_target(np.array(json.loads(target)))


def test_a_step_target_outside_the_working_range_on_the_command_line(capsys, tmp_path):
    code = main(["run", "seed000_continuum", "--case", "st", "--backend", "native", "--quiet",
                 "--set", "ref.q1=[0.28, 0.25, 0.22, 0.3, 0.3, -0.55]", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 1 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("robocosim: error: scenario seed000_continuum, case st: ctl at t = 0 s")
    assert "q_ref[6] = th3 = -0.55 rad is outside the working range [-0.5, 0.5] rad" in lines[0]


def test_a_step_target_outside_the_working_range_on_the_fmu_backend(fmu_dir):
    """The controller FMU's own message reaches the user (each instance's log is its own)."""
    with pytest.raises(SimulationError, match=r"case bsc: ctl at t = 0 s: continuum_backstepping: "
                                              r"reference q_ref\[4\] = th1 = 0\.6 rad is outside"):
        robocosim.run("seed001_continuum", cases=["bsc"], fmu_dir=fmu_dir,
                      assignments=["ref.q1=[0.28, 0.25, 0.22, 0.6, 0.3, 0.3]"])


def test_bad_parameters_on_the_command_line_are_one_line(capsys, tmp_path, fmu_dir):
    code = main(["run", "seed001_continuum", "--case", "bsc", "--set", "plant.l=0", "--quiet",
                 "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "continuum.l = 0 must be positive: det F_coeff = l^3" in lines[0]
    assert not (tmp_path / "out").exists()


# -- BSC: the designed linear error dynamics through the master ----------------------------------------

def closed_form_error(t: np.ndarray, kp: float, kd: float, e0: np.ndarray) -> np.ndarray:
    """Solution of e'' + (Kp + Kd) e' + Kp Kd e = 0, e(0) = e0, e'(0) = 0."""
    if kp == kd:
        shape = (1.0 + kp * t) * np.exp(-kp * t)
    else:
        shape = (kd * np.exp(-kp * t) - kp * np.exp(-kd * t)) / (kd - kp)
    return np.outer(shape, e0)


@pytest.mark.parametrize("kp, kd", [(6.85, 6.85), (5.0, 9.0)])
def test_bsc_with_the_exact_model_has_the_designed_error_dynamics(kp, kd, fmu_dir):
    """With the exact model the nonlinear dynamics cancel and every coordinate's error obeys
    e'' + (Kp + Kd) e' + Kp Kd e = 0 from the initial error (3 cm, 0.3 rad) at rest. The
    controller is sampled (zero-order hold over h): the deviation from the closed form is
    below 1 % of the initial error at h = 1 ms (the scenario's step), halves when h halves
    (first order in h: the hold, not a model error), and the Richardson combination
    2 e(h/2) - e(h) matches the closed form to 0.02 %."""
    e0 = TARGET - HOME
    deviations, errors = {}, {}
    for h in (1e-3, 5e-4):
        result = robocosim.run("seed001_continuum", cases=["bsc"], stop_time=1.5, step=h,
                               assignments=[f"ctl.Kp={kp}", f"ctl.Kd={kd}"], fmu_dir=fmu_dir)["bsc"]
        t, q = positions(result)
        errors[h] = (t, TARGET - q)
        deviations[h] = np.abs(errors[h][1] - closed_form_error(t, kp, kd, e0)).max(axis=0) / np.abs(e0)
    assert deviations[1e-3].max() < 0.01
    ratio = deviations[1e-3] / deviations[5e-4]
    assert np.all((ratio > 1.9) & (ratio < 2.1)), ratio
    t_coarse, e_coarse = errors[1e-3]
    e_fine = errors[5e-4][1][::2]
    extrapolated = 2.0 * e_fine - e_coarse
    residual = np.abs(extrapolated - closed_form_error(t_coarse, kp, kd, e0)).max(axis=0) / np.abs(e0)
    assert residual.max() < 2e-4, residual


# -- the scenarios' set-up ---------------------------------------------------------------------------

def test_the_scenarios_share_target_model_error_and_noise():
    """Target inside the working range; the '1 % model' changes exactly the physical
    constants m, I, k, c of the controller to 99 % of the plant's; h <= 1 ms <= noise Ts;
    one noise seed; weak noise = the 40 % powers / 200; both papers' sets alike."""
    plant_defaults = Continuum().p
    powers: dict[str, set] = {"noise": set(), "weak": set()}
    for scenario in SCENARIOS:
        loaded = load_scenario(scenario)
        for name, case in loaded.cases.items():
            system = system_from_dict(case.data)
            assert system.step <= 1e-3 and system.stop_time == 6.0
            components = case.data["components"]
            np.testing.assert_array_equal(components["ref"]["parameters"]["q1"], TARGET)
            np.testing.assert_array_equal(components["ref"]["parameters"]["q0"], HOME)
            np.testing.assert_array_equal(components["plant"]["parameters"]["q0"], HOME)
            Continuum.validate_target(TARGET)
            nominal = components["ctl"].get("parameters", {})
            if "unc" in name:
                assert set(nominal) == set(UNCERTAIN), name
                for key in UNCERTAIN:
                    np.testing.assert_allclose(nominal[key], 0.99 * np.asarray(getattr(plant_defaults, key)),
                                               rtol=1e-12, err_msg=f"{scenario} {name} {key}")
            else:
                assert not nominal, name
            if "dist" in components:
                noise = components["dist"]["parameters"]
                assert noise["seed"] == 23341 and noise["Ts"] >= system.step
                powers["weak" if name.endswith("weak") else "noise"].add(tuple(noise["power"]))
            else:
                assert not name.endswith(("noise", "weak")), name
    assert len(powers["noise"]) == 1 and len(powers["weak"]) == 1
    np.testing.assert_allclose(np.array(powers["weak"].pop()),
                               np.array(powers["noise"].pop()) * WEAK_RATIO / NOISE_RATIO, rtol=1e-12)


@pytest.fixture(scope="module")
def mean_square():
    """Mean square per channel of the generalized force F_coeff(q) F of the undisturbed
    exact-model BSC run of seed001_continuum, over its held commands."""
    undisturbed = simulate(system_from_dict(load_scenario("seed001_continuum").cases["bsc"].data),
                           backend="native")
    assert undisturbed.completed, undisturbed.error
    frame = undisturbed.frame()
    q = frame[Q].to_numpy()[:-1]
    forces = frame[[f"ctl.F[{i}]" for i in range(1, 7)]].to_numpy()[:-1]
    plant = Continuum()
    generalized = np.array([plant.actuator_matrix(qk) @ fk for qk, fk in zip(q, forces)])
    return np.mean(generalized**2, axis=0)


@pytest.mark.parametrize("case, ratio", [("bsc_noise", NOISE_RATIO), ("bsc_weak", WEAK_RATIO)])
def test_the_applied_noise_has_the_stated_fraction_of_the_generalized_force_power(case, ratio, mean_square):
    """"40% the power of input signal" as the docs define it, measured on what the case
    applies rather than re-derived from its parameters: on each generalized-force channel
    the recorded noise (6000 samples, Ts = h = 1 ms) is zero-mean and white, with sample
    variance = ratio x the mean square of that channel's force F_coeff(q) F in the
    undisturbed exact-model BSC run (over its 6000 held commands). Statistical bounds:
    4 standard errors (variance: sqrt(2/N) = 1.8 %; mean and lag-1 correlation: 1/sqrt(N))."""
    loaded = load_scenario("seed001_continuum")
    case_system = loaded.cases[case].data
    noise_only = {"experiment": case_system["experiment"],
                  "components": {"dist": case_system["components"]["dist"]}, "connections": {}}
    applied = simulate(system_from_dict(noise_only), backend="native").frame()
    noise = applied[[f"dist.tau_dist[{i}]" for i in range(1, 7)]].to_numpy()[:-1]
    n = len(noise)
    assert n == 6000 and case_system["components"]["dist"]["parameters"]["Ts"] == 1e-3
    variance = noise.var(axis=0)
    np.testing.assert_allclose(variance / (ratio * mean_square), 1.0, atol=4 * math.sqrt(2 / n))
    std = np.sqrt(variance)
    assert np.all(np.abs(noise.mean(axis=0)) < 4 * std / math.sqrt(n))
    lag1 = np.array([np.corrcoef(noise[:-1, i], noise[1:, i])[0, 1] for i in range(6)])
    assert np.all(np.abs(lag1) < 4 / math.sqrt(n)), lag1
    cross = np.corrcoef(noise.T)[np.triu_indices(6, 1)]
    assert np.all(np.abs(cross) < 4 / math.sqrt(n)), cross


# -- the claims on the papers' own numbers ----------------------------------------------------------------

def paper_results(scenario: str) -> ResultSet:
    """The paper's printed figures as a ResultSet ("*" = every coordinate)."""
    loaded = load_scenario(scenario)
    results = {}
    for name, case in loaded.cases.items():
        if not case.paper:
            continue
        frame = pd.DataFrame(np.nan, index=pd.Index(LABELS, name="signal"), columns=["unit", *METRIC_COLUMNS])
        frame["unit"] = ["mm"] * 3 + ["deg"] * 3
        for signal, figures in sorted(case.paper.items(), key=lambda item: item[0] != "*"):
            for metric, raw in figures.items():
                rows = list(LABELS) if signal == "*" else [signal]
                frame.loc[rows, metric] = PaperFigure.parse(raw).value
        results[name] = Result(timeseries=pd.DataFrame(), metrics=frame)
    return ResultSet(scenario=scenario, results=results)


def test_001_claims_hold_on_the_paper_own_numbers():
    """Every claim of seed001_continuum involves only cases with printed figures (overshoot
    1.4/1.6 % undisturbed, 1.6/3 % and rise 0.5/0.49 s disturbed); on those figures every
    claim holds, so no encoding (signal, factor, "present" threshold) is stricter than the
    paper. (000 prints figures only for BSC, so none of its orderings can be checked so.)"""
    loaded = load_scenario("seed001_continuum")
    paper = paper_results("seed001_continuum")
    verdicts = evaluate_claims(loaded.claims, paper.metrics_by_case())
    assert len(verdicts) == len(loaded.claims) >= 10
    failing = verdicts[verdicts["verdict"] != "holds"]
    assert failing.empty, failing.to_string()


def test_000_steady_state_figure_is_five_percent_of_the_step():
    """000's "steady state error is about 0.05" is read as 5 % of the step, in the display
    units (mm, deg) of each coordinate; "removes" is a tenth of it, 0.5 % of the step."""
    loaded = load_scenario("seed000_continuum")
    step = (TARGET - HOME) * np.array([1e3] * 3 + [180.0 / math.pi] * 3)
    for name in ("bsc", "bsc_unc"):
        figures = loaded.cases[name].paper
        values = [PaperFigure.parse(figures[label]["steady_state_error"]).value for label in LABELS]
        np.testing.assert_allclose(values, 0.05 * step, rtol=1e-4)
    bounds = {(c.lhs.signal, c.op): c.rhs for c in loaded.claims
              if isinstance(c.lhs, ClaimSide) and c.lhs.metric == "steady_state_error"}
    assert len(bounds) == 12
    for label, size in zip(LABELS, step):
        assert bounds[(label, "<")] == pytest.approx(0.005 * size, rel=1e-4)
        assert bounds[(label, ">")] == pytest.approx(-0.005 * size, rel=1e-4)
