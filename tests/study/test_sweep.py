"""Sweeps (cosim/study/sweep.py, cosim/study/parallel.py): expansion, validation, faults, resume, and rows
equal to the same runs done one by one.

The fault tests use a third-party FMU written here with plain pythonfmu: a ramp ``y = gain *
t`` against the reference ``r = t`` (so a run's max |e| is ``|gain - 1| * T`` in closed
form) whose ``do_step`` calls ``os.abort()`` when ``gain`` equals its parameter ``abort_at``
-- the process dies as a segfaulting FMU's does --, outputs NaN when ``gain`` equals
``nan_at``, and sleeps ``pause`` seconds per step (runs of a known wall time).
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import robocosim
from cosim.core.errors import ConfigurationError
from cosim.io.system_file import load_toml
from cosim.study.scenario import load_scenario, scenario_from_dict, scenario_names, scenario_path
from cosim.study.sweep import GridAxis, SweepSpec, parse_grid, parse_random, plan_sweep

RAMP_SCRIPT = '''"""A ramp y = gain * t beside its reference r = t; aborts the process or outputs NaN on request."""
import ctypes
import math
import os
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))  # NTNU-IHB/PythonFMU#228 (tests/helpers/third_party_fmus.py)


class Ramp(Fmi2Slave):
    author = "a test"
    description = "ramp that can kill its process"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.gain, self.abort_at, self.nan_at, self.pause = 1.0, -1.0, -1.0, 0.0
        self.time = 0.0
        for name in ("gain", "abort_at", "nan_at", "pause"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    getter=lambda: math.nan if self.gain == self.nan_at and self.time > 0.05
                                    else self.gain * self.time))
        self.register_variable(Real("r", causality=Fmi2Causality.output, getter=lambda: self.time))

    def do_step(self, current_time, step_size):
        if self.gain == self.abort_at:
            os.abort()
        if self.pause > 0:
            time.sleep(self.pause)  # a run of known wall time, whatever the machine
        self.time = current_time + step_size
        return True
'''

RAMP_SCENARIO = """
title = "a ramp FMU"
[experiment]
step = 0.01
stop_time = 0.2
[components.ramp]
fmu = "{fmu}"
feedthrough = false
[[tracking]]
signal = "ramp.y"
reference = "ramp.r"
labels = ["ramp"]
"""


@pytest.fixture(scope="module")
def ramp_scenario(tmp_path_factory) -> Path:
    from pythonfmu import FmuBuilder

    directory = tmp_path_factory.mktemp("ramp")
    script = directory / "src" / "Ramp.py"
    script.parent.mkdir()
    script.write_text(RAMP_SCRIPT)
    fmu = Path(FmuBuilder.build_FMU(script, dest=directory, needsExecutionTool="false"))
    path = directory / "ramp.toml"
    path.write_text(RAMP_SCENARIO.format(fmu=fmu.as_posix()))
    return path


def _spec(*grid: str, random: tuple[str, ...] = (), cases: tuple[str, ...] = (), samples=None, seed=None):
    return SweepSpec(cases=cases, grid=tuple(parse_grid(g) for g in grid),
                     random=tuple(parse_random(r) for r in random), samples=samples, seed=seed)


# -- expansion ------------------------------------------------------------------------------

def test_grids_combine_as_a_product_over_every_case():
    scenario = load_scenario("seed004_scara", cases=["sim1", "sim2"], stop_time=0.1)
    plan = plan_sweep(scenario, _spec("plant.fv=0,0.1,0.2", "ctl.model_scale=linspace(0.7, 1.0, 4)",
                                      cases=("sim1", "sim2")))
    assert len(plan.runs) == 3 * 4 * 2
    assert len({r.key for r in plan.runs}) == len(plan.runs)
    points = {(r.case, dict(r.values)["plant.fv"], dict(r.values)["ctl.model_scale"]) for r in plan.runs}
    assert points == {(c, f, s) for c in ("sim1", "sim2") for f in (0, 0.1, 0.2) for s in (0.7, 0.8, 0.9, 1.0)}
    assert parse_grid("dist.seed=range(23341, 73341, 1000)").values[-1] == 72341


def test_random_draws_are_reproducible_from_the_seed_and_shared_by_the_cases():
    scenario = load_scenario("seed004_scara", cases=["sim1", "sim2"], stop_time=0.1)
    spec = _spec("plant.fv=0,0.2", random=("plant.m3~uniform(3, 5)", "ctl.Kp~normal(200, 10)"),
                 cases=("sim1", "sim2"), samples=7, seed=42)
    first, again = plan_sweep(scenario, spec), plan_sweep(scenario, spec)
    other = plan_sweep(scenario, _spec("plant.fv=0,0.2", random=("plant.m3~uniform(3, 5)", "ctl.Kp~normal(200, 10)"),
                                       cases=("sim1", "sim2"), samples=7, seed=43))
    assert len(first.runs) == 2 * 7 * 2
    assert [r.values for r in first.runs] == [r.values for r in again.runs]
    assert [r.key for r in first.runs] == [r.key for r in again.runs]
    assert [r.values for r in first.runs] != [r.values for r in other.runs]
    generator = np.random.default_rng(42)  # the documented order: axis by axis, `samples` draws each
    m3, kp = generator.uniform(3, 5, 7), generator.normal(200, 10, 7)
    for run in first.runs:
        values = dict(run.values)
        assert values["plant.m3"] == m3[run.sample] and values["ctl.Kp"] == kp[run.sample]
    by_point = {}
    for run in first.runs:  # the same draw for every case and grid point: a paired design
        by_point.setdefault(run.sample, set()).add(dict(run.values)["plant.m3"])
    assert all(len(v) == 1 for v in by_point.values())


def test_integer_draws_include_both_ends_and_a_seedless_sweep_records_its_seed():
    scenario = load_scenario("seed001_continuum", cases=["bsc_noise"], stop_time=0.1)
    plan = plan_sweep(scenario, _spec(random=("dist.seed~integers(1, 3)",), samples=200))
    seeds = {dict(r.values)["dist.seed"] for r in plan.runs}
    assert seeds == {1, 2, 3}
    assert isinstance(plan.spec.seed, int)
    replay = plan_sweep(scenario, _spec(random=("dist.seed~integers(1, 3)",), samples=200, seed=plan.spec.seed))
    assert [r.values for r in replay.runs] == [r.values for r in plan.runs]


def test_elements_scales_and_the_nominal_model_scale_set_what_they_say():
    from plant_models.scara import Scara

    scenario = load_scenario("seed001_continuum", cases=["bsc_noise"], stop_time=0.1)
    run = plan_sweep(scenario, _spec("dist.power_scale=0.5", "plant.c1[2]=7.0")).runs[0]
    case_power = [scenario.cases["bsc_noise"].system.components["dist"].parameters[f"power[{i}]"] for i in range(1, 7)]
    assert run.parameters["dist"] == {f"power[{i}]": 0.5 * p for i, p in enumerate(case_power, start=1)}
    assert run.parameters["plant"] == {"c1[2]": 7.0}

    scara = load_scenario("seed004_scara", cases=["sim3"], stop_time=0.1)
    nominal = plan_sweep(scara, _spec("ctl.model_scale=0.9")).runs[0].parameters["ctl"]
    table = {p.name: p.default for p in Scara.parameters}
    expected = {name: round(0.9 * table[name], 12) for name in ("l1", "l2", "l3", "m1", "m2", "m3", "I1", "I2", "I3")}
    expected.update({f"fv[{i}]": 0.0 for i in (1, 2, 3)})  # the nominal model has no friction
    assert nominal == expected  # g stays 9.81; sim2's file values: 0.36, 9.0, 3.51, 0.792 ...


# -- bad specifications: one line each, before anything runs --------------------------------

@pytest.mark.parametrize("spec, message", [
    (lambda: _spec("plant.fw=0,1"), "scara) has no parameter 'fw' (did you mean plant.fv?)"),
    (lambda: _spec("plant.fv[4]=0,1"), "has no parameter 'fv[4]'"),
    (lambda: _spec("ctl.model_scale=0.9", "ctl.m1=5"), "ctl.model_scale and ctl.m1 both set ctl.m1"),
    (lambda: _spec("plant.model_scale=0.9"), "plant (scara, a plant) keeps none"),
    (lambda: _spec("plant.fv=0", random=("plant.m2~uniform(5, 20)",)), "need a number of samples"),
    (lambda: _spec("plant.fv=0", random=("plant.m2~uniform(5, 20)",), samples=0), "must be a positive integer"),
    (lambda: _spec("plant.fv=0", samples=3), "--samples 3 without a random value"),
    (lambda: _spec(), "nothing to sweep"),
    (lambda: _spec("plant.fv=0", cases=("sim9",)), "no case 'sim9'"),
    (lambda: _spec("plant.m2=-1,10"), "m2"),
])
def test_bad_specifications_are_one_line_errors_before_anything_runs(spec, message):
    scenario = load_scenario("seed004_scara", cases=["sim1"], stop_time=0.1)
    with pytest.raises(ConfigurationError) as caught:
        plan_sweep(scenario, spec() if not isinstance(spec, SweepSpec) else spec)
    assert message in str(caught.value)
    assert all(len(line) < 400 for line in caught.value.problems)


@pytest.mark.parametrize("text, message", [
    ("plant.fv=", "the grid is empty"),
    ("plant.fv=0,0", "the grid repeats 0"),
    ("plant.fv=linspace(0, 1)", "linspace takes (start, stop, count)"),
    ("plantfv=0,1", "must be INSTANCE.PARAMETER"),
])
def test_bad_grids(text, message):
    with pytest.raises(ConfigurationError, match=None) as caught:
        parse_grid(text)
    assert message in str(caught.value) and "\n" not in str(caught.value)


@pytest.mark.parametrize("text, message", [
    ("plant.m2~uniform(5)", "uniform takes two numbers"),
    ("plant.m2~uniform(20, 5)", "needs a < b"),
    ("plant.m2~normal(1, 0)", "needs sigma > 0"),
    ("plant.m2~gamma(1, 2)", "is not a distribution"),
    ("dist.seed~integers(1.5, 3)", "needs integers a <= b"),
])
def test_bad_distributions(text, message):
    with pytest.raises(ConfigurationError) as caught:
        parse_random(text)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_an_integer_parameter_cannot_be_drawn_from_a_continuous_distribution():
    scenario = load_scenario("seed001_continuum", cases=["bsc_noise"], stop_time=0.1)
    with pytest.raises(ConfigurationError, match="draw it with integers"):
        plan_sweep(scenario, _spec(random=("dist.seed~uniform(0, 100)",), samples=3))


def test_a_sweep_table_is_checked_when_the_scenario_loads():
    base = load_toml(scenario_path("seed004_scara"))
    good = dict(base, sweeps={"s": {"cases": ["sim1"], "grid": {"plant.fv": "linspace(0, 0.4, 3)"}}})
    spec = scenario_from_dict(good, "x.toml").sweeps["s"]
    assert spec.grid == (GridAxis("plant.fv", (0.0, 0.2, 0.4)),)
    with pytest.raises(Exception):  # frozen: a study ships as data
        spec.cases = ("sim2",)
    bad = dict(base, sweeps={"s": {"cases": ["sim1"], "grid": {"plant.fw": [0, 1]},
                                   "random": {"plant.m2": "beta(1, 2)"}, "samples": 3, "colour": 1}})
    with pytest.raises(ConfigurationError) as caught:
        scenario_from_dict(bad, "x.toml")
    assert "sweeps.s: unknown key 'colour'" in str(caught.value)
    bad.pop("sweeps")["s"].pop("colour")
    bad["sweeps"] = {"s": {"cases": ["sim1"], "grid": {"plant.fw": [0, 1]}, "random": {"plant.m2": "beta(1, 2)"},
                           "samples": 3}}
    with pytest.raises(ConfigurationError) as caught:
        scenario_from_dict(bad, "x.toml")
    assert "'beta(1, 2)' is not a distribution" in str(caught.value)


def test_every_shipped_study_plans():
    found = 0
    for name in scenario_names():
        scenario = load_scenario(name)
        for spec in scenario.sweeps.values():
            plan = plan_sweep(load_scenario(name, cases=list(spec.cases)), spec)
            assert len(plan.runs) == spec.runs_per_case * len(spec.cases)
            found += 1
    assert found >= 4


def test_the_cli_refuses_a_bad_sweep_in_one_line_and_runs_nothing(tmp_path):
    result = subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", "seed004_scara", "--grid", "plant.fw=0,1",
                             "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "has no parameter 'fw'" in result.stderr
    assert not (tmp_path / "out").exists()


# -- real sweeps ----------------------------------------------------------------------------

@pytest.mark.filterwarnings("ignore:Port .* is already in use")
def test_rows_of_a_sweep_on_two_workers_equal_the_same_runs_done_one_by_one(tmp_path):
    """On an existing Dask cluster of two worker processes, by its scheduler's address."""
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        table = robocosim.sweep("seed004_scara", cases=["sim1"],
                                grid={"plant.fv": [0.0, 0.2], "ctl.model_scale": [0.9, 1.0]}, stop_time=0.3,
                                scheduler=cluster.scheduler_address, out=tmp_path / "sweep", keep_timeseries=True)
        workers = len(cluster.workers)
    assert workers == 2
    assert list(table["status"]) == ["completed"] * 4
    assert table.equals(robocosim.load_sweep(tmp_path / "sweep"))
    metrics = [c for c in table.columns if c.startswith("joint ")]
    scara_table = {"l1": 0.4, "l2": 0.4, "l3": 0.3, "m1": 10.0, "m2": 10.0, "m3": 3.9, "I1": 0.88, "I2": 0.58,
                   "I3": 0.15}  # seed 004, table 2
    for _, row in table.iterrows():
        scale = row["ctl.model_scale"]
        assignments = [f"plant.fv={row['plant.fv']}"] + [f"ctl.{k}={scale * v:.15g}" for k, v in scara_table.items()]
        alone = robocosim.run("seed004_scara", cases=["sim1"], assignments=assignments, stop_time=0.3)["sim1"]
        ours = [row[c] for c in metrics]
        theirs = [alone.metrics.loc[c.split(".")[0], c.split(".")[1]] for c in metrics]
        np.testing.assert_array_equal(ours, theirs)
        kept = robocosim.load_result(tmp_path / "sweep" / "runs" / row["key"])
        pd.testing.assert_frame_equal(kept.timeseries, alone.timeseries)
    # the nominal model at 0.9 with friction 0.2 is the scenario's own simulation 2
    sim2 = robocosim.run("seed004_scara", cases=["sim2"], stop_time=0.3)["sim2"]
    row = table[(table["ctl.model_scale"] == 0.9) & (table["plant.fv"] == 0.2)].iloc[0]
    np.testing.assert_array_equal([row[c] for c in metrics],
                                  [sim2.metrics.loc[c.split(".")[0], c.split(".")[1]] for c in metrics])


def test_a_failing_run_and_a_dying_worker_cost_their_own_rows_only(ramp_scenario, tmp_path):
    table = robocosim.sweep(ramp_scenario, grid={"ramp.gain": [0.5, 1.0, 1.5, 2.0, 2.5]},
                            assignments=["ramp.abort_at=1.5", "ramp.nan_at=2.0"], workers=2, out=tmp_path / "s")
    by_gain = table.set_index("ramp.gain")
    assert by_gain.loc[1.5, "status"] == "failed" and by_gain.loc[1.5, "error"].startswith("worker died")
    assert by_gain.loc[2.0, "status"] == "failed" and "non-finite value (nan) in ramp.y" in by_gain.loc[2.0, "error"]
    assert math.isnan(by_gain.loc[2.0, "ramp.max_abs_error"])
    for gain in (0.5, 1.0, 2.5):
        assert by_gain.loc[gain, "status"] == "completed"
        assert by_gain.loc[gain, "ramp.max_abs_error"] == pytest.approx(abs(gain - 1.0) * 0.2, abs=1e-12)
    saved = json.loads((tmp_path / "s" / "sweep.json").read_text())
    assert saved["counts"] == {"completed": 3, "failed": 2, "interrupted": 0}


def _journal_rows(out: Path) -> int:
    rows = out.parent / f".{out.name}.rows" / "rows"
    return len(list(rows.glob("*.json"))) if rows.is_dir() else 0


def test_ctrl_c_keeps_finished_rows_and_resume_runs_only_the_rest(ramp_scenario, tmp_path):
    out = tmp_path / "sweep"
    # 12 runs of 20 steps of 25 ms each: about 0.5 s per run on any machine
    command = [sys.executable, "-m", "cosim.cli", "sweep", str(ramp_scenario), "--grid",
               "ramp.gain=linspace(0.5, 1.6, 12)", "--set", "ramp.pause=0.025", "--workers", "2", "--out", str(out),
               "--quiet"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    deadline = time.monotonic() + 120
    while _journal_rows(out) < 3 and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    assert process.poll() is None, "the sweep ended before it could be interrupted"
    os.killpg(process.pid, signal.SIGINT)  # as the terminal does: the client and its workers
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "add --resume to run the rest" in stderr
    first = robocosim.load_sweep(out)
    assert len(first) == 12
    done = first[first["status"] == "completed"]
    assert 3 <= len(done) < 12 and set(first["status"]) == {"completed", "interrupted"}
    assert not (out.parent / f".{out.name}.rows").exists()  # its rows are in the result now

    resumed = subprocess.run(command + ["--resume"], capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    second = robocosim.load_sweep(out)
    assert list(second["status"]) == ["completed"] * 12
    assert list(second["key"]) == list(first["key"])
    # the runs finished before the interrupt were not run again (their wall times are the old ones)
    pd.testing.assert_frame_equal(second.set_index("key").loc[done["key"]], done.set_index("key"))


def test_a_negative_number_of_workers_is_refused(tmp_path):
    with pytest.raises(ConfigurationError, match="number of workers must be 0"):
        robocosim.sweep("seed004_scara", cases=["sim1"], grid={"plant.fv": [0.0]}, stop_time=0.05, workers=-1)


def test_an_unusable_scheduler_address_is_a_one_line_error(tmp_path):
    command = [sys.executable, "-m", "cosim.cli", "sweep", "seed004_scara", "--case", "sim1", "--grid", "plant.fv=0.0",
               "--stop-time", "0.05", "--scheduler", "bogus://nowhere", "--out", str(tmp_path / "s")]
    finished = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert finished.returncode == 2, finished.stderr
    [line] = finished.stderr.strip().splitlines()
    assert line.startswith("robocosim: error: cannot use the Dask scheduler at bogus://nowhere: unknown address scheme")
    assert not (tmp_path / "s").exists()


def test_resume_refuses_another_sweep_in_the_same_place(tmp_path):
    out = tmp_path / "s"
    robocosim.sweep("seed004_scara", cases=["sim1"], grid={"plant.fv": [0.0]}, stop_time=0.05, workers=0, out=out)
    with pytest.raises(ConfigurationError, match="holds another sweep"):
        robocosim.sweep("seed004_scara", cases=["sim1"], grid={"plant.fv": [0.0]}, stop_time=0.1, workers=0, out=out,
                        resume=True)


def test_a_local_cluster_that_loses_every_worker_fails_the_rest_instead_of_hanging(ramp_scenario, tmp_path,
                                                                                   monkeypatch):
    """The local cluster's workers gone mid-sweep and not coming back (here: scaled to 0):
    after WORKERLESS_GRACE the runs not done are `failed` rows saying so, and the sweep
    returns instead of waiting for ever."""
    import threading

    from cosim.study import parallel

    monkeypatch.setattr(parallel, "WORKERLESS_GRACE", 2.0)
    clusters = []
    original = parallel._client

    def keep_the_cluster(*args, **kwargs):
        client, cluster = original(*args, **kwargs)
        clusters.append(cluster)
        return client, cluster

    monkeypatch.setattr(parallel, "_client", keep_the_cluster)
    out = tmp_path / "s"

    def lose_the_workers() -> None:
        deadline = time.monotonic() + 120
        while _journal_rows(out) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        clusters[0].scale(0)

    killer = threading.Thread(target=lose_the_workers, daemon=True)
    killer.start()
    started = time.monotonic()
    table = robocosim.sweep(ramp_scenario, grid={"ramp.gain": list(np.linspace(0.5, 1.6, 24))},
                            assignments=["ramp.pause=0.025"], workers=2, out=out)
    killer.join(timeout=5)
    assert time.monotonic() - started < 300  # a hang guard (without it the sweep waits for workers forever), not a speed bound
    assert len(table) == 24
    lost = table[table["status"] == "failed"]
    assert len(lost) >= 1 and set(table["status"]) <= {"completed", "failed"}, table[["status", "error"]]
    assert all(error.startswith("no Dask worker left") for error in lost["error"])
    assert (table["status"] == "completed").sum() >= 2


def test_an_external_scheduler_without_workers_is_waited_for_with_a_warning(ramp_scenario, tmp_path,
                                                                          monkeypatch, caplog):
    """--scheduler with no worker yet (an adaptive deployment scaling up): the sweep warns
    once that its runs wait, fails nothing, and completes every run when a worker joins."""
    import logging
    import threading

    from dask.distributed import LocalCluster

    from cosim.study import parallel

    monkeypatch.setattr(parallel, "WORKERLESS_NOTICE", 0.5)
    cluster = LocalCluster(n_workers=0, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=40)
    try:
        def join_later() -> None:
            deadline = time.monotonic() + 60
            while not any("no Dask worker at" in r.getMessage() for r in caplog.records) \
                    and time.monotonic() < deadline:
                time.sleep(0.05)
            cluster.scale(1)

        joiner = threading.Thread(target=join_later, daemon=True)
        joiner.start()
        with caplog.at_level(logging.WARNING, logger="cosim.study.parallel"):
            table = robocosim.sweep(ramp_scenario, grid={"ramp.gain": [0.5, 1.0, 1.5]},
                                    scheduler=cluster.scheduler_address, out=tmp_path / "s")
        joiner.join(timeout=5)
    finally:
        cluster.close(timeout=10)
    notices = [r.getMessage() for r in caplog.records if "no Dask worker at" in r.getMessage()]
    assert len(notices) == 1 and cluster.scheduler_address in notices[0] and "wait" in notices[0]
    assert list(table["status"]) == ["completed"] * 3, table[["status", "error"]]
