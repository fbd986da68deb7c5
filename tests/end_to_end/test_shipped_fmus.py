"""Every FMU as shipped: run in an interpreter that cannot import robocosim, so that the
sources packaged inside the FMU are what runs, and compared with the native model.

An FMU loaded in a process that has robocosim importable imports the host's
``plant_models`` and ``controller_models``, not its own copies; these tests therefore start
``python -I -S`` with a ``sys.path`` of only numpy, scipy, fmpy and what fmpy needs (one
subprocess per FMU, so no FMU borrows another's packages), drive the FMU through fmpy with
constant inputs, and compare every output at every step with the model class run natively
with the same inputs.
"""
from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from cosim.adapter.layout import variable_layout
from cosim.core.catalog import models
from cosim.engine.components import NativeComponent
from cosim.fmu.build import ensure_fmus

STEP, STEPS = 1e-3, 25
ISOLATED_PACKAGES = ("numpy", "numpy.libs", "scipy", "scipy.libs", "fmpy", "lxml", "attrs", "attr")

DRIVER = r'''
import json, sys
sys.path[:0] = [SITE]
for forbidden in ("cosim", "plant_models", "controller_models", "pythonfmu", "pythonfmu3", "pandas"):
    try:
        __import__(forbidden)
    except ImportError:
        continue
    raise SystemExit(f"{forbidden} is importable: not an isolated interpreter")
import numpy as np
from fmpy import extract, read_model_description

path, version, inputs, step, steps = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
parameters = json.loads(sys.argv[6])
description = read_model_description(path)
directory = extract(path)
variables = {v.name: v for v in description.modelVariables}
outputs = [v for v in description.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
texts = [v for v in description.modelVariables if v.causality == "output" and v.type == "String"]
if version == 2:
    from fmpy.fmi2 import FMU2Slave as Slave
    fmu = Slave(guid=description.guid, unzipDirectory=directory, modelIdentifier=description.coSimulation.modelIdentifier,
                instanceName="shipped")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    set_real, get_real, get_string = fmu.setReal, fmu.getReal, fmu.getString
    if parameters:
        set_real([variables[n].valueReference for n in parameters], list(parameters.values()))
    fmu.enterInitializationMode(); fmu.exitInitializationMode()
else:
    from fmpy.fmi3 import FMU3Slave as Slave
    fmu = Slave(guid=description.instantiationToken, unzipDirectory=directory,
                modelIdentifier=description.coSimulation.modelIdentifier, instanceName="shipped")
    fmu.instantiate()
    set_real, get_real, get_string = fmu.setFloat64, fmu.getFloat64, fmu.getString
    if parameters:
        set_real([variables[n].valueReference for n in parameters], list(parameters.values()))
    fmu.enterInitializationMode(startTime=0.0); fmu.exitInitializationMode()
references = [variables[name].valueReference for name in inputs]
if references:
    set_real(references, list(inputs.values()))
rows = []
for k in range(steps + 1):
    rows.append(list(get_real([v.valueReference for v in outputs])))
    if k < steps:
        fmu.doStep(k * step, step)
final = [s.decode() if isinstance(s, bytes) else s for s in get_string([v.valueReference for v in texts])] if texts else []
fmu.terminate(); fmu.freeInstance()
print(json.dumps({"outputs": [v.name for v in outputs], "rows": rows, "texts": dict(zip([v.name for v in texts], final)),
                  "modules": sorted(m for m in sys.modules if m.split(".")[0] in ("plant_models", "controller_models", "cosim"))}))
'''


@pytest.fixture(scope="module")
def isolated_site(tmp_path_factory) -> Path:
    """A folder with only numpy, scipy, fmpy (and fmpy's lxml and attrs): symlinks into this
    environment's site-packages."""
    import numpy

    site = Path(numpy.__file__).resolve().parents[1]
    folder = tmp_path_factory.mktemp("isolated_site")
    for name in ISOLATED_PACKAGES:
        if (site / name).exists():
            (folder / name).symlink_to(site / name)
    return folder


def constant_inputs(model_class: type) -> dict[str, float]:
    """Small, distinct, deterministic input values: a controller sees a modest error about
    its nominal plant's initial configuration (the continuum robot's working range excludes
    q = 0), its velocities and accelerations small."""
    plant = getattr(model_class, "plant", None)
    home = plant.parameter("q0").scalar_defaults() if plant is not None else None
    values = {}
    for k, spec in enumerate(s for s in variable_layout(model_class) if s.role == "input"):
        small = 0.01 * (k % 5 + 1) * (-1) ** k
        if home is not None and spec.owner in ("q", "q_ref"):
            values[spec.name] = home[spec.index] + small
        else:
            values[spec.name] = 5 * small
    return values


def moving_parameters(model_class: type) -> dict[str, float]:
    """A source's control parameters that default to zero (a reference's final value, a
    noise power) set to 0.1, so that its outputs move and the comparison means something."""
    values = {}
    for scalar, param, _ in model_class.scalar_parameters():
        if param.type is float and param.group == "control" and not any(param.scalar_defaults()):
            values[scalar] = 0.1
    return values if model_class.kind in ("reference", "disturbance") else {}


def native_rows(model_class: type, inputs: dict[str, float]) -> tuple[list[str], np.ndarray, dict[str, str]]:
    variables = {s.name: s for s in variable_layout(model_class)}
    component = NativeComponent("native", variables, model_class, moving_parameters(model_class))
    component.connect_inputs(list(inputs))
    component.start(0.0, STEP * STEPS)
    rows = []
    for k in range(STEPS + 1):
        if inputs:
            component.set_inputs(np.array(list(inputs.values())))
        rows.append(np.array(component.get_outputs(), dtype=float).copy())
        if k < STEPS:
            component.do_step(k * STEP, STEP)
    texts = component.text_outputs()
    component.close()
    return component.output_names, np.array(rows), texts


def shipped_rows(path: Path, version: int, inputs: dict[str, float], parameters: dict[str, float],
                 site: Path) -> dict:
    driver = DRIVER.replace("SITE", repr(str(site)))
    done = subprocess.run([sys.executable, "-I", "-S", "-c", driver, str(path), str(version), json.dumps(inputs),
                           repr(STEP), str(STEPS), json.dumps(parameters)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, f"{path.name}: {done.stderr[-2000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def fmi3_fmus(fmu_dir):
    return ensure_fmus(list(models()), fmu_dir, fmi_version=3)


@pytest.mark.parametrize("version", [2, 3])
def test_every_fmu_runs_its_own_sources_as_the_native_model(version, fmu_dir, fmi3_fmus, isolated_site):
    paths = ensure_fmus(list(models()), fmu_dir) if version == 2 else fmi3_fmus
    catalogue = models()
    jobs = {name: constant_inputs(catalogue[name]) for name in catalogue}
    with ThreadPoolExecutor(max_workers=2) as pool:  # one interpreter per FMU, two at a time
        shipped = dict(zip(jobs, pool.map(lambda n: shipped_rows(paths[n], version, jobs[n],
                                                                  moving_parameters(catalogue[n]), isolated_site),
                                          jobs)))
    for name, inputs in jobs.items():
        got = shipped[name]
        # the FMU imported the packages it carries, from its own extraction folder
        package = catalogue[name].__module__.split(".")[0]  # plant_models or controller_models
        assert package in got["modules"] and f"cosim.adapter.fmi{version}" in got["modules"], name
        columns, expected, texts = native_rows(catalogue[name], inputs)
        assert got["outputs"] == columns, name
        rows = np.array(got["rows"], dtype=float)
        np.testing.assert_allclose(rows, expected, rtol=1e-12, atol=1e-12, err_msg=name)
        assert got["texts"] == texts, name
        assert np.abs(rows).max() > 0, f"{name}: all outputs zero, nothing compared"


def test_tracking_controllers_answer_before_their_inputs_are_set(fmu_dir, isolated_site):
    """An engine's first exchange (our Jacobi, libcosim, ecos) reads a controller before it has
    set its inputs. Shipped, every joint-space tracking controller answers from its start
    values, its plant at rest at the plant's default position and asked to stay there, as the
    native model does; for the continuum robot, whose controllers refuse positions outside its
    working range, that answer is the force that holds the robot still there."""
    from plant_models.continuum import Continuum

    catalogue = models()
    names = [n for n, c in catalogue.items()
             if c.kind == "controller" and {"q_ref", "q"} <= {p.name for p in c.inputs}]
    paths = ensure_fmus(names, fmu_dir)
    with ThreadPoolExecutor(max_workers=2) as pool:
        shipped = dict(zip(names, pool.map(lambda n: shipped_rows(paths[n], 2, {}, {}, isolated_site), names)))
    held = 0
    for name in names:
        columns, expected, _ = native_rows(catalogue[name], {})
        rows = np.array(shipped[name]["rows"], dtype=float)
        np.testing.assert_allclose(rows, expected, rtol=1e-12, atol=1e-12, err_msg=name)
        if getattr(catalogue[name], "plant", None) is Continuum:
            robot = Continuum()
            robot.u[:6] = rows[0, [columns.index(f"F[{i}]") for i in range(1, 7)]]
            acceleration = robot.derivatives(0.0, robot.x.tolist())[6:]
            assert max(map(abs, acceleration)) < 1e-9, name
            held += 1
    assert held == 4  # BSC, robust BSC, fuzzy BSC and self-tuning BSC
