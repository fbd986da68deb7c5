"""FMUs of every catalogue model: valid, self-describing, and usable by another master."""
from __future__ import annotations

import importlib
import json
import os
import pickle
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from helpers.fmu_files import rewritten

from cosim.core.catalog import get_model, models
from cosim.core.errors import ConfigurationError
from cosim.fmu import build
from cosim.fmu.build import build_fmus, ensure_fmus, fmu_is_current, fmu_path, fmu_state, model_identifier, verify_fmu


def test_every_model_has_a_valid_fmu(fmu_dir):
    for name in models():
        path = fmu_path(name, fmu_dir)
        assert path.is_file(), name
        assert validate_fmu(str(path)) == [], name


def test_model_identifiers_and_script_names_are_unique(fmu_dir):
    identifiers = [model_identifier(cls) for cls in models().values()]
    assert len(set(identifiers)) == len(identifiers)
    for name in models():
        with zipfile.ZipFile(fmu_path(name, fmu_dir)) as fmu:
            module = fmu.read("resources/slavemodule.txt").decode().strip()
            assert module == model_identifier(models()[name])
            assert f"binaries/linux64/{module}.so" in fmu.namelist()


def test_every_fmu_imports_the_class_of_its_own_model(fmu_dir):
    """An FMU's script imports its model class by the class's name, and pickle finds classes
    the same way: each name must lead back to that very class. (joint_reference_3r's class
    was also called JointReference3, so its FMU ran joint_reference_3's class.)"""
    for name, cls in models().items():
        assert getattr(importlib.import_module(cls.__module__), cls.__name__) is cls, name
        assert pickle.loads(pickle.dumps(cls)) is cls, name
        with zipfile.ZipFile(fmu_path(name, fmu_dir)) as fmu:
            script = fmu.read(f"resources/{model_identifier(cls)}.py").decode()
        assert f"from {cls.__module__} import {cls.__name__}  # noqa: E402\n" in script, name
        assert f"    model_class = {cls.__name__}\n" in script, name


def test_variables_carry_units_descriptions_and_contract_names(fmu_dir):
    description = read_model_description(str(fmu_path("scara", fmu_dir)))
    assert description.coSimulation.needsExecutionTool is False
    assert description.coSimulation.canGetAndSetFMUstate is True
    by_name = {v.name: v for v in description.modelVariables}
    assert by_name["q[1]"].unit == "rad" and by_name["q[3]"].unit == "m"
    assert by_name["tau[3]"].unit == "N" and by_name["tau[1]"].causality == "input"
    assert by_name["tau_dist[2]"].causality == "input"
    assert by_name["I1"].unit == "kg.m2" and by_name["I1"].start == "0.88"
    assert all(v.description for v in description.modelVariables)
    units = {u.name: u for u in description.unitDefinitions}
    newton_metre = units["N.m"].baseUnit
    assert (newton_metre.kg, newton_metre.m, newton_metre.s) == (1, 2, -2)


def test_controller_outputs_declare_feedthrough_and_plants_do_not(fmu_dir):
    ctl = read_model_description(str(fmu_path("scara_computed_torque", fmu_dir)))
    plant = read_model_description(str(fmu_path("scara", fmu_dir)))
    assert all(len(u.dependencies) == 15 for u in ctl.outputs)
    assert all(u.dependencies == [] for u in plant.outputs)


LINEAR_STEP = """
[experiment]
step = 0.001
stop_time = 1.0

[components.src]
model = "joint_reference_3"
parameters = { profile = "step", q1 = 3.0 }

[components.plant]
model = "mass_spring_damper_1"
parameters = { m = 2.0, c = 1.2, k = 50.0 }

[connections]
"src.q_ref[1]" = "plant.tau[1]"
"""


def linear_step_response(t: np.ndarray, force: float, m: float = 2.0, c: float = 1.2, k: float = 50.0) -> np.ndarray:
    """Closed form of m q'' + c q' + k q = force from rest (underdamped)."""
    wn, zeta = np.sqrt(k / m), c / (2.0 * np.sqrt(k * m))
    wd = wn * np.sqrt(1.0 - zeta**2)
    return force / k * (1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))


class CopiedCheckout:
    """A copy of the installed packages, run in subprocesses whose PYTHONPATH puts the
    copy first, so its sources can be edited without touching ours."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.env = dict(os.environ, PYTHONPATH=str(root))
        self.env.pop("ROBOCOSIM_FMU_DIR", None)
        self.fmus = root / "fmu_cache"
        (root / "step.toml").write_text(LINEAR_STEP)

    def python(self, *args: str) -> subprocess.CompletedProcess:
        done = subprocess.run([sys.executable, *args], cwd=self.root, env=self.env, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        return done

    def state(self, model: str = "mass_spring_damper_1") -> tuple[str, str]:
        """The source digest of the copy, and what ``robocosim list`` says of ``model``'s FMU."""
        out = self.python("-c", "import json, sys, cosim, cosim.fmu.build as e, cosim.cli as cli; "
                                "print(json.dumps([cosim.__file__, e.source_digest()])); sys.stdout.flush(); "
                                f"cli.main(['list', '--models', '--fmu-dir', {str(self.fmus)!r}])").stdout
        lines = out.splitlines()
        where, digest = json.loads(lines[0])
        assert Path(where).resolve().is_relative_to(self.root.resolve()), where  # the copy, not ours
        return digest, next(line.split()[2] for line in lines[1:] if line.split()[:1] == [model])

    def run(self, out: str) -> pd.DataFrame:
        self.python("-m", "cosim.cli", "run", "step.toml", "--fmu-dir", str(self.fmus), "--out", out, "--quiet")
        return pd.read_csv(self.root / out / "run" / "timeseries.csv", index_col="time")

    def fmu(self, model: str) -> tuple[str, str, bytes]:
        """GUID, recorded source digest and the packaged linear.py of an FMU."""
        with zipfile.ZipFile(self.fmus / f"robocosim_{model}.fmu") as archive:
            guid = ET.fromstring(archive.read("modelDescription.xml")).get("guid")
            digest = json.loads(archive.read(build.BUILD_INFO))["source_digest"]
            return guid, digest, archive.read("resources/plant_models/linear.py")

    def edit(self, relative: str, old: str, new: str) -> None:
        path = self.root / relative
        text = path.read_text()
        assert text.count(old) == 1, (relative, old)
        path.write_text(text.replace(old, new))


def test_editing_a_model_source_changes_the_digest_and_run_rebuilds(package_copy):
    """"run never runs a stale FMU" (README), end to end in a copied checkout: the digest
    covers every model source (nested packages too) and the adapter, and nothing else; an
    unchanged source tree reuses the FMU; after a physics edit ``robocosim list`` calls
    the FMU stale, ``run`` rebuilds it (new GUID, the new digest recorded, the edited source
    packaged), and the result is the closed form of the edited physics. (A process with
    robocosim importable runs the host's model sources even from a stale FMU, so the
    result alone could not show the rebuild: the FMU's contents do.)"""
    checkout = CopiedCheckout(package_copy)
    first_digest, listed = checkout.state()
    assert listed == "-"  # not built yet
    q = checkout.run("first")["plant.q[1]"]
    t = q.index.to_numpy()
    np.testing.assert_allclose(q.to_numpy(), linear_step_response(t, 3.0), atol=1e-9)
    guid, recorded, _ = checkout.fmu("mass_spring_damper_1")
    assert recorded == first_digest

    checkout.run("again")  # nothing changed: the FMU is reused, not rebuilt
    assert checkout.fmu("mass_spring_damper_1")[0] == guid

    checkout.edit("cosim/study/scenario.py", '"""Scenarios:', '"""Edited. Scenarios:')  # not part of any FMU
    assert checkout.state() == (first_digest, "built")

    # the physics: the applied force counts twice
    checkout.edit("plant_models/linear.py", "qdd = [(f + d - c * v - k * position) / m",
                  "qdd = [(2.0 * f + d - c * v - k * position) / m")
    edited_digest, listed = checkout.state()
    assert edited_digest != first_digest and listed == "stale"
    q = checkout.run("edited")["plant.q[1]"]
    new_guid, recorded, packaged = checkout.fmu("mass_spring_damper_1")
    assert new_guid != guid and recorded == edited_digest
    assert b"qdd = [(2.0 * f + d - c * v - k * position) / m" in packaged
    np.testing.assert_allclose(q.to_numpy(), linear_step_response(t, 6.0), atol=1e-9)

    # a nested controller module and the FMU adapter are covered too
    fuzzy = sorted((checkout.root / "controller_models" / "fuzzy").glob("*.py"))[-1]
    fuzzy.write_text(fuzzy.read_text() + "\n# edited\n")
    nested_digest, listed = checkout.state()
    assert nested_digest != edited_digest and listed == "stale"
    digest = nested_digest
    for module in ("layout.py", "lazy.py", "hosting.py", "fallbacks.py", "fmi2.py"):  # every module the FMU carries
        adapter = checkout.root / "cosim" / "adapter" / module
        adapter.write_text(adapter.read_text() + "\n# edited\n")
        assert checkout.state()[0] != digest, module
        digest = checkout.state()[0]


def test_an_fmu_runs_in_fmpys_own_master_and_matches_the_closed_form(fmu_dir):
    """Another master (fmpy.simulate_fmu): joint 3 of the SCARA is decoupled and falls
    freely, q3(t) = g t^2 / 2 from rest, while joint 1 spins at constant speed."""
    result = simulate_fmu(str(fmu_path("scara", fmu_dir)), stop_time=1.0, step_size=1e-3,
                          output_interval=1e-3, start_values={"qd0[1]": 0.7, "g": 9.81},
                          output=["q[1]", "q[3]"], validate=True)
    t = result["time"]
    np.testing.assert_allclose(result["q[3]"], 0.5 * 9.81 * t**2, atol=1e-9)
    assert result["q[1]"][-1] == pytest.approx(0.7, abs=1e-9)


def test_model_description_lists_every_parameter_with_its_start(fmu_dir):
    with zipfile.ZipFile(fmu_path("scara_pid", fmu_dir)) as fmu:
        root = ET.fromstring(fmu.read("modelDescription.xml"))
    params = {v.get("name"): v for v in root.iter("ScalarVariable") if v.get("causality") == "parameter"}
    assert {"Kp[1]", "Kd[3]", "Ki[2]", "saturate", "u_max[1]"} <= set(params)
    assert params["saturate"].find("Boolean").get("start") == "false"


def test_inputs_declare_their_start_values_element_by_element(fmu_dir):
    """A continuum controller's positions start at the robot's default q0 (in its working
    range), velocities at 0; a start tuple of the wrong length is refused."""
    from plant_models.base import Port
    from plant_models.continuum import Continuum

    with zipfile.ZipFile(fmu_path("continuum_backstepping", fmu_dir)) as fmu:
        root = ET.fromstring(fmu.read("modelDescription.xml"))
    start = {v.get("name"): float(v.find("Real").get("start")) for v in root.iter("ScalarVariable")
             if v.get("causality") == "input"}
    q0 = Continuum.parameter("q0").scalar_defaults()
    for prefix in ("q_ref", "q"):
        assert [start[f"{prefix}[{i}]"] for i in range(1, 7)] == q0
    for prefix in ("qd_ref", "qdd_ref", "qd"):
        assert [start[f"{prefix}[{i}]"] for i in range(1, 7)] == [0.0] * 6
    with pytest.raises(ValueError, match="2 start values for 3 elements"):
        Port("q", 3, start=(0.1, 0.2))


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


def _lunar_gravity(text: str) -> str:
    """The start value of the parameter g set to the Moon's."""
    return re.sub(r'(name="g".*?start=")[^"]*', r"\g<1>1.62", text, count=1, flags=re.S)


def test_a_changed_model_description_is_detected(fmu_dir, tmp_path):
    """verify-python-only. An FMU is code and data: a start value edited in modelDescription.xml
    after the build is a changed FMU."""
    source = fmu_path("scara", fmu_dir)
    verify_fmu(source)
    tampered = rewritten(source, tmp_path / source.name, _lunar_gravity)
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
    rewritten(path, tmp_path / "tmp.fmu", _lunar_gravity).replace(path)
    assert fmu_state(path) == "modified"
    with pytest.raises(ConfigurationError, match="contents differ from what was built"):
        ensure_fmus(["scara"], tmp_path, fmi_version=3)
