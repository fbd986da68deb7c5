"""Bad input to ``robocosim calibrate``: one line on stderr, exit 2, before anything runs."""
from __future__ import annotations

from pathlib import Path

import pytest
from test_calibration_synthetic import write_scenario

from cosim.cli import main


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_scenario(tmp_path_factory.mktemp("input") / "msd.toml")


@pytest.fixture
def nothing_runs(monkeypatch):
    import cosim.study.parallel
    import cosim.study.runner

    def refuse(*args, **kwargs):
        raise AssertionError("a run started on bad input")

    monkeypatch.setattr(cosim.study.parallel, "execute", refuse)
    monkeypatch.setattr(cosim.study.runner, "prepare_fmus", refuse)


GOOD = ["--param", "plant.k~log[50, 1000]", "--param", "plant.c~[1, 40]", "--fit", "fit"]


@pytest.mark.parametrize("arguments, message", [
    (["--param", "plant.kk~[50, 1000]", "--fit", "fit"],
     "plant (mass_spring_damper_3) has no parameter 'kk' (did you mean plant.k?)"),
    (["--param", "plant.k~[50, 50]", "--fit", "fit"], "the range is empty (low = high = 50)"),
    (["--param", "plant.k~[1000, 50]", "--fit", "fit"], "the range is inverted (low 1000 > high 50)"),
    (["--param", "plant.k~log[0, 50]", "--fit", "fit"], "a log range needs low > 0"),
    (["--param", "plant.k~[50, 1000", "--fit", "fit"], "expected INSTANCE.NAME~[low, high]"),
    (["--param", "plant.c~[-1, 40]", "--fit", "fit"], "case fit at plant.c = -1"),
    (["--param", "plant.k~[50, 1000]"], "at least one case to fit (--fit CASE)"),
    (["--fit", "fit"], "at least one --param"),
    (GOOD[:-1] + ["bare"], "case bare has no paper figure to fit"),
    (GOOD[:-1] + ["nosuch"], "no case 'nosuch'; cases: fit, check, bare, fit_copy"),
    (GOOD + ["--validate", "fit"], "case fit is fitted; a held-out case must be another"),
    (GOOD + ["--validate", "fit_copy"],
     "case fit_copy is the same system with the same parameters as the fitted case fit"),
    (GOOD + ["--validate", "bare"], "case bare has no paper figure to test"),
    (GOOD + ["--budget", "0"], "--budget must be an integer >= 1, got 0"),
    (["stiffness_damping_typo"], "has no calibration 'stiffness_damping_typo'; calibrations: stiffness_damping"),
])
def test_bad_input_is_one_line_and_exit_2(scenario, tmp_path, capsys, nothing_runs, arguments, message):
    out = tmp_path / "cal"
    name = [] if arguments and arguments[0].startswith("--") else [arguments.pop(0)] if arguments else []
    status = main(["calibrate", str(scenario), *name, *arguments, "--out", str(out), "--workers", "0",
                   "--backend", "native"])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert status == 2, captured.err
    assert len(lines) == 1 and lines[0].startswith("robocosim: error: "), lines
    assert message in lines[0]
    assert not out.exists()


def test_a_held_out_case_of_another_scenario_that_is_a_fitted_one_is_refused(capsys, nothing_runs, tmp_path):
    # table 5-1's r = 0.2 and table 5-2's basic FLC at 10 kg are one system with one set of parameters
    status = main(["calibrate", "seed003_table5_1", "--param", "ctl.GE~[0.5, 2]", "--fit", "r02",
                   "--validate", "seed003_table5_2:basic_10kg", "--out", str(tmp_path / "cal")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(lines) == 1
    assert "basic_10kg is the same system with the same parameters as the fitted case r02" in lines[0]


def test_resume_of_nothing_and_a_second_calibration_into_one_directory(scenario, tmp_path, capsys, nothing_runs):
    status = main(["calibrate", str(scenario), *GOOD, "--out", str(tmp_path / "none"), "--resume"])
    assert status == 2 and "holds no calibration journal" in capsys.readouterr().err
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    status = main(["calibrate", str(scenario), *GOOD, "--out", str(other)])
    assert status == 2 and "a directory of other files" in capsys.readouterr().err


def test_one_unknown_can_set_several_parameters(scenario):
    from cosim.study.calibration import plan

    checked = plan(scenario, parameters=["plant.k_scale+plant.c_scale~log[0.5, 2]"], fit=["fit"], backend="native")
    (fitted,) = checked.fitted
    assert checked.spec.parameters[0].targets == ("plant.k_scale", "plant.c_scale")
    parameters = fitted.parameters([2.0])["plant"]
    assert parameters["k[1]"] == 300.0 and parameters["c[3]"] == 12.0  # the scenario's k = 150, c = 6, doubled
    assert checked.start == (1.0,)


def test_two_unknowns_may_not_set_one_parameter(scenario, capsys, nothing_runs, tmp_path):
    status = main(["calibrate", str(scenario), "--param", "plant.k~[50, 1000]", "--param",
                   "plant.k_scale+plant.c_scale~[0.5, 2]", "--fit", "fit", "--out", str(tmp_path / "cal")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(lines) == 1
    assert "plant.k and plant.k_scale both set plant.k[1], plant.k[2], plant.k[3]" in lines[0]
