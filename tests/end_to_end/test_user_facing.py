"""What users rely on beyond the physics: the files a run writes, ``show`` / ``info`` /
``--plot``, runs that start at t0 != 0, the trapezoidal integrator's convergence, external
FMUs used by path (with and without dependency information), and the README's recipe for
running our FMUs outside any Python host.

Everything goes through the public surface (``robocosim.run``, ``robocosim.load_result``,
the command line, scenario files written here), and is checked against truth that does not
come from the code under test: the files re-read with pandas / json / matplotlib, closed
forms, exact discrete solutions, scipy's ``solve_ivp``.
"""
from __future__ import annotations

import datetime
import json
import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

import robocosim
from cosim.cli import main
from cosim.engine.ordering import Feedthrough, fmu_feedthrough
from cosim.fmu.build import fmu_path
from cosim.study.scenario import load_scenario

README = Path(__file__).resolve().parents[2] / "README.md"


def run_cli(capsys, *args) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# -- every file a run writes, read back ---------------------------------------------------------

CASE_FILES = {"timeseries.parquet", "timeseries.csv", "metrics.parquet", "metrics.csv", "result.json"}


def read_csv_frame(path: Path, index: str | list[int]) -> pd.DataFrame:
    return pd.read_csv(path, index_col=index)


@pytest.fixture(scope="module")
def written(tmp_path_factory, fmu_dir):
    """seed004 sims 1 and 2 for 1 s, saved by ``run``, and what ``run`` returned."""
    out = tmp_path_factory.mktemp("written") / "seed004"
    results = robocosim.run("seed004_scara", cases=["sim1", "sim2"], stop_time=1.0, fmu_dir=fmu_dir, out=out,
                            assignments=["ctl.Kd=21.0"])
    return out, results


def test_the_run_directory_holds_exactly_the_documented_files(written):
    out, results = written
    files = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    expected = {"resultset.json", "metrics.csv", "comparison.csv", "claims.csv"}
    expected |= {f"{case}/{name}" for case in ("sim1", "sim2") for name in CASE_FILES}
    assert files == expected


@pytest.mark.consistency  # a file round trip
@pytest.mark.parametrize("case", ["sim1", "sim2"])
def test_timeseries_files_hold_what_run_returned(written, case):
    """Parquet exactly; CSV to the last bit (floats written as their shortest round-trip form)."""
    out, results = written
    returned = results[case].timeseries
    assert returned.index.name == "time" and len(returned) == 1001
    parquet = pd.read_parquet(out / case / "timeseries.parquet")
    pd.testing.assert_frame_equal(parquet, returned, check_exact=True)
    csv = read_csv_frame(out / case / "timeseries.csv", "time")
    pd.testing.assert_frame_equal(csv, returned, check_exact=False, rtol=1e-15, atol=0.0)
    assert list(csv.columns) == list(returned.columns) and "plant.q[3]" in csv.columns


def test_the_timeseries_csv_round_trips_awkward_names_and_values(tmp_path):
    """Names that need CSV quoting (a Modelica array ``x[1,2]``, a quote) and values at the
    edges of the doubles read back exactly, with the header pandas would write."""
    from cosim.io.results import write_timeseries_csv

    values = [0.0, -0.0, 1e-300, 5e-324, 1.7976931348623157e308, 0.1, 1 / 3, -12345678901234.5, float("inf")]
    frame = pd.DataFrame({"fmu.x[1,2]": values, 'a."b"': values[::-1], "plain.q[1]": np.arange(len(values)) * 0.1},
                         index=pd.Index(np.arange(len(values)) * 1e-3, name="time"))
    write_timeseries_csv(frame, tmp_path / "t.csv")
    back = pd.read_csv(tmp_path / "t.csv", index_col="time")
    pd.testing.assert_frame_equal(back, frame, check_exact=True)
    assert np.signbit(back["fmu.x[1,2]"].iloc[1])  # -0.0 stays negative
    header = (tmp_path / "t.csv").read_text().splitlines()[0]
    assert header == 'time,"fmu.x[1,2]","a.""b""",plain.q[1]' == frame.to_csv().splitlines()[0]


@pytest.mark.parametrize("case", ["sim1", "sim2"])
def test_metrics_files_hold_what_run_returned(written, case):
    out, results = written
    returned = results[case].metrics
    pd.testing.assert_frame_equal(pd.read_parquet(out / case / "metrics.parquet"), returned, check_exact=True)
    csv = read_csv_frame(out / case / "metrics.csv", "signal")
    pd.testing.assert_frame_equal(csv, returned, check_exact=False, rtol=1e-15, atol=0.0)
    # and the figures are those of the saved time series (deg, deg, mm)
    series = pd.read_parquet(out / case / "timeseries.parquet")
    for joint, scale in zip((1, 2, 3), (180.0 / math.pi, 180.0 / math.pi, 1000.0)):
        error = (series[f"ref.q_ref[{joint}]"] - series[f"plant.q[{joint}]"]).to_numpy() * scale
        assert csv.at[f"joint {joint}", "max_abs_error"] == pytest.approx(np.abs(error).max(), rel=1e-12)
        assert csv.at[f"joint {joint}", "rms_error"] == pytest.approx(np.sqrt(np.mean(error**2)), rel=1e-12)


def test_result_json_records_the_run(written):
    out, results = written
    import fmpy
    import numpy

    for case in ("sim1", "sim2"):
        meta = json.loads((out / case / "result.json").read_text())
        returned = json.loads(json.dumps(results[case].metadata, default=lambda v: v.item()))
        # what is written beside the metadata: the row counts load_result checks the files against
        assert (meta.pop("rows"), meta.pop("metric_rows")) == (len(results[case].timeseries), 3)
        assert meta == returned
        assert (meta["scenario"], meta["case"], meta["status"], meta["error"]) == ("seed004_scara", case, "completed", None)
        assert (meta["backend"], meta["algorithm"], meta["step"]) == ("fmu", "gauss-seidel", 0.001)
        assert (meta["start_time"], meta["stop_time"], meta["recorded_until"]) == (0.0, 1.0, 1.0)
        assert meta["components"]["ctl"]["model"] == "scara_computed_torque"
        assert meta["components"]["ctl"]["parameters"]["Kd[2]"] == 21.0  # the --set override, per element
        assert meta["units"]["plant.q[3]"] == "m" and meta["units"]["plant.q[1]"] == "rad"
        assert meta["versions"]["numpy"] == numpy.__version__ and meta["versions"]["fmpy"] == fmpy.__version__
        assert 0 < meta["wall_time_s"] < 600
        created = datetime.datetime.fromisoformat(meta["created"])
        assert abs((datetime.datetime.now(datetime.timezone.utc) - created).total_seconds()) < 3600
        assert "ref.q_ref[1] -> ctl.q_ref[1]" in meta["connections"]
    sim2_plant = json.loads((out / "sim2" / "result.json").read_text())["components"]["ctl"]["parameters"]
    assert sim2_plant["m1"] == 9.0  # the case's 90 % model


def test_result_set_files_hold_what_run_returned(written):
    out, results = written
    meta = json.loads((out / "resultset.json").read_text())
    assert meta["scenario"] == "seed004_scara" and meta["cases"] == ["sim1", "sim2"]
    assert meta["claims"] == [c.as_dict() for c in load_scenario("seed004_scara").claims]
    metrics = read_csv_frame(out / "metrics.csv", [0, 1])
    pd.testing.assert_frame_equal(metrics, results.metrics, check_exact=False, rtol=1e-15, atol=0.0)

    comparison = pd.read_csv(out / "comparison.csv", dtype={"paper": str, "verdict": str})
    pd.testing.assert_frame_equal(comparison, results.comparison(), check_exact=False, rtol=1e-15, atol=0.0)
    # the paper's bounds decided on the saved figures: sim 1 below 1e-3 (3 joints), sim 2's joint 2 above 0.03
    by_row = comparison.set_index(["case", "signal"])
    for joint in ("joint 1", "joint 2", "joint 3"):
        ours = metrics.at[("sim1", joint), "max_abs_error"]
        assert by_row.at[("sim1", joint), "ours"] == ours
        assert by_row.at[("sim1", joint), "verdict"] == ("holds" if ours < 1e-3 else "fails")
    assert by_row.at[("sim2", "joint 2"), "verdict"] == ("holds" if metrics.at[("sim2", "joint 2"), "max_abs_error"] > 0.03 else "fails")
    assert len(comparison) == 4

    claims = pd.read_csv(out / "claims.csv", dtype=str, keep_default_na=False)
    pd.testing.assert_frame_equal(claims, results.claims().astype(str))
    assert len(claims) == 1  # the only claim whose cases both ran: sim 2 above sim 1 on every joint
    holds = all(metrics.at[("sim2", j), "max_abs_error"] > metrics.at[("sim1", j), "max_abs_error"]
                for j in ("joint 1", "joint 2", "joint 3"))
    assert claims.at[0, "verdict"] == ("holds" if holds else "fails")


@pytest.mark.consistency  # a file round trip
def test_load_result_gives_back_what_run_returned(written):
    out, results = written
    assert robocosim.load_result(out) == results
    assert robocosim.load_result(out / "sim2") == results["sim2"]


@pytest.mark.consistency  # a file round trip
def test_text_outputs_are_saved_in_result_json(tmp_path, fmu_dir):
    """A String output (a learned rule base) survives on disk exactly."""
    out = tmp_path / "learned"
    results = robocosim.run("seed003_table5_5", cases=["zr_run1"], stop_time=0.05, fmu_dir=fmu_dir, out=out)
    text = results["zr_run1"].text_outputs["ctl.rule_base_out"]
    assert text.count("|") == 2  # three rule bases, one per joint
    assert json.loads((out / "zr_run1" / "result.json").read_text())["text_outputs"]["ctl.rule_base_out"] == text


# -- show, info, --plot ---------------------------------------------------------------------------

def png_checks(path: Path) -> np.ndarray:
    """A readable RGBA image with plotted content: black (dashed reference) and red (error) pixels."""
    import matplotlib.image

    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[2] in (3, 4)
    rgb = image[..., :3]
    black = np.all(rgb < 0.15, axis=-1).sum()
    red = ((rgb[..., 0] > 0.7) & (rgb[..., 1] < 0.3) & (rgb[..., 2] < 0.3)).sum()
    assert black > 1000 and red > 300, (black, red)
    return image


def test_run_plot_show_and_show_plot(capsys, tmp_path, fmu_dir):
    """``run --plot`` writes tracking.png: 2 rows (signal, error) per reported case and one
    column per tracked signal, so with twice the cases it is twice as tall and as wide;
    ``show`` prints the same report as the run; ``show --plot`` writes the same figure."""
    one, two = tmp_path / "one", tmp_path / "two"
    code, run_one, _ = run_cli(capsys, "run", "seed004_scara", "--case", "sim1", "--stop-time", "0.5",
                               "--fmu-dir", fmu_dir, "--out", one, "--quiet", "--plot")
    assert code == 0
    code, run_two, _ = run_cli(capsys, "run", "seed004_scara", "--case", "sim1", "--case", "sim2",
                               "--stop-time", "0.5", "--fmu-dir", fmu_dir, "--out", two, "--quiet", "--plot")
    assert code == 0
    assert f"plot: {two / 'tracking.png'}" in run_two
    small, large = png_checks(one / "tracking.png"), png_checks(two / "tracking.png")
    assert large.shape[1] == small.shape[1] and large.shape[0] == 2 * small.shape[0]
    assert small.shape[1] >= 3 * 300 and small.shape[0] >= 2 * 150  # three readable columns, two rows

    code, shown, err = run_cli(capsys, "show", two)
    assert code == 0 and err == ""
    report = run_two.split("\nplot: ")[0].rstrip()
    assert shown.rstrip() == report
    assert "[sim1]" in shown and "[sim2]" in shown and "[> 0.03 holds]" in shown

    (two / "tracking.png").unlink()
    code, shown_plot, _ = run_cli(capsys, "show", two, "--plot")
    assert code == 0 and f"plot: {two / 'tracking.png'}" in shown_plot
    assert png_checks(two / "tracking.png").shape == large.shape

    code, case_table, _ = run_cli(capsys, "show", two / "sim2")
    saved = robocosim.load_result(two / "sim2").metrics
    assert code == 0 and case_table.rstrip() == saved.to_string()

    code, _, err = run_cli(capsys, "show", tmp_path / "nothing")
    assert code == 2 and err.startswith("robocosim: error: ") and len(err.strip().splitlines()) == 1


def test_info_of_a_model_lists_its_ports_and_table_2_parameters(capsys):
    """``info scara``: the contract names with sizes and units, and every parameter with
    its default: the SCARA's are seed 004's table 2."""
    code, out, _ = run_cli(capsys, "info", "scara")
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith("scara (plant): ")
    section = {title: lines.index(f"{title}:") for title in ("inputs", "outputs", "parameters")}
    inputs = lines[section["inputs"] + 1:section["outputs"]]
    outputs = lines[section["outputs"] + 1:section["parameters"]]
    assert [line.split()[0] for line in inputs] == ["tau[1..3]", "tau_dist[1..3]"]
    assert "[N.m, N.m, N]" in inputs[0]
    assert [line.split()[0] for line in outputs][:2] == ["q[1..3]", "qd[1..3]"]
    assert "[rad, rad, m]" in outputs[0]
    parameters = {line.split()[0]: line.split("=", 1)[1] for line in lines[section["parameters"] + 1:]}
    table_2 = {"l1": 0.4, "l2": 0.4, "l3": 0.3, "m1": 10.0, "m2": 10.0, "m3": 3.9, "I1": 0.88, "I2": 0.58, "I3": 0.15}
    for name, value in table_2.items():
        assert float(parameters[name].split()[0]) == value, name
    assert parameters["g"].split()[0] == "9.81"
    from plant_models.scara import Scara

    assert set(parameters) == {p.name for p in Scara.parameters}


def test_info_of_a_scenario_lists_components_and_cases(capsys):
    code, out, _ = run_cli(capsys, "info", "seed004_scara")
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith("seed004_scara: Seed 004")
    components = lines[lines.index("components:") + 1:lines.index("cases:")]
    assert [line.split() for line in components] == [["ref", "joint_reference_3"], ["ctl", "scara_computed_torque"],
                                                     ["plant", "scara"]]
    cases = [line.split()[0] for line in lines[lines.index("cases:") + 1:]]
    assert cases == ["sim1", "sim2", "sim3_fl", "sim3", "sim3_gamma8e5", "sim3_deg"]
    code, _, err = run_cli(capsys, "info", "no_such_thing")
    assert code == 2 and "unknown scenario 'no_such_thing'" in err and len(err.strip().splitlines()) == 1


# -- a run that starts at t0 != 0 ------------------------------------------------------------------

MSD = dict(m=2.0, c=1.2, k=50.0)


def msd_step(t: np.ndarray, force: float) -> np.ndarray:
    """m q'' + c q' + k q = force from rest at t = 0 (closed form, underdamped)."""
    m, c, k = MSD["m"], MSD["c"], MSD["k"]
    wn, zeta = math.sqrt(k / m), c / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - zeta**2)
    return force / k * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))


SHIFTED_OPEN_LOOP = """
[experiment]
step = 0.001
start_time = {t0}
stop_time = {t1}

[components.src]
model = "joint_reference_3"
parameters = {{ profile = "step", q1 = 3.0, t0 = {step_at} }}

[components.dist]
model = "square_pulse_3"
parameters = {{ amplitude = 0.5, period = 1.0, duty = 0.25, delay = 0.1 }}

[components.plant]
model = "mass_spring_damper_1"
parameters = {{ m = 2.0, c = 1.2, k = 50.0 }}

[connections]
"src.q_ref[3]" = "plant.tau[1]"   # the prismatic joint's step, in m: comparable with q (m)

[[tracking]]
signal = "plant.q[1]"
reference = "src.q_ref[3]"
"""


@pytest.mark.parametrize("backend", ["fmu", "native"])
def test_a_run_starting_at_2_s_is_the_time_shifted_closed_form(backend, tmp_path, fmu_dir):
    """start_time = 2 s with the force stepping on at 2 s: the time axis is 2 .. 4 s and the
    response is the closed form of t - 2; a source evaluates at absolute time (the pulse
    train's edges are at 2.1 + k and 2.35 + k); the step figures equal the unshifted run's."""
    path = write(tmp_path, "shifted.toml", SHIFTED_OPEN_LOOP.format(t0=2.0, t1=4.0, step_at=2.0))
    shifted = robocosim.run(path, backend=backend, fmu_dir=fmu_dir)["run"]
    frame = shifted.timeseries
    t = frame.index.to_numpy()
    assert len(t) == 2001 and t[0] == 2.0 and t[-1] == pytest.approx(4.0, abs=1e-12)
    np.testing.assert_allclose(np.diff(t), 0.001, rtol=1e-9)
    np.testing.assert_allclose(frame["plant.q[1]"].to_numpy(), msd_step(t - 2.0, 3.0), atol=1e-9)
    phase = (t - 0.1) % 1.0
    pulse = np.where((phase < 0.25 - 1e-9) | (phase > 1.0 - 1e-9), 0.5, 0.0)
    np.testing.assert_array_equal(frame["dist.tau_dist[1]"].to_numpy(), pulse)
    assert shifted.metadata["start_time"] == 2.0 and shifted.metadata["recorded_until"] == pytest.approx(4.0)

    unshifted_path = write(tmp_path, "unshifted.toml", SHIFTED_OPEN_LOOP.format(t0=0.0, t1=2.0, step_at=0.0))
    unshifted = robocosim.run(unshifted_path, backend=backend, fmu_dir=fmu_dir)["run"]
    step_figures = ["overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error", "rms_error",
                    "max_abs_error", "iae", "itae"]
    np.testing.assert_allclose(shifted.metrics[step_figures].to_numpy(), unshifted.metrics[step_figures].to_numpy(),
                               rtol=1e-7, atol=1e-12)


def test_a_closed_loop_with_a_moving_reference_shifts_with_its_start_time(tmp_path, fmu_dir):
    """Seed 004's computed torque on its sinusoid started at t0 = 2 s (reference and run)
    is the run started at 0 shifted by 2 s; the reference is A (1 - cos w (t - 2))."""
    base = robocosim.run("seed004_scara", cases=["sim2"], fmu_dir=fmu_dir, stop_time=1.5)["sim2"].timeseries
    # the shipped scenario starts at 0: start it later through a copy of its file
    text = load_scenario("seed004_scara").path.read_text().replace("step = 0.001\n", "step = 0.001\nstart_time = 2.0\n", 1)
    later = robocosim.run(write(tmp_path, "later.toml", text), cases=["sim2"], fmu_dir=fmu_dir, stop_time=3.5,
                          assignments=["ref.t0=2.0"])["sim2"].timeseries
    assert later.index[0] == 2.0 and len(later) == len(base)
    np.testing.assert_allclose(later.index.to_numpy() - 2.0, base.index.to_numpy(), atol=1e-12)
    np.testing.assert_allclose(later.to_numpy(), base.to_numpy(), rtol=1e-9, atol=1e-12)
    t = later.index.to_numpy()
    amplitude, omega = np.array([0.5, 0.5, 0.05]), 2 * math.pi / 5
    expected = amplitude * (1 - np.cos(omega * (t[:, None] - 2.0)))
    np.testing.assert_allclose(later[[f"ref.q_ref[{i}]" for i in (1, 2, 3)]].to_numpy(), expected, atol=1e-12)
    assert np.abs(later["plant.q[1]"].to_numpy() - later["ref.q_ref[1]"].to_numpy()).max() > 1e-4  # 90 % model


# -- the trapezoidal integrator --------------------------------------------------------------------

# three axes: stiff overdamped (eigenvalues -10.1 and -989.9 1/s: h |lambda| / 2 = 0.49 at
# h = 1 ms, so the fixed-point iteration contracts slowly), lightly damped at 20 rad/s, and a
# pure damper with an initial velocity
AXES = dict(m=[1.0, 1.0, 2.0], c=[1000.0, 0.5, 4.0], k=[1.0e4, 400.0, 0.0])
X0 = dict(q0=[1.0, 1.0, 0.0], qd0=[0.0, 0.0, 1.0])
FORCE = 3.0

TRAPEZOID = """
[experiment]
step = {h}
stop_time = 1.0

[components.src]
model = "joint_reference_3"
parameters = {{ profile = "step", q1 = {force} }}

[components.plant]
model = "mass_spring_damper_3"
parameters = {{ m = {m}, c = {c}, k = {k}, q0 = {q0}, qd0 = {qd0}, integrator = "trapezoidal" }}

[connections]
"src.q_ref[1]" = "plant.tau[1]"
"""


def trapezoid_run(tmp_path: Path, h: float, fmu_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    text = TRAPEZOID.format(h=h, force=FORCE, **AXES, **X0)
    frame = robocosim.run(write(tmp_path, f"trapezoid_{h:g}.toml", text), fmu_dir=fmu_dir)["run"].timeseries
    return frame.index.to_numpy(), frame[[f"plant.{v}[{i}]" for v in ("q", "qd") for i in (1, 2, 3)]].to_numpy()


def axis_matrices(axis: int) -> tuple[np.ndarray, np.ndarray]:
    m, c, k = (AXES[key][axis] for key in ("m", "c", "k"))
    return np.array([[0.0, 1.0], [-k / m, -c / m]]), np.array([0.0, 1.0 / m])


def test_trapezoidal_plant_is_the_exact_implicit_trapezoid_of_a_linear_system(tmp_path, fmu_dir):
    """For x' = A x + B u with u held, the implicit trapezoid is exactly
    x+ = (I - hA/2)^-1 ((I + hA/2) x + h B u): the plant, solved by fixed-point iteration
    to its tolerance, must give that solution to round-off (1e-12 of the state), also on the
    stiff axis where the iteration contracts slowly."""
    h = 1e-3
    t, states = trapezoid_run(tmp_path, h, fmu_dir)
    for axis in range(3):
        a, b = axis_matrices(axis)
        u = FORCE if axis == 0 else 0.0
        left = np.linalg.inv(np.eye(2) - 0.5 * h * a)
        x = np.array([X0["q0"][axis], X0["qd0"][axis]])
        exact = [x]
        for _ in range(len(t) - 1):
            x = left @ ((np.eye(2) + 0.5 * h * a) @ x + h * b * u)
            exact.append(x)
        exact = np.array(exact)
        np.testing.assert_allclose(states[:, [axis, axis + 3]], exact, rtol=0, atol=1e-10, err_msg=f"axis {axis + 1}")


def test_trapezoidal_plant_converges_to_the_true_solution_at_second_order(tmp_path, fmu_dir):
    """Against scipy's solve_ivp (Radau, rtol 1e-12), after the stiff axis' fast transient
    (t >= 0.1 s; during it, at h |lambda| ~ 1, the trapezoid is not yet in its asymptotic
    regime): the error relative to the state's size is below 1e-3 at h = 1 ms, and halving
    h divides it by 4 (second order), on each axis."""
    errors = {}
    for h in (1e-3, 5e-4):
        t, states = trapezoid_run(tmp_path, h, fmu_dir)
        late = t >= 0.1
        worst = []
        for axis in range(3):
            a, b = axis_matrices(axis)
            u = FORCE if axis == 0 else 0.0
            reference = solve_ivp(lambda _, x: a @ x + b * u, (0.0, 1.0), [X0["q0"][axis], X0["qd0"][axis]],
                                  method="Radau", t_eval=t, rtol=1e-12, atol=1e-14).y.T
            size = np.abs(reference).max(axis=0)
            worst.append((np.abs(states[:, [axis, axis + 3]] - reference)[late] / size).max())
        errors[h] = np.array(worst)
    assert np.all(errors[1e-3] < 1e-3), errors[1e-3]
    ratio = errors[1e-3] / errors[5e-4]
    assert np.all((ratio > 3.9) & (ratio < 4.1)), ratio


# -- external FMUs by path: feedthrough from the declared dependencies -------------------------------

GAIN_SCRIPT = '''"""{doc} (plain pythonfmu, nothing of robocosim)."""
import ctypes

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

# pythonfmu 0.7 releases a reference to this module's namespace that it never took, once per
# instance (NTNU-IHB/PythonFMU#228); without this the second instance in a process crashes
ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))


class {name}(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.u = 0.0
        self.held = 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output, getter=lambda: {output}))

    def do_step(self, current_time, step_size):
        self.held = -self.k * self.u
        return True
'''

SOURCE_SCRIPT = '''"""A constant output and no input (plain pythonfmu)."""
import ctypes

from pythonfmu import Fmi2Causality, Fmi2Slave, Real

ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))


class Constant(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.25
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
'''


def build_plain_fmu(directory: Path, name: str, script: str, dependencies: str | None = "keep") -> Path:
    """Build with plain pythonfmu; optionally rewrite the outputs' ``dependencies`` attribute
    (pythonfmu writes none, which FMI 2.0 reads as "depends on every input")."""
    from pythonfmu import FmuBuilder

    source = directory / "scripts" / f"{name}.py"
    source.parent.mkdir(parents=True, exist_ok=True)
    source.write_text(script)
    saved = list(sys.path)
    try:
        built = Path(FmuBuilder.build_FMU(source, dest=directory / "built", needsExecutionTool="false"))
    finally:
        sys.path[:] = saved
        sys.modules.pop(name, None)
    target = directory / f"{name}.fmu"
    with zipfile.ZipFile(built) as original, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as copy:
        for item in original.infolist():
            data = original.read(item.filename)
            if item.filename == "modelDescription.xml" and dependencies != "keep":
                root = ET.fromstring(data)
                unknowns = root.findall("./ModelStructure/Outputs/Unknown")
                assert unknowns and all("dependencies" not in u.attrib for u in unknowns)
                for unknown in unknowns:
                    unknown.set("dependencies", dependencies)
                    if dependencies:
                        unknown.set("dependenciesKind", " ".join("dependent" for _ in dependencies.split()))
                data = ET.tostring(root, xml_declaration=True, encoding="UTF-8")
            copy.writestr(item, data)
    return target


@pytest.fixture(scope="module")
def plain_fmus(tmp_path_factory):
    """Gains y = -k u without and with dependency information, a unit delay y = -k u(t - h)
    that declares no dependency, and a source without inputs."""
    directory = tmp_path_factory.mktemp("plain_fmus")
    gain = GAIN_SCRIPT.format(doc="A gain y = -k u", name="{name}", output="-self.k * self.u")
    # u is the ScalarVariable with index 2 (k, u, y in registration order)
    return {
        "undeclared": build_plain_fmu(directory, "GainUndeclared", gain.format(name="GainUndeclared")),
        "declared": build_plain_fmu(directory, "GainDeclared", gain.format(name="GainDeclared"), dependencies="2"),
        "delay": build_plain_fmu(directory, "UnitDelay", GAIN_SCRIPT.format(
            doc="A unit delay y(t) = -k u(t - h)", name="UnitDelay", output="self.held"), dependencies=""),
        "source": build_plain_fmu(directory, "Constant", SOURCE_SCRIPT),
    }


def test_feedthrough_is_read_from_the_declared_dependencies(plain_fmus):
    """No dependencies attribute = may depend on every input (FMI 2.0, 2.2.8) = feedthrough,
    assumed; dependencies listing an input = feedthrough, declared; an empty list = none;
    no inputs = none."""
    assert fmu_feedthrough(plain_fmus["undeclared"]) == Feedthrough(True, "assumed")
    assert fmu_feedthrough(plain_fmus["declared"]) == Feedthrough(True, "declared")
    assert fmu_feedthrough(plain_fmus["delay"]) == Feedthrough(False, "declared")
    assert fmu_feedthrough(plain_fmus["source"]) == Feedthrough(False, "declared")


LOOP = """
[experiment]
step = 0.01
stop_time = 2.0

[components.plant]
model = "mass_spring_damper_1"
parameters = {{ m = 2.0, c = 0.4, k = 0.0, q0 = 1.0 }}

[components.gain]
fmu = "{fmu}"
parameters = {{ k = 30.0 }}

[connections]
"plant.q[1]" = "gain.u"
"gain.y" = "plant.tau[1]"
"""


def sampled_loop(steps: int, h: float, delayed: bool) -> np.ndarray:
    """2 q'' + 0.4 q' = -30 q_held, q(0) = 1, with the command held over each step; with
    ``delayed`` the command is that of the previous sample (0 at the start)."""
    a = np.array([[0.0, 1.0], [0.0, -0.2]])
    b = np.array([0.0, 0.5])
    big = expm(np.block([[a, b[:, None]], [np.zeros((1, 3))]]) * h)
    phi, gamma = big[:2, :2], big[:2, 2]
    x, previous, q = np.array([1.0, 0.0]), 0.0, []
    for _ in range(steps + 1):
        q.append(x[0])
        command = -30.0 * x[0]
        x = phi @ x + gamma * (previous if delayed else command)
        previous = command
    return np.array(q)


@pytest.mark.parametrize("variant, delayed", [("undeclared", False), ("declared", False), ("delay", True)])
def test_an_external_fmu_is_ordered_by_its_dependencies(variant, delayed, plain_fmus, tmp_path, fmu_dir):
    """A plant closed through an external FMU given by path. A gain (direct feedthrough,
    whether or not it says so) is evaluated after the plant at each instant: the loop is the
    exactly discretised sampled loop without delay. A unit delay that declares no
    dependency is read first: the same loop with one step of delay. Treating the undeclared
    gain as state-driven would delay it too, and give the second answer for the first."""
    path = write(tmp_path, "loop.toml", LOOP.format(fmu=plain_fmus[variant].as_posix()))
    result = robocosim.run(path, fmu_dir=fmu_dir)["run"]
    assert result.metadata["components"]["gain"]["fmu"] == str(plain_fmus[variant])
    q = result.timeseries["plant.q[1]"].to_numpy()
    np.testing.assert_allclose(q, sampled_loop(200, 0.01, delayed), rtol=0, atol=1e-10)
    other = sampled_loop(200, 0.01, not delayed)
    assert np.abs(q - other).max() > 1e-2  # the two orderings are far apart


TWO_GAINS = """
[experiment]
step = 0.01
stop_time = 0.1

[components.a]
fmu = "{a}"

[components.b]
fmu = "{b}"

[connections]
"a.y" = "b.u"
"b.y" = "a.u"
"""


def test_two_declared_gains_in_a_loop_are_an_algebraic_loop(plain_fmus, tmp_path):
    declared = plain_fmus["declared"].as_posix()
    with pytest.raises(robocosim.RobocosimError, match="algebraic loop"):
        robocosim.run(write(tmp_path, "algebraic.toml", TWO_GAINS.format(a=declared, b=declared)))
    jacobi = robocosim.run(write(tmp_path, "algebraic.toml", TWO_GAINS.format(a=declared, b=declared)),
                           algorithm="jacobi")  # Jacobi delays every connection: no loop to refuse
    assert jacobi.completed


def test_a_loop_closed_only_by_missing_dependencies_is_broken_with_a_warning(plain_fmus, tmp_path):
    text = TWO_GAINS.format(a=plain_fmus["undeclared"].as_posix(), b=plain_fmus["declared"].as_posix())
    result = robocosim.run(write(tmp_path, "assumed.toml", text))["run"]
    (warning,) = result.metadata["warnings"]
    assert warning.startswith("a: its FMU gives no output dependencies") and "feedthrough = false" in warning


# -- the README's recipe for a host without Python --------------------------------------------------

def ecos_executable(tmp_path: Path) -> Path:
    """The ``ecos`` command-line tool (cosim.core.ecos: on PATH, or the one ecospy ships)."""
    from cosim.core import ecos

    reason = ecos.unavailable()
    if reason:
        pytest.skip(reason)
    try:
        found = ecos.executable(tmp_path / "bin")
    except ecos.EcosUnavailable as error:
        pytest.skip(str(error))
    probe = subprocess.run([found, "--version"], capture_output=True, text=True, env=ecos.cli_environment(python_fmus=False))
    if probe.returncode != 0:
        pytest.skip(f"the ecos executable does not start here: {probe.stderr.strip()[:200]}")
    return found


def readme_recipe() -> str:
    text = README.read_text()
    section = text[text.index("**Outside any Python host**"):]
    block = section[section.index("```bash") + len("```bash"):section.index("```", section.index("```bash") + 7)]
    commands = [line.strip() for line in block.strip().splitlines()]
    assert commands[-1].startswith("ecos simulate") and any("LD_PRELOAD" in c for c in commands)
    assert any("LD_LIBRARY_PATH" in c for c in commands)  # the TBB of PyPI's wheel, in the environment's lib/
    return "\n".join(commands)


def test_the_readme_recipe_runs_an_fmu_in_the_ecos_command_line_tool(tmp_path, fmu_dir):
    """The README's three commands, verbatim, with ``python`` being this environment's
    interpreter: ecos (C++) loads the SCARA FMU, and its CSV shows the unforced prismatic
    joint falling freely, q3 = g t^2 / 2 (the closed form), while joints 1 and 2 rest."""
    ecos = ecos_executable(tmp_path)
    work = tmp_path / "host"
    (work / "fmus").mkdir(parents=True)
    shutil.copy2(fmu_path("scara", fmu_dir), work / "fmus" / "robocosim_scara.fmu")
    env = {key: value for key, value in os.environ.items() if key not in ("PYTHONPATH", "LD_PRELOAD", "LD_LIBRARY_PATH")}
    env["PATH"] = os.pathsep.join([str(ecos.parent), str(Path(sys.executable).parent), env.get("PATH", "")])
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", readme_recipe()], cwd=work, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    frame = pd.read_csv(work / "robocosim_scara.csv", skipinitialspace=True)
    t = frame["time"].to_numpy()
    assert t[-1] == pytest.approx(0.499) and len(t) == 500
    np.testing.assert_allclose(frame["instance::q[3][REAL]"], 0.5 * 9.81 * t**2, atol=2e-6)  # CSV: 6 decimals
    assert np.abs(frame[["instance::q[1][REAL]", "instance::q[2][REAL]"]].to_numpy()).max() == 0.0


def test_a_copied_or_pickled_model_is_its_own_and_goes_on_as_the_original():
    """A script that copies a model (`copy.deepcopy`, or pickle, as a process pool does) gets a
    model whose ports are views of its own inputs and outputs and which, given the same
    inputs, goes on exactly as the original: same outputs, state and text outputs, step by step.
    Every catalogue model, after a few steps with small constant inputs about its start values,
    copied between two steps and between an `evaluate` and its `advance` (which uses what
    `evaluate` left, the FLCs' errors say)."""
    import copy
    import pickle

    from cosim.core.catalog import models

    def copies(model):
        return [copy.deepcopy(model), pickle.loads(pickle.dumps(model))]

    h = 1e-3
    for name, model_class in models().items():
        model = model_class()
        k = np.arange(len(model.u))
        model.u[:] = model.u + 0.01 * (k % 5 + 1) * (-1.0) ** k
        for step in range(5):
            model.evaluate(step * h)
            model.advance(step * h, h)
        between_steps = copies(model)
        model.evaluate(5 * h)
        others = [*between_steps, *copies(model)]  # the last two copied after evaluate(5 h)
        for other in between_steps:
            other.evaluate(5 * h)
        for other in others:
            assert not np.shares_memory(other.u, model.u) and not np.shares_memory(other.y, model.y), name
            for port, view in [*other.input.items(), *other.output.items()]:
                assert np.shares_memory(view, other.u) or np.shares_memory(view, other.y), (name, port)
        for step in range(5, 10):
            for m in (model, *others):
                if step > 5:
                    m.evaluate(step * h)
                m.advance(step * h, h)
            for other in others:
                np.testing.assert_array_equal(other.y, model.y, err_msg=name)
                assert other.get_state() == model.get_state(), name
                assert [other.text(t.name) for t in other.text_outputs] == [model.text(t.name) for t in model.text_outputs]
        if len(model.u):  # a model driven by inputs moved: the comparison means something
            assert np.any(model.y != 0.0), name
