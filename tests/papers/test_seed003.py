"""Seed 003 (basic and self-learning FLC on the 3-joint revolute arm) through the FMUs.

Short runs only (the tables themselves are `robocosim run seed003_table5_X`): FMU against
native, the rule base as String parameter / text output / FMU state, carrying a learned
rule base from one case into the next, saturation counting, bad input, one qualitative
finding of the thesis, and the scenario files' claims against the thesis' own numbers.
"""
from __future__ import annotations

import copy

import numpy as np
import pandas as pd
import pytest

import robocosim
from controller_models.fuzzy.rules_003 import TABLE_4_1, TABLE_5_4
from controller_models.self_learning import format_rule_bases, parse_rule_bases
from cosim.analysis.claims import ClaimSide, evaluate_claims
from cosim.analysis.metrics import METRIC_COLUMNS
from cosim.cli import main
from cosim.core.errors import ConfigurationError
from cosim.engine.components import FmuCache
from cosim.engine.fmi2 import Fmi2CoSimulationComponent
from cosim.engine.system import ComponentSpec, component_variables
from cosim.fmu.build import fmu_path
from cosim.io.results import PaperFigure, Result, ResultSet
from cosim.io.system_file import system_from_dict
from cosim.study.runner import simulate
from cosim.study.scenario import load_scenario

TABLES = ("seed003_table5_1", "seed003_table5_2", "seed003_table5_3", "seed003_table5_5")
JOINTS = ("joint 1", "joint 2", "joint 3")


def case_system(scenario: str, case: str, stop_time: float, **parameters: dict) -> dict:
    """A case's system description with a shorter run and some parameters changed."""
    data = copy.deepcopy(load_scenario(scenario).cases[case].data)
    data["experiment"]["stop_time"] = stop_time
    for instance, values in parameters.items():
        data["components"][instance].setdefault("parameters", {}).update(values)
    return data


# -- FMU against native ------------------------------------------------------------------------

@pytest.mark.parametrize("case", ["basic_T1", "sl_T1"])
def test_fmu_reproduces_native_on_trajectory_v(case, fmu_dir):
    """0.2 s of trajectory V at 0.1 ms: every recorded signal, and the learned rule base."""
    system = system_from_dict(case_system("seed003_table5_3", case, 0.2))
    native = simulate(system, backend="native")
    fmu = simulate(system, backend="fmu", fmu_dir=fmu_dir)
    assert native.completed and fmu.completed, (native.error, fmu.error)
    assert fmu.columns == native.columns and len(fmu.time) == 2001
    np.testing.assert_allclose(fmu.values, native.values, rtol=0, atol=1e-9)
    assert fmu.text_outputs == native.text_outputs
    if case == "sl_T1":
        learned = parse_rule_bases(fmu.text_outputs["ctl.rule_base_out"])
        initial = parse_rule_bases(TABLE_4_1)
        assert np.abs(learned - initial).max() > 1e-3  # the rule bases did learn in 0.2 s
        assert fmu.frame()[[f"ctl.learning[{i}]" for i in (1, 2, 3)]].to_numpy().max() == 1.0


# -- the rule base as text ------------------------------------------------------------------------

def test_rule_base_round_trips_through_the_fmu_string_parameter_and_text_output(fmu_dir):
    """Three different numeric rule bases in (String parameter), the same three out (String
    output), exactly, on both backends; with learning off nothing changes them."""
    rng = np.random.default_rng(3)
    bases = np.round(rng.uniform(-6.0, 6.0, size=(3, 13, 13)), 6)
    bases[1, 6, 6] = -1.0 / 3.0  # a number without a short decimal form
    text = format_rule_bases(bases)
    system = system_from_dict(case_system("seed003_table5_5", "zr_run1", 0.01,
                                          ctl={"rules": text, "learn": False}))
    out = {backend: simulate(system, backend=backend, fmu_dir=fmu_dir) for backend in ("native", "fmu")}
    for recording in out.values():
        assert recording.completed, recording.error
        np.testing.assert_array_equal(parse_rule_bases(recording.text_outputs["ctl.rule_base_out"]), bases)
    assert out["fmu"].text_outputs == out["native"].text_outputs


def test_a_carried_rule_base_changes_the_next_case(fmu_dir):
    """Run 2 of table 5-5 starts from the rule base run 1 learned (carry ctl.rules <-
    ctl.rule_base_out): its parameter is that text, and it behaves differently from a run
    that starts from the initial rule base x = ZR."""
    results = robocosim.run("seed003_table5_5", cases=["zr_run2"], stop_time=0.3, fmu_dir=fmu_dir)
    assert list(results) == ["zr_run1", "zr_run2"]
    run1, run2 = results["zr_run1"], results["zr_run2"]
    learned = run1.text_outputs["ctl.rule_base_out"]
    assert run2.metadata["components"]["ctl"]["parameters"]["rules"] == learned
    assert run1.metadata["components"]["ctl"]["parameters"]["rules"] == "table 5-4 ZR"
    zr = parse_rule_bases(TABLE_5_4["ZR"])
    assert np.all(zr == 0.0) and np.abs(parse_rule_bases(learned)).max() > 0.05
    # x = ZR commands nothing at the start (every rule ZR); the learned rules do
    tau = [r.timeseries[[f"ctl.tau[{i}]" for i in (1, 2, 3)]].to_numpy() for r in (run1, run2)]
    assert np.abs(tau[0][0]).max() < 1e-12
    assert np.abs(tau[1] - tau[0]).max() > 1.0
    # and the arm falls less under gravity: joint 2's largest error shrinks
    assert run2.metrics.at["joint 2", "max_abs_error"] < run1.metrics.at["joint 2", "max_abs_error"]


def test_the_learned_rule_base_is_the_fmu_state(fmu_dir):
    """fmi2GetFMUstate/fmi2SetFMUstate (and the serialised state) carry the modified rule
    bases: after a restore the text output and the next steps are those of the saved
    instant, not those reached since."""
    name = "revolute_self_learning_flc"
    variables = component_variables(ComponentSpec("ctl", model=name))
    cache = FmuCache()
    ctl = Fmi2CoSimulationComponent("ctl", variables, fmu_path(name, fmu_dir), {"rules": "table 4-1"}, cache)
    inputs = [f"{port}[{i}]" for port in ("q_ref", "qd_ref") for i in (1, 2, 3)]
    ctl.connect_inputs(inputs)
    h = 1e-4
    errors = np.array([0.04, -0.03, 0.02, 0.5, -0.4, 0.3])  # 2 levels of e and ec: learning on

    def steps(first: int, count: int) -> np.ndarray:
        outputs = []
        for k in range(first, first + count):
            ctl.set_inputs(errors)
            outputs.append(ctl.get_outputs().copy())
            ctl.do_step(k * h, h)
        return np.array(outputs)

    try:
        ctl.start(0.0, 1.0)
        initial = ctl.text_outputs()["rule_base_out"]
        steps(0, 150)  # more than d = 100 samples: rules are modified
        saved_text = ctl.text_outputs()["rule_base_out"]
        assert saved_text != initial
        state = ctl.get_state()
        blob = ctl._fmu.serializeFMUstate(state)
        after_save = steps(150, 60)
        assert ctl.text_outputs()["rule_base_out"] != saved_text
        ctl.set_state(ctl._fmu.deSerializeFMUstate(blob))
        assert ctl.text_outputs()["rule_base_out"] == saved_text
        np.testing.assert_array_equal(steps(150, 60), after_save)
        ctl.set_state(state)
        assert ctl.text_outputs()["rule_base_out"] == saved_text
        ctl.free_state(state)
    finally:
        ctl.close()
        cache.cleanup()


# -- saturation ---------------------------------------------------------------------------------

def test_saturation_is_counted(fmu_dir):
    """With tau_max = 50 N.m joint 2 (gravity load about 40 N.m) saturates part of the
    time: saturation_pct is the percentage of samples whose flag is set, and the flag of
    sample k + 1 says whether the command of sample k exceeded the limit."""
    tau_max = 50.0
    results = robocosim.run("seed003_table5_1", cases=["r02"], stop_time=0.3,
                            assignments=[f"plant.tau_max={tau_max}"], fmu_dir=fmu_dir)
    result = results["r02"]
    frame = result.timeseries
    flags = frame[[f"plant.saturated[{i}]" for i in (1, 2, 3)]].to_numpy()
    commands = frame[[f"ctl.tau[{i}]" for i in (1, 2, 3)]].to_numpy()
    np.testing.assert_array_equal(flags[1:], (np.abs(commands[:-1]) > tau_max).astype(float))
    assert flags[0].max() == 0.0
    percent = result.metrics["saturation_pct"].to_numpy()
    np.testing.assert_allclose(percent, 100.0 * flags.mean(axis=0), rtol=0, atol=1e-12)
    assert percent[1] > 1.0 and percent[1] < 99.0
    assert results.metadata["report_metrics"][-1] == "saturation_pct"


# -- bad input ------------------------------------------------------------------------------------

ROWS = TABLE_4_1.split("; ")
UNKNOWN_LABEL = "; ".join(ROWS[:4] + [ROWS[4].replace("NM", "QQ", 1)] + ROWS[5:])
RAGGED = "; ".join(ROWS[:6] + [" ".join(ROWS[6].split()[:-1])] + ROWS[7:])


@pytest.mark.parametrize("scenario, case", [("seed003_table5_2", "basic_10kg"), ("seed003_table5_2", "sl_10kg")])
@pytest.mark.parametrize("assignment, message", [
    ("plant.m2=25", r"plant: revolute\.m2 = 25 is above its maximum 20"),
    ("plant.m2=4", r"plant: revolute\.m2 = 4 is below its minimum 5"),
    (f'ctl.rules="{UNKNOWN_LABEL}"', r"rules (table 1 )?row 5, column 5: .*'QQ'.*NE, NX, NB, NM"),
    (f'ctl.rules="{RAGGED}"', r"rules (table 1 )?row 7 has 12 cells, expected 13"),
    ('ctl.rules="table 5-4 QQ"', r"rules = 'table 5-4 QQ' is neither a rule table .* names: 'table 4-1'"),
])
def test_bad_input_is_one_clear_error(scenario, case, assignment, message, fmu_dir):
    with pytest.raises(ConfigurationError, match=message) as caught:
        robocosim.run(scenario, cases=[case], assignments=[assignment], fmu_dir=fmu_dir)
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("assignment, message", [
    ("plant.m2=25", "revolute.m2 = 25 is above its maximum 20"),
    (f"ctl.rules={UNKNOWN_LABEL}", "unknown label 'QQ'"),
    (f"ctl.rules={RAGGED}", "row 7 has 12 cells, expected 13 (ragged or malformed table)"),
])
def test_bad_input_on_the_command_line_is_one_line(assignment, message, capsys, tmp_path, fmu_dir):
    code = main(["run", "seed003_table5_1", "--case", "r02", "--set", assignment, "--quiet",
                 "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("robocosim: error: ") and message in lines[0]
    assert not (tmp_path / "out").exists()


# -- a finding of the thesis -------------------------------------------------------------------------

def test_on_fast_trajectory_v_self_learning_reduces_joint_2_max_error(fmu_dir):
    """Thesis 5.2.3, T = 1 s: "For joint 2 the maximum angular position error is reduced
    from 9 degrees to less than 3 degrees". Over the first 0.3 s (the fast part of the
    motion) the self-learning FLC must at least halve the basic FLC's joint-2 max error."""
    results = robocosim.run("seed003_table5_3", cases=["basic_T1", "sl_T1"], stop_time=0.3, fmu_dir=fmu_dir)
    basic = results["basic_T1"].metrics.at["joint 2", "max_abs_error"]
    learning = results["sl_T1"].metrics.at["joint 2", "max_abs_error"]
    assert basic > 3.0
    assert learning < 0.5 * basic


# -- the scenario files ---------------------------------------------------------------------------

def paper_results(scenario: str) -> ResultSet:
    """The thesis' own figures as a ResultSet (one Result per case with figures)."""
    loaded = load_scenario(scenario)
    results = {}
    for name, case in loaded.cases.items():
        if not case.paper:
            continue
        frame = pd.DataFrame(np.nan, index=pd.Index(JOINTS, name="signal"), columns=["unit", *METRIC_COLUMNS])
        frame["unit"] = "deg"
        for signal, figures in case.paper.items():
            for metric, raw in figures.items():
                frame.at[signal, metric] = PaperFigure.parse(raw).value
        results[name] = Result(timeseries=pd.DataFrame(), metrics=frame)
    return ResultSet(scenario=scenario, results=results)


@pytest.mark.parametrize("scenario", TABLES)
def test_claims_hold_on_the_thesis_own_numbers(scenario):
    """Every claim that can be evaluated on the thesis' printed figures (both sides are
    error figures of printed cases) holds on them: the encodings (signals, factors) are
    not stricter than the thesis' own table."""
    loaded = load_scenario(scenario)
    paper = paper_results(scenario)

    def printed(side: object) -> bool:
        if not isinstance(side, ClaimSide):
            return True
        return side.case in paper.results and not paper[side.case].metrics[side.metric].isna().any()

    checkable = [c for c in loaded.claims if printed(c.lhs) and printed(c.rhs)]
    assert len(checkable) >= 4
    verdicts = evaluate_claims(checkable, paper.metrics_by_case())
    assert len(verdicts) == len(checkable)
    failing = verdicts[verdicts["verdict"] != "holds"]
    assert failing.empty, failing.to_string()


@pytest.mark.parametrize("scenario", TABLES)
def test_scenarios_use_the_chapter_5_setup(scenario):
    """Plant parameters of ch. 5, 0.1 ms integration in every case, the thesis' figures
    for every reported case of the thesis' own experiments, |max| as a non-negative figure."""
    loaded = load_scenario(scenario)
    assert list(loaded.report_metrics) == ["mean_error", "mean_abs_error", "rms_error", "max_abs_error",
                                           "control_peak", "control_variation", "saturation_pct"]
    assert loaded.tracking[0].saturation == "plant.saturated"
    for name, case in loaded.cases.items():
        system = system_from_dict(case.data)
        plant = system.components["plant"]
        assert plant.model == "revolute"
        p = plant.parameters
        assert (p["J"], p["m1"], p["l1"], p["l2"], p["g"], p["tau_max"]) == (0.5, 10.0, 0.6, 0.8, 9.8, 1000.0)
        assert p["m2"] in (10.0, 20.0) and all(p[f"fv[{i}]"] == 10.0 for i in (1, 2, 3))
        assert system.step / p.get("substeps", 1) == pytest.approx(1e-4, rel=1e-12), name
        T = system.components["ref"].parameters["T"]
        assert system.stop_time == pytest.approx(T + 0.5), name
        for figures in case.paper.values():
            assert figures["max_abs_error"] >= 0.0
