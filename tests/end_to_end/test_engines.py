"""One exported SSP, five engines: libcosim, ecos (library and command line), fmpy and our master.

The SSPs are what ``robocosim export-ssp`` writes for seed 004's simulations 1 (computed
torque) and 3 (adaptive fuzzy compensator: internal state), run unchanged. Engines with the
same algorithm as our Jacobi (libcosim, ecos: docs/ssp.md, "What each engine does") must
agree to 1e-9; fmpy's simpler start is reproduced exactly and its difference bounded; our
Gauss-Seidel differs from Jacobi by one step of delay, O(h). Each engine is skipped where it
cannot run.
"""
from __future__ import annotations

import numpy as np
import pytest
from helpers import engines
from helpers.engines import available, fmpy_sets_strings, jacobi_from_zero_inputs, run_robocosim
from helpers.third_party_fmus import build_third_party_fmus, write_pendulum_ssp

from cosim.study.export import export_scenario_ssp

STEP = 1e-3
STEPS = 500  # 0.5 s
Q = [f"plant.q[{i}]" for i in (1, 2, 3)]
SAME_ALGORITHM = 1e-9  # rad / m


def need(engine: str) -> None:
    reason = available(engine)
    if reason:
        pytest.skip(reason)


@pytest.fixture(scope="module")
def exported(fmu_dir, tmp_path_factory):
    """case -> (the .ssp export-ssp writes, our Jacobi on it with a consistent start)."""
    directory = tmp_path_factory.mktemp("exported")
    result = {}
    for case in ("sim1", "sim3"):
        path = export_scenario_ssp("seed004_scara", case, [], directory / f"{case}.ssp", fmu_dir=fmu_dir,
                                   stop_time=STEPS * STEP)
        with pytest.MonkeyPatch.context() as patch:
            result[case] = (path, run_robocosim(path, STEP, STEPS, Q))
    return result


def max_difference(a: np.ndarray, b: np.ndarray) -> float:
    assert a.shape == b.shape
    return float(np.abs(a - b).max())


@pytest.mark.parametrize("case", ["sim1", "sim3"])
def test_libcosim_runs_the_exported_ssp_as_our_jacobi(case, exported):
    need("libcosim")
    path, ours = exported[case]
    theirs = engines.run_libcosim(path, STEP, STEPS, Q)  # the step from the SSP's osp annotation
    np.testing.assert_allclose(theirs.time, ours.time, rtol=0, atol=1e-12)
    assert max_difference(theirs.values, ours.values) <= SAME_ALGORITHM


@pytest.mark.parametrize("case", ["sim1", "sim3"])
def test_ecos_runs_the_exported_ssp_as_our_jacobi(case, exported):
    need("ecos")
    path, ours = exported[case]
    theirs = engines.run_ecos(path, STEP, STEPS, Q)
    assert max_difference(theirs.values, ours.values) <= SAME_ALGORITHM


def test_ecos_command_line_runs_the_exported_ssp(exported):
    """The ecos tool (C++ host, libpython preloaded) on the archive; its CSV has six decimals."""
    need("ecos-cli")
    path, ours = exported["sim1"]
    theirs = engines.run_ecos_cli(path, STEP, STEPS, Q)
    rows = len(theirs.time)  # ecos 0.7 writes t_0 .. t_{n-1}
    assert rows >= STEPS
    np.testing.assert_allclose(theirs.time, ours.time[:rows], rtol=0, atol=1e-9)
    assert max_difference(theirs.values, ours.values[:rows]) <= 0.5e-6 + 1e-12


@pytest.mark.parametrize("case", ["sim1", "sim3"])
def test_fmpy_runs_the_ssp_as_jacobi_from_zero_inputs(case, exported, monkeypatch):
    """fmpy's simulate_ssp starts every connected input at 0.0 and reads no initial outputs;
    our Jacobi started the same way reproduces it to 1e-9, and the two starts differ by a
    bounded amount (the plant's first step runs with zero torque)."""
    need("fmpy")
    path, consistent = exported[case]
    fmpy_sets_strings(monkeypatch)  # fmpy 0.3 cannot set the reference's String `profile`
    theirs = engines.run_fmpy(path, STEP, STEPS, Q, strings=True)
    jacobi_from_zero_inputs(monkeypatch)
    ours = run_robocosim(path, STEP, STEPS, Q)
    np.testing.assert_allclose(theirs.time, ours.time[1:], rtol=0, atol=1e-12)
    assert max_difference(theirs.values, ours.values[1:]) <= SAME_ALGORITHM
    start = max_difference(theirs.values, consistent.values[1:])
    assert 1e-6 < start < 1e-3  # rad / m: measured 3.2e-4 (sim1); docs/ssp.md explains it


def test_fmpy_cannot_set_string_bindings_on_its_own(exported, tmp_path, monkeypatch):
    """fmpy 0.3's simulate_ssp ignores the SSD's bindings (only its parameter_set argument is
    applied) and has no String case: without the test's patch the reference's `profile` fails."""
    need("fmpy")
    from fmpy.ssp.simulation import simulate_ssp

    path, _ = exported["sim1"]
    parameters, dropped = engines.fmpy_parameter_set(path)
    assert dropped == ["ref.profile[1]", "ref.profile[2]", "ref.profile[3]"]
    with_strings, _ = engines.fmpy_parameter_set(path, strings=True)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))  # fmpy leaves its unpacked FMUs when it fails
    with pytest.raises(Exception, match="Unsupported type: String"):
        simulate_ssp(str(path), stop_time=0.01, step_size=STEP, parameter_set=with_strings)


def test_gauss_seidel_differs_from_jacobi_by_one_step_of_delay(exported, fmu_dir, tmp_path):
    """Jacobi delays the controller's command by one step, so the two differ by O(h)."""
    differences = {}
    for step in (1e-3, 2e-3):
        path = export_scenario_ssp("seed004_scara", "sim1", [], tmp_path / f"h{step}.ssp", fmu_dir=fmu_dir,
                                   stop_time=0.5, step=step)
        steps = round(0.5 / step)
        with pytest.MonkeyPatch.context() as patch:
            jacobi = run_robocosim(path, step, steps, Q)
        gauss_seidel = run_robocosim(path, step, steps, Q, algorithm="gauss-seidel")
        differences[step] = max_difference(gauss_seidel.values, jacobi.values)
    assert 0 < differences[1e-3] < 1e-5
    assert 1.6 < differences[2e-3] / differences[1e-3] < 2.4  # first order in h



CONTINUUM_Q = [f"plant.q[{i}]" for i in range(1, 7)]
CONTINUUM_STEPS = 200  # 0.2 s


@pytest.fixture(scope="module")
def continuum_exported(fmu_dir, tmp_path_factory):
    """Seed 001's BSC as export-ssp writes it, and our Jacobi on it."""
    path = export_scenario_ssp("seed001_continuum", "bsc", [], tmp_path_factory.mktemp("continuum") / "bsc.ssp",
                               fmu_dir=fmu_dir, stop_time=CONTINUUM_STEPS * STEP)
    return path, run_robocosim(path, STEP, CONTINUUM_STEPS, CONTINUUM_Q)


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_a_continuum_ssp_runs_in_other_engines_as_our_jacobi(engine, continuum_exported):
    """libcosim and ecos read the controller at its start values in their first exchange; the
    continuum controllers refuse positions outside the robot's working range, so those start at
    the robot's default position. Before, libcosim stopped at t0 and ecos recorded NaN."""
    need(engine)
    path, ours = continuum_exported
    theirs = engines.RUNNERS[engine](path, STEP, CONTINUUM_STEPS, CONTINUUM_Q)
    assert np.isfinite(theirs.values).all()
    assert max_difference(theirs.values, ours.values) <= SAME_ALGORITHM
    assert np.ptp(ours["plant.q[1]"]) > 1e-3  # the robot moved: the comparison means something


@pytest.fixture(scope="module")
def pendulum_ssp(tmp_path_factory):
    directory = tmp_path_factory.mktemp("pendulum")
    fmus = build_third_party_fmus(directory)
    return write_pendulum_ssp(directory / "pendulum.ssp", fmus, step=0.01, stop_time=1.0,
                              plant={"theta0": 0.6}, controller={"Kp": 20.0, "Kd": 4.0, "theta_ref": 0.2})


def test_third_party_ssp_in_libcosim_and_ecos(pendulum_ssp):
    """The hand-written SSP of two plain-pythonfmu FMUs: libcosim and ecos step it as our Jacobi.
    ecos records an output after its inputs were set anew, so its `pd.tau` at t_k is the
    command for t_k, not the one the pendulum held over the step before (docs/ssp.md)."""
    need("libcosim")
    need("ecos")
    signals = ["pendulum.theta", "pendulum.omega", "pd.tau"]
    with pytest.MonkeyPatch.context() as patch:
        ours = run_robocosim(pendulum_ssp, 0.01, 100, signals)
    libcosim = engines.run_libcosim(pendulum_ssp, 0.01, 100, signals)
    ecos = engines.run_ecos(pendulum_ssp, 0.01, 100, signals, parameter_set="case")
    assert max_difference(libcosim.values, ours.values) <= SAME_ALGORITHM
    assert max_difference(ecos.values[:, :2], ours.values[:, :2]) <= SAME_ALGORITHM
    theta, omega = ours.values[:, 0], ours.values[:, 1]
    np.testing.assert_allclose(ecos["pd.tau"], 20.0 * (0.2 - theta) - 4.0 * omega, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours["pd.tau"][1:], 20.0 * (0.2 - theta[:-1]) - 4.0 * omega[:-1], rtol=0, atol=1e-12)
