"""Checks added where a mutation pass (tools/mutate.py) found the suite blind.

Each test names the mutation(s) of ``tools/mutations.toml`` that survived without it, and
checks against an independent truth -- a closed form, a hand-computed value, the FMI or SSP
standard's meaning of an attribute, an equivalence with a simpler law -- never against a
previous output of ours.
"""
from __future__ import annotations

import math
import re
import signal
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fmpy import read_model_description

from cosim.analysis.claims import Claim, ClaimSide, evaluate_claims
from cosim.analysis.metrics import TrackedSignal, signal_metrics
from cosim.core.catalog import get_model
from cosim.core.errors import ConfigurationError, ResultError, SimulationError
from cosim.engine import interrupts
from cosim.engine.components import FmuCache
from cosim.engine.fmi3 import Fmi3ModelExchangeComponent
from cosim.engine.fmu_info import read_fmu
from cosim.engine.ordering import Feedthrough, fmu_feedthrough, schedule
from cosim.engine.settings import SolverSettings
from cosim.fmu.build import build_fmus, ensure_fmus, fmu_is_current, fmu_path, fmu_state, verify_fmu
from cosim.io.results import Result, ResultSet, load_result
from cosim.io.ssp import read_ssp, write_ssp
from cosim.io.system_file import system_from_dict
from cosim.study.runner import run_scenario, simulate
from cosim.study.scenario import load_scenario, scenario_from_dict

# -- metrics ----------------------------------------------------------------------------------

def test_itae_weights_the_error_by_the_time_since_the_start():
    """metrics-itae-absolute-time. A constant error 1 over [t0, t0 + T] has
    ITAE = int_0^T tau dtau = T^2 / 2 whatever t0 (the trapezoidal rule is exact on the ramp)."""
    for t0 in (0.0, 2.0, 100.0):
        t = t0 + np.linspace(0.0, 3.0, 31)
        m = signal_metrics(TrackedSignal("y", "", t, np.zeros_like(t), np.ones_like(t)))
        assert m["itae"] == pytest.approx(4.5, rel=1e-12), t0


def test_control_effort_is_the_zero_order_hold_integral():
    """metrics-effort-right-value. u = t on a grid of h = 0.1 over [0, 1], each sample held for
    one step: h sum_{k=0}^{9} (k h)^2 = h^3 * 285 = 0.285 (the last sample is held past the end
    of the run, so it is not counted)."""
    t = np.linspace(0.0, 1.0, 11)
    m = signal_metrics(TrackedSignal("y", "", t, np.zeros_like(t), np.zeros_like(t), control=t.copy()))
    assert m["control_effort"] == pytest.approx(0.285, rel=1e-12)


def test_iae_integrates_the_magnitude_of_a_sign_changing_error():
    """metrics-iae-signed. e = sin t over one period: int |sin t| dt = 4 (the signed integral is 0)."""
    t = np.linspace(0.0, 2.0 * math.pi, 20001)
    m = signal_metrics(TrackedSignal("y", "", t, np.zeros_like(t), np.sin(t)))
    assert m["iae"] == pytest.approx(4.0, abs=1e-6)
    assert m["mean_error"] == pytest.approx(0.0, abs=1e-9)


def test_settling_time_of_a_delayed_first_order_step_counts_from_the_jump():
    """metrics-step-start. Reference 0 -> 1 at t = 1 s (sampled every 0.1 s), response
    1 - exp(-(t - 1)): it enters the 2 % band for good ln(50) s after the jump (crossing
    interpolated between samples: error ~1e-3 s here, far below one sample)."""
    t = np.round(np.arange(0.0, 10.0001, 0.1), 12)
    r = np.where(t >= 1.0, 1.0, 0.0)
    y = np.where(t >= 1.0, 1.0 - np.exp(-(t - 1.0)), 0.0)
    m = signal_metrics(TrackedSignal("y", "", t, y, r))
    assert m["settling_time_s"] == pytest.approx(math.log(50.0), abs=2e-3)


# -- integrators -----------------------------------------------------------------------------

def test_a_trapezoidal_step_from_rest_converges_to_the_exact_implicit_trapezoid():
    """trapezoidal-tolerance-absolute. For x' = A x + B u from x = 0 the implicit trapezoid is
    x+ = (I - hA/2)^-1 h B u. At rest the iteration's tolerance is the absolute 1e-12 of
    ``TRAPEZOIDAL_TOLERANCE * (1 + max|x|)``; a purely relative one (zero at rest) leaves a few
    per cent of such steps alternating between two floating-point neighbours until "did not
    converge". 1000 random damped oscillators, each step must converge to the closed form."""
    from plant_models.integrators import trapezoidal_step

    rng = np.random.default_rng(2024)
    for _ in range(1000):
        k, c, u, h = rng.uniform(1, 1000), rng.uniform(0, 20), rng.uniform(-10, 10), rng.uniform(1e-4, 1e-2)
        x = trapezoidal_step(lambda t, x: [x[1], -k * x[0] - c * x[1] + u], 0.0, [0.0, 0.0], h)
        a = np.array([[0.0, 1.0], [-k, -c]])
        exact = np.linalg.solve(np.eye(2) - 0.5 * h * a, np.array([0.0, h * u]))
        np.testing.assert_allclose(x, exact, rtol=0, atol=1e-11)


# -- claims -------------------------------------------------------------------------------------

def _set(**cases: list[float]) -> ResultSet:
    """A result set whose cases have the given max_abs_error per joint (and nothing else)."""
    results = {}
    for name, values in cases.items():
        metrics = pd.DataFrame({"unit": ["deg"] * len(values), "max_abs_error": values},
                               index=pd.Index([f"joint {i + 1}" for i in range(len(values))], name="signal"))
        results[name] = Result(timeseries=pd.DataFrame(), metrics=metrics, metadata={"status": "completed"})
    return ResultSet(scenario="hand-made", results=results)


def test_a_paper_value_without_a_bound_is_compared_as_ours_over_the_papers():
    """figure-ratio-inverted. Ours 3 beside the paper's 2 is x1.5 (README: "shown with the ratio
    ours/paper"); 1 beside 4 is x0.25; bounds give holds/fails, at equality as written."""
    results = _set(a=[3.0, 1.0, 2.0])
    results.metadata["paper"] = {"a": {"joint 1": {"max_abs_error": 2.0}, "joint 2": {"max_abs_error": "~4"},
                                       "joint 3": {"max_abs_error": "<= 2"}}}
    verdicts = results.comparison().set_index("signal")["verdict"].to_dict()
    assert verdicts == {"joint 1": "x1.5", "joint 2": "x0.25", "joint 3": "holds"}


def test_claims_aggregate_and_compare_as_written():
    """claims-max-as-min, claims-mean-as-median, claims-all-as-any, claims-op-strictness.
    Case a has 1, 2, 6 on its three joints (max 6, mean 3, median 2, min 1), case b 2, 2, 2."""
    results = _set(a=[1.0, 2.0, 6.0], b=[2.0, 2.0, 2.0])

    def verdict(lhs, op, rhs, factor=1.0):
        table = evaluate_claims([Claim("", lhs, op, rhs, factor)], results.metrics_by_case())
        return table["verdict"].item()

    a = lambda signal: ClaimSide("a", "max_abs_error", signal)  # noqa: E731
    b = lambda signal: ClaimSide("b", "max_abs_error", signal)  # noqa: E731
    assert verdict(a("max"), ">", 5.0) == "holds"          # max is 6
    assert verdict(a("mean"), ">", 2.5) == "holds"         # mean is 3 (the median, 2, is not)
    assert verdict(a("mean"), "<", 3.5) == "holds"
    assert verdict(a("all"), "<", b("all")) == "fails"     # 1 < 2 only on joint 1
    assert verdict(a("all"), "<", b("all"), 4.0) == "holds"  # 1, 2, 6 < 8 each
    assert verdict(b("all"), "<=", 2.0) == "holds"         # equality satisfies <=
    assert verdict(b("all"), "<", 2.0) == "fails"
    assert verdict(a("joint 3"), ">=", 6.0) == "holds"


# -- the master, ordering and the system description --------------------------------------------

SOURCE_INTO_MASSES = {
    "experiment": {"step": 0.01, "stop_time": 1.0},
    "components": {
        "ref": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": [1.0, 2.0, 3.0]}},
        "plant": {"model": "mass_spring_damper_3"},
    },
    "connections": {
        "ref.q_ref[1]": {"to": "plant.tau[1]", "factor": 2.0, "offset": 0.5},
        "ref.q_ref[2]": "plant.tau[2]",
    },
}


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


def test_feedthrough_components_are_ordered_after_the_ones_that_feed_them():
    """ordering-successors. Three declared feedthrough components in a chain c -> a -> b,
    listed b, a, c: Gauss-Seidel must evaluate c, a, b (each after its predecessor)."""
    direct = Feedthrough(True, "declared")
    order = schedule(["b", "a", "c"], {n: "controller" for n in "abc"}, {n: direct for n in "abc"},
                     [(("c", "y"), ("a", "u")), (("a", "y"), ("b", "u"))], "gauss-seidel")
    assert order.feedthrough == ("c", "a", "b")


def test_the_recorded_values_are_bounded_rows_times_columns():
    """system-recorded-size. 5e7 steps (within the step bound) of six outputs would record
    3e8 values, above the documented bound of 2e8: refused before anything runs."""
    data = {"experiment": {"step": 2e-5, "stop_time": 1000.0},
            "components": {"plant": {"model": "mass_spring_damper_3"}}}
    with pytest.raises(ConfigurationError, match="would record"):
        system_from_dict(data)
    data["components"]["plant"]["model"] = "mass_spring_damper_1"  # 1e8 values: allowed
    system_from_dict(data)


def test_a_scalar_given_for_a_vector_parameter_sets_every_element():
    """system-scalar-for-vector (README: '--set ...'; system.py: 'a scalar given for a vector
    parameter sets every element'), in a file and on the command line."""
    system = system_from_dict({"experiment": {"step": 0.01, "stop_time": 0.1},
                               "components": {"plant": {"model": "scara", "parameters": {"fv": 0.2}}}})
    assert dict(system.components["plant"].parameters) == {"fv[1]": 0.2, "fv[2]": 0.2, "fv[3]": 0.2}
    sim1 = load_scenario("seed004_scara", assignments=["plant.fv=0.3"], cases=["sim1"]).cases["sim1"]
    parameters = sim1.system.components["plant"].parameters
    assert [parameters[f"fv[{i}]"] for i in (1, 2, 3)] == [0.3, 0.3, 0.3]


# -- scenarios ------------------------------------------------------------------------------------

def test_a_case_overrides_what_the_base_sets():
    """case-overrides-under-base. The base says stop at 1 s with k = 1; case b says 0.5 s and
    k = 4: case b's values win (cases are deep-merged *over* the base), case a keeps the base's."""
    scenario = scenario_from_dict({
        "experiment": {"step": 0.01, "stop_time": 1.0},
        "components": {"plant": {"model": "mass_spring_damper_1", "parameters": {"k": 1.0, "m": 2.0}}},
        "cases": {"a": {}, "b": {"experiment": {"stop_time": 0.5},
                                 "components": {"plant": {"parameters": {"k": 4.0}}}}},
    })
    a, b = scenario.cases["a"].system, scenario.cases["b"].system
    assert (a.stop_time, b.stop_time) == (1.0, 0.5)
    assert a.components["plant"].parameters["k[1]"] == 1.0
    assert dict(b.components["plant"].parameters) == {"k[1]": 4.0, "m[1]": 2.0}


def test_set_adds_to_what_each_case_gives_a_component():
    """set-replaces-parameters. --set ctl.Kp=150 changes Kp in every case and nothing else:
    sim2's 90 % nominal model (l1 = 0.36 ...) stays."""
    plain = load_scenario("seed004_scara", cases=["sim2"]).cases["sim2"].system.components["ctl"].parameters
    assert plain["l1"] == 0.36 and plain["m1"] == 9.0
    changed = load_scenario("seed004_scara", assignments=["ctl.Kp=150"],
                            cases=["sim2"]).cases["sim2"].system.components["ctl"].parameters
    assert [changed[f"Kp[{i}]"] for i in (1, 2, 3)] == [150, 150, 150]
    assert {k: v for k, v in changed.items() if not k.startswith("Kp")} == \
        {k: v for k, v in plain.items() if not k.startswith("Kp")}


# -- results on disk, interrupts, the runner -------------------------------------------------------

def test_a_result_without_a_status_is_refused(tmp_path):
    """load-unknown-status. result.json must say completed, failed or interrupted."""
    frame = pd.DataFrame({"plant.q[1]": [0.0, 1.0]}, index=pd.Index([0.0, 0.1], name="time"))
    metrics = pd.DataFrame({"unit": ["m"]}, index=pd.Index(["q"], name="signal"))
    directory = Result(frame, metrics, {"status": "completed"}).save(tmp_path / "case")
    assert load_result(directory).status == "completed"
    text = (directory / "result.json").read_text()
    (directory / "result.json").write_text(text.replace('"status": "completed",', ""))
    with pytest.raises(ResultError, match="unknown status None"):
        load_result(directory)


def test_sigterm_is_deferred_during_a_run_and_the_handlers_are_restored_after():
    """interrupts-sigterm-not-deferred, interrupts-handlers-not-restored (in-process, no timing):
    inside a run both signals only set the pending flag; afterwards the previous handlers
    receive them again."""
    received: list[int] = []
    previous = {s: signal.signal(s, lambda number, frame: received.append(number))
                for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with interrupts.deferred():
            signal.raise_signal(signal.SIGTERM)
            assert interrupts.pending() == signal.SIGTERM and received == []
        interrupts.clear()
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGTERM)
        assert received == [signal.SIGINT, signal.SIGTERM]
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        interrupts.clear()


PID_LOOP = {
    "experiment": {"step": 0.01, "stop_time": 0.5},
    "components": {
        "ref": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": [0.1, 0.1, 0.01]}},
        "ctl": {"model": "scara_pid"},
        "plant": {"model": "scara"},
    },
    "connections": {"ref.q_ref": "ctl.q_ref", "ref.qd_ref": "ctl.qd_ref", "plant.q": "ctl.q",
                    "plant.qd": "ctl.qd", "ctl.tau": "plant.tau"},
}


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_the_runner_stops_at_the_first_case_that_fails():
    """runner-continue-after-failure. Case 'diverges' (Kp = 1e9 at h = 10 ms) fails; case 'fine'
    after it never runs, and the run says which case failed."""
    scenario = scenario_from_dict({**PID_LOOP, "cases": {
        "diverges": {"components": {"ctl": {"parameters": {"Kp": 1e9, "Kd": 0.0}}}}, "fine": {}}})
    with pytest.raises(SimulationError, match="case diverges: non-finite value") as error:
        run_scenario(scenario, backend="native")
    assert list(error.value.result.results) == ["diverges"]
    assert error.value.result["diverges"].status == "failed"


# -- SSP ------------------------------------------------------------------------------------------

SSC = "{http://ssp-standard.org/SSP1/SystemStructureCommon}"


def test_an_exported_transformation_is_the_ssp_linear_transformation_and_runs_back(fmu_dir, tmp_path):
    """ssp-export-transformation-swapped. SSP 1.0: ssc:LinearTransformation factor and offset
    mean target = factor * source + offset. The written attributes, what our reader makes of
    them, and the run of the SSP (free masses, as in the native test above) all agree."""
    from lxml import etree

    system = system_from_dict(SOURCE_INTO_MASSES)
    paths = {name: fmu_path(spec.model, fmu_dir) for name, spec in system.components.items()}
    path = write_ssp(system, paths, tmp_path / "masses.ssp")
    with zipfile.ZipFile(path) as archive:
        root = etree.fromstring(archive.read("SystemStructure.ssd"))
    (linear,) = root.iter(f"{SSC}LinearTransformation")
    assert (float(linear.get("factor")), float(linear.get("offset"))) == (2.0, 0.5)
    back = read_ssp(path, tmp_path / "x")
    (connection,) = [c for c in back.description().connections if c.target == ("plant", "tau[1]")]
    assert (connection.factor, connection.offset) == (2.0, 0.5)
    recording = simulate(back.description(), backend="fmu", fmu_dir=fmu_dir)
    t = recording.time
    np.testing.assert_allclose(recording.values[:, recording.columns.index("plant.q[1]")], 2.5 * t**2 / 2,
                               rtol=0, atol=1e-12)


# -- FMUs: modelDescription, build records ----------------------------------------------------------

def test_declared_dependencies_are_the_inputs_by_the_fmi_2_index(fmu_dir):
    """md-dependencies-zero-based. FMI 2.0 (2.2.8): dependencies are 1-based indices into
    ModelVariables. Read by fmpy, every output of a controller depends on exactly its inputs,
    a plant's outputs on nothing."""
    for name in ("scara_computed_torque", "revolute_flc", "scara"):
        description = read_model_description(str(fmu_path(name, fmu_dir)))
        inputs = {v.name for v in description.modelVariables if v.causality == "input"}
        expected = inputs if get_model(name).feedthrough else set()
        for output in description.outputs:
            assert {d.name for d in output.dependencies} == expected, (name, output.variable.name)


def _rewritten(source: Path, target: Path, edit) -> Path:
    """A copy of the FMU ``source`` with its modelDescription.xml passed through ``edit``."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for item in old.infolist():
            data = old.read(item.filename)
            if item.filename == "modelDescription.xml":
                edited = edit(data.decode())
                assert edited != data.decode()
                data = edited.encode()
            new.writestr(item, data)
    return target


def _lunar_gravity(text: str) -> str:
    """The start value of the parameter g set to the Moon's."""
    return re.sub(r'(name="g".*?start=")[^"]*', r"\g<1>1.62", text, count=1, flags=re.S)


def test_a_changed_model_description_is_detected(fmu_dir, tmp_path):
    """verify-python-only. An FMU is code and data: a start value edited in modelDescription.xml
    after the build is a changed FMU."""
    source = fmu_path("scara", fmu_dir)
    verify_fmu(source)
    tampered = _rewritten(source, tmp_path / source.name, _lunar_gravity)
    with pytest.raises(ConfigurationError, match="contents differ from what was built"):
        verify_fmu(tampered)


def test_fmi3_fmus_are_current_after_a_build_and_a_changed_one_is_refused(tmp_path):
    """fmu-state-fmi3-digest, build-modified-replaced. Right after a build an FMI 3.0 FMU is
    'built' (not stale, so not rebuilt); one changed after its build is refused by the
    next run's ensure_fmus, not silently replaced."""
    (path,) = build_fmus(["scara"], tmp_path, fmi_version=3)
    assert fmu_is_current(path) and fmu_state(path) == "built"
    before = path.stat().st_mtime_ns
    assert ensure_fmus(["scara"], tmp_path, fmi_version=3) == {"scara": path}
    assert path.stat().st_mtime_ns == before
    _rewritten(path, tmp_path / "tmp.fmu", _lunar_gravity).replace(path)
    assert fmu_state(path) == "modified"
    with pytest.raises(ConfigurationError, match="contents differ from what was built"):
        ensure_fmus(["scara"], tmp_path, fmi_version=3)


def _without_dependencies(text: str) -> str:
    return re.sub(r' dependencies(Kind)?="[^"]*"', "", text)


def test_outputs_without_dependencies_feed_through_unless_they_are_states(tmp_path):
    """feedthrough-states, fmi3-feedthrough-missing-dependencies. FMI 3.0: an output without
    a dependencies attribute depends on every input -- unless it is a continuous state, which
    only integration sets. A plant's FMU so edited still does not feed through; a controller's
    does (assumed, since nothing declared it)."""
    plant, controller = (build_fmus([name], tmp_path, fmi_version=3)[0]
                         for name in ("scara", "scara_computed_torque"))
    plant = _rewritten(plant, tmp_path / "plant.fmu", _without_dependencies)
    controller = _rewritten(controller, tmp_path / "controller.fmu", _without_dependencies)
    assert all(u.dependencies is None for u in read_model_description(str(plant)).outputs)
    assert fmu_feedthrough(plant) == Feedthrough(False, "declared")
    assert read_fmu(plant).feedthrough is False
    assert fmu_feedthrough(controller) == Feedthrough(True, "assumed")
    assert read_fmu(controller).feedthrough is True


# -- model exchange: the master's integration of an FMI 3.0 plant ---------------------------------

OMEGA = 10.0  # rad/s: m = 1, k = 100


def _oscillator_error(fmu: Path, solver: SolverSettings, parameters: dict, step: float = 0.05,
                      stop: float = 1.0) -> tuple[float, int]:
    """Largest |q - cos(omega t)| of the undamped oscillator from q = 1 integrated by the
    master as model exchange, and the number of derivative evaluations it took."""
    cache = FmuCache()
    plant = Fmi3ModelExchangeComponent("plant", read_fmu(fmu).variables, fmu,
                                       {"k[1]": OMEGA**2, "q0[1]": 1.0, **parameters}, cache, None, solver)
    try:
        plant.connect_inputs([])
        plant.start(0.0, stop)
        worst = 0.0
        for k in range(int(round(stop / step))):
            plant.do_step(k * step, step)
            worst = max(worst, abs(plant.get_outputs()[0] - math.cos(OMEGA * (k + 1) * step)))
        return worst, plant.derivative_calls
    finally:
        plant.close()
        cache.cleanup()


@pytest.fixture(scope="module")
def oscillator_fmu(tmp_path_factory):
    return build_fmus(["mass_spring_damper_1"], tmp_path_factory.mktemp("me"), fmi_version=3)[0]


def test_model_exchange_rk4_takes_the_plants_substeps(oscillator_fmu):
    """me-substeps-ignored. RK4 is fourth order: four substeps per interval divide the error
    against the closed form cos(omega t) by about 4^4 = 256 (omega h = 0.5 here)."""
    coarse, calls1 = _oscillator_error(oscillator_fmu, SolverSettings("rk4"), {"substeps": 1})
    fine, calls4 = _oscillator_error(oscillator_fmu, SolverSettings("rk4"), {"substeps": 4})
    assert calls4 == 4 * calls1
    assert 150 < coarse / fine < 300


def test_cvode_takes_its_relative_tolerance_and_largest_step(oscillator_fmu):
    """cvode-rtol-from-atol, cvode-max-step-ignored. With atol negligible, CVODE's error
    follows rtol (a looser rtol, a larger error against the closed form); max_step = 1 ms
    over 1 s needs at least 1000 steps, each at least one derivative evaluation."""
    loose, _ = _oscillator_error(oscillator_fmu, SolverSettings("cvode", rtol=1e-3, atol=1e-12), {})
    tight, free_calls = _oscillator_error(oscillator_fmu, SolverSettings("cvode", rtol=1e-8, atol=1e-12), {})
    assert loose > 100 * tight
    _, bounded_calls = _oscillator_error(oscillator_fmu, SolverSettings("cvode", rtol=1e-8, atol=1e-12,
                                                                        max_step=1e-3), {})
    assert bounded_calls >= 1000 > free_calls


# -- plants and controllers ---------------------------------------------------------------------------

def test_the_revolute_arm_limits_its_command_but_not_the_disturbance():
    """revolute-saturation-includes-disturbance. At rest at q = 0, joint 1 sees
    D11 = J + m1 l1^2 + m2 (l1 + l2)^2 = 0.5 + 3.6 + 19.6 = 23.7 kg.m2 and no other torque:
    a command of 2000 N.m is limited to 1000, the 300 N.m disturbance adds on top."""
    arm = get_model("revolute")()
    arm.input["tau"][:] = [2000.0, 0.0, 0.0]
    arm.input["tau_dist"][:] = [300.0, 0.0, 0.0]
    qdd1 = arm.derivatives(0.0, arm.x.tolist())[3]
    assert qdd1 == pytest.approx(1300.0 / 23.7, rel=1e-12)


def test_self_tuning_gains_scale_with_the_magnitude_of_nu():
    """stbs-gain-scale-signed. With theta = 0 the self-tuning law is backstepping with gains
    K (1 + |nu|): for nu = +-0.5 it commands exactly what plain backstepping with
    Kp = Kd = 1.5 K commands."""
    tuned = get_model("continuum_self_tuning_backstepping")()
    plain = get_model("continuum_backstepping")(Kp=1.5 * tuned.p.K1, Kd=1.5 * tuned.p.K2)
    target = np.array([0.27, 0.23, 0.20, 0.05, -0.04, 0.03])
    for controller in (tuned, plain):
        controller.input["q_ref"][:] = target
        controller.input["q"][:] = target - np.array([0.01, -0.005, 0.004, 0.02, 0.01, -0.01])
        controller.input["qd"][:] = [0.02, 0.0, -0.01, 0.1, 0.0, 0.05]
    plain.evaluate(0.0)
    for nu in (0.5, -0.5):
        tuned.nu[:] = nu
        tuned.evaluate(0.0)
        np.testing.assert_allclose(tuned.output["F"], plain.output["F"], rtol=1e-12, atol=1e-12)


def test_self_learning_credits_a_deviation_beyond_half_the_tolerance_band():
    """sl-tolerance-band. Thesis eq. 4-10: C = 0 if |delta| <= b/2, else sgn(delta).
    At e = 2, ec = 0 (levels) the desired dec/dt is -reach k e; a measured rate that deviates
    by delta = 0.15 (b = 0.2) earns credit 0.15: dR = learn_rate 0.15 W = 0.003 W;
    delta = 0.05 earns nothing."""
    flc = get_model("revolute_self_learning_flc")()
    k = flc.p.GE[0] / flc.p.GC[0]
    e, ec, activation = np.full(3, 2.0), np.zeros(3), np.ones((3, 13, 13))
    for delta, expected in ((0.15, 0.02 * 0.15), (0.05, 0.0)):
        rate = np.full(3, -flc.p.reach * k * 2.0 + delta * k * 2.0)
        change = flc.rule_changes(e, ec, rate, activation)
        np.testing.assert_allclose(change, expected, rtol=1e-12, atol=1e-15)
