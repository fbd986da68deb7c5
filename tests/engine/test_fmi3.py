"""FMI 3.0 FMUs (co-simulation, and model exchange integrated by the master) against the
FMI 2.0 path, scipy's solve_ivp, fmpy's own CVODE, and exact sampled-loop solutions."""
from __future__ import annotations

import ctypes
import dataclasses
import json
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from cosim.adapter.layout import derivative_unit
from cosim.core.catalog import get_model, models
from cosim.core.errors import ConfigurationError, SimulationError
from cosim.engine.components import Component, FmuCache
from cosim.engine.fmi3 import Fmi3ModelExchangeComponent, fmi3_component
from cosim.engine.fmu_info import check_interface, interfaces_of, model_interfaces, read_fmu
from cosim.engine.master import FixedStepAlgorithm
from cosim.engine.settings import SolverSettings
from cosim.fmu import build
from cosim.fmu.build import (
    build_fmus,
    fmu_contents_digest,
    fmu_is_current,
    fmu_path,
    verify_fmu,
)
from cosim.io.system_file import system_from_dict
from cosim.study.runner import simulate
from cosim.study.scenario import load_scenario
from plant_models.base import Plant

STOP = 1.0  # s of seed 004's 10 s, to keep CI fast


@pytest.fixture(scope="session")
def fmi3_dir(tmp_path_factory):
    """FMI 3.0 FMUs of every catalogue model."""
    directory = tmp_path_factory.mktemp("fmus3")
    build_fmus(directory=directory, fmi_version=3)
    return directory


# -- a small driver: the master's algorithm over any components ------------------------------------

def drive(components: list[Component], kinds: dict[str, str], connections: list, step: float,
          stop: float) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Run ``components`` with cosim.engine.master.FixedStepAlgorithm (Gauss-Seidel) from 0 to ``stop``.

    Until the master's ``simulate`` takes interfaces and solvers, this is its loop:
    exchange at every communication point, record, step; every component closed.
    """
    algorithm = FixedStepAlgorithm(components, kinds, connections, "gauss-seidel")
    n = int(round(stop / step))
    rows = np.full((n + 1, len(algorithm.columns)), np.nan)
    try:
        algorithm.initialize(0.0, stop)
        for k in range(n + 1):
            rows[k] = algorithm.exchange()
            if not np.isfinite(rows[k]).all():
                reasons = "; ".join(f"{c.name}: {c.diagnostic()}" for c in components if c.diagnostic())
                raise SimulationError(f"non-finite value at t = {k * step:g} s ({reasons})")
            if k == n:
                break
            algorithm.step(k * step, step)
    finally:
        for c in components:
            c.close()
    return algorithm.columns, np.arange(n + 1) * step, rows


def seed004_system(case: str, stop: float = STOP):
    return load_scenario("seed004_scara", stop_time=stop, cases=[case]).cases[case].system


def run_fmi3(system, fmi3_dir, interfaces=None, solver=None, fmi2_cs=False):
    """``system`` through the master's public path, :func:`cosim.engine.master.simulate`: the
    components named in ``interfaces`` with that interface (``"me"``: FMI 3.0 model
    exchange, integrated by the master with ``solver``), the other catalogue models as
    their FMI 3.0 (or, with ``fmi2_cs``, FMI 2.0) co-simulation FMUs."""
    components = dict(system.components)
    for name, interface in (interfaces or {}).items():
        components[name] = dataclasses.replace(components[name], interface=interface)
    settings = {}
    if solver is not None:
        settings = {"solver": solver.solver, "rtol": solver.rtol, "atol": solver.atol, "max_step": solver.max_step}
    variant = dataclasses.replace(system, components=components, **settings).validate()
    recording = simulate(variant, backend="fmu", fmu_dir=fmi3_dir, fmi_version=2 if fmi2_cs else 3)
    assert recording.completed, recording.error
    return recording.columns, recording.time, recording.values


def columns_of(columns, rows, names):
    return rows[:, [columns.index(n) for n in names]]


JOINTS = [f"plant.{v}[{i}]" for v in ("q", "qd") for i in (1, 2, 3)]


# -- the FMUs themselves ------------------------------------------------------------------------------

def test_every_fmi3_fmu_is_valid_and_offers_the_right_interfaces(fmi3_dir):
    for name, model_class in models().items():
        path = fmu_path(name, fmi3_dir, 3)
        assert path.name == f"robocosim_{name}_fmi3.fmu"
        assert validate_fmu(str(path)) == [], name
        expected = ("cs", "me") if issubclass(model_class, Plant) else ("cs",)
        assert interfaces_of(path) == expected, name
        assert model_interfaces(model_class)["FMI 3.0"] == expected
        assert fmu_is_current(path)
        verify_fmu(path)


def test_fmi3_variables_are_the_fmi2_variables(fmu_dir, fmi3_dir):
    """Same names, value references, types, causalities, units and start values."""
    for name in ("scara", "revolute_dc", "scara_adaptive_fuzzy", "joint_reference_3", "revolute_self_learning_flc"):
        fmi2 = read_fmu(fmu_path(name, fmu_dir)).variables
        fmi3 = read_fmu(fmu_path(name, fmi3_dir, 3)).variables
        assert list(fmi2) == list(fmi3), name
        for variable, spec in fmi2.items():
            other = fmi3[variable]
            assert (other.value_reference, other.type, other.causality, other.variability, other.unit) == (
                spec.value_reference, spec.type, spec.causality, spec.variability, spec.unit), variable
            assert other.start == spec.start, variable


def test_plant_states_have_derivatives_units_and_nominals(fmi3_dir):
    description = read_model_description(str(fmu_path("revolute_dc", fmi3_dir, 3)))
    by_name = {v.name: v for v in description.modelVariables}
    states = [u.variable.derivative for u in description.derivatives]
    assert [s.name for s in states] == [f"{p}[{i}]" for p in ("q", "qd", "i") for i in (1, 2, 3)]
    assert [s.causality for s in states] == ["output"] * 9  # the outputs are the states
    assert by_name["der(qd[1])"].unit == "rad/s2" and by_name["der(i[2])"].unit == "A/s"
    assert by_name["der(q[3])"].derivative is by_name["q[3]"]
    assert all(float(s.nominal) == 1.0 for s in states)
    assert by_name["time"].causality == "independent"
    assert description.modelExchange.needsCompletedIntegratorStep is False
    outputs = {u.variable.name: u.dependencies for u in description.outputs}
    assert [d.name for d in outputs["q[2]"]] == ["q[2]"]  # a plant's outputs depend on states only
    assert not read_fmu(fmu_path("revolute_dc", fmi3_dir, 3)).feedthrough
    assert read_fmu(fmu_path("scara_computed_torque", fmi3_dir, 3)).feedthrough


@pytest.mark.parametrize("unit, expected", [("rad", "rad/s"), ("rad/s", "rad/s2"), ("m/s2", "m/s3"),
                                            ("", "1/s"), ("A", "A/s"), ("N.m/rad", "N.m/(rad.s)")])
def test_derivative_units(unit, expected):
    assert derivative_unit(unit) == expected


def test_build_records_digests_and_verify_detects_tampering(fmu_dir, fmi3_dir, tmp_path, monkeypatch):
    for path in (fmu_path("scara", fmu_dir), fmu_path("scara", fmi3_dir, 3)):
        info = build.build_info(path)
        assert info["contents_digest"] == fmu_contents_digest(path)
        verify_fmu(path)
        tampered = tmp_path / path.name
        with zipfile.ZipFile(path) as source, zipfile.ZipFile(tampered, "w") as out:
            for item in source.infolist():
                data = source.read(item.filename)
                if item.filename == "resources/plant_models/scara.py":
                    data = data.replace(b"self.p.g * self.p.m3", b"0.0 * self.p.m3")
                out.writestr(item, data)
        with pytest.raises(ConfigurationError, match="contents differ from what was built") as error:
            verify_fmu(tampered)
        assert "\n" not in str(error.value)
    assert build.build_info(fmu_path("scara", fmi3_dir, 3))["fmi_version"] == "3.0"
    monkeypatch.setattr(build, "fmi3_source_digest", lambda: "something else")
    assert not fmu_is_current(fmu_path("scara", fmi3_dir, 3))
    assert fmu_is_current(fmu_path("scara", fmu_dir))  # FMI 2.0 keeps its own digest


# -- model exchange against co-simulation, closed loop -----------------------------------------------

@pytest.mark.parametrize("case, fmi2_cs", [("sim1", False), ("sim3", False), ("sim3", True)])
def test_me_plant_with_rk4_matches_the_fmi2_cs_plant(case, fmi2_cs, fmu_dir, fmi3_dir):
    """RK4 with the plant's own substeps is the plant's CS integrator: the same numbers
    (controller, reference, disturbance as FMI 3.0 or, ``fmi2_cs``, FMI 2.0 FMUs)."""
    system = seed004_system(case)
    reference = simulate(system, backend="fmu", fmu_dir=fmu_dir)
    assert reference.completed
    # what `robocosim run --interface me` loads: every plant (here the one) as model exchange
    as_me = load_scenario("seed004_scara", cases=[case], interface="me").cases[case].system
    interfaces = {name: spec.interface for name, spec in as_me.components.items() if spec.interface == "me"}
    assert interfaces == {"plant": "me"}
    columns, t, rows = run_fmi3(system, fmi3_dir if not fmi2_cs else fmu_dir, interfaces, SolverSettings("rk4"),
                                fmi2_cs=fmi2_cs)
    assert columns == reference.columns
    np.testing.assert_array_equal(t, reference.time)
    np.testing.assert_allclose(columns_of(columns, rows, JOINTS), columns_of(columns, reference.values, JOINTS),
                               rtol=0, atol=1e-10)
    assert np.ptp(columns_of(columns, rows, ["plant.q[1]"])) > 0.05  # the arm really moved


@pytest.mark.parametrize("case", ["sim1", "sim3"])
def test_me_plant_with_cvode_matches_the_fmi2_cs_plant(case, fmu_dir, fmi3_dir):
    system = seed004_system(case)
    reference = simulate(system, backend="fmu", fmu_dir=fmu_dir)
    columns, _, rows = run_fmi3(system, fmi3_dir, {"plant": "me"},
                                SolverSettings("cvode", rtol=1e-10, atol=1e-10))
    difference = np.abs(columns_of(columns, rows, JOINTS) - columns_of(columns, reference.values, JOINTS))
    assert difference.max() < 1e-6
    assert difference.max() > 0  # a different integrator: not the same numbers by accident


@pytest.mark.parametrize("case", ["sim1", "sim3"])
def test_whole_seed004_system_as_fmi3_cs_gives_the_fmi2_figures(case, fmu_dir, fmi3_dir):
    system = seed004_system(case)
    reference = simulate(system, backend="fmu", fmu_dir=fmu_dir)
    columns, _, rows = run_fmi3(system, fmi3_dir)
    assert columns == reference.columns
    np.testing.assert_allclose(rows, reference.values, rtol=0, atol=1e-12)


# -- the ME plant alone, in fmpy's own simulator ------------------------------------------------------

def held_input_solution(model_class, parameters, inputs, t_switch, u0, u1, t_end, samples):
    """solve_ivp of Plant.derivatives with the input ``u0`` before ``t_switch`` and ``u1`` after."""
    plant = model_class.from_scalars(parameters)
    x = plant.initial_state()
    out = []
    for (a, b), u in (((0.0, t_switch), u0), ((t_switch, t_end), u1)):
        for name, value in zip(inputs, u):
            base, index = name.split("[")
            plant.input[base][int(index[:-1]) - 1] = value
        plant.advance(a, 0.0)  # a plant that latches its held input (actuator limits) does it here
        ts = samples[(samples >= a) & (samples <= b)]
        solution = solve_ivp(plant.derivatives, (a, b), x, t_eval=ts, rtol=1e-12, atol=1e-12, method="DOP853")
        out.append((ts, solution.y.T))
        x = solution.y[:, -1]
    return out


@pytest.mark.parametrize("name, parameters, inputs, u0, u1", [
    ("scara", {"qd0[1]": 0.7, "q0[2]": 0.3}, ["tau[1]", "tau[2]", "tau[3]"], [2.0, -1.0, 0.0], [-3.0, 0.5, 40.0]),
    # torques beyond tau_max = 1000 N.m: the ME derivatives must use the limited torque
    ("revolute", {"q0[2]": 0.2}, ["tau[1]", "tau[2]", "tau[3]"], [1500.0, 900.0, -2000.0], [-300.0, 2500.0, 100.0]),
])
def test_me_plant_in_fmpy_matches_solve_ivp(name, parameters, inputs, u0, u1, fmi3_dir):
    t_switch, t_end = 0.3, 0.6
    disturbance = [f"tau_dist[{i}]" for i in (1, 2, 3)]
    signal = np.array([(0.0, *u0, 0, 0, 0), (t_switch, *u0, 0, 0, 0), (t_switch, *u1, 0, 0, 0), (t_end, *u1, 0, 0, 0)],
                      dtype=[("time", float)] + [(n, float) for n in inputs + disturbance])
    outputs = [f"{v}[{i}]" for v in ("q", "qd") for i in (1, 2, 3)]
    result = simulate_fmu(str(fmu_path(name, fmi3_dir, 3)), fmi_type="ModelExchange", stop_time=t_end,
                          output_interval=0.01, start_values=parameters, input=signal, output=outputs,
                          relative_tolerance=1e-10, validate=True)
    times = result["time"]
    fmpy_x = np.column_stack([result[n] for n in outputs])
    samples = np.unique(times)
    for ts, expected in held_input_solution(get_model(name), parameters, inputs, t_switch, u0, u1, t_end, samples):
        # fmpy records the input event's instant twice (before and after): take the one of this segment
        rows = [int(np.flatnonzero(times == t)[0 if t < t_switch or ts[0] < t_switch else -1]) for t in ts]
        np.testing.assert_allclose(fmpy_x[rows], expected, rtol=0, atol=1e-6)
    assert np.ptp(fmpy_x[:, 0]) > 0.01


# -- an external FMI 3.0 ME FMU written with pythonfmu3 -----------------------------------------------

PENDULUM = '''
from pythonfmu3 import Fmi3Causality, Fmi3Initial, Fmi3SlaveBase, Fmi3Variability, Float64, ModelExchange
import math


class Pendulum(Fmi3SlaveBase, ModelExchange):
    """Damped pendulum m l^2 theta'' = tau - c theta' - m g l sin(theta)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.theta, self.omega, self.tau = 1.0, 0.0, 0.0
        self.m, self.l, self.c, self.g = 1.0, 0.5, 0.4, 9.81
        cont, out, local = Fmi3Variability.continuous, Fmi3Causality.output, Fmi3Causality.local
        self.register_variable(Float64("time", causality=Fmi3Causality.independent, variability=cont))
        self.register_variable(Float64("theta", causality=out, variability=cont, initial=Fmi3Initial.exact, start=1.0))
        self.register_variable(Float64("omega", causality=out, variability=cont, initial=Fmi3Initial.exact, start=0.0))
        self.register_variable(Float64("der(theta)", causality=local, variability=cont, derivative=1,
                                       getter=lambda: self.omega))
        self.register_variable(Float64("der(omega)", causality=local, variability=cont, derivative=2,
                                       getter=lambda: self.acceleration()))
        self.register_variable(Float64("tau", causality=Fmi3Causality.input, variability=cont, start=0.0))
        for name in ("m", "l", "c", "g"):
            self.register_variable(Float64(name, causality=Fmi3Causality.parameter,
                                           variability=Fmi3Variability.fixed, start=getattr(self, name)))

    def acceleration(self):
        return (self.tau - self.c * self.omega - self.m * self.g * self.l * math.sin(self.theta)) / (self.m * self.l ** 2)

    def get_continuous_state_derivatives(self):
        return [self.omega, self.acceleration()]
'''

BOUNCING_BALL = '''
from pythonfmu3 import Fmi3Causality, Fmi3Initial, Fmi3SlaveBase, Fmi3Variability, Float64, ModelExchange


class BouncingBall(Fmi3SlaveBase, ModelExchange):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time, self.h, self.v = 0.0, 1.0, 0.0
        cont = Fmi3Variability.continuous
        self.register_variable(Float64("time", causality=Fmi3Causality.independent, variability=cont))
        self.register_variable(Float64("h", causality=Fmi3Causality.output, variability=cont,
                                       initial=Fmi3Initial.exact, start=1.0), has_event_indicator=True)
        self.register_variable(Float64("v", causality=Fmi3Causality.output, variability=cont,
                                       initial=Fmi3Initial.exact, start=0.0))
        self.register_variable(Float64("der(h)", causality=Fmi3Causality.local, variability=cont, derivative=1,
                                       getter=lambda: self.v))
        self.register_variable(Float64("der(v)", causality=Fmi3Causality.local, variability=cont, derivative=2,
                                       getter=lambda: -9.81))

    def get_continuous_state_derivatives(self):
        return [self.v, -9.81]

    def get_event_indicators(self):
        return [self.h]
'''

SWITCH = '''
from pythonfmu3 import (Fmi3Causality, Fmi3Initial, Fmi3SlaveBase, Fmi3UpdateDiscreteStatesResult,
                        Fmi3Variability, Float64, ModelExchange)


class Switch(Fmi3SlaveBase, ModelExchange):
    """x' = slope; slope jumps from +1 to -1 at a time event at t = 0.25 s."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time, self.x, self.slope = 0.0, 0.0, 1.0
        cont = Fmi3Variability.continuous
        self.register_variable(Float64("time", causality=Fmi3Causality.independent, variability=cont))
        self.register_variable(Float64("x", causality=Fmi3Causality.output, variability=cont,
                                       initial=Fmi3Initial.exact, start=0.0))
        self.register_variable(Float64("der(x)", causality=Fmi3Causality.local, variability=cont, derivative=1,
                                       getter=lambda: self.slope))

    def get_continuous_state_derivatives(self):
        return [self.slope]

    def update_discrete_states(self):
        if self.time >= 0.25 - 1e-12:
            self.slope = -1.0
            return Fmi3UpdateDiscreteStatesResult()
        return Fmi3UpdateDiscreteStatesResult(nextEventTimeDefined=True, nextEventTime=0.25)
'''


def build_pythonfmu3(source: str, name: str, directory: Path) -> Path:
    from pythonfmu3 import FmuBuilder

    script = directory / f"{name}.py"
    script.write_text(source)
    return FmuBuilder.build_FMU(script, dest=directory)


@pytest.fixture(scope="module")
def external_fmus(tmp_path_factory):
    directory = tmp_path_factory.mktemp("pythonfmu3")
    return {name: build_pythonfmu3(source, f"{name}_me", directory)
            for name, source in (("pendulum", PENDULUM), ("ball", BOUNCING_BALL), ("switch", SWITCH))}


KP, KD, KI = 40.0, 4.0, 20.0


def pendulum_sampled_loop(step: float, n: int) -> np.ndarray:
    """The PID of 003 eq. (2-31) sampled every ``step`` (command held, integral by the
    forward rectangle rule, as the controller documents), the pendulum integrated exactly
    (solve_ivp, 1e-12) between samples; regulation from theta = 1 rad to 0."""
    m, l, c, g = 1.0, 0.5, 0.4, 9.81
    x, integral = np.array([1.0, 0.0]), 0.0
    rows = []
    for k in range(n + 1):
        rows.append(x.copy())
        e, ed = -x[0], -x[1]
        u = KP * e + KD * ed + KI * integral
        integral += e * step
        f = lambda t, y: [y[1], (u - c * y[1] - m * g * l * math.sin(y[0])) / (m * l * l)]  # noqa: E731
        x = solve_ivp(f, (k * step, (k + 1) * step), x, rtol=1e-12, atol=1e-12, method="DOP853").y[:, -1]
    return np.array(rows)


@pytest.mark.parametrize("solver, tolerance", [(SolverSettings("rk4", substeps=10), 1e-9),
                                               (SolverSettings("cvode", rtol=1e-10, atol=1e-10), 1e-6)])
def test_external_pythonfmu3_pendulum_runs_closed_loop_with_our_pid(solver, tolerance, external_fmus, fmi3_dir):
    step, stop = 0.01, 1.0
    path = external_fmus["pendulum"]
    info = read_fmu(path)
    assert info.interfaces == ("me",) and not info.feedthrough  # its outputs are states
    cache = FmuCache()
    try:
        ctl_variables = read_fmu(fmu_path("scara_pid", fmi3_dir, 3)).variables
        ctl = fmi3_component("ctl", ctl_variables, fmu_path("scara_pid", fmi3_dir, 3),
                             {"Kp[1]": KP, "Kd[1]": KD, "Ki[1]": KI}, cache, "cs", feedthrough=True)
        pendulum = fmi3_component("pend", info.variables, path, {}, cache, "me", solver)
        connections = [(("pend", "theta"), ("ctl", "q[1]")), (("pend", "omega"), ("ctl", "qd[1]")),
                       (("ctl", "tau[1]"), ("pend", "tau"))]
        columns, _, rows = drive([ctl, pendulum], {"ctl": "controller", "pend": "plant"}, connections, step, stop)
    finally:
        cache.cleanup()
    expected = pendulum_sampled_loop(step, int(round(stop / step)))
    np.testing.assert_allclose(columns_of(columns, rows, ["pend.theta", "pend.omega"]), expected,
                               rtol=0, atol=tolerance)
    assert abs(expected[-1, 0]) < 0.2 < abs(expected[0, 0])  # the loop really regulates


@pytest.mark.parametrize("solver", [SolverSettings("rk4"), SolverSettings("cvode", rtol=1e-10, atol=1e-10)])
def test_time_event_splits_the_interval(solver, external_fmus):
    """x' = 1 until the FMU's time event at 0.25 s, then -1: exact for both integrators
    only if the interval [0.2, 0.3] is split at the event."""
    cache = FmuCache()
    try:
        info = read_fmu(external_fmus["switch"])
        switch = Fmi3ModelExchangeComponent("sw", info.variables, external_fmus["switch"], {}, cache, None, solver)
        _, t, rows = drive([switch], {"sw": "plant"}, [], 0.1, 1.0)
    finally:
        cache.cleanup()
    np.testing.assert_allclose(rows[:, 0], np.where(t <= 0.25, t, 0.5 - t), rtol=0, atol=1e-9)


def test_model_exchange_starts_at_the_start_time(external_fmus):
    """pythonfmu3 drops the start time of fmi3EnterInitializationMode; the component sets it,
    so the FMU's initial event iteration at t0 = 0.5 s already sees its event of 0.25 s past."""
    cache = FmuCache()
    info = read_fmu(external_fmus["switch"])
    switch = Fmi3ModelExchangeComponent("sw", info.variables, external_fmus["switch"], {}, cache)
    try:
        switch.connect_inputs([])
        switch.start(0.5, 1.0)
        switch.do_step(0.5, 0.25)
        assert switch.get_outputs()[0] == pytest.approx(-0.25, abs=1e-12)
    finally:
        switch.close()
        cache.cleanup()


# -- bad input ----------------------------------------------------------------------------------------

def one_line(error: pytest.ExceptionInfo) -> str:
    text = str(error.value)
    assert "\n" not in text
    return text


def test_unknown_solver_and_bad_tolerances_are_one_line_errors():
    with pytest.raises(ConfigurationError) as error:
        SolverSettings("euler")
    assert one_line(error) == "unknown solver 'euler'; valid: rk4, cvode"
    for key, value in (("rtol", 0.0), ("atol", -1e-6), ("max_step", 0.0), ("rtol", math.nan), ("atol", "1e-6")):
        with pytest.raises(ConfigurationError) as error:
            SolverSettings("cvode", **{key: value})
        assert one_line(error).startswith(f"{key} must be a positive number")
    with pytest.raises(ConfigurationError) as error:
        SolverSettings(substeps=0)
    assert "substeps must be a positive integer" in one_line(error)
    # the same settings as a system file gives them (the path users take)
    base = {"experiment": {"step": 0.001, "stop_time": 0.01},
            "components": {"plant": {"model": "mass_spring_damper_1", "interface": "me"}}}
    for experiment, message in (({"solver": "cvode", "rtol": -1.0}, "rtol"), ({"solver": "dopri"}, "dopri")):
        with pytest.raises(ConfigurationError) as error:
            system_from_dict({**base, "experiment": {**base["experiment"], **experiment}}, "s.toml")
        assert one_line(error).startswith("s.toml") and message in one_line(error)
    system = system_from_dict({**base, "experiment": {**base["experiment"], "solver": "cvode", "rtol": 1e-8}}, "s.toml")
    assert system.solver_settings().rtol == 1e-8 and system.solver_settings().solver == "cvode"


def test_an_fmu_without_model_exchange_is_refused(fmi3_dir):
    path = fmu_path("scara_computed_torque", fmi3_dir, 3)
    cache = FmuCache()
    with pytest.raises(ConfigurationError) as error:
        fmi3_component("ctl", read_fmu(path).variables, path, {}, cache, "me")
    assert one_line(error) == ("ctl (robocosim_scara_computed_torque_fmi3.fmu) has no ModelExchange interface "
                               "(it offers: CoSimulation)")
    ctl_as_me = seed004_system("sim1")
    ctl_as_me = dataclasses.replace(ctl_as_me, components={
        **ctl_as_me.components, "ctl": dataclasses.replace(ctl_as_me.components["ctl"], interface="me")})
    with pytest.raises(ConfigurationError) as error:
        ctl_as_me.validate()
    # the path users take: the system is refused before any FMU is built or loaded
    assert 'ctl: interface = "me" needs a plant; scara_computed_torque is a controller' in one_line(error)
    with pytest.raises(ConfigurationError) as error:
        check_interface("hybrid", ("cs", "me"), "plant (scara)")
    assert one_line(error) == "plant (scara): unknown interface 'hybrid'; valid: cs, me"
    with pytest.raises(ConfigurationError) as error:
        Fmi3ModelExchangeComponent("ctl", read_fmu(path).variables, path, {}, cache)
    assert one_line(error) == "ctl: robocosim_scara_computed_torque_fmi3.fmu has no ModelExchange interface"
    cache.cleanup()


def test_a_pythonfmu3_cs_fmu_is_refused_a_start_time_other_than_zero(fmi3_dir):
    path = fmu_path("joint_reference_3", fmi3_dir, 3)
    cache = FmuCache()
    component = fmi3_component("ref", read_fmu(path).variables, path, {}, cache, "cs")
    try:
        with pytest.raises(ConfigurationError) as error:
            component.start(1.0, 2.0)
    finally:
        component.close()
        cache.cleanup()
    assert "cannot start at t = 1 s" in one_line(error)


def test_an_me_fmu_with_event_indicators_runs_and_its_crossing_is_located(external_fmus):
    """A pythonfmu3 ball (not ours) whose indicator h crosses zero and whose FMU does nothing
    about it: one state event, at the closed-form impact time sqrt(2 h0 / g)."""
    path = external_fmus["ball"]
    assert read_fmu(path).event_indicators == 1
    cache = FmuCache()
    ball = fmi3_component("ball", read_fmu(path).variables, path, {}, cache, "me", SolverSettings(substeps=1))
    try:
        ball.start(0.0, 1.0)
        for k in range(100):
            ball.do_step(k * 0.01, 0.01)
    finally:
        ball.close()
        cache.cleanup()
    assert ball.events["state"] == 1
    assert abs(ball.event_times[0] - (2 * 1.0 / 9.81) ** 0.5) < 1e-10


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_a_model_error_is_reported_and_leaves_the_process_healthy(interface, fmi3_dir):
    """pythonfmu3, like pythonfmu 0.7, corrupts memory after an exception reaches it; the
    adapter never lets one through, the component reports the model's own message."""
    import gc

    path = fmu_path("scara", fmi3_dir, 3)
    variables = read_fmu(path).variables
    for _ in range(10):
        cache = FmuCache()
        component = fmi3_component("plant", variables, path, {"m1": -1.0}, cache, interface)
        try:
            with pytest.raises(SimulationError) as error:
                component.start(0.0, 1.0)
        finally:
            component.close()
            cache.cleanup()
        assert one_line(error) == "plant: initialisation failed: scara.m1 = -1 is below its minimum 0"
    gc.collect()
    columns, _, rows = run_fmi3(seed004_system("sim1", 0.05), fmi3_dir, {"plant": interface})
    assert np.isfinite(rows).all()


# -- pythonfmu3 workarounds, FMU state ----------------------------------------------------------------

def test_update_discrete_states_writes_every_flag(fmi3_dir):
    """pythonfmu3's own result type spells two flags differently from what its C++ reads, so
    they would stay as the caller left them; the adapter's result writes all of them."""
    from fmpy import extract
    from fmpy.fmi3 import FMU3Model, fmi3Boolean, fmi3Float64

    path = fmu_path("scara", fmi3_dir, 3)
    description = read_model_description(str(path))
    unzipped = extract(str(path))
    fmu = FMU3Model(guid=description.guid, unzipDirectory=unzipped,
                    modelIdentifier=description.modelExchange.modelIdentifier, instanceName="scara")
    fmu.instantiate()
    try:
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        flags = [fmi3Boolean(True) for _ in range(5)]
        next_time = fmi3Float64(-1.0)
        fmu.fmi3UpdateDiscreteStates(fmu.component, *[ctypes.byref(f) for f in flags], ctypes.byref(next_time))
        assert [f.value for f in flags] == [False] * 5
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_fmu_state_round_trip_and_serialisation(fmi3_dir):
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave

    path = fmu_path("scara", fmi3_dir, 3)
    description = read_model_description(str(path))
    fmu = FMU3Slave(guid=description.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName="scara")
    fmu.instantiate()
    q = [v.valueReference for v in description.modelVariables if v.name in ("q[1]", "qd[1]")]
    tau = [v.valueReference for v in description.modelVariables if v.name == "tau[1]"]
    try:
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.setFloat64(tau, [3.0])
        for k in range(10):
            fmu.doStep(k * 0.01, 0.01)
        state = fmu.getFMUState()
        serialised = fmu.serializeFMUState(state)
        for k in range(10, 20):
            fmu.doStep(k * 0.01, 0.01)
        after = fmu.getFloat64(q)
        fmu.setFMUState(state)
        for k in range(10, 20):
            fmu.doStep(k * 0.01, 0.01)
        assert fmu.getFloat64(q) == after
        restored = fmu.deserializeFMUState(serialised)
        fmu.setFMUState(restored)
        for k in range(10, 20):
            fmu.doStep(k * 0.01, 0.01)
        assert fmu.getFloat64(q) == after and after[1] > 0
        fmu.freeFMUState(state)
        fmu.freeFMUState(restored)
    finally:
        fmu.terminate()
        fmu.freeInstance()


# -- the shipped sources, without robocosim -------------------------------------------------------------

ISOLATED = '''
import importlib.util, json, sys
sys.path.append({site!r})
assert importlib.util.find_spec("robocosim") is None and importlib.util.find_spec("cosim") is None
assert importlib.util.find_spec("pythonfmu3") is None and importlib.util.find_spec("pythonfmu") is None
from fmpy import simulate_fmu
import numpy as np
out = {{}}
# an FMI 2.0 FMU first: its copy of the cosim package has no FMI 3.0 adapter
cs2 = simulate_fmu({fmi2!r}, stop_time=0.1, step_size=0.01, output=["q_ref[1]"])
me = simulate_fmu({plant!r}, fmi_type="ModelExchange", stop_time=0.5, output_interval=0.05,
                  start_values={{"qd0[1]": 0.7, "tau[2]": 1.5}}, output=["q[1]", "q[2]", "q[3]"],
                  relative_tolerance=1e-10)
cs = simulate_fmu({reference!r}, fmi_type="CoSimulation", stop_time=1.0, step_size=0.01,
                  start_values={sinusoid!r}, output=["q_ref[1]", "qd_ref[2]"])
import cosim
out["cosim"] = list(cosim.__path__)
out["me"] = {{k: me[k].tolist() for k in ("time", "q[1]", "q[2]", "q[3]")}}
out["cs"] = {{k: cs[k].tolist() for k in ("time", "q_ref[1]", "qd_ref[2]")}}
print(json.dumps(out))
'''


SINUSOID = {"profile[1]": "sinusoid", "A[1]": 0.5, "omega[1]": 2.0,
            "profile[2]": "sinusoid", "A[2]": 0.3, "omega[2]": 3.0}


def isolated_site(directory: Path) -> Path:
    """A folder with numpy, scipy and fmpy (and fmpy's own dependencies) only."""
    import fmpy

    site = Path(fmpy.__file__).parents[1]
    directory.mkdir()
    for name in ("numpy", "numpy.libs", "scipy", "scipy.libs", "fmpy", "attr", "attrs", "lxml"):
        if (site / name).exists():
            (directory / name).symlink_to(site / name)
    return directory


def test_shipped_sources_run_without_robocosim(fmu_dir, fmi3_dir, tmp_path):
    script = ISOLATED.format(site=str(isolated_site(tmp_path / "site")),
                             fmi2=str(fmu_path("joint_reference_3", fmu_dir)),
                             plant=str(fmu_path("scara", fmi3_dir, 3)),
                             reference=str(fmu_path("joint_reference_3", fmi3_dir, 3)), sinusoid=SINUSOID)
    done = subprocess.run([sys.executable, "-I", "-S", "-c", script], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path, env={"PATH": os.environ.get("PATH", "")})
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert all("resources" in p for p in out["cosim"])  # the FMUs' own adapters were used
    # native: the SCARA with tau[2] held, integrated by solve_ivp
    scara = get_model("scara").from_scalars({"qd0[1]": 0.7})
    scara.input["tau"][1] = 1.5
    t = np.array(out["me"]["time"])
    expected = solve_ivp(scara.derivatives, (0, 0.5), scara.initial_state(), t_eval=t, rtol=1e-12, atol=1e-12,
                         method="DOP853").y
    for i in (1, 2, 3):
        np.testing.assert_allclose(out["me"][f"q[{i}]"], expected[i - 1], rtol=0, atol=1e-6)
    reference = get_model("joint_reference_3").from_scalars(SINUSOID)
    for k, t_k in enumerate(out["cs"]["time"]):
        reference.evaluate(t_k)
        assert out["cs"]["q_ref[1]"][k] == reference.output["q_ref"][0]
        assert out["cs"]["qd_ref[2]"][k] == reference.output["qd_ref"][1]
    assert np.ptp(out["me"]["q[2]"]) > 0.01 and np.ptp(out["cs"]["qd_ref[2]"]) > 0.1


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
