"""The command line end to end, and every kind of bad input it must answer in one line."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

import robocosim
from cosim.cli import main
from cosim.io.results import ResultSet

BASE = """
[experiment]
step = 0.01
stop_time = 0.5

[components.ref]
model = "joint_reference_3"
parameters = { profile = "step", q1 = [0.1, 0.1, 0.01] }

[components.ctl]
model = "scara_computed_torque"

[components.plant]
model = "scara"

[connections]
"ref.q_ref" = "ctl.q_ref"
"plant.q" = "ctl.q"
"plant.qd" = "ctl.qd"
"ctl.tau" = "plant.tau"

[[tracking]]
signal = "plant.q"
reference = "ref.q_ref"
"""


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def scenario_file(tmp_path, text=BASE, name="case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def one_line_error(err):
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith("running ")]
    assert len(lines) == 1, err
    assert lines[0].startswith("robocosim: error: ")
    assert "Traceback" not in err
    return lines[0]


def test_unknown_scenario_lists_the_known_ones(capsys):
    code, _, err = run_cli(capsys, "run", "no_such_scenario")
    assert code == 2
    line = one_line_error(err)
    assert "unknown scenario 'no_such_scenario'" in line and "seed004_scara" in line


def test_unknown_instance_in_set_names_the_valid_ones(capsys, tmp_path):
    code, _, err = run_cli(capsys, "run", scenario_file(tmp_path), "--set", "nope.Kp=1", "--out", tmp_path / "o")
    assert code == 2
    assert "no component 'nope'; components: ref, ctl, plant" in one_line_error(err)


def test_unknown_parameter_in_set_names_the_valid_ones(capsys, tmp_path):
    code, _, err = run_cli(capsys, "run", scenario_file(tmp_path), "--set", "ctl.Kq=1", "--out", tmp_path / "o")
    assert code == 2
    line = one_line_error(err)
    assert "ctl has no parameter 'Kq'" in line and "Kp" in line and "Kd" in line


def test_bad_parameter_value_is_one_line(capsys, tmp_path):
    code, _, err = run_cli(capsys, "run", scenario_file(tmp_path), "--set", "plant.m1=-3", "--out", tmp_path / "o")
    assert code == 2
    assert "scara.m1 = -3 is below its minimum 0" in one_line_error(err)


def test_malformed_toml_names_file_and_line(capsys, tmp_path):
    text = BASE.replace('model = "scara"\n', 'model = "scara\n')
    broken = text.splitlines().index('model = "scara') + 1
    path = scenario_file(tmp_path, text)
    code, _, err = run_cli(capsys, "run", path)
    assert code == 2
    line = one_line_error(err)
    assert str(path) in line and "malformed TOML" in line and f"line {broken}," in line


@pytest.mark.parametrize("connection, message", [
    ('"ctl.tau" = "plant.nothing"', "plant has no variable 'nothing'"),
    ('"ctl.tau" = "ref.q_ref"', "ref.q_ref[1] is an output, not an input"),
    ('"ctl.q" = "plant.tau"', "ctl.q[1] is an input, not an output"),
    ('"ctl.tau[1]" = "plant.tau[1]"\n"ref.q_ref[1]" = "plant.tau[1]"', "input plant.tau[1] is connected twice"),
    ('"ctl.tau" = "plant.tau_dist[1]"', "3 outputs but 1 inputs"),
    ('"ctl.tau" = "plant.tau"\n"plant.q" = "ref.q_ref"', "a key can appear only once"),
])
def test_bad_connections_are_clear_errors(capsys, tmp_path, connection, message):
    text = BASE.replace('"ctl.tau" = "plant.tau"', connection)
    code, _, err = run_cli(capsys, "run", scenario_file(tmp_path, text))
    assert code == 2
    assert message in one_line_error(err)


def test_step_that_does_not_fit_the_stop_time(capsys, tmp_path):
    code, _, err = run_cli(capsys, "run", scenario_file(tmp_path), "--step", "0.003", "--stop-time", "1")
    assert code == 2
    assert "step 0.003 s does not fit the stop time" in one_line_error(err)


def test_unknown_model_lists_the_catalogue(capsys, tmp_path):
    code, _, err = run_cli(capsys, "run", scenario_file(tmp_path, BASE.replace('"scara"', '"scarra"')))
    assert code == 2
    line = one_line_error(err)
    assert "unknown model 'scarra'" in line and "scara_computed_torque" in line


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_non_finite_values_stop_the_run_and_keep_the_recorded_part(capsys, tmp_path, fmu_dir):
    text = BASE.replace('model = "scara_computed_torque"', 'model = "scara_pid"\nparameters = { Kp = 1e9, Kd = 0.0 }')
    out = tmp_path / "diverged"
    code, stdout, err = run_cli(capsys, "run", scenario_file(tmp_path, text), "--out", out,
                                "--fmu-dir", fmu_dir, "--quiet")
    assert code == 1
    line = one_line_error(err)
    assert "non-finite value" in line and "at t = " in line and str(out) in line
    saved = robocosim.load_result(out)
    assert isinstance(saved, ResultSet)
    partial = saved["run"]
    assert partial.metadata["status"] == "failed"
    assert 0 < len(partial.timeseries) < 51
    assert partial.metadata["error"] in line


def test_run_load_result_round_trip(tmp_path, fmu_dir):
    out = tmp_path / "sim1"
    results = robocosim.run("seed004_scara", cases=["sim1"], stop_time=1.0, fmu_dir=fmu_dir, out=out)
    loaded = robocosim.load_result(out)
    assert loaded == results
    assert list(loaded["sim1"].timeseries.index[:2]) == [0.0, 0.001]
    assert loaded["sim1"].timeseries.index.name == "time"
    assert "plant.q[2]" in loaded["sim1"].timeseries.columns
    assert list(loaded["sim1"].metrics.index) == ["joint 1", "joint 2", "joint 3"]
    assert loaded["sim1"].metrics.loc["joint 3", "unit"] == "mm"
    assert robocosim.load_result(out / "sim1") == results["sim1"]


def test_console_script_end_to_end_from_another_directory(tmp_path, package_copy):
    """build, list and run as a user would after ``pip install .``: from a directory that
    is not the checkout, with a robocosim that has no ``fmus/`` beside its packages (a copy
    of them on PYTHONPATH), so FMUs go to the per-user cache (here a temporary cache home)
    -- checked unconditionally, also under an editable install or ``python -m pytest``."""
    assert not (package_copy / "fmus").exists()
    cache = tmp_path / "cache"
    env = dict(os.environ, XDG_CACHE_HOME=str(cache), PYTHONPATH=str(package_copy))
    env.pop("ROBOCOSIM_FMU_DIR", None)
    cli = [sys.executable, "-m", "cosim.cli"]
    work = tmp_path / "elsewhere"
    work.mkdir()

    built = subprocess.run(cli + ["build", "--out", "fmus", "--quiet", "scara", "scara_pid"], cwd=work,
                           env=env, capture_output=True, text=True, check=True)
    assert (work / "fmus" / "robocosim_scara.fmu").is_file() and "ok" in built.stdout

    listed = subprocess.run(cli + ["list", "--fmu-dir", "fmus"], cwd=work, env=env, capture_output=True,
                            text=True, check=True)
    lines = {line.split()[0]: line for line in listed.stdout.splitlines() if line.startswith("  ")}
    assert "seed004_scara" in lines and "cases" in lines["seed004_scara"]
    assert lines["scara"].split()[1:3] == ["plant", "built"]
    assert lines["scara_computed_torque"].split()[1:3] == ["controller", "-"]

    ran = subprocess.run(cli + ["run", "seed004_scara", "--case", "sim1", "--stop-time", "0.5", "--quiet"],
                         cwd=work, env=env, capture_output=True, text=True)
    assert ran.returncode == 0, ran.stderr
    assert "max |e| [paper]" in ran.stdout and "[< 1e-3 holds]" in ran.stdout
    out = work / "results" / "seed004_scara"
    for name in ("resultset.json", "metrics.csv", "comparison.csv", "sim1/timeseries.parquet",
                 "sim1/timeseries.csv", "sim1/metrics.parquet", "sim1/result.json"):
        assert (out / name).is_file(), name
    meta = json.loads((out / "sim1" / "result.json").read_text())
    assert meta["status"] == "completed" and meta["backend"] == "fmu" and meta["step"] == 0.001
    assert meta["versions"]["fmpy"] and meta["wall_time_s"] > 0
    cached = {p.name for p in (cache / "robocosim" / "fmus").glob("*.fmu")}
    assert cached == {"robocosim_joint_reference_3.fmu", "robocosim_scara.fmu",
                      "robocosim_scara_computed_torque.fmu"}


def test_fmu_directory_precedence(tmp_path, package_copy):
    """README: FMUs go to $ROBOCOSIM_FMU_DIR if set, else to fmus/ of a source checkout
    (a writable fmus/ beside the packages), else to the per-user cache."""
    cache, chosen = tmp_path / "cache", tmp_path / "chosen"
    env = dict(os.environ, XDG_CACHE_HOME=str(cache), PYTHONPATH=str(package_copy))
    env.pop("ROBOCOSIM_FMU_DIR", None)

    def built_where(**extra: str) -> list[str]:
        subprocess.run([sys.executable, "-m", "cosim.cli", "build", "--quiet", "square_pulse_3"], cwd=tmp_path,
                       env=dict(env, **extra), capture_output=True, text=True, check=True)
        found = sorted(tmp_path.rglob("robocosim_square_pulse_3.fmu"))
        for path in found:
            path.unlink()
        return [path.relative_to(tmp_path).as_posix() for path in found]

    assert built_where() == ["cache/robocosim/fmus/robocosim_square_pulse_3.fmu"]
    (package_copy / "fmus").mkdir()
    assert built_where() == ["site/fmus/robocosim_square_pulse_3.fmu"]
    assert built_where(ROBOCOSIM_FMU_DIR=str(chosen)) == ["chosen/robocosim_square_pulse_3.fmu"]
