"""Standalone (C) FMUs generated from the models' Python code (issue 24's first slice).

Truths they are held to: the Python FMUs and the Python models of the same models (same
numbers, bit for bit where the operation order is kept), fmpy's validator and source build,
a C host program with no Python in it (linux64, and win64 under wine), and the binaries'
own headers (lief) for the platforms that cannot run here.

Zig's first build for a target fills its cache (about 2 min per target); the FMUs are built
once per session for the three FMI 2.0 platforms (:func:`standalone_dir`).
"""
from __future__ import annotations

import ctypes
import json
import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("ziglang")

from controller_models.references import JointReference3
from cosim.core.catalog import get_model
from cosim.engine import master
from cosim.fmu import build as export
from cosim.fmu.standalone import build as standalone
from cosim.study.runner import simulate
from cosim.study.scenario import load_scenario
from plant_models.scara import Scara

SLICE = ("joint_reference_3", "scara_computed_torque", "scara")
HOSTS = Path(__file__).parent / "hosts"
FMI2_FUNCTIONS = (  # noqa: SIM905 -- the standard's list, as it reads
    "fmi2GetTypesPlatform fmi2GetVersion fmi2SetDebugLogging fmi2Instantiate fmi2FreeInstance "
    "fmi2SetupExperiment fmi2EnterInitializationMode fmi2ExitInitializationMode fmi2Terminate fmi2Reset "
    "fmi2GetReal fmi2GetInteger fmi2GetBoolean fmi2GetString fmi2SetReal fmi2SetInteger fmi2SetBoolean "
    "fmi2SetString fmi2GetFMUstate fmi2SetFMUstate fmi2FreeFMUstate fmi2SerializedFMUstateSize "
    "fmi2SerializeFMUstate fmi2DeSerializeFMUstate fmi2GetDirectionalDerivative "
    "fmi2SetRealInputDerivatives fmi2GetRealOutputDerivatives fmi2DoStep fmi2CancelStep fmi2GetStatus "
    "fmi2GetRealStatus fmi2GetIntegerStatus fmi2GetBooleanStatus fmi2GetStringStatus").split()


def _built_once(tmp_path_factory, name: str, build) -> Path:
    """``build(directory)`` once per test session, also when pytest-xdist runs it in several
    workers (they share the session's temporary root; the first one builds under a lock):
    the slice's first Zig build for three targets is the file's most expensive step."""
    import fcntl

    shared = os.environ.get("PYTEST_XDIST_WORKER") is not None
    root = tmp_path_factory.getbasetemp().parent if shared else tmp_path_factory.getbasetemp()
    directory = root / name
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (directory / "done").is_file():
            shutil.rmtree(directory, ignore_errors=True)
            directory.mkdir()
            build(directory)
            (directory / "done").touch()
    return directory


@pytest.fixture(scope="session")
def standalone_dir(tmp_path_factory) -> Path:
    """The slice's standalone FMUs, built once, with binaries for every FMI 2.0 platform."""
    return _built_once(tmp_path_factory, "standalone_fmus", lambda directory: standalone.build_standalone_fmus(
        SLICE, directory, platforms=standalone.DEFAULT_PLATFORMS))


@pytest.fixture(scope="session")
def python_fmu_dir(tmp_path_factory) -> Path:
    return _built_once(tmp_path_factory, "python_fmus", lambda directory: export.build_fmus(SLICE, directory))


@pytest.fixture(scope="session")
def seed004_sim1():
    return load_scenario("seed004_scara").cases["sim1"].system


@pytest.fixture(scope="session")
def standalone_run(standalone_dir, seed004_sim1):
    recording = run_standalone(seed004_sim1, standalone_dir)
    assert recording.completed, recording.error
    return recording


def run_standalone(system, directory: Path, **options):
    """``system`` run by the engine with every catalogue model as its standalone FMU from
    ``directory`` (built there before: the engine never builds)."""
    fmus = {name: standalone.standalone_fmu_path(spec.model, directory)
            for name, spec in system.components.items() if spec.model}
    return master.simulate(system, fmus=fmus, **options)


def _unzip(fmu: Path, into: Path) -> Path:
    target = into / fmu.stem
    if not target.exists():
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(target)
    return target


def _zig(*arguments: str, cwd: Path | None = None) -> None:
    done = subprocess.run([sys.executable, "-m", "ziglang", "cc", *arguments], check=False, capture_output=True, text=True, cwd=cwd)
    assert done.returncode == 0, done.stderr[-3000:]


# -- the description: the Python FMU's contract ----------------------------------------------------

@pytest.mark.parametrize("name", standalone.STANDALONE_MODELS)
def test_model_description_is_the_python_fmus(request, name):
    directory = request.getfixturevalue("standalone_dir" if name in SLICE else "linux_only_dir")
    with zipfile.ZipFile(standalone.standalone_fmu_path(name, directory)) as archive:
        ours = ElementTree.fromstring(archive.read("modelDescription.xml"))
    python = ElementTree.fromstring(export.model_description(get_model(name), ours.get("guid")))
    for section in ("ModelVariables", "ModelStructure", "UnitDefinitions", "DefaultExperiment", "LogCategories"):
        mine, theirs = ours.find(section), python.find(section)
        assert (mine is None) == (theirs is None), section
        if mine is not None:
            assert ElementTree.tostring(mine) == ElementTree.tostring(theirs), section
    co_simulation = ours.find("CoSimulation")
    assert co_simulation.get("modelIdentifier") == f"robocosim_{name}_c"
    assert [f.get("name") for f in co_simulation.find("SourceFiles")] == [f"robocosim_{name}_c.c"]
    assert "pythonfmu" not in ours.get("generationTool")


@pytest.mark.parametrize("name", standalone.STANDALONE_MODELS)
def test_fmpy_validates_the_standalone_fmu(request, name):
    """Every standalone FMU there is: 0 problems (the slice with three platforms' binaries)."""
    from fmpy.validation import validate_fmu

    directory = request.getfixturevalue("standalone_dir" if name in SLICE else "linux_only_dir")
    assert validate_fmu(str(standalone.standalone_fmu_path(name, directory))) == []


def test_build_record_and_state(standalone_dir, tmp_path):
    path = standalone.standalone_fmu_path("scara", standalone_dir)
    assert standalone.standalone_fmu_state(path) == "built"
    export.verify_fmu(path)
    changed = tmp_path / path.name
    with zipfile.ZipFile(path) as source, zipfile.ZipFile(changed, "w") as target:
        for item in source.infolist():
            data = source.read(item.filename)
            if item.filename.endswith(".c") and "casadi" in item.filename:
                data += b"\n/* edited */\n"
            target.writestr(item, data)
    assert standalone.standalone_fmu_state(changed) == "modified"
    assert standalone.standalone_fmu_state(tmp_path / "none.fmu") == "missing"


# -- same numbers ----------------------------------------------------------------------------------

def test_seed004_sim1_same_numbers_as_the_python_fmus(standalone_run, python_fmu_dir, seed004_sim1):
    python = simulate(seed004_sim1, fmu_dir=python_fmu_dir)
    assert python.completed, python.error
    assert standalone_run.columns == python.columns and len(standalone_run.time) == len(python.time) == 10001
    values, reference = standalone_run.values, python.values
    spans = np.ptp(reference, axis=0)
    assert (spans > 0).all()
    worst = np.max(np.abs(values - reference), axis=0) / spans
    assert worst.max() <= 1e-9, dict(zip(python.columns, worst))
    # the C keeps the Python code's operation order and runs on the same libm: the same bits
    assert np.array_equal(values, reference), "standalone and Python FMUs differ in the last bits"


def _logging_instance(path: Path, tmp_path: Path):
    """An fmpy FMU2Slave whose logger collects the messages."""
    from fmpy import calloc, free, read_model_description
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    unzipped = _unzip(path, tmp_path)
    description = read_model_description(str(unzipped))
    messages: list[tuple[int, str]] = []

    def logger(environment, instance, status, category, message):
        messages.append((status, message.decode()))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=str(unzipped),
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName="checked")
    fmu.instantiate(loggingOn=True, callbacks=callbacks)
    fmu._keep = callbacks  # the callbacks must outlive the instance
    references = {v.name: v.valueReference for v in description.modelVariables}
    return fmu, references, messages


def test_integrators_and_substeps_are_the_python_plants(standalone_dir, tmp_path):
    """The C RK4 and trapezoidal steppers with substeps against plant_models' own (Plant.advance)."""
    path = standalone.standalone_fmu_path("scara", standalone_dir)
    torque = [3.0, -1.0, 2.0, 0.1, 0.2, -0.3]
    for integrator, substeps in (("rk4", 1), ("rk4", 4), ("trapezoidal", 1), ("trapezoidal", 3)):
        model = Scara(integrator=integrator, substeps=substeps, fv=[0.1, 0.2, 0.3], q0=[0.1, -0.2, 0.05])
        model.u[:] = torque
        fmu, vr, _ = _logging_instance(path, tmp_path / f"{integrator}{substeps}")
        fmu.setupExperiment(startTime=0.0)
        fmu.setString([vr["integrator"]], [integrator])
        fmu.setInteger([vr["substeps"]], [substeps])
        fmu.setReal([vr[f"fv[{i}]"] for i in (1, 2, 3)] + [vr[f"q0[{i}]"] for i in (1, 2, 3)],
                    [0.1, 0.2, 0.3, 0.1, -0.2, 0.05])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        inputs = [vr[f"tau[{i}]"] for i in (1, 2, 3)] + [vr[f"tau_dist[{i}]"] for i in (1, 2, 3)]
        outputs = [vr[f"q[{i}]"] for i in (1, 2, 3)] + [vr[f"qd[{i}]"] for i in (1, 2, 3)]
        fmu.setReal(inputs, torque)
        for k in range(300):
            t = k * 1e-3
            model.advance(t, 1e-3)
            fmu.doStep(t, 1e-3)
        assert fmu.getReal(outputs) == model.x.tolist(), (integrator, substeps)
        fmu.terminate()
        fmu.freeInstance()


def test_trapezoidal_failure_is_the_python_plants_message(standalone_dir, tmp_path):
    path = standalone.standalone_fmu_path("scara", standalone_dir)
    fmu, vr, messages = _logging_instance(path, tmp_path)
    fmu.setupExperiment(startTime=0.0)
    fmu.setString([vr["integrator"]], ["trapezoidal"])
    fmu.setReal([vr["fv[1]"]], [1e6])  # stiff: a 1 s step cannot converge by fixed-point iteration
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([vr["tau[1]"]], [1.0])
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 1.0)
    model = Scara(integrator="trapezoidal", fv=[1e6, 0.0, 0.0])
    model.u[0] = 1.0
    with pytest.raises(ValueError) as python_error:
        model.advance(0.0, 1.0)
    assert (3, str(python_error.value)) in messages
    fmu.freeInstance()


def test_reference_profiles_are_the_python_references(standalone_dir, tmp_path):
    """Every profile, before, during and after its motion, against JointReference3."""
    values = {"profile": ["step", "quintic", "sinusoid"], "q0": [0.1, 0.2, 0.3], "q1": [1.0, 2.0, 3.0],
              "t0": [0.5, 1.0, 1.5], "T": [1.0, 2.0, 0.5], "A": [1.0, 0.5, 0.2], "omega": [1.0, 2.0, 3.0],
              "phi": [0.1, -1.5, 2.0]}
    for rotation in range(3):  # every profile on every joint
        chosen = {k: (v[rotation:] + v[:rotation]) for k, v in values.items()}
        model = JointReference3(**chosen)
        fmu, vr, _ = _logging_instance(standalone.standalone_fmu_path("joint_reference_3", standalone_dir),
                                       tmp_path / str(rotation))
        fmu.setupExperiment(startTime=0.0)
        for key, column in chosen.items():
            names = [vr[f"{key}[{i}]"] for i in (1, 2, 3)]
            (fmu.setString if key == "profile" else fmu.setReal)(names, column)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        outputs = [vr[f"{p}[{i}]"] for p in ("q_ref", "qd_ref", "qdd_ref") for i in (1, 2, 3)]
        h = 0.01
        for k in range(400):
            model.evaluate(k * h)
            got = np.array(fmu.getReal(outputs))
            # quintic's s**3 is pow() in Python and s*(s*s) in CasADi's C: a few ulps
            assert np.allclose(got, model.y, rtol=1e-14, atol=1e-14), (rotation, k * h, got - model.y)
            fmu.doStep(k * h, h)
        fmu.terminate()
        fmu.freeInstance()


@pytest.fixture(scope="session")
def linux_only_dir(tmp_path_factory) -> Path:
    """The other standalone models, linux64 only (one Zig target: the session's cache is warm)."""
    from cosim.fmu.standalone import STANDALONE_MODELS

    return _built_once(tmp_path_factory, "standalone_linux", lambda directory: standalone.build_standalone_fmus(
        [m for m in STANDALONE_MODELS if m not in SLICE], directory, platforms=["linux64"]))


TWIN_PARAMETERS = {  # a motion on every output (the defaults are at rest)
    "joint_reference_3r": {"profile": ["sinusoid", "quintic", "step"], "A": [0.3] * 3, "q1": [1.0] * 3},
    "joint_reference_6": {"profile": ["sinusoid", "quintic", "step"] * 2, "A": [0.3] * 6, "q1": [1.0] * 6,
                          "t0": [0.2] * 6},
    "mass_spring_damper_1": {"c": [0.5], "k": [20.0]},
    "mass_spring_damper_3": {"c": [0.5, 1.0, 2.0], "k": [20.0, 5.0, 1.0], "integrator": "trapezoidal", "substeps": 2},
    "scara_pid": {"Ki": [50.0, 20.0, 100.0]},  # its integral: a controller's discrete state in C
    "square_pulse_3": {"period": [0.05, 0.02, 0.1], "duty": [0.3, 0.5, 1.0], "delay": [0.01, 0.0, 0.2],
                       "offset": [0.1, 0.0, -1.0]},
    "square_pulse_3r": {"period": [0.002, 0.03, 0.007], "amplitude": [2.0, -1.0, 0.5]},
    "square_pulse_6": {"period": [0.025] * 6, "delay": [0.0, 0.005, 0.01, 0.015, 0.02, 0.1]},
    # a plant with discrete state beside x (the saturation flags, set in advance): both integrators
    "revolute": {"tau_max": 0.5, "q0": [0.1, 0.4, -0.3], "fv": [1.0, 2.0, 0.5]},
    "revolute_rk4": {"tau_max": 0.8, "integrator": "rk4", "substeps": 2},
    "revolute_dc": {"Vmax": 0.5, "i0": [0.1, -0.2, 0.3]},  # voltages limited; currents are states
}


#: not bit for bit yet: the DC arm's currents (a stiff loop under the trapezoid's iteration)
#: drift by a few ulps per step from the Python plant's (cause not found; 5e-13 relative
#: after 3 steps, far inside the issue's 1e-9 of the range)
TWIN_RTOL = {"revolute_dc": 1e-10}


@pytest.mark.parametrize("name", sorted(TWIN_PARAMETERS))
def test_standalone_model_is_its_python_twin(linux_only_dir, tmp_path, name):
    """Random inputs, 300 steps: the standalone FMU's outputs are the Python model's under
    cosim.adapter.lazy.LazyEvaluation (what the Python FMU runs)."""
    from cosim.adapter.lazy import LazyEvaluation

    values = TWIN_PARAMETERS[name]
    name = name.removesuffix("_rk4")
    model_class = get_model(name)
    model = model_class(**values)
    model.reset(0.0)
    lazy = LazyEvaluation(model, 0.0)
    fmu, vr, _ = _logging_instance(standalone.standalone_fmu_path(name, linux_only_dir), tmp_path)
    fmu.setupExperiment(startTime=0.0)
    for scalar, param, k in model_class.scalar_parameters():
        value = getattr(model.p, param.name)
        element = value.ravel()[k] if param.shape else value
        if param.type is float:
            fmu.setReal([vr[scalar]], [float(element)])
        elif param.type is int:
            fmu.setInteger([vr[scalar]], [int(element)])
        elif param.type is str:
            fmu.setString([vr[scalar]], [str(element)])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    inputs = [vr[n] for port in model_class.inputs for n in port.scalar_names()]
    outputs = [vr[n] for port in model_class.outputs for n in port.scalar_names()]
    rng = np.random.default_rng(7)
    h = 1e-3
    for k in range(300):
        if inputs:
            u = rng.normal(size=len(inputs))
            model.u[:] = u
            lazy.inputs_changed()
            fmu.setReal(inputs, u.tolist())
        expected = lazy.outputs()
        if k == 0:
            first = expected.copy()
        np.testing.assert_allclose(fmu.getReal(outputs), expected, rtol=TWIN_RTOL.get(name, 1e-13), atol=1e-13,
                                   err_msg=f"t = {k * h}")
        lazy.step(k * h, h)
        fmu.doStep(k * h, h)
    assert not np.array_equal(first, lazy.outputs())  # the motion reached the outputs
    fmu.terminate()
    fmu.freeInstance()


# -- bad input, state, several instances -----------------------------------------------------------

@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", [m for m in standalone.STANDALONE_MODELS if get_model(m).inputs])
def test_nonfinite_input_gives_what_the_python_model_gives(request, tmp_path, name, bad):
    """One input element NaN or infinite from step 5 on: the standalone FMU gives the Python
    model's outputs under LazyEvaluation (a clip, a pass-through or a NaN state: the same),
    NaN where NaN, and stays callable; never an abort."""
    from cosim.adapter.lazy import LazyEvaluation

    directory = request.getfixturevalue("standalone_dir" if name in SLICE else "linux_only_dir")
    model_class = get_model(name)
    model = model_class()
    model.reset(0.0)
    lazy = LazyEvaluation(model, 0.0)
    fmu, vr, messages = _logging_instance(standalone.standalone_fmu_path(name, directory), tmp_path / "bad")
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    inputs = [vr[n] for port in model_class.inputs for n in port.scalar_names()]
    outputs = [vr[n] for port in model_class.outputs for n in port.scalar_names()]
    rng = np.random.default_rng(11)
    h = 1e-3
    with np.errstate(all="ignore"):
        for k in range(20):
            u = rng.normal(size=len(inputs))
            if k >= 5:
                u[0] = bad
            model.u[:] = u
            lazy.inputs_changed()
            fmu.setReal(inputs, u.tolist())
            np.testing.assert_allclose(fmu.getReal(outputs), lazy.outputs(), rtol=TWIN_RTOL.get(name, 1e-13),
                                       atol=1e-13, equal_nan=True, err_msg=f"step {k}")
            try:
                lazy.step(k * h, h)
            except ValueError as error:  # the Python FMU's doStep returns fmi2Error with this message
                from fmpy.fmi1 import FMICallException

                with pytest.raises(FMICallException):
                    fmu.doStep(k * h, h)
                assert (3, str(error)) in messages, (str(error), messages)
                break
            fmu.doStep(k * h, h)
    fmu.freeInstance()


def test_bad_parameters_and_calls_are_errors_with_messages(standalone_dir, linux_only_dir, tmp_path):
    from fmpy.fmi1 import FMICallException

    fmu, vr, messages = _logging_instance(standalone.standalone_fmu_path("scara", standalone_dir), tmp_path)
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 1e-3)  # before initialisation
    assert messages[-1] == (3, "fmi2DoStep is not allowed in state instantiated")
    with pytest.raises(FMICallException):
        fmu.setReal([vr["m1"]], [-1.0])
    assert messages[-1] == (3, "scara.m1 = -1 is below its minimum 0")  # the Python model's words
    with pytest.raises(FMICallException):
        fmu.setInteger([vr["substeps"]], [0])
    assert messages[-1] == (3, "scara.substeps = 0 is below its minimum 1")
    with pytest.raises(FMICallException):
        fmu.setReal([vr["q[1]"]], [1.0])
    assert messages[-1] == (3, "q[1] is an output and cannot be set")
    fmu.setString([vr["integrator"]], ["euler"])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    assert messages[-1] == (3, "scara.integrator = 'euler' is not one of: rk4, trapezoidal")
    fmu.freeInstance()

    reference, vr, messages = _logging_instance(
        standalone.standalone_fmu_path("joint_reference_3", standalone_dir), tmp_path / "ref")
    reference.setString([vr["profile[2]"]], ["quintic"])
    reference.setReal([vr["T[2]"]], [0.0])
    reference.enterInitializationMode()
    with pytest.raises(FMICallException):
        reference.exitInitializationMode()
    with pytest.raises(ValueError) as python_error:
        JointReference3(profile=["step", "quintic", "step"], T=[1.0, 0.0, 1.0])
    assert messages[-1] == (3, str(python_error.value))  # the model's own check, traced into the C
    reference.freeInstance()

    pulse, vr, messages = _logging_instance(
        standalone.standalone_fmu_path("square_pulse_3", linux_only_dir), tmp_path / "pulse")
    pulse.setReal([vr["period[2]"]], [0.0])
    pulse.enterInitializationMode()
    with pytest.raises(FMICallException):
        pulse.exitInitializationMode()
    with pytest.raises(ValueError) as python_error:
        get_model("square_pulse_3")(period=[5.0, 0.0, 5.0])
    assert messages[-1] == (3, str(python_error.value)) == (3, "square_pulse_3.period[2] = 0 must be > 0")
    pulse.freeInstance()


def _started(path: Path, tmp_path: Path, name: str):
    fmu, vr, _ = _logging_instance(path, tmp_path / name)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, vr


def test_fmu_state_reset_and_independent_instances(standalone_dir, tmp_path):
    path = standalone.standalone_fmu_path("scara", standalone_dir)
    first, vr = _started(path, tmp_path, "a")
    second, _ = _started(path, tmp_path, "b")
    inputs = [vr["tau[1]"], vr["tau[2]"], vr["tau[3]"]]
    outputs = [vr[f"q[{i}]"] for i in (1, 2, 3)] + [vr[f"qd[{i}]"] for i in (1, 2, 3)]
    first.setReal(inputs, [5.0, -2.0, 40.0])
    second.setReal(inputs, [-5.0, 2.0, 30.0])
    for k in range(100):
        first.doStep(k * 1e-3, 1e-3)
        second.doStep(k * 1e-3, 1e-3)
    state = first.getFMUstate()
    serialized = first.serializeFMUstate(state)
    at_100 = first.getReal(outputs)
    assert at_100 != second.getReal(outputs)  # two instances, two motions

    def run_on(fmu, start):
        for k in range(start, start + 50):
            fmu.doStep(k * 1e-3, 1e-3)
        return fmu.getReal(outputs)

    after = run_on(first, 100)
    first.setFMUstate(state)
    assert first.getReal(outputs) == at_100
    assert run_on(first, 100) == after
    restored = first.deSerializeFMUstate(serialized)
    first.setFMUstate(restored)
    assert run_on(first, 100) == after
    first.freeFMUstate(state)
    first.freeFMUstate(restored)

    first.reset()  # back to the start values: a fresh run gives the fresh run's numbers
    first.setupExperiment(startTime=0.0)
    first.enterInitializationMode()
    first.exitInitializationMode()
    assert first.getReal(outputs) == [0.0] * 6
    fresh, _ = _started(path, tmp_path, "c")
    for fmu in (first, fresh):
        fmu.setReal(inputs, [5.0, -2.0, 40.0])
        for k in range(100):
            fmu.doStep(k * 1e-3, 1e-3)
    assert first.getReal(outputs) == fresh.getReal(outputs) == at_100
    for fmu in (first, second, fresh):
        fmu.terminate()
        fmu.freeInstance()


def test_nan_input_is_what_the_python_fmu_gives(standalone_dir, tmp_path):
    """A NaN torque makes the Python plant's state NaN (Plant.advance); so it does the C plant's."""
    fmu, vr = _started(standalone.standalone_fmu_path("scara", standalone_dir), tmp_path, "nan")
    fmu.setReal([vr["tau[1]"]], [math.nan])
    fmu.doStep(0.0, 1e-3)
    model = Scara()
    model.u[0] = math.nan
    model.advance(0.0, 1e-3)
    got = fmu.getReal([vr[f"q[{i}]"] for i in (1, 2, 3)] + [vr[f"qd[{i}]"] for i in (1, 2, 3)])
    assert np.isnan(got).all() and np.isnan(model.x).all()
    fmu.freeInstance()


def test_run_with_the_standalone_backend(python_fmu_dir, tmp_path):
    """``run_scenario(..., backend="standalone")`` (the CLI's ``--backend standalone``) builds the
    standalone FMUs it needs, runs them, records the kind, and gives the Python FMUs' numbers:
    seed 004 sim 2 (nominal model at 90 %, friction) and sim3_fl (plus the square pulse)."""
    from cosim.study.runner import run_scenario

    cases = ["sim2", "sim3_fl"]
    scenario = load_scenario("seed004_scara", stop_time=3.0, cases=cases)  # the pulse falls at 2.5 s
    python = run_scenario(scenario, cases=cases, fmu_dir=tmp_path / "python")
    ours = run_scenario(scenario, cases=cases, backend="standalone", fmu_dir=tmp_path / "c")
    assert standalone.standalone_fmu_state(standalone.standalone_fmu_path("square_pulse_3", tmp_path / "c")) == "built"
    for case in cases:
        assert ours[case].metadata["backend"] == "standalone" and python[case].metadata["backend"] == "fmu"
        assert ours[case].metadata["fmu_kind"] == "standalone" and python[case].metadata["fmu_kind"] == "python"
        assert ours[case].completed and python[case].completed
        assert ours[case].timeseries.equals(python[case].timeseries), case
        assert ours[case].metrics.equals(python[case].metrics), case  # what the claims are judged on
    assert np.ptp(ours["sim3_fl"].timeseries["dist.tau_dist[1]"]) == 1.0  # the pulse acted


def test_pid_scenario_with_the_standalone_backend(tmp_path):
    """The SCARA under PID (a controller with an integrator state) as standalone FMUs: the
    Python FMUs' numbers, bit for bit."""
    from cosim.study.runner import run_scenario

    scenario = load_scenario("scara_pid_step", stop_time=1.0)
    case = scenario.case_order(None)[0]
    python = run_scenario(scenario, cases=[case], fmu_dir=tmp_path / "python")[case]
    ours = run_scenario(scenario, cases=[case], backend="standalone", fmu_dir=tmp_path / "c")[case]
    assert python.completed and ours.completed
    assert ours.timeseries.equals(python.timeseries)


# -- a C host, no Python ----------------------------------------------------------------------------

def _plan(system, directory: Path, unzipped: dict[str, Path], platform: str, windows: bool = False) -> tuple[str, list[str]]:
    """The C host's plan for ``system`` run on the standalone FMUs; and the recorded columns."""
    from fmpy import read_model_description

    names = [n for n, s in system.components.items() if get_model(s.model).kind != "controller"]
    names += [n for n, s in system.components.items() if get_model(s.model).kind == "controller"]
    index = {n: k for k, n in enumerate(names)}
    references: dict[str, dict[str, int]] = {}
    kinds: dict[str, dict[str, str]] = {}
    outputs: dict[str, list[str]] = {}
    lines = []

    def host_path(path: Path) -> str:
        return "Z:" + str(path).replace("/", "\\") if windows else str(path)

    for name in names:
        model = system.components[name].model
        root = unzipped[model]
        description = read_model_description(str(root))
        references[name] = {v.name: v.valueReference for v in description.modelVariables}
        kinds[name] = {v.name: v.type for v in description.modelVariables}
        outputs[name] = [v.name for v in description.modelVariables if v.causality == "output"]
        identifier = description.coSimulation.modelIdentifier
        suffix = standalone.PLATFORMS[platform].suffix
        library = root / "binaries" / platform / f"{identifier}{suffix}"
        lines.append(f"component {index[name]} {host_path(library)} {description.guid} {name}")
    for name in names:
        for variable, value in system.components[name].parameters.items():
            kind = {"Real": "real", "Integer": "integer", "String": "string"}[kinds[name][variable]]
            text = repr(float(value)) if kind == "real" else str(value)
            lines.append(f"{kind} {index[name]} {references[name][variable]} {text}")
    for connection in system.connections:
        (source, output), (target, input_) = connection.source, connection.target
        lines.append(f"connect {index[source]} {references[source][output]} {index[target]} {references[target][input_]}")
    columns = []
    for name in names:
        for variable in outputs[name]:
            columns.append(f"{name}.{variable}")
            lines.append(f"record {index[name]} {references[name][variable]}")
    lines.append(f"run {system.start_time!r} {system.step!r} {system.steps}")
    plan = directory / ("plan_windows.txt" if windows else "plan.txt")
    plan.write_text("\n".join(lines) + "\n")
    return host_path(plan), columns


def _host_rows(stdout: str) -> np.ndarray:
    return np.array([[float(x) for x in line.split(",")] for line in stdout.splitlines() if line.strip()])


@pytest.fixture(scope="session")
def unzipped_slice(standalone_dir, tmp_path_factory) -> dict[str, Path]:
    into = tmp_path_factory.mktemp("unzipped")
    return {name: _unzip(standalone.standalone_fmu_path(name, standalone_dir), into) for name in SLICE}


@pytest.fixture(scope="session")
def linux_host_rows(unzipped_slice, seed004_sim1, tmp_path_factory):
    work = tmp_path_factory.mktemp("host_linux")
    host = work / "host"
    _zig("-target", "x86_64-linux-gnu.2.17", "-O2", "-std=c99", "-I", str(standalone.codegen.RUNTIME_DIR),
         "-o", str(host), str(HOSTS / "fmi2_host.c"), "-ldl")
    plan, columns = _plan(seed004_sim1, work, unzipped_slice, "linux64")
    done = subprocess.run([str(host), plan], check=False, capture_output=True, text=True, env={"PATH": os.environ.get("PATH", "")})
    assert done.returncode == 0, done.stderr
    return _host_rows(done.stdout), columns


def test_c_host_runs_seed004_sim1_linux64(linux_host_rows, standalone_run):
    rows, columns = linux_host_rows
    assert rows.shape == (len(standalone_run.time), 1 + len(columns))
    np.testing.assert_array_equal(rows[:, 0], standalone_run.time)
    ours = standalone_run.values[:, [standalone_run.columns.index(c) for c in columns]]
    assert sorted(columns) == sorted(standalone_run.columns)
    assert np.max(np.abs(rows[:, 1:] - ours)) <= 1e-12


def test_c_host_runs_seed004_sim1_win64_under_wine(linux_host_rows, unzipped_slice, seed004_sim1, tmp_path):
    wine = shutil.which("wine") or shutil.which("wine64")
    if wine is None:
        pytest.skip("wine is not installed (Debian: apt-get install wine wine64); the win64 binaries are "
                    "checked as files only")
    host = tmp_path / "host.exe"
    _zig("-target", "x86_64-windows-gnu", "-O2", "-std=c99", "-I", str(standalone.codegen.RUNTIME_DIR),
         "-o", str(host), str(HOSTS / "fmi2_host.c"), cwd=tmp_path)
    plan, columns = _plan(seed004_sim1, tmp_path, unzipped_slice, "win64", windows=True)
    done = subprocess.run([wine, str(host), plan], check=False, capture_output=True, text=True,
                          env={**os.environ, "WINEDEBUG": "-all"}, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = _host_rows(done.stdout)
    linux_rows, linux_columns = linux_host_rows
    assert columns == linux_columns and rows.shape == linux_rows.shape
    # MinGW's sin/cos are not glibc's (one ulp now and then): 1e-12, not bits
    assert np.max(np.abs(rows - linux_rows)) <= 1e-12


# -- the binaries as files ------------------------------------------------------------------------

ALLOWED_IMPORTS = {
    "ELF": {"libc.so.6", "libm.so.6"},
    "PE": {"kernel32.dll"},  # plus the UCRT's api-ms-win-crt-*.dll
    "MACHO": {"/usr/lib/libSystem.B.dylib"},
}


def _check_binary(path: Path, fmt: str, arch: str) -> None:
    import lief

    binary = lief.parse(str(path))
    assert binary is not None, path
    if fmt == "ELF":
        assert isinstance(binary, lief.ELF.Binary)
        assert binary.header.machine_type == getattr(lief.ELF.ARCH, arch)
        assert set(binary.libraries) <= ALLOWED_IMPORTS["ELF"], binary.libraries
        versions = {s.symbol_version.symbol_version_auxiliary.name for s in binary.imported_symbols
                    if s.has_version and s.symbol_version.has_auxiliary_version}
        glibc = [tuple(int(p) for p in v.split("_")[1].split(".")) for v in versions if v.startswith("GLIBC_")]
        assert glibc and max(glibc) <= (2, 17), versions
        exported = {s.name for s in binary.exported_functions}
    elif fmt == "PE":
        assert isinstance(binary, lief.PE.Binary)
        assert binary.header.machine == lief.PE.Header.MACHINE_TYPES.AMD64
        imports = {i.name.lower() for i in binary.imports}
        assert {i for i in imports if not i.startswith("api-ms-win-crt-")} <= ALLOWED_IMPORTS["PE"], imports
        exported = {e.name for e in binary.get_export().entries}
    else:
        assert isinstance(binary, lief.MachO.Binary)
        assert binary.header.cpu_type == getattr(lief.MachO.Header.CPU_TYPE, arch)
        loaded = {c.name for c in binary.commands if c.command == lief.MachO.LoadCommand.TYPE.LOAD_DYLIB}
        assert loaded <= ALLOWED_IMPORTS["MACHO"], loaded  # (the library's own name is ID_DYLIB)
        exported = {s.name.lstrip("_") for s in binary.exported_functions}
    missing = set(FMI2_FUNCTIONS) - exported
    assert not missing, (path, sorted(missing))
    assert not {e for e in exported if e.startswith("fmi2")} - set(FMI2_FUNCTIONS)


def test_every_fmi2_platform_binary(unzipped_slice):
    for root in unzipped_slice.values():
        identifier = root.name
        _check_binary(root / "binaries" / "linux64" / f"{identifier}.so", "ELF", "X86_64")
        _check_binary(root / "binaries" / "win64" / f"{identifier}.dll", "PE", "AMD64")
        _check_binary(root / "binaries" / "darwin64" / f"{identifier}.dylib", "MACHO", "X86_64")


def test_arm64_binaries(unzipped_slice, tmp_path):
    """The FMI 3.0 platforms of arm64 (aarch64-linux, aarch64-darwin) from the same sources."""
    root = unzipped_slice["scara"]
    sources = root / "sources"
    linux = standalone.compile_binary(sources, "robocosim_scara_c.c", "aarch64-linux", tmp_path / "a.so")
    darwin = standalone.compile_binary(sources, "robocosim_scara_c.c", "aarch64-darwin", tmp_path / "a.dylib")
    _check_binary(linux, "ELF", "AARCH64")
    _check_binary(darwin, "MACHO", "ARM64")


def test_linux_binary_loads_without_python_libraries(unzipped_slice):
    """Loaded with ctypes, the linux64 library pulls in nothing beyond libc and libm."""
    library = ctypes.CDLL(str(unzipped_slice["scara"] / "binaries" / "linux64" / "robocosim_scara_c.so"))
    library.fmi2GetVersion.restype = ctypes.c_char_p
    assert library.fmi2GetVersion() == b"2.0"


# -- fmpy's source build -----------------------------------------------------------------------------

def test_fmpy_source_build_gives_the_same_numbers(standalone_dir, standalone_run, seed004_sim1, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("fmpy's source build needs cmake")
    from fmpy.build import build_platform_binary

    rebuilt = tmp_path / "rebuilt"
    rebuilt.mkdir()
    env_cc = os.environ.get("CC")
    if shutil.which("cc") is None and env_cc is None:  # no system compiler: Zig's, via a wrapper
        wrapper = tmp_path / "zigcc"
        wrapper.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m ziglang cc "$@"\n')
        wrapper.chmod(0o755)
        os.environ["CC"] = str(wrapper)
    try:
        for name in SLICE:
            path = standalone.standalone_fmu_path(name, standalone_dir)
            unzipped = tmp_path / name
            with zipfile.ZipFile(path) as archive:
                archive.extractall(unzipped)
            prebuilt = unzipped / "binaries" / "linux64" / f"robocosim_{name}_c.so"
            prebuilt.unlink()
            (tmp_path / f"build_{name}").mkdir()
            build_platform_binary(unzipped, build_dir=tmp_path / f"build_{name}")
            assert prebuilt.is_file()
            shutil.make_archive(str(rebuilt / f"robocosim_{name}_c"), "zip", unzipped)
            (rebuilt / f"robocosim_{name}_c.zip").rename(rebuilt / f"robocosim_{name}_c.fmu")
    finally:
        if env_cc is None:
            os.environ.pop("CC", None)
    recording = run_standalone(seed004_sim1, rebuilt)
    assert recording.completed, recording.error
    spans = np.ptp(standalone_run.values, axis=0)
    assert np.max(np.abs(recording.values - standalone_run.values) / spans) <= 1e-9


# -- one source of truth: an edit of the Python code reaches the C ------------------------------------

#: per model family that generates: one constant in its Python code, old -> new text
SINGLE_SOURCE_EDITS = {
    "SCARA (plant; also the computed torque's nominal model)":
        ("plant_models/scara.py", "self._b = (p.m2 / 2 + p.m3)", "self._b = (p.m2 / 3 + p.m3)"),
    "references": ("controller_models/references.py", "(10.0 - 15.0 * s + 6.0 * s * s)",
                   "(10.0 - 15.0 * s + 6.5 * s * s)"),
    "disturbances": ("plant_models/disturbances.py", "offset + ops.if_else(high, amplitude, 0.0)",
                     "offset + ops.if_else(high, 0.5 * amplitude, 0.0)"),
    "computed torque": ("controller_models/computed_torque.py", "kd * (vr - v) + kp * (r - x)",
                        "kd * (vr - v) + 0.5 * kp * (r - x)"),
    "PID": ("controller_models/pid.py", "command = kp * e + kd * (vr - v) + ki * integral",
            "command = kp * e + 0.5 * kd * (vr - v) + ki * integral"),
    "revolute arm": ("plant_models/revolute.py", "a3 = -2.0 * p.m2 * reach * self._l2 * s3",
                     "a3 = -2.5 * p.m2 * reach * self._l2 * s3"),
}

#: the models the edits reach, with start values that make every output move
SINGLE_SOURCE_MODELS = {
    "scara": {},
    "joint_reference_3": {f"{key}[{i}]": value for i in (1, 2, 3)
                          for key, value in (("profile", "quintic"), ("q1", 1.0), ("T", 0.2 * i), ("t0", 0.0))},
    "square_pulse_3": {"period[1]": 0.05, "period[2]": 0.1, "period[3]": 0.02},
    "scara_computed_torque": {},
    "scara_pid": {"Ki[1]": 10.0},
    "revolute": {"qd0[1]": 2.0, "q0[3]": 0.5},
}

_TWIN_SCRIPT = r"""
import json, sys
from pathlib import Path
import numpy as np
import fmpy
import cosim
from cosim.core.catalog import get_model
from cosim.fmu.build import build_fmus, fmu_path
from cosim.fmu.standalone import build_standalone_fmus, standalone_fmu_path

plan, out = json.loads(sys.argv[1]), Path(sys.argv[2])
build_fmus(list(plan), out, force=True)
build_standalone_fmus(list(plan), out, platforms=["linux64"])
result = {"cosim": cosim.__file__}
for name, start in plan.items():
    cls = get_model(name)
    inputs = [n for port in cls.inputs for n in port.scalar_names()]
    outputs = [n for port in cls.outputs for n in port.scalar_names()]
    t = np.round(np.arange(301) * 1e-3, 12)
    signals = None
    if inputs:
        signals = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in inputs])
        signals["time"] = t
        rng = np.random.default_rng(3)
        for n in inputs:
            signals[n] = rng.normal(size=len(t))
    for kind, path in (("python", fmu_path(name, out)), ("standalone", standalone_fmu_path(name, out))):
        run = fmpy.simulate_fmu(str(path), stop_time=0.3, step_size=1e-3, output_interval=1e-3,
                                start_values=start, input=signals, output=outputs)
        result[f"{name}/{kind}"] = np.column_stack([run[n] for n in outputs]).tolist()
if len(sys.argv) > 3:  # FMUs built before the edit: stale now, and rebuilt where a run needs them
    from cosim.fmu.standalone import ensure_standalone_fmus, standalone_fmu_state
    older = Path(sys.argv[3])
    result["states"] = {n: standalone_fmu_state(standalone_fmu_path(n, older)) for n in plan}
    ensure_standalone_fmus(list(plan), older)
    result["rebuilt"] = {n: standalone_fmu_state(standalone_fmu_path(n, older)) for n in plan}
print(json.dumps(result))
"""


def _twin_outputs(root: Path, out: Path, older: Path | None = None) -> dict[str, Any]:
    env = dict(os.environ, PYTHONPATH=str(root))
    env.pop("ROBOCOSIM_FMU_DIR", None)
    done = subprocess.run([sys.executable, "-c", _TWIN_SCRIPT, json.dumps(SINGLE_SOURCE_MODELS), str(out)]
                          + ([str(older)] if older else []),
                          cwd=root, env=env, check=False, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.splitlines()[-1])
    assert Path(result.pop("cosim")).resolve().is_relative_to(root.resolve())  # the copy ran, not ours
    return {key: value if key in ("states", "rebuilt") else np.array(value) for key, value in result.items()}


def test_one_constant_edited_in_the_python_code_changes_both_fmus_alike(package_copy, tmp_path):
    """For each family that generates (SCARA, references, disturbances, computed torque, PID,
    revolute arm), one constant of its Python code edited in a copy of
    the tree: after ``build``, the Python FMU's outputs change, and the standalone FMU's
    outputs are still the Python FMU's (to 1e-12), before and after: the C is generated from
    the edited code, not typed again."""
    before = _twin_outputs(package_copy, tmp_path / "before")
    for family, (relative, old, new) in SINGLE_SOURCE_EDITS.items():
        path = package_copy / relative
        text = path.read_text()
        assert text.count(old) == 1, (family, old)
        path.write_text(text.replace(old, new))
    after = _twin_outputs(package_copy, tmp_path / "after", older=tmp_path / "before")
    # the digest check: what was built from the unedited code is stale, and a run rebuilds it
    assert set(after.pop("states").values()) == {"stale"}
    assert set(after.pop("rebuilt").values()) == {"built"}
    for name in SINGLE_SOURCE_MODELS:
        python_before, python_after = before[f"{name}/python"], after[f"{name}/python"]
        assert np.ptp(python_before, axis=0).max() > 0, name  # the outputs move
        assert np.abs(python_after - python_before).max() > 1e-6, name  # the edit changed the model
        for outputs, python in ((before, python_before), (after, python_after)):
            np.testing.assert_allclose(outputs[f"{name}/standalone"], python, rtol=1e-12, atol=1e-12, err_msg=name)


# -- other engines: exported SSPs of standalone FMUs ---------------------------------------------------

SSP_STEP, SSP_STEPS = 1e-3, 500  # 0.5 s
SSP_Q = [f"plant.q[{i}]" for i in (1, 2, 3)]


@pytest.fixture(scope="session")
def standalone_ssps(standalone_dir, python_fmu_dir, tmp_path_factory):
    """case -> (the standalone .ssp, our master on it, our master on the Python FMUs' .ssp)."""
    from helpers.engines import run_robocosim

    from cosim.study.export import export_scenario_ssp

    directory = tmp_path_factory.mktemp("standalone_ssp")
    result = {}
    for case in ("sim1", "sim3_fl"):
        ours = export_scenario_ssp("seed004_scara", case, [], directory / f"{case}_c.ssp", fmu_dir=standalone_dir,
                                   stop_time=SSP_STEPS * SSP_STEP, standalone=True)
        python = export_scenario_ssp("seed004_scara", case, [], directory / f"{case}.ssp", fmu_dir=python_fmu_dir,
                                     stop_time=SSP_STEPS * SSP_STEP)
        result[case] = (ours, run_robocosim(ours, SSP_STEP, SSP_STEPS, SSP_Q),
                        run_robocosim(python, SSP_STEP, SSP_STEPS, SSP_Q))
    return result


@pytest.mark.parametrize("case", ["sim1", "sim3_fl"])
def test_standalone_ssp_carries_the_c_fmus_and_runs_as_the_python_ssp(standalone_ssps, case):
    path, ours, python = standalone_ssps[case]
    with zipfile.ZipFile(path) as archive:
        fmus = [n for n in archive.namelist() if n.endswith(".fmu")]
    assert fmus and all(n.endswith("_c.fmu") for n in fmus), fmus
    assert np.abs(ours.values - python.values).max() <= 1e-9


@pytest.mark.parametrize("engine", ["libcosim", "ecos", "ecos-cli", "fmpy"])
@pytest.mark.parametrize("case", ["sim1", "sim3_fl"])
def test_other_engines_run_the_standalone_ssp(standalone_ssps, case, engine, monkeypatch):
    """libcosim and ecos run the standalone SSP as our Jacobi to 1e-9 (ecos's command line
    writes six decimals); fmpy's simulate_ssp as our Jacobi started from zero inputs, as for
    the Python FMUs (tests/test_engines.py)."""
    from helpers import engines

    reason = engines.available(engine)
    if reason:
        pytest.skip(reason)
    path, ours, _ = standalone_ssps[case]
    if engine == "libcosim":
        theirs = engines.run_libcosim(path, SSP_STEP, SSP_STEPS, SSP_Q)
        assert np.abs(theirs.values - ours.values).max() <= 1e-9
    elif engine == "ecos":
        theirs = engines.run_ecos(path, SSP_STEP, SSP_STEPS, SSP_Q)
        assert np.abs(theirs.values - ours.values).max() <= 1e-9
    elif engine == "ecos-cli":
        theirs = engines.run_ecos_cli(path, SSP_STEP, SSP_STEPS, SSP_Q)
        rows = len(theirs.time)
        assert rows >= SSP_STEPS
        assert np.abs(theirs.values - ours.values[:rows]).max() <= 0.5e-6 + 1e-12
    else:
        engines.fmpy_sets_strings(monkeypatch)
        theirs = engines.run_fmpy(path, SSP_STEP, SSP_STEPS, SSP_Q, strings=True)
        engines.jacobi_from_zero_inputs(monkeypatch)
        zero_start = engines.run_robocosim(path, SSP_STEP, SSP_STEPS, SSP_Q)
        assert np.abs(theirs.values - zero_start.values[1:]).max() <= 1e-9


# -- list, info, build: the CLI ------------------------------------------------------------------------

def test_list_and_info_show_the_standalone_fmus(standalone_dir, tmp_path, capsys, monkeypatch):
    from cosim import cli

    assert cli.main(["list", "--models", "--fmu-dir", str(standalone_dir)]) == 0
    lines = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines() if line.startswith("  ")}
    assert lines["scara"][3] == "c:built" and lines["scara"][2] == "-"  # no Python FMU there
    assert lines["scara_pid"][3] == "c:-"  # generates, not built there
    assert lines["continuum"][3] == "c:n/a"  # does not generate yet
    copy = tmp_path / "copy"
    copy.mkdir()
    original = standalone.standalone_fmu_path("scara", standalone_dir)
    with zipfile.ZipFile(original) as source, zipfile.ZipFile(copy / original.name, "w") as target:
        for item in source.infolist():
            data = source.read(item.filename)
            target.writestr(item, data + b"\n" if item.filename.endswith("modelDescription.xml") else data)
    assert cli.main(["list", "--models", "--fmu-dir", str(copy)]) == 0
    lines = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines() if line.startswith("  ")}
    assert lines["scara"][3] == "c:modified"
    monkeypatch.setenv("ROBOCOSIM_FMU_DIR", str(standalone_dir))
    assert cli.main(["info", "scara"]) == 0
    assert "standalone C: robocosim_scara_c.fmu, FMI 2.0 co-simulation (built in" in capsys.readouterr().out
    assert cli.main(["info", "continuum"]) == 0
    assert "standalone C: not generated yet" in capsys.readouterr().out


def test_build_of_a_model_that_does_not_generate_is_one_line_naming_it(tmp_path, capsys):
    from cosim import cli

    assert cli.main(["build", "--standalone", "--platform", "linux64", "--out", str(tmp_path), "continuum"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("robocosim: ") and "continuum: its code does not trace" in err[0], err
    # the basic FLC's inference runs in numpy on floats only: its trace gives a constant NaN,
    # which is refused rather than packaged as an FMU that outputs NaN
    assert cli.main(["build", "--standalone", "--platform", "linux64", "--out", str(tmp_path), "revolute_flc"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "revolute_flc: output[0] traced to the constant nan" in err[0], err
    assert not (tmp_path / "robocosim_revolute_flc_c.fmu").exists()
    assert cli.main(["build", "--standalone", "--platform", "linux64", "--out", str(tmp_path),
                     "square_pulse_6", "band_limited_noise_6"]) == 1
    captured = capsys.readouterr()
    assert "square_pulse_6_c.fmu  ok" in captured.out
    errors = captured.err.strip().splitlines()
    assert errors[0].startswith("robocosim: band_limited_noise_6: ") and "1 of 2 model(s)" in errors[1], errors


def test_sweep_with_the_standalone_backend_gives_the_python_fmus_table(tmp_path):
    """``sweep(..., backend="standalone")`` (the CLI's ``sweep --backend standalone``): a grid
    over a plant parameter, in this process, gives the Python FMUs' table value for value."""
    from cosim.study.sweep import sweep

    options = {"cases": ["run"], "grid": ["plant.fv=0,0.5"], "stop_time": 0.3, "workers": 0}
    python = sweep("scara_pid_step", backend="fmu", fmu_dir=tmp_path / "python", **options)
    ours = sweep("scara_pid_step", backend="standalone", fmu_dir=tmp_path / "c", **options)
    assert len(ours) == len(python) == 2 and (ours["status"] == "completed").all()
    numeric = [c for c in python.columns if python[c].dtype.kind == "f" and c != "wall_time_s"]
    assert numeric
    pd_testing = pytest.importorskip("pandas").testing
    pd_testing.assert_frame_equal(ours[numeric], python[numeric])
    assert standalone.standalone_fmu_state(standalone.standalone_fmu_path("scara_pid", tmp_path / "c")) == "built"
