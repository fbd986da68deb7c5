"""The FMU boundary: the adapter's containment of exceptions and interrupts, pythonfmu 0.7's
defects worked around, the value-reference layout and the lazy-evaluation rule.

Whatever can corrupt the process runs in a subprocess, whose exit code is the verdict: a
memory error shows up as a crash there (often only at a later garbage collection or at
exit, which the scripts force), not as a failed assertion here.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ElementTree
import zipfile

import numpy as np
import pytest

from cosim.adapter.layout import VariableSpec, check_value_reference_layout, variable_layout
from cosim.adapter.lazy import LazyEvaluation
from cosim.core.catalog import get_model, models
from cosim.fmu.build import model_description

# -- helpers ------------------------------------------------------------------------------------

PRELUDE = """
import gc, os, random, signal, subprocess, sys, threading, weakref
# Python's default SIGINT handling even when started from a background job (which passes
# SIGINT on as ignored, and Python then leaves it ignored): these scripts are about Ctrl-C
signal.signal(signal.SIGINT, signal.default_int_handler)
import numpy as np
from cosim.core.catalog import get_model
from cosim.engine.components import FmuCache
from cosim.engine.fmi2 import Fmi2CoSimulationComponent
from cosim.fmu.build import fmu_path
from cosim.adapter.fmi2 import Fmi2ModelSlave
from cosim.engine.system import ComponentSpec, component_variables
FMU_DIR = sys.argv[1]

def component(model, name="c", parameters=None):
    variables = component_variables(ComponentSpec(name, model=model))
    cache = FmuCache()
    c = Fmi2CoSimulationComponent(name, variables, fmu_path(model, FMU_DIR), parameters or {}, cache)
    c.connect_inputs([n for n, v in variables.items() if v.causality == "input"])
    c.start(0.0, 1e9)
    return c, cache

slaves = []  # weak references to every slave instance created, to check they are freed
original_init = Fmi2ModelSlave.__init__
def tracking_init(self, **kwargs):
    original_init(self, **kwargs)
    slaves.append(weakref.ref(self))
Fmi2ModelSlave.__init__ = tracking_init

def all_slaves_freed():
    gc.collect()
    return all(ref() is None for ref in slaves)
"""


def run_script(body: str, fmu_dir, timeout: float = 240) -> subprocess.CompletedProcess:
    """Run PRELUDE + ``body`` in a fresh interpreter; a crash is a non-zero exit code."""
    code = PRELUDE + textwrap.dedent(body)
    return subprocess.run([sys.executable, "-X", "faulthandler", "-c", code, str(fmu_dir)],
                          capture_output=True, text=True, timeout=timeout)


def assert_healthy(result: subprocess.CompletedProcess) -> list[str]:
    assert result.returncode == 0, f"exit code {result.returncode}\n{result.stdout}\n{result.stderr[-3000:]}"
    return result.stdout.split()


# -- containment: no exception reaches pythonfmu's wrapper -------------------------------------------


class Escape(BaseException):
    """A BaseException that is neither an Exception nor an interrupt."""


@pytest.mark.parametrize("raised", ["SystemExit(3)", "GeneratorExit()", "Escape('boom')"])
def test_a_base_exception_in_a_model_fails_the_fmu_cleanly(fmu_dir, raised):
    """A model raising a BaseException (not an Exception) fails the FMU with its message;
    twenty such FMUs, a full garbage collection and the exit leave the process healthy."""
    result = run_script(f"""
        class Escape(BaseException):
            pass
        scara = get_model("scara")
        def advance(self, t, dt):
            raise {raised}
        scara.advance = advance
        from cosim.core.errors import SimulationError
        for _ in range(20):
            c, cache = component("scara")
            try:
                c.do_step(0.0, 1e-3)
                print("no-error")
            except SimulationError as error:
                print("error:" + str(error).replace(" ", "_"))
            try:
                c.do_step(1e-3, 1e-3)
            except SimulationError as error:
                print("again:" + ("cannot_step" if "cannot step" in str(error) else "?"))
            assert np.isnan(c.get_outputs()).all()
            c.close()
            cache.cleanup()
        print("freed" if all_slaves_freed() else "leaked")
    """, fmu_dir)
    words = assert_healthy(result)
    assert words.count("freed") == 1
    errors = [w for w in words if w.startswith("error:")]
    assert len(errors) == 20 and "no-error" not in words
    assert all(w.startswith("error:c:_fmi2DoStep_failed_at_t_=_0_s") for w in errors)
    if raised.startswith("Escape"):
        assert all(w.endswith(":_boom") for w in errors)
    assert words.count("again:cannot_step") == 20


def test_keyboard_interrupt_inside_an_fmu_reaches_the_host_as_an_interrupt(fmu_dir):
    """Ctrl-C raised inside the model's code (default SIGINT handler): the adapter stops the
    FMU, logs no error and raises SIGINT again, so that the host gets KeyboardInterrupt right
    after the FMI call -- not an FMU failure, not a crash."""
    result = run_script("""
        scara = get_model("scara")
        calls = []
        def advance(self, t, dt):
            calls.append(t)
            if len(calls) % 3 == 0:
                raise KeyboardInterrupt
        scara.advance = advance
        for _ in range(20):
            c, cache = component("scara")
            try:
                for k in range(10):
                    c.set_inputs(np.zeros(6)); c.get_outputs(); c.do_step(k * 1e-3, 1e-3)
                print("not-interrupted")
            except KeyboardInterrupt:
                print("interrupted")
            except Exception as error:
                print("failure:", error)
            assert not [m for m in c.messages if m.startswith(("[error]", "[fatal]"))], c.messages
            c.close()
            cache.cleanup()
            calls.clear()
        print("freed" if all_slaves_freed() else "leaked")
    """, fmu_dir)
    words = assert_healthy(result)
    assert words.count("interrupted") == 20, result.stdout
    assert words[-1] == "freed"


@pytest.mark.parametrize("raised", ["KeyboardInterrupt", "RuntimeError('escaped')"])
def test_an_exception_escaping_into_pythonfmus_wrapper_frees_nothing_alive(fmu_dir, raised):
    """An exception raised where the adapter cannot catch it -- on entry to an FMI entry point,
    as a signal can be -- reaches pythonfmu's wrapper, which then releases the slave, its
    class and its log queue once too often. The adapter's spare references absorb that:
    later calls, terminate, free, garbage collection and exit stay healthy, and the slaves
    are still freed in the end. A KeyboardInterrupt is reported to the host as one."""
    result = run_script(f"""
        from cosim.core.errors import SimulationError
        original = Fmi2ModelSlave.do_step
        def do_step(self, t, h):  # replaces the entry point itself: nothing contains this
            raise {raised}
        for _ in range(20):
            c, cache = component("scara")
            Fmi2ModelSlave.do_step = do_step
            try:
                c.set_inputs(np.zeros(6)); c.get_outputs(); c.do_step(0.0, 1e-3)
                print("nothing")
            except KeyboardInterrupt:
                print("interrupted")
            except SimulationError as error:
                print("failure" if "escaped" in str(error) else "other-failure")
            finally:
                Fmi2ModelSlave.do_step = original
            c.get_outputs()  # the wrapper still uses its (over-released) instance
            c.close()
            cache.cleanup()
            gc.collect()
        print("freed" if all_slaves_freed() else "leaked")
    """, fmu_dir)
    words = assert_healthy(result)
    expected = "interrupted" if raised == "KeyboardInterrupt" else "failure"
    assert words.count(expected) == 20, result.stdout
    assert words[-1] == "freed"


def test_sigint_at_random_moments_of_fmu_calls_is_an_interrupt_and_never_a_crash(fmu_dir):
    """Real SIGINTs, delivered at random moments of a closed loop of FMU calls, with Python's
    default handler (a host that does not defer signals as cosim.engine.interrupts does): every one
    ends the loop with KeyboardInterrupt; none is an FMU failure; the process stays healthy.
    Some arrive while the FMU's Python code runs (contained by the adapter), some on entry
    to it (reaching pythonfmu's wrapper, absorbed by the spare references), some in the
    host's code."""
    result = run_script("""
        from cosim.core.errors import SimulationError
        random.seed(4)
        outcomes = {"interrupted": 0, "failure": 0, "not-interrupted": 0}
        for _ in range(40):
            ctl, cache1 = component("scara_computed_torque", "ctl")
            plant, cache2 = component("scara", "plant")
            try:  # another process sends it: a thread of ours would need the GIL to, which the FMU calls hold
                killer = subprocess.Popen(["sh", "-c", f"sleep {random.uniform(0.0, 0.03):.4f}; kill -INT {os.getpid()}"])
                t = 0.0
                for k in range(200000):
                    y = plant.get_outputs()
                    ctl.set_inputs(np.concatenate([[0.5, -0.2, 0.1], np.zeros(6), y]))
                    tau = ctl.get_outputs()
                    plant.set_inputs(np.concatenate([tau, np.zeros(3)]))
                    ctl.do_step(t, 1e-3); plant.do_step(t, 1e-3); t += 1e-3
                outcomes["not-interrupted"] += 1
            except KeyboardInterrupt:
                outcomes["interrupted"] += 1
            except SimulationError as error:
                outcomes["failure"] += 1
                print("failure:", error, file=sys.stderr)
            killer.wait()
            if any("Fatal py exception" in m for c in (ctl, plant) for m in c.messages):
                outcomes["escaped"] = outcomes.get("escaped", 0) + 1  # on entry: absorbed
            for c, cache in ((ctl, cache1), (plant, cache2)):
                c.close()
                cache.cleanup()
        print(*(f"{k}={v}" for k, v in outcomes.items()))
        print("freed" if all_slaves_freed() else "leaked")
    """, fmu_dir)
    words = assert_healthy(result)
    assert "interrupted=40" in words, result.stdout + result.stderr[-2000:]
    assert words[-1] == "freed"


def test_repeated_load_and_free_cycles(fmu_dir):
    """Instantiating and freeing the same FMUs many times in one process (each instance
    re-runs the FMU script, pythonfmu#228) frees every slave and ends healthily."""
    result = run_script("""
        for k in range(30):
            for model in ("joint_reference_3", "scara_computed_torque", "scara"):
                c, cache = component(model)
                c.get_outputs(); c.do_step(0.0, 1e-3)
                c.close()
                cache.cleanup()
        print("freed" if all_slaves_freed() else "leaked")
    """, fmu_dir)
    assert assert_healthy(result) == ["freed"]


def test_the_adapter_finds_the_library_it_runs_in(fmu_dir):
    """The exit-time work-around (``_release_pythonfmu_state``) calls pythonfmu 0.7's
    ``finalizePythonInterpreter`` of the library the slave runs in: that library must be
    found, loaded, from the slave's resources folder and class name, and export it."""
    import _ctypes
    import gc

    from cosim.adapter.fmi2 import Fmi2ModelSlave
    from cosim.adapter.hosting import loaded_library
    from cosim.engine.components import FmuCache
    from cosim.engine.fmi2 import Fmi2CoSimulationComponent
    from cosim.engine.system import ComponentSpec, component_variables
    from cosim.fmu.build import fmu_path

    cache = FmuCache()
    c = Fmi2CoSimulationComponent("c", component_variables(ComponentSpec("c", model="scara")), fmu_path("scara", fmu_dir),
                     {}, cache)
    try:
        c.start(0.0, 1.0)
        slave = next(o for o in gc.get_objects() if isinstance(o, Fmi2ModelSlave) and o.instance_name == "c")
        library = loaded_library(slave.resources, type(slave).__name__)
        assert library is not None and hasattr(library, "finalizePythonInterpreter")
        _ctypes.dlclose(library._handle)
        assert loaded_library(str(fmu_dir / "nowhere" / "resources"), "robocosim_scara") is None
    finally:
        c.close()
        cache.cleanup()


# -- the value-reference layout -----------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(models()))
def test_value_reference_layout_of_every_model(name):
    """Reals first, inputs then outputs; value reference = position = ModelStructure index - 1,
    as written in modelDescription.xml."""
    model_class = get_model(name)
    specs = variable_layout(model_class)
    check_value_reference_layout(specs)
    root = ElementTree.fromstring(model_description(model_class, "{0}"))
    variables = root.find("ModelVariables").findall("ScalarVariable")
    assert [int(v.get("valueReference")) for v in variables] == list(range(len(specs)))
    kinds = [next(iter(v)).tag for v in variables]
    n_real = kinds.count("Real")
    assert kinds[:n_real] == ["Real"] * n_real
    causality = [v.get("causality") for v in variables]
    n_in = sum(1 for s in specs if s.role == "input")
    n_out = sum(1 for s in specs if s.role == "output")
    assert causality[:n_in] == ["input"] * n_in
    assert causality[n_in:n_in + n_out] == ["output"] * n_out
    for unknown in root.find("ModelStructure").iter("Unknown"):
        index = int(unknown.get("index"))
        assert variables[index - 1].get("causality") == "output"
        assert int(variables[index - 1].get("valueReference")) == index - 1


def test_the_layout_check_rejects_other_layouts():
    specs = variable_layout(get_model("scara_pid"))

    def renumbered(items: list[VariableSpec]) -> list[VariableSpec]:
        from dataclasses import replace

        return [replace(s, value_reference=i) for i, s in enumerate(items)]

    with pytest.raises(ValueError, match="value reference"):
        check_value_reference_layout([specs[1], specs[0], *specs[2:]])
    with pytest.raises(ValueError, match="out of order"):  # an output before an input
        n_in = sum(1 for s in specs if s.role == "input")
        check_value_reference_layout(renumbered([specs[n_in], *specs[:n_in], *specs[n_in + 1:]]))
    integer = next(i for i, s in enumerate(specs) if s.type != "Real")
    with pytest.raises(ValueError, match="Real prefix"):  # a non-Real before the last Real
        check_value_reference_layout(renumbered([specs[integer], *specs[:integer], *specs[integer + 1:]]))


def test_the_fmu_carries_the_adapter_that_checks_the_layout(fmu_dir):
    from cosim.fmu.build import fmu_path

    with zipfile.ZipFile(fmu_path("scara", fmu_dir)) as archive:
        shipped = archive.read("resources/cosim/adapter/layout.py").decode()
        names = set(archive.namelist())
    assert "def check_value_reference_layout" in shipped
    assert {f"resources/cosim/adapter/{m}" for m in ("__init__.py", "fmi2.py", "lazy.py", "hosting.py")} <= names


# -- the lazy-evaluation rule --------------------------------------------------------------------


class Counting:
    """A model stand-in that counts evaluate/advance calls."""

    def __init__(self, feedthrough: bool) -> None:
        self.feedthrough = feedthrough
        self.u = np.zeros(1)
        self.y = np.zeros(1)
        self.calls: list[tuple[str, float]] = []

    def evaluate(self, t: float) -> None:
        self.calls.append(("evaluate", t))
        self.y[0] = self.u[0] + t

    def advance(self, t: float, dt: float) -> None:
        self.calls.append(("advance", t))


@pytest.mark.parametrize("feedthrough", [True, False])
def test_lazy_evaluation_rule(feedthrough):
    model = Counting(feedthrough)
    lazy = LazyEvaluation(model, 0.0)
    lazy.outputs()
    lazy.outputs()
    assert model.calls == [("evaluate", 0.0)]  # evaluated once when read, not again
    model.u[0] = 5.0
    lazy.inputs_changed()
    y = lazy.outputs()[0]
    if feedthrough:  # new inputs make a feedthrough model's outputs stale
        assert model.calls[-1] == ("evaluate", 0.0) and y == 5.0
    else:  # ... but not a state-driven model's: inputs act during the next step
        assert len(model.calls) == 1 and y == 0.0
    model.calls.clear()
    lazy.step(0.0, 0.1)  # outputs current at 0 (feedthrough or not): straight to advance
    assert model.calls == [("advance", 0.0)]
    model.calls.clear()
    lazy.step(0.1, 0.1)  # never read at 0.1: brought to 0.1 first, then advanced
    assert model.calls == [("evaluate", 0.1), ("advance", 0.1)]
    model.calls.clear()
    lazy.outputs()
    assert model.calls == [("evaluate", pytest.approx(0.2))]
    model.calls.clear()
    lazy.step(0.2, 0.1)
    lazy.outputs()  # at 0.2 + 0.1 = 0.30000000000000004
    assert lazy.time != 0.3
    model.calls.clear()
    lazy.step(0.3, 0.1)  # the master's 0.3 is that time to rounding: no second evaluation
    assert model.calls == [("advance", 0.3)]
    model.calls.clear()
    lazy.step(0.5, 0.1)  # a jump in time: the outputs are brought to the new time first
    assert model.calls == [("evaluate", 0.5), ("advance", 0.5)]


def in_process_slave(model: str, resources):
    """The adapter of ``model``'s FMU as a Python object (no FMU around it), in
    initialization mode."""
    from cosim.adapter.fmi2 import Fmi2ModelSlave

    cls = type(f"robocosim_{model}", (Fmi2ModelSlave,), {"model_class": get_model(model)})
    instance = cls(instance_name="s", resources=str(resources))
    instance.setup_experiment(0.0)
    instance.enter_initialization_mode()
    return instance


def test_inputs_set_again_in_one_assignment_land_where_the_general_path_puts_them(tmp_path):
    """The adapter remembers the inputs a master set last (a subset: the plant's ``tau``
    without its ``tau_dist``) and sets them next time in one assignment; whatever the
    sequence of subsets, contiguous or not, the model sees what element-wise writes give,
    a feedthrough model's outputs go stale, and an output in the list is still refused."""
    def slave(model: str):
        instance = in_process_slave(model, tmp_path)
        instance.exit_initialization_mode()
        return instance

    rng = np.random.default_rng(3)
    plant = slave("scara")
    expected = plant._lazy.model.u.copy()
    subsets = [[0, 1, 2], [0, 2], [3, 4, 5], [1, 2, 3], [0, 1, 2, 3, 4, 5], [5, 1]]
    for _ in range(60):
        vrs = subsets[rng.integers(len(subsets))]
        values = rng.normal(size=len(vrs)).tolist()
        plant.set_real(list(vrs), values)
        expected[vrs] = values
        assert plant._lazy.model.u.tolist() == expected.tolist()
    assert plant._some_inputs is not None  # the remembered subset was used along the way
    plant.set_real([0, 6], [1.0, 2.0])  # q[1] is an output: refused, contained, nothing remembered
    assert plant._failure and "cannot be set" in plant._failure and plant._some_inputs != [0, 6]

    controller = slave("scara_pid")  # feedthrough: new inputs make its outputs stale
    n_in = controller._n_inputs
    first = controller.get_real(controller._all_outputs)
    for _ in range(2):  # the second time through the remembered subset
        controller.set_real([0, 1], [0.3, -0.2])
        controller.get_real(controller._all_outputs)
    moved = controller.get_real(controller._all_outputs)
    controller.set_real([0, 1], [0.0, 0.0])
    assert controller.get_real(controller._all_outputs) == first != moved
    assert controller._some_inputs == [0, 1] and n_in > 2


def test_an_input_and_a_parameter_set_together_in_initialization_mode(tmp_path):
    """A host that reads an output in initialization mode (the model then exists) and sets
    an input and a parameter in one call: the parameter rebuilds the model, which keeps the
    input (this failed with "'NoneType' object has no attribute 'inputs_changed'")."""
    plant = in_process_slave("scara", tmp_path)
    m3 = next(spec for spec in plant._specs if spec.name == "m3")
    outputs = list(range(plant._n_inputs, plant._n_inputs + plant._n_outputs))
    assert plant.get_real(outputs) == [0.0] * 6
    plant.set_real([0, m3.value_reference], [1.5, 7.0])
    plant.exit_initialization_mode()
    assert plant._failure is None, plant._failure
    assert plant._lazy.model.p.m3 == 7.0 and plant._lazy.model.u[0] == 1.5


def test_in_a_host_without_robocosim_every_fmus_resources_folder_stays_on_sys_path(fmu_dir, tmp_path):
    """In a plain fmpy process the first FMU's adapter-only copy of ``cosim`` is the one
    imported; the folders stay (at the end of ``sys.path``) for the FMUs' own later imports,
    the second FMU's as well as the first's, in FMI 2.0 and 3.0."""
    script = textwrap.dedent(f"""
        import os, sys
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave
        from cosim.fmu.build import ensure_fmus
        sys.modules.pop("cosim.fmu.build"); sys.modules.pop("cosim")  # built; now a host without it
        for name in [n for n in sys.modules if n.startswith(("cosim.", "plant_models", "controller_models"))]:
            sys.modules.pop(name)
        version = int(sys.argv[1])
        folders = []
        for model in ("scara", "scara_pid"):
            path = str(ensure_paths[model])
            description = read_model_description(path)
            unzipped = extract(path)
            slave = (FMU3Slave if version == 3 else FMU2Slave)(
                guid=description.guid, unzipDirectory=unzipped,
                modelIdentifier=description.coSimulation.modelIdentifier, instanceName=model)
            slave.instantiate()
            if version == 2:
                slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            folders.append(os.path.realpath(os.path.join(unzipped, "resources")))
        print(sys.modules["cosim"].__file__.startswith(folders[0]),
              *[any(p and os.path.realpath(p) == f for p in sys.path) for f in folders])
    """)
    for version in (2, 3):
        prelude = (f"from cosim.fmu.build import ensure_fmus\n"
                   f"ensure_paths = ensure_fmus(['scara', 'scara_pid'], {str(fmu_dir)!r}, fmi_version={version})\n")
        finished = subprocess.run([sys.executable, "-c", prelude + script, str(version)], capture_output=True,
                                  text=True, timeout=240, cwd=tmp_path)
        assert finished.returncode == 0, finished.stderr[-3000:]
        assert finished.stdout.split() == ["True", "True", "True"], (version, finished.stdout)


def test_fmu_and_native_evaluate_equally_often(fmu_dir, monkeypatch):
    """Both backends follow the one rule: the same evaluate/advance calls at the same times
    (the FMU, loaded in this process, runs the host's model class)."""
    from cosim.io.system_file import system_from_dict
    from cosim.study.runner import simulate

    system = system_from_dict({
        "experiment": {"step": 0.01, "stop_time": 0.2},
        "components": {
            "ref": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": 0.5}},
            "ctl": {"model": "scara_pid"},
            "plant": {"model": "mass_spring_damper_3"},
        },
        "connections": {"ref.q_ref": "ctl.q_ref", "ref.qd_ref": "ctl.qd_ref", "ref.qdd_ref": "ctl.qdd_ref",
                        "plant.q": "ctl.q", "plant.qd": "ctl.qd", "ctl.tau": "plant.tau"},
    })
    calls: list[tuple[str, str, float]] = []
    for name in ("joint_reference_3", "scara_pid", "mass_spring_damper_3"):
        cls = get_model(name)
        for method in ("evaluate", "advance"):
            original = getattr(cls, method)

            def counted(self, t, *rest, _original=original, _label=(name, method)):
                calls.append((*_label, round(t, 9)))
                return _original(self, t, *rest)

            monkeypatch.setattr(cls, method, counted)
    counts = {}
    for backend in ("native", "fmu"):
        calls.clear()
        recording = simulate(system, backend=backend, fmu_dir=fmu_dir)
        assert recording.completed, recording.error
        counts[backend] = sorted(calls)
    assert counts["fmu"] == counts["native"]
    steps = system.steps
    assert sum(1 for c in counts["fmu"] if c[:2] == ("scara_pid", "evaluate")) == steps + 1


def test_the_fmu_cache_extracts_an_fmu_rebuilt_at_the_same_path_afresh(fmu_dir, tmp_path):
    """A cache shared across runs (a sweep worker's) must not hand out the extraction of an
    FMU that has since been rebuilt at the same path."""
    import os
    import shutil

    from cosim.engine.components import FmuCache
    from cosim.fmu.build import fmu_path

    fmu = tmp_path / "m.fmu"
    cache = FmuCache()
    try:
        shutil.copyfile(fmu_path("mass_spring_damper_3", fmu_dir), fmu)
        first_dir, first = cache.get(fmu)
        assert cache.get(fmu)[0] == first_dir  # the same file: the same extraction
        stamp = fmu.stat().st_mtime_ns
        shutil.copyfile(fmu_path("scara", fmu_dir), fmu)
        os.utime(fmu, ns=(stamp + 10**9, stamp + 10**9))
        second_dir, second = cache.get(fmu)
        assert second_dir != first_dir
        assert (first.modelName, second.modelName) == ("robocosim_mass_spring_damper_3", "robocosim_scara")
    finally:
        cache.cleanup()


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_an_fmu_loaded_in_process_leaves_no_resources_folder_on_sys_path(fmu_dir, fmi_version):
    """pythonfmu puts the FMU's resources folder (a partial copy of ``cosim``) first on
    ``sys.path``; left there, processes spawned later (Dask's workers, which inherit
    ``sys.path``) imported that copy and died ("No module named 'cosim.study.parallel'"); left at
    the end, it still shadowed a robocosim that only an import hook finds (an editable
    install). In a process that runs robocosim the adapter takes it off: after a run no
    FMU's resources folder is on ``sys.path``, and ``cosim`` found along it -- what a
    spawned process imports -- is the package this process runs, or none."""
    import sys
    from importlib.machinery import PathFinder
    from pathlib import Path

    import cosim
    from cosim.engine.components import FmuCache
    from cosim.study.runner import simulate
    from cosim.study.scenario import load_scenario

    system = load_scenario("seed004_scara", cases=["sim1"], stop_time=0.01).cases["sim1"].system
    cache = FmuCache()  # kept, as a sweep worker's or a notebook's is: the extracted FMUs stay
    try:
        recording = simulate(system, backend="fmu", fmu_dir=fmu_dir, cache=cache, fmi_version=fmi_version)
        assert recording.completed, recording.error
        resources = [Path(unzipped).resolve() / "resources" for unzipped, _ in cache._dirs.values()]
        assert len(resources) == 3 and all((r / "cosim" / "adapter" / "hosting.py").is_file() for r in resources), \
            "the FMUs carry no copy of cosim: the check below would prove nothing"
        on_path = {Path(p).resolve() for p in sys.path if p}
        assert not on_path & set(resources), sys.path
        found = PathFinder.find_spec("cosim", sys.path)
        ours = Path(cosim.__file__).resolve().parent
        assert found is None or Path(found.origin).resolve().parent == ours, (found, sys.path[:5])
    finally:
        cache.cleanup()
