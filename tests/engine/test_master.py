"""The master against closed-form and exactly discretised solutions, FMU against native,
and its behaviour when a run fails."""
from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.systems import SOURCE_INTO_MASSES
from scipy.linalg import expm

from cosim.engine.components import FmuCache
from cosim.engine.fmi2 import Fmi2CoSimulationComponent
from cosim.fmu.build import fmu_path
from cosim.io.system_file import system_from_dict
from cosim.study.runner import simulate
from cosim.study.scenario import load_scenario

MASS, DAMPING, STIFFNESS = 2.0, 1.2, 50.0


def linear_step_system(algorithm="gauss-seidel", step=1e-3, stop=2.0, force=3.0):
    return system_from_dict({
        "experiment": {"step": step, "stop_time": stop, "algorithm": algorithm},
        "components": {
            "src": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": force}},
            "plant": {"model": "mass_spring_damper_1",
                      "parameters": {"m": MASS, "c": DAMPING, "k": STIFFNESS}},
        },
        "connections": {"src.q_ref[1]": "plant.tau[1]"},
    })


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("backend", ["native", "fmu"])
def test_inputs_from_scattered_and_repeated_sources_reach_the_right_inputs(backend, algorithm, fmu_dir):
    """Free unit masses at rest driven by a source held at (1, 2, 3) from t = 0, wired out of
    order and with one output feeding two inputs: tau = (q_ref[3], q_ref[1], q_ref[1]) =
    (3, 1, 1), so q_i = tau_i t^2 / 2 (RK4 is exact on it). Under Jacobi the first step still
    sees the consistent initial exchange. The master must pick scattered sources from the
    row element by element (a slice serves only sources that are consecutive)."""
    system = system_from_dict({
        "experiment": {"step": 0.01, "stop_time": 0.5, "algorithm": algorithm},
        "components": {
            "ref": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": [1.0, 2.0, 3.0]}},
            "plant": {"model": "mass_spring_damper_3"},
        },
        "connections": {"ref.q_ref[3]": "plant.tau[1]", "ref.q_ref[1]": ["plant.tau[2]", "plant.tau[3]"]},
    })
    recording = simulate(system, backend=backend, fmu_dir=fmu_dir)
    assert recording.completed, recording.error
    t = recording.time
    q = recording.values[:, [recording.columns.index(f"plant.q[{i}]") for i in (1, 2, 3)]]
    np.testing.assert_allclose(q, np.outer(t**2 / 2, [3.0, 1.0, 1.0]), rtol=0, atol=1e-12)


@pytest.mark.parametrize("backend", ["native", "fmu"])
def test_open_loop_linear_plant_matches_closed_form(backend, fmu_dir):
    force = 3.0
    rec = simulate(linear_step_system(force=force), backend=backend, fmu_dir=fmu_dir)
    assert rec.completed
    t = rec.time
    wn = math.sqrt(STIFFNESS / MASS)
    zeta = DAMPING / (2 * math.sqrt(STIFFNESS * MASS))
    wd = wn * math.sqrt(1 - zeta**2)
    exact = force / STIFFNESS * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)))
    q = rec.values[:, rec.columns.index("plant.q[1]")]
    np.testing.assert_allclose(q, exact, atol=1e-9)
    assert rec.time[-1] == pytest.approx(2.0)


GAINS_P, GAINS_D = np.array([400.0, 100.0, 900.0]), np.array([20.0, 5.0, 30.0])
TARGET = np.array([0.5, -0.2, 1.0])


def closed_loop_system(algorithm, step=0.01, stop=1.0):
    return system_from_dict({
        "experiment": {"step": step, "stop_time": stop, "algorithm": algorithm},
        "components": {
            "ref": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": TARGET.tolist()}},
            "ctl": {"model": "scara_pid", "parameters": {"Kp": GAINS_P.tolist(), "Kd": GAINS_D.tolist(), "Ki": 0.0}},
            "plant": {"model": "mass_spring_damper_3",
                      "parameters": {"m": [1.0, 0.5, 2.0], "c": [0.3, 0.1, 0.0], "k": [10.0, 0.0, 40.0],
                                     "substeps": 50}},
        },
        "connections": {"ref.q_ref": "ctl.q_ref", "ref.qd_ref": "ctl.qd_ref", "ref.qdd_ref": "ctl.qdd_ref",
                        "plant.q": "ctl.q", "plant.qd": "ctl.qd", "ctl.tau": "plant.tau"},
    })


def exact_sampled_loop(step, n, delayed):
    """PD on each axis with the command held over each step: x+ = Phi x + Gamma u."""
    m, c, k = np.array([1.0, 0.5, 2.0]), np.array([0.3, 0.1, 0.0]), np.array([10.0, 0.0, 40.0])
    q = np.zeros((n + 1, 3))
    for axis in range(3):
        a = np.array([[0.0, 1.0], [-k[axis] / m[axis], -c[axis] / m[axis]]])
        b = np.array([0.0, 1.0 / m[axis]])
        big = expm(np.block([[a, b[:, None]], [np.zeros((1, 3))]]) * step)
        phi, gamma = big[:2, :2], big[:2, 2]
        x = np.zeros(2)
        # what a Jacobi controller saw one step earlier; at t0 the consistent initial exchange
        # gives it the values at t0 (as libcosim and ecos do)
        previous = x.copy()
        r_previous = TARGET[axis]
        for i in range(n + 1):
            q[i, axis] = x[0]
            if delayed:
                u = GAINS_P[axis] * (r_previous - previous[0]) - GAINS_D[axis] * previous[1]
                previous, r_previous = x.copy(), TARGET[axis]
            else:
                u = GAINS_P[axis] * (TARGET[axis] - x[0]) - GAINS_D[axis] * x[1]
            x = phi @ x + gamma * u
    return q


@pytest.mark.parametrize("backend", ["native", "fmu"])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_sampled_closed_loop_matches_exact_discretisation(backend, algorithm, fmu_dir):
    system = closed_loop_system(algorithm)
    rec = simulate(system, backend=backend, fmu_dir=fmu_dir)
    assert rec.completed
    q = rec.values[:, [rec.columns.index(f"plant.q[{i}]") for i in (1, 2, 3)]]
    expected = exact_sampled_loop(system.step, system.steps, delayed=algorithm == "jacobi")
    np.testing.assert_allclose(q, expected, atol=1e-9)


def test_fmu_backend_reproduces_native(fmu_dir):
    scenario = load_scenario("seed004_scara")
    data = scenario.cases["sim2"].data
    data["experiment"]["stop_time"] = 2.0
    system = system_from_dict(data)
    native = simulate(system, backend="native")
    fmu = simulate(system, backend="fmu", fmu_dir=fmu_dir)
    assert native.columns == fmu.columns
    np.testing.assert_allclose(fmu.values, native.values, rtol=0, atol=1e-9)


def test_repeated_runs_in_one_process(fmu_dir):
    """pythonfmu 0.7 crashes on the second instance of an FMU in a process unless the
    generated script compensates (see cosim.fmu.build.SCRIPT); many runs must work."""
    system = linear_step_system(stop=0.01)
    for _ in range(20):
        assert simulate(system, backend="fmu", fmu_dir=fmu_dir).completed


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the overflow is the point
@pytest.mark.parametrize("backend", ["native", "fmu"])
def test_divergence_stops_naming_variable_and_time_and_keeps_what_was_recorded(backend, fmu_dir):
    system = system_from_dict({
        "experiment": {"step": 0.01, "stop_time": 10.0},
        "components": {
            "ref": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": 1.0}},
            "ctl": {"model": "scara_pid", "parameters": {"Kp": 1e8, "Kd": 0.0, "Ki": 0.0}},
            "plant": {"model": "mass_spring_damper_3"},
        },
        "connections": {"ref.q_ref": "ctl.q_ref", "plant.q": "ctl.q", "plant.qd": "ctl.qd", "ctl.tau": "plant.tau"},
    })
    rec = simulate(system, backend=backend, fmu_dir=fmu_dir)
    assert not rec.completed
    assert "non-finite value" in rec.error and "at t = " in rec.error
    assert any(name in rec.error for name in rec.columns)
    assert 10 < len(rec.time) < system.steps
    assert np.isfinite(rec.values).all()
    stopped = float(rec.error.rsplit("at t = ", 1)[1].split()[0])
    assert stopped == pytest.approx(rec.time[-1] + system.step)


def test_large_finite_values_are_not_taken_for_a_divergence():
    """The per-step check (the row's dot product with itself, then a look at each value
    only if that overflows) lets values whose squares overflow pass, and still stops a run
    whose plant then leaves the range of floats."""
    for level, completes in ((1e200, True), (1e300, True), (1.7e308, False)):
        system = linear_step_system(stop=0.05, force=level)
        rec = simulate(system, backend="native")
        assert rec.completed is completes, rec.error
        if completes:
            assert np.isfinite(rec.values).all() and rec.values.max() == level
        else:
            assert "non-finite value (nan) in plant." in rec.error and 1 <= len(rec.time) < system.steps


def test_model_error_inside_an_fmu_is_reported_and_every_instance_closed(fmu_dir, monkeypatch):
    closed = []
    original = Fmi2CoSimulationComponent.close
    monkeypatch.setattr(Fmi2CoSimulationComponent, "close", lambda self: (closed.append(self.name), original(self)))
    system = system_from_dict({
        "experiment": {"step": 0.01, "stop_time": 1.0},
        "components": {
            "src": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": 1.0}},
            "plant": {"model": "mass_spring_damper_1",
                      "parameters": {"k": 1e12, "integrator": "trapezoidal"}},
        },
        "connections": {"src.q_ref[1]": "plant.tau[1]"},
    })
    rec = simulate(system, backend="fmu", fmu_dir=fmu_dir)
    assert not rec.completed
    assert rec.error.startswith("plant: fmi2DoStep failed at t = 0 s: trapezoidal step")
    assert "did not converge" in rec.error
    assert sorted(closed) == ["plant", "src"]
    assert len(rec.time) == 1  # the initial point was recorded


def test_fmu_state_round_trip(fmu_dir):
    """fmi2Get/SetFMUstate restores the PID's integrator: the same steps give the same outputs."""
    system = closed_loop_system("gauss-seidel")
    variables = system.variables("ctl")

    cache = FmuCache()
    ctl = Fmi2CoSimulationComponent("ctl", variables, fmu_path("scara_pid", fmu_dir), {"Ki[1]": 5.0}, cache)
    ctl.connect_inputs(["q_ref[1]", "q[1]"])
    try:
        ctl.start(0.0, 1.0)
        ctl.set_inputs(np.array([1.0, 0.0]))
        for k in range(5):
            ctl.do_step(k * 0.01, 0.01)
        state = ctl.get_state()
        before = ctl.get_outputs().copy()
        for k in range(5, 10):
            ctl.do_step(k * 0.01, 0.01)
        after_first = ctl.get_outputs().copy()
        ctl.set_state(state)
        np.testing.assert_array_equal(ctl.get_outputs(), before)
        for k in range(5, 10):
            ctl.do_step(k * 0.01, 0.01)
        np.testing.assert_array_equal(ctl.get_outputs(), after_first)
        assert after_first[0] > before[0]  # the integral kept growing: the state is real
        ctl.free_state(state)
    finally:
        ctl.close()
        cache.cleanup()


def test_failing_fmus_leave_the_process_healthy(fmu_dir):
    """pythonfmu 0.7 double-releases its objects after a Python exception; the adapter never
    lets one escape. Many failing runs, then a full garbage collection, must not crash."""
    import gc

    system = system_from_dict({
        "experiment": {"step": 0.01, "stop_time": 1.0},
        "components": {
            "src": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": 1.0}},
            "plant": {"model": "mass_spring_damper_1", "parameters": {"k": 1e12, "integrator": "trapezoidal"}},
        },
        "connections": {"src.q_ref[1]": "plant.tau[1]"},
    })
    for _ in range(30):
        assert "did not converge" in simulate(system, backend="fmu", fmu_dir=fmu_dir).error
    gc.collect()


def test_bad_parameter_reaching_an_fmu_is_reported(fmu_dir):
    """Parameters that bypass the up-front validation (an FMU user's mistake) fail cleanly."""
    from cosim.engine.system import ComponentSpec, component_variables

    cache = FmuCache()
    variables = component_variables(ComponentSpec("plant", model="scara"))
    plant = Fmi2CoSimulationComponent("plant", variables, fmu_path("scara", fmu_dir), {"m1": -1.0}, cache)
    try:
        plant.start(0.0, 1.0)
        assert np.isnan(plant.get_outputs()).all()
        assert plant.diagnostic() == "scara.m1 = -1 is below its minimum 0"
        with pytest.raises(Exception, match="fmi2DoStep failed at t = 0 s: .*below its minimum"):
            plant.do_step(0.0, 0.01)
    finally:
        plant.close()
        cache.cleanup()


@pytest.mark.parametrize("backend", ["native", "fmu"])
@pytest.mark.parametrize("scenario, case", [("seed001_continuum", "bsc"), ("seed001_continuum", "fbsc"),
                                            ("seed001_continuum", "rbsc"), ("seed000_continuum", "st")])
def test_jacobi_reads_the_continuum_controllers_at_their_start_values_and_starts_consistent(
        scenario, case, backend, fmu_dir):
    """Jacobi's first exchange at t0 reads every controller before it has set its inputs. The
    continuum controllers refuse a reference outside the robot's working range, so their
    positions start at the robot's default initial position (`joint_ports`). The run then
    completes and its start is consistent: the t0 row is Gauss-Seidel's (which sets the
    controller's inputs before reading it), the plant held the same command over the first
    step, and the controller's next command is Jacobi's, one step behind."""
    data = load_scenario(scenario).cases[case].data
    data["experiment"]["stop_time"] = 0.02
    runs = {}
    for algorithm in ("gauss-seidel", "jacobi"):
        data["experiment"]["algorithm"] = algorithm
        runs[algorithm] = simulate(system_from_dict(data), backend=backend, fmu_dir=fmu_dir)
        assert runs[algorithm].completed, runs[algorithm].error
    jacobi, gauss_seidel = runs["jacobi"], runs["gauss-seidel"]
    assert jacobi.columns == gauss_seidel.columns
    np.testing.assert_array_equal(jacobi.values[0], gauss_seidel.values[0])
    plant = [j for j, c in enumerate(jacobi.columns) if c.startswith("plant.")]
    command = [j for j, c in enumerate(jacobi.columns) if c.startswith("ctl.F[")]
    np.testing.assert_array_equal(jacobi.values[1, plant], gauss_seidel.values[1, plant])
    assert np.abs(jacobi.values[1, command] - gauss_seidel.values[1, command]).max() > 1e-9


@pytest.mark.parametrize("backend", ["native", "fmu"])
def test_a_controller_failing_on_its_start_values_in_jacobi_says_so(backend, fmu_dir):
    """The start values are the plant class's defaults, fixed in the FMU. A run that narrows a
    continuum controller's working range to exclude them fails in Jacobi's first exchange (as
    libcosim's would), and the one-line error says that it failed in that exchange, which
    reads every component at its inputs' start values; Gauss-Seidel, which sets a
    controller's inputs before reading it, runs the same case."""
    data = load_scenario("seed001_continuum").cases["bsc"].data
    data["experiment"]["stop_time"] = 0.02
    data["components"]["ctl"]["parameters"] = {"s_min": [0.26, 0.16, 0.14]}
    data["components"]["plant"]["parameters"]["q0"] = [0.3, 0.22, 0.19, 0.0, 0.0, 0.0]
    data["components"]["ref"]["parameters"].update(q0=[0.3, 0.22, 0.19, 0.0, 0.0, 0.0],
                                                   q1=[0.31, 0.25, 0.22, 0.3, 0.3, 0.3])
    data["experiment"]["algorithm"] = "jacobi"
    jacobi = simulate(system_from_dict(data), backend=backend, fmu_dir=fmu_dir)
    assert jacobi.status == "failed" and len(jacobi.time) == 0
    assert jacobi.error.startswith("ctl at t = 0 s: ")
    assert "q_ref[1] = s1 = 0.25 m is outside the working range [0.26, 0.34] m" in jacobi.error
    assert jacobi.error.endswith("(in Jacobi's first exchange at t0, which reads every component at its inputs' "
                                 "start values, before it sets them; see docs/ssp.md)")
    assert "\n" not in jacobi.error
    data["experiment"]["algorithm"] = "gauss-seidel"
    assert simulate(system_from_dict(data), backend=backend, fmu_dir=fmu_dir).completed


def test_a_transformed_connection_beside_a_plain_one_drives_free_masses_as_written():
    """master-transform-all, master-transform-order. Unit masses at rest, forces held from
    t = 0: tau1 = 2 * 1 + 0.5 = 2.5 and tau2 = 2, so q_i = tau_i t^2 / 2 (RK4 is exact on it)."""
    recording = simulate(system_from_dict(SOURCE_INTO_MASSES), backend="native")
    assert recording.completed, recording.error
    t = recording.time
    q = recording.values[:, [recording.columns.index(f"plant.q[{i}]") for i in (1, 2, 3)]]
    np.testing.assert_allclose(q[:, 0], 2.5 * t**2 / 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q[:, 1], 2.0 * t**2 / 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q[:, 2], 0.0, atol=0)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_an_infinite_output_stops_the_run_at_once_naming_it():
    """master-nonfinite-nan-only. A PID with Kp = 1e308 commands 1e308 * 10 = inf at t = 0:
    the run stops there, naming ctl.tau[1] and the value, before anything is recorded."""
    system = system_from_dict({
        "experiment": {"step": 0.01, "stop_time": 0.1},
        "components": {
            "ref": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": [10.0, 0.0, 0.0]}},
            "ctl": {"model": "scara_pid", "parameters": {"Kp": 1e308}},
            "plant": {"model": "scara"},
        },
        "connections": {"ref.q_ref": "ctl.q_ref", "ref.qd_ref": "ctl.qd_ref", "plant.q": "ctl.q",
                        "plant.qd": "ctl.qd", "ctl.tau": "plant.tau"},
    })
    recording = simulate(system, backend="native")
    assert recording.status == "failed"
    assert recording.error == "non-finite value (inf) in ctl.tau[1] at t = 0 s"
    assert len(recording.time) == 0
