"""Reliability as a user meets it: every bad input one line before anything runs, interrupts
that save what was done, results that are never half-written or mixed, a full disk that
keeps the previous result, and saved results that are checked when read."""
from __future__ import annotations

import importlib.util
import json
import os
import re
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import robocosim
from cosim.core.errors import ResultError, RunInterrupted

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("bad_inputs", ROOT / "tools" / "bad_inputs.py")
bad_inputs = importlib.util.module_from_spec(_spec)
sys.modules["bad_inputs"] = bad_inputs
_spec.loader.exec_module(bad_inputs)

CATALOGUE = {item.id: item for item in bad_inputs.catalogue()}

# a few seconds of simulation on either backend: long enough to interrupt, short for CI
LONG = bad_inputs.BASE.replace("step = 0.01\nstop_time = 0.5", "step = 0.001\nstop_time = 300.0")


@pytest.fixture(scope="module")
def harness_fmus(tmp_path_factory, fmu_dir):
    os.environ.setdefault("ROBOCOSIM_FMU_DIR", str(fmu_dir))
    yield fmu_dir


@pytest.mark.parametrize("item_id", sorted(CATALOGUE))
def test_bad_input_is_one_line_before_anything_runs(item_id, harness_fmus, monkeypatch):
    """tools/bad_inputs.py's catalogue: exit 2, one `robocosim: error:` line per problem, no
    traceback, no simulation started, nothing written to --out."""
    monkeypatch.setenv("ROBOCOSIM_FMU_DIR", str(harness_fmus))
    outcome = bad_inputs.try_one(CATALOGUE[item_id], None, timeout=60)
    assert outcome.ok, f"{outcome.problems}: {outcome.stderr}"


def test_the_catalogue_covers_every_category_of_the_issue():
    categories = {item.category for item in CATALOGUE.values()}
    assert len(CATALOGUE) >= 106 and len(categories) >= 10


# -- helpers for runs in a child process ---------------------------------------------------------

def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", *args]


def child_env(tmp: Path, fmu_dir: Path) -> dict[str, str]:
    scratch = tmp / "scratch"
    scratch.mkdir(exist_ok=True)
    return dict(os.environ, ROBOCOSIM_FMU_DIR=str(fmu_dir), TMPDIR=str(scratch), PYTHONFAULTHANDLER="1")


def wait_for(proc: subprocess.Popen, text: str, timeout: float = 60.0) -> str:
    """Read the child's stderr until ``text`` appears; return what was read."""
    seen = ""
    deadline = time.monotonic() + timeout
    while text not in seen:
        assert time.monotonic() < deadline, f"no {text!r} in {seen!r}"
        line = proc.stderr.readline()
        assert line or proc.poll() is None, f"child ended ({proc.poll()}) before {text!r}: {seen}"
        seen += line
    return seen


# -- interrupts ------------------------------------------------------------------------------------

@pytest.mark.parametrize("backend", ["native", "fmu"])
@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_saves_what_was_done(tmp_path, fmu_dir, backend, signum, status):
    """SIGINT/SIGTERM during the second case: stop at once, the first case saved as
    completed, the recorded part of the second as interrupted, no temporary folder left,
    exit 128 + signal, and never an FMU failure."""
    scenario = tmp_path / "long.toml"
    scenario.write_text(LONG.replace('title = "case a"', 'title = "case a"\nexperiment.stop_time = 0.2'))
    out = tmp_path / "out"
    env = child_env(tmp_path, fmu_dir)
    proc = subprocess.Popen(cli("run", str(scenario), "--out", str(out), "--backend", backend), env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(proc, "running long / b")
        time.sleep(1.0)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)  # a hang guard, not a bound on promptness
    finally:
        proc.kill()
    assert proc.returncode == status, err
    # promptly, not at the end of case b (300 s of simulated time, minutes away): told by where
    # in simulated time it stopped; how promptly in wall time is measured, not asserted
    # (benchmarks/interrupt_latency.py: wall-clock bounds here failed on a loaded machine)
    assert "interrupted at t = " in err and "in case b" in err, err
    stopped_at = float(re.search(r"interrupted at t = ([0-9.e+-]+)", err).group(1))
    assert stopped_at < 150.0, err
    assert "Traceback" not in err and "failed" not in err.lower() and "fatal" not in err.lower(), err
    saved = robocosim.load_result(out)
    assert saved["a"].status == "completed" and saved["b"].status == "interrupted"
    assert saved.status == "interrupted"
    recorded = saved["b"].metadata["recorded_until"]
    assert 0.0 < recorded < 300.0 and len(saved["b"].timeseries) > 10
    assert list(Path(env["TMPDIR"]).iterdir()) == []  # the FMU extraction folders are gone
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out.partial")] == []


def test_interrupt_in_the_api_is_a_keyboard_interrupt(tmp_path, fmu_dir):
    """A script's Ctrl-C handler sees a KeyboardInterrupt that carries the partial result."""
    from cosim.engine import interrupts

    scenario = tmp_path / "long.toml"
    scenario.write_text(LONG)
    seen = []

    def interrupt_soon(name, case):
        seen.append(name)
        signal.setitimer(signal.ITIMER_REAL, 0.5)

    previous = signal.signal(signal.SIGALRM, lambda *_: os.kill(os.getpid(), signal.SIGINT))
    try:
        with pytest.raises(KeyboardInterrupt) as caught:
            robocosim.run(scenario, cases=["a"], backend="native", out=tmp_path / "out", on_case=interrupt_soon)
    finally:
        signal.signal(signal.SIGALRM, previous)
        interrupts.clear()
    error = caught.value
    assert isinstance(error, RunInterrupted) and error.exit_status == 130
    assert error.result["a"].status == "interrupted"
    assert robocosim.load_result(tmp_path / "out")["a"].status == "interrupted"


# -- concurrent writers, atomic replacement ------------------------------------------------------

def test_a_second_run_into_the_same_out_fails_at_start(tmp_path, fmu_dir):
    scenario = tmp_path / "long.toml"
    scenario.write_text(LONG)
    out = tmp_path / "out"
    env = child_env(tmp_path, fmu_dir)
    first = subprocess.Popen(cli("run", str(scenario), "--out", str(out), "--backend", "native", "--case", "a"),
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(first, "running long / a")
        second = subprocess.run(cli("run", str(scenario), "--out", str(out), "--backend", "native"),
                                env=env, capture_output=True, text=True, timeout=120)
        # it failed at its start, not after waiting for the first (no wall-clock bound: under
        # load a CLI start alone can take seconds)
        assert first.poll() is None, "the first run ended before the second gave up"
        assert second.returncode == 2, second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and "being written by another robocosim run" in lines[0]
        assert f"pid {first.pid}" in lines[0]
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=30)
    finally:
        first.kill()
    assert robocosim.load_result(out)["a"].status == "interrupted"  # the first run's, unmixed


def test_a_new_result_replaces_the_old_whole(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(bad_inputs.BASE)
    out = tmp_path / "out"
    first = robocosim.run(scenario, backend="native", out=out)
    assert set(p.name for p in out.iterdir()) >= {"a", "b", "resultset.json"}
    second = robocosim.run(scenario, cases=["a"], assignments=["ctl.Kp=300"], backend="native", out=out)
    loaded = robocosim.load_result(out)
    assert loaded == second and loaded != first
    assert not (out / "b").exists()  # nothing of the first result is left beside the second
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out.") and "partial" in p.name] == []


def test_out_that_holds_other_files_is_refused(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(bad_inputs.BASE)
    precious = tmp_path / "mine"
    precious.mkdir()
    (precious / "thesis.tex").write_text("do not delete")
    with pytest.raises(ResultError, match="not a robocosim result; refusing to replace it"):
        robocosim.run(scenario, backend="native", out=precious)
    assert (precious / "thesis.tex").read_text() == "do not delete"


def test_a_full_disk_keeps_the_previous_result(tmp_path, fmu_dir):
    """A write that fails (here: a file-size limit, as a full disk would) is one line, exit 1,
    and the result that was there before is untouched."""
    scenario = tmp_path / "s.toml"
    scenario.write_text(bad_inputs.BASE)
    out = tmp_path / "out"
    before = robocosim.run(scenario, backend="native", out=out)

    def small_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # write() then fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    bigger = bad_inputs.BASE.replace("stop_time = 0.5", "stop_time = 5.0")
    scenario.write_text(bigger)
    ran = subprocess.run(cli("run", str(scenario), "--out", str(out), "--backend", "native", "--quiet"),
                         env=child_env(tmp_path, fmu_dir), capture_output=True, text=True, timeout=120,
                         preexec_fn=small_files)
    assert ran.returncode == 1, ran.stderr
    errors = [line for line in ran.stderr.splitlines() if line.startswith("robocosim: error:")]
    assert len(errors) == 1 and "cannot save the results" in errors[0] and "unchanged" in errors[0], ran.stderr
    assert "Traceback" not in ran.stderr
    assert robocosim.load_result(out) == before
    assert [p.name for p in tmp_path.iterdir() if "partial" in p.name] == []


# -- what load_result checks ---------------------------------------------------------------------

@pytest.fixture()
def saved(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(bad_inputs.BASE)
    out = tmp_path / "out"
    robocosim.run(scenario, backend="native", out=out)
    return out


@pytest.mark.parametrize("damage, message", [
    (lambda d: (d / "a" / "timeseries.csv").write_text("time,x\n0,1\n"), "time series rows differ"),
    (lambda d: (d / "a" / "metrics.csv").unlink(), "metrics.csv missing"),
    (lambda d: (d / "b" / "timeseries.parquet").write_bytes(b"PAR1 not really"), "corrupt"),
    (lambda d: _edit_json(d / "a" / "result.json", status="running"), "unknown status"),
    (lambda d: _edit_json(d / "a" / "result.json", status="failed"), "case statuses"),
    (lambda d: _edit_json(d / "resultset.json", status="failed"), "resultset.json says 'failed'"),
    (lambda d: _edit_json(d / "resultset.json", cases=["a", "../a"]), "must list case names"),
    (lambda d: _edit_json(d / "a" / "result.json", rows=3), "result.json 3"),
])
def test_load_result_says_what_is_wrong(saved, damage, message):
    damage(saved)
    with pytest.raises(ResultError, match=message) as caught:
        robocosim.load_result(saved)
    assert "\n" not in str(caught.value)


def _edit_json(path: Path, **changes: object) -> None:
    data = json.loads(path.read_text())
    data.update(changes)
    path.write_text(json.dumps(data))
