"""A catalogue of bad inputs to the ``robocosim`` command line, and a harness that tries them.

Every entry must be answered *before any simulation starts* with exit status 2 and a
one-line error on stderr (``robocosim: error: ...``; an input with several problems may
give one such line per problem), never a traceback, and nothing written to ``--out``.
Run it against the installed ``robocosim``::

    python tools/bad_inputs.py                 # table by category, and every failure
    python tools/bad_inputs.py --json out.json # also the per-input outcomes
    python tools/bad_inputs.py -k claims       # only ids containing "claims"

``tests/test_bad_inputs.py`` runs the whole catalogue in-process (fast) in CI.

A run counts as "simulated" when the CLI announced a case (``running <scenario> / <case>``
on stderr): the error came too late.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

BASE = """\
title = "bad-input harness base"

[experiment]
step = 0.01
stop_time = 0.5

[components.ref]
model = "joint_reference_3"
parameters = { profile = "step", q1 = [0.1, 0.1, 0.01] }

[components.ctl]
model = "scara_computed_torque"
parameters = { Kp = 200.0, Kd = 20.0 }

[components.plant]
model = "scara"

[connections]
"ref.q_ref" = "ctl.q_ref"
"ref.qd_ref" = "ctl.qd_ref"
"ref.qdd_ref" = "ctl.qdd_ref"
"plant.q" = "ctl.q"
"plant.qd" = "ctl.qd"
"ctl.tau" = "plant.tau"

[[tracking]]
signal = "plant.q"
reference = "ref.q_ref"
control = "ctl.tau"
labels = ["joint 1", "joint 2", "joint 3"]
units = ["deg", "deg", "mm"]

[cases.a]
title = "case a"
[cases.a.paper]
"joint 1" = { max_abs_error = "< 1" }

[cases.b]
title = "case b"
components.ctl.parameters = { Kp = 100.0 }

[[claims]]
text = "a beats b"
lhs = { case = "a", signal = "max", metric = "max_abs_error" }
op = "<"
rhs = { case = "b", signal = "max", metric = "max_abs_error" }
"""


def replace(old: str, new: str, count: int = 1) -> Callable[[str], str]:
    def edit(text: str) -> str:
        if old not in text:
            raise AssertionError(f"harness: {old!r} not in the base scenario")
        return text.replace(old, new, count)
    return edit


def append(extra: str) -> Callable[[str], str]:
    return lambda text: text + "\n" + extra + "\n"


@dataclass
class BadInput:
    id: str
    category: str
    args: list[str]                               # {scenario}, {tmp}, {out} are substituted
    scenario: Callable[[str], str] | str | bytes | None = None   # edit of BASE, or the whole file
    setup: Callable[[Path], None] | None = None   # prepares files under {tmp}
    note: str = ""


def _result_dir(tmp: Path) -> Path:
    return tmp / "result"


def _write_result(tmp: Path) -> None:
    """A valid saved result under {tmp}/result, made without the CLI (pandas only)."""
    import pandas as pd

    case = tmp / "result" / "a"
    case.mkdir(parents=True)
    frame = pd.DataFrame({"plant.q[1]": [0.0, 0.1]}, index=pd.Index([0.0, 0.01], name="time"))
    frame.to_parquet(case / "timeseries.parquet")
    frame.to_csv(case / "timeseries.csv")
    metrics = pd.DataFrame({"unit": ["deg"], "max_abs_error": [0.1]}, index=pd.Index(["joint 1"], name="signal"))
    metrics.to_parquet(case / "metrics.parquet")
    metrics.to_csv(case / "metrics.csv")
    (case / "result.json").write_text(json.dumps({"status": "completed", "case": "a", "rows": 2}))
    (tmp / "result" / "resultset.json").write_text(json.dumps({"scenario": "x", "cases": ["a"]}))


def _break(path: str, content: bytes | None) -> Callable[[Path], None]:
    def setup(tmp: Path) -> None:
        _write_result(tmp)
        target = tmp / "result" / path
        if content is None:
            target.unlink()
        else:
            target.write_bytes(content)
    return setup


def _file(name: str, content: bytes = b"x") -> Callable[[Path], None]:
    def setup(tmp: Path) -> None:
        (tmp / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp / name).write_bytes(content)
    return setup


def catalogue() -> list[BadInput]:
    S, O = "{scenario}", "{out}"
    run = ["run", S, "--out", O]
    cases: list[BadInput] = []

    def add(id: str, category: str, args: list[str], scenario=None, setup=None, note: str = "") -> None:
        cases.append(BadInput(id, category, args, scenario, setup, note))

    # -- command line -------------------------------------------------------------------
    c = "command line"
    add("cli-unknown-command", c, ["frobnicate"])
    add("cli-unknown-option", c, run + ["--frobnicate"])
    add("cli-stop-time-not-a-number", c, run + ["--stop-time", "abc"])
    add("cli-step-not-a-number", c, run + ["--step", "abc"])
    add("cli-unknown-backend", c, run + ["--backend", "gpu"])
    add("cli-unknown-case", c, run + ["--case", "nope"])
    add("cli-stop-time-negative", c, run + ["--stop-time", "-1"])
    add("cli-stop-time-zero", c, run + ["--stop-time", "0"])
    add("cli-stop-time-nan", c, run + ["--stop-time", "nan"])
    add("cli-stop-time-inf", c, run + ["--stop-time", "inf"])
    add("cli-step-zero", c, run + ["--step", "0"])
    add("cli-step-negative", c, run + ["--step", "-0.01"])
    add("cli-step-nan", c, run + ["--step", "nan"])
    add("cli-step-tiny", c, run + ["--step", "1e-9", "--stop-time", "20"], note="would record 2e10 rows")
    add("cli-step-does-not-fit", c, run + ["--step", "0.003"])
    add("cli-step-larger-than-run", c, run + ["--step", "1", "--stop-time", "0.5"])
    add("cli-show-no-path", c, ["show"])
    add("cli-info-unknown", c, ["info", "no_such_thing"])
    add("cli-build-unknown-model", c, ["build", "--out", O, "no_such_model"])
    add("cli-unknown-scenario", c, ["run", "no_such_scenario", "--out", O])
    add("cli-unknown-solver", c, run + ["--interface", "me", "--solver", "euler"])
    add("cli-unknown-interface", c, run + ["--interface", "hybrid"])
    add("cli-rtol-zero", c, run + ["--interface", "me", "--solver", "cvode", "--rtol", "0"])
    add("cli-atol-negative", c, run + ["--interface", "me", "--solver", "cvode", "--atol", "-1e-8"])
    add("cli-max-step-nan", c, run + ["--interface", "me", "--solver", "cvode", "--max-step", "nan"])
    add("cli-me-on-native", c, run + ["--interface", "me", "--backend", "native"])
    add("cli-unknown-fmi-version", c, run + ["--fmi", "4"])

    # -- --set ---------------------------------------------------------------------------
    c = "--set"
    add("set-no-equals", c, run + ["--set", "ctl.Kp"])
    add("set-no-dot", c, run + ["--set", "Kp=1"])
    add("set-empty-instance", c, run + ["--set", ".Kp=1"])
    add("set-empty-parameter", c, run + ["--set", "ctl.=1"])
    add("set-unknown-instance", c, run + ["--set", "nope.Kp=1"])
    add("set-unknown-parameter", c, run + ["--set", "ctl.Kq=1"])
    add("set-string-for-number", c, run + ["--set", "ctl.Kp=abc"])
    add("set-bool-for-number", c, run + ["--set", "ctl.Kp=true"])
    add("set-vector-wrong-length", c, run + ["--set", "ctl.Kp=[1, 2]"])
    add("set-below-minimum", c, run + ["--set", "plant.m1=-3"])
    add("set-nan", c, run + ["--set", "plant.m1=nan"])
    add("set-inf", c, run + ["--set", "plant.m1=inf"])
    add("set-element-out-of-range", c, run + ["--set", "ctl.Kp[4]=1"])
    add("set-element-of-scalar", c, run + ["--set", "plant.m1[1]=1"])
    add("set-table-value", c, run + ["--set", "ctl.Kp={a = 1}"])
    add("set-integer-gets-fraction", c, run + ["--set", "plant.substeps=1.5"])
    add("set-substeps-huge", c, run + ["--set", "plant.substeps=1000000000"], note="hangs on main")
    add("set-unknown-integrator", c, run + ["--set", "plant.integrator=euler"])

    # -- files and directories -------------------------------------------------------------
    c = "paths"
    add("path-scenario-missing", c, ["run", "{tmp}/missing.toml", "--out", O])
    add("path-scenario-is-directory", c, ["run", "{tmp}/adir.toml", "--out", O],
        setup=lambda tmp: (tmp / "adir.toml").mkdir())
    add("path-scenario-not-utf8", c, run, scenario=b"title = \"\xff\xfe\"\n" + BASE.encode())
    add("path-scenario-binary", c, run, scenario=bytes(range(256)))
    add("path-scenario-empty", c, run, scenario="")
    add("path-out-is-a-file", c, ["run", S, "--out", "{tmp}/afile"], setup=_file("afile"))
    add("path-out-parent-is-a-file", c, ["run", S, "--out", "{tmp}/afile/sub"], setup=_file("afile"))
    add("path-out-unwritable", c, ["run", S, "--out", "/proc/robocosim/out"])
    add("path-fmu-dir-is-a-file", c, run + ["--fmu-dir", "{tmp}/afile"], setup=_file("afile"))
    add("path-fmu-dir-unwritable", c, run + ["--fmu-dir", "/proc/robocosim/fmus"])
    add("path-build-out-is-a-file", c, ["build", "--out", "{tmp}/afile", "scara"], setup=_file("afile"))

    # -- TOML syntax and top-level types -----------------------------------------------------
    c = "TOML syntax and types"
    add("toml-malformed", c, run, scenario=replace('model = "scara"\n', 'model = "scara\n'))
    add("toml-duplicate-key", c, run, scenario=replace('"ctl.tau" = "plant.tau"', '"ctl.tau" = "plant.tau"\n"ctl.tau" = "plant.tau_dist"'))
    add("toml-components-number", c, run, scenario='components = 5\n[experiment]\nstep = 0.01\nstop_time = 0.5\n')
    add("toml-connections-number", c, run, scenario='connections = 5\n' + BASE.replace("[connections]", "[unused]"))
    add("toml-experiment-number", c, run, scenario='experiment = 5\n' + BASE.replace("[experiment]\nstep = 0.01\nstop_time = 0.5\n", ""))
    add("toml-tracking-number", c, run, scenario=lambda t: "tracking = 5\n" + t.split("[[tracking]]")[0] + "[cases.a]\n" + t.split("[cases.a]")[1].split("[[claims]]")[0])
    add("toml-cases-number", c, run, scenario=lambda t: "cases = 5\n" + t.split("[cases.a]")[0])
    add("toml-claims-table", c, run, scenario=lambda t: "claims = 5\n" + t.split("[[claims]]")[0])
    add("toml-report-number", c, run, scenario=lambda t: "report = 5\n" + t)
    add("toml-title-number", c, run, scenario=replace('title = "bad-input harness base"', "title = 5"))
    add("toml-paper-string", c, run, scenario=lambda t: 'paper = "x"\n' + t)
    add("toml-unknown-top-level", c, run, scenario=lambda t: 'componets = {}\n' + t)
    add("toml-description-list", c, run, scenario=lambda t: 'description = [1]\n' + t)

    # -- experiment --------------------------------------------------------------------------
    c = "experiment"
    add("exp-step-string", c, run, scenario=replace("step = 0.01", 'step = "0.01"'))
    add("exp-step-bool", c, run, scenario=replace("step = 0.01", "step = true"))
    add("exp-step-list", c, run, scenario=replace("step = 0.01", "step = [0.01]"))
    add("exp-step-missing", c, run, scenario=replace("step = 0.01\n", ""))
    add("exp-stop-missing", c, run, scenario=replace("stop_time = 0.5\n", ""))
    add("exp-start-after-stop", c, run, scenario=replace("stop_time = 0.5", "stop_time = 0.5\nstart_time = 1.0"))
    add("exp-unknown-algorithm", c, run, scenario=replace("stop_time = 0.5", 'stop_time = 0.5\nalgorithm = "newton"'))
    add("exp-unknown-key", c, run, scenario=replace("step = 0.01", "step = 0.01\nstpe = 0.01"))
    add("exp-step-nan", c, run, scenario=replace("step = 0.01", "step = nan"))
    add("exp-stop-inf", c, run, scenario=replace("stop_time = 0.5", "stop_time = inf"))
    add("exp-step-huge-count", c, run, scenario=replace("step = 0.01\nstop_time = 0.5", "step = 1e-7\nstop_time = 100.0"))

    # -- components and parameters -------------------------------------------------------------
    c = "components"
    add("comp-model-list", c, run, scenario=replace('model = "scara"\n', 'model = ["scara"]\n'))
    add("comp-model-number", c, run, scenario=replace('model = "scara"\n', "model = 5\n"))
    add("comp-unknown-model", c, run, scenario=replace('model = "scara"\n', 'model = "scarra"\n'))
    add("comp-model-and-fmu", c, run, scenario=replace('model = "scara"\n', 'model = "scara"\nfmu = "x.fmu"\n'))
    add("comp-neither-model-nor-fmu", c, run, scenario=replace('[components.plant]\nmodel = "scara"\n', "[components.plant]\n"))
    add("comp-unknown-key", c, run, scenario=replace('model = "scara"\n', 'model = "scara"\nparamters = { m1 = 1.0 }\n'))
    add("comp-not-a-table", c, run, scenario=lambda t: t.replace("[components.plant]\nmodel = \"scara\"\n", "").replace("[connections]", "[components]\nplant = 5\n\n[connections]"))
    add("comp-parameters-number", c, run, scenario=replace('model = "scara"\n', 'model = "scara"\nparameters = 5\n'))
    add("comp-name-with-dot", c, run, scenario=replace("[components.plant]", '[components."pl.ant"]'))
    add("comp-fmu-missing", c, run, scenario=replace('model = "scara"\n', 'fmu = "missing.fmu"\n'))
    add("comp-fmu-not-zip", c, run, scenario=replace('model = "scara"\n', 'fmu = "notzip.fmu"\n'),
        setup=_file("notzip.fmu", b"this is not a zip"))
    add("comp-fmu-directory", c, run, scenario=replace('model = "scara"\n', 'fmu = "somedir"\n'),
        setup=lambda tmp: (tmp / "somedir").mkdir())
    add("comp-me-on-controller", c, run, scenario=replace('model = "scara_computed_torque"\n',
                                                          'model = "scara_computed_torque"\ninterface = "me"\n'))
    add("comp-unknown-interface", c, run, scenario=replace('model = "scara"\n', 'model = "scara"\ninterface = "dae"\n'))
    add("comp-feedthrough-string", c, run, scenario=replace('model = "scara"\n', 'model = "scara"\nfeedthrough = "no"\n'))
    add("exp-unknown-solver", "experiment", run, scenario=replace("stop_time = 0.5", 'stop_time = 0.5\nsolver = "euler"'))
    add("exp-substeps-zero", "experiment", run, scenario=replace("stop_time = 0.5", "stop_time = 0.5\nsubsteps = 0"))
    add("exp-rtol-zero", "experiment", run, scenario=replace("stop_time = 0.5", "stop_time = 0.5\nrtol = 0.0"))
    c = "parameters"
    add("par-unknown", c, run, scenario=replace("Kp = 200.0, Kd = 20.0", "Kp = 200.0, Kq = 20.0"))
    add("par-string-for-number", c, run, scenario=replace("Kp = 200.0, Kd = 20.0", 'Kp = "a", Kd = 20.0'))
    add("par-bool-for-number", c, run, scenario=replace("Kp = 200.0, Kd = 20.0", "Kp = true, Kd = 20.0"))
    add("par-vector-too-long", c, run, scenario=replace("Kp = 200.0, Kd = 20.0", "Kp = [1.0, 2.0, 3.0, 4.0], Kd = 20.0"))
    add("par-matrix-for-vector", c, run, scenario=replace("Kp = 200.0, Kd = 20.0", "Kp = [[1.0], [2.0], [3.0]], Kd = 20.0"))
    add("par-table-value", c, run, scenario=replace("Kp = 200.0, Kd = 20.0", "Kp = { a = 1 }, Kd = 20.0"))
    add("par-below-minimum", c, run, scenario=replace('model = "scara"\n', 'model = "scara"\nparameters = { m1 = -1.0 }\n'))
    add("par-substeps-huge", c, run, scenario=replace('model = "scara"\n', 'model = "scara"\nparameters = { substeps = 1000000000 }\n'))
    add("par-substeps-float", c, run, scenario=replace('model = "scara"\n', 'model = "scara"\nparameters = { substeps = 1e9 }\n'))
    add("par-substeps-zero", c, run, scenario=replace('model = "scara"\n', 'model = "scara"\nparameters = { substeps = 0 }\n'))
    add("par-unknown-integrator", c, run, scenario=replace('model = "scara"\n', 'model = "scara"\nparameters = { integrator = "euler" }\n'))
    add("par-unknown-profile", c, run, scenario=replace('profile = "step"', 'profile = "stepp"'))
    add("par-case-override-unknown", c, run, scenario=replace("components.ctl.parameters = { Kp = 100.0 }", "components.ctl.parameters = { Kq = 100.0 }"))
    add("par-case-override-unknown-component", c, run, scenario=replace("components.ctl.parameters = { Kp = 100.0 }", "components.cttl.parameters = { Kp = 100.0 }"))

    # -- connections ---------------------------------------------------------------------------
    c = "connections"
    add("con-unknown-instance", c, run, scenario=replace('"ctl.tau" = "plant.tau"', '"ctl.tau" = "plnt.tau"'))
    add("con-unknown-variable", c, run, scenario=replace('"ctl.tau" = "plant.tau"', '"ctl.tau" = "plant.nothing"'))
    add("con-output-to-output", c, run, scenario=replace('"ctl.tau" = "plant.tau"', '"ctl.tau" = "ref.q_ref"'))
    add("con-input-to-input", c, run, scenario=replace('"ctl.tau" = "plant.tau"', '"ctl.q" = "plant.tau"'))
    add("con-connected-twice", c, run, scenario=replace('"ctl.tau" = "plant.tau"', '"ctl.tau" = "plant.tau"\n"ctl.tau[1]" = ["plant.tau[1]"]'))
    add("con-size-mismatch", c, run, scenario=replace('"ctl.tau" = "plant.tau"', '"ctl.tau" = "plant.tau_dist[1]"'))
    add("con-target-number", c, run, scenario=replace('"ctl.tau" = "plant.tau"', '"ctl.tau" = 5'))
    add("con-target-list-of-numbers", c, run, scenario=replace('"ctl.tau" = "plant.tau"', '"ctl.tau" = [5]'))
    add("con-end-without-dot", c, run, scenario=replace('"ctl.tau" = "plant.tau"', '"ctl" = "plant.tau"'))
    add("con-self-loop", c, run, scenario=lambda t: t.replace('"plant.q" = "ctl.q"', '"plant.q[2]" = "ctl.q[2]"\n"plant.q[3]" = "ctl.q[3]"\n"ctl.tau[1]" = "ctl.q[1]"'))

    # -- tracking ------------------------------------------------------------------------------
    c = "tracking"
    add("trk-typo-key", c, run, scenario=replace("reference = \"ref.q_ref\"\ncontrol", "refrence = \"ref.q_ref\"\nreference = \"ref.q_ref\"\ncontrol"))
    add("trk-missing-signal", c, run, scenario=replace('signal = "plant.q"\n', ""))
    add("trk-missing-reference", c, run, scenario=replace('reference = "ref.q_ref"\n', ""))
    add("trk-signal-not-recorded", c, run, scenario=replace('signal = "plant.q"', 'signal = "plant.qq"'))
    add("trk-control-not-recorded", c, run, scenario=replace('control = "ctl.tau"', 'control = "ctl.torque"'))
    add("trk-saturation-not-recorded", c, run, scenario=replace('control = "ctl.tau"', 'control = "ctl.tau"\nsaturation = "plant.saturated"'))
    add("trk-labels-wrong-length", c, run, scenario=replace('labels = ["joint 1", "joint 2", "joint 3"]', 'labels = ["joint 1"]'))
    add("trk-units-wrong-length", c, run, scenario=replace('units = ["deg", "deg", "mm"]', 'units = ["deg"]'))
    add("trk-units-incompatible", c, run, scenario=replace('units = ["deg", "deg", "mm"]', 'units = ["kg", "deg", "mm"]'))
    add("trk-units-unknown", c, run, scenario=replace('units = ["deg", "deg", "mm"]', 'units = ["furlong", "deg", "mm"]'))
    add("trk-window-too-large", c, run, scenario=replace('control = "ctl.tau"', 'control = "ctl.tau"\nsteady_state_window = 2.0'))
    add("trk-window-zero", c, run, scenario=replace('control = "ctl.tau"', 'control = "ctl.tau"\nsteady_state_window = 0.0'))
    add("trk-window-string", c, run, scenario=replace('control = "ctl.tau"', 'control = "ctl.tau"\nsteady_state_window = "x"'))
    add("trk-labels-number", c, run, scenario=replace('labels = ["joint 1", "joint 2", "joint 3"]', "labels = 5"))
    add("trk-signal-number", c, run, scenario=replace('signal = "plant.q"', "signal = 5"))
    add("trk-duplicate-labels", c, run, scenario=replace('labels = ["joint 1", "joint 2", "joint 3"]', 'labels = ["joint 1", "joint 1", "joint 3"]'))

    # -- report and paper figures --------------------------------------------------------------
    c = "report and paper"
    add("rep-unknown-metric", c, run, scenario=lambda t: t + '\n[report]\nmetrics = ["max_error"]\n')
    add("rep-metrics-number", c, run, scenario=lambda t: t + "\n[report]\nmetrics = 5\n")
    add("rep-unknown-key", c, run, scenario=lambda t: t + '\n[report]\nmetric = ["rms_error"]\n')
    add("pap-unknown-metric", c, run, scenario=replace('{ max_abs_error = "< 1" }', '{ max_error = "< 1" }'))
    add("pap-bad-figure", c, run, scenario=replace('{ max_abs_error = "< 1" }', '{ max_abs_error = "<< 1" }'))
    add("pap-bool-figure", c, run, scenario=replace('{ max_abs_error = "< 1" }', "{ max_abs_error = true }"))
    add("pap-unknown-signal", c, run, scenario=replace('"joint 1" = { max_abs_error', '"joint 9" = { max_abs_error'))
    add("pap-signal-not-table", c, run, scenario=replace('"joint 1" = { max_abs_error = "< 1" }', '"joint 1" = 5'))

    # -- claims --------------------------------------------------------------------------------
    c = "claims"
    add("clm-unknown-metric", c, run, scenario=replace('metric = "max_abs_error" }\nop', 'metric = "max_error" }\nop'))
    add("clm-unknown-case", c, run, scenario=replace('lhs = { case = "a"', 'lhs = { case = "c"'))
    add("clm-unknown-op", c, run, scenario=replace('op = "<"', 'op = "<<"'))
    add("clm-missing-lhs", c, run, scenario=replace('lhs = { case = "a", signal = "max", metric = "max_abs_error" }\n', ""))
    add("clm-unknown-signal", c, run, scenario=replace('lhs = { case = "a", signal = "max"', 'lhs = { case = "a", signal = "joint 9"'))
    add("clm-factor-string", c, run, scenario=replace('op = "<"', 'op = "<"\nfactor = "x"'))
    add("clm-unknown-key", c, run, scenario=replace('op = "<"', 'op = "<"\nfactr = 2.0'))
    add("clm-lhs-string", c, run, scenario=replace('lhs = { case = "a", signal = "max", metric = "max_abs_error" }', 'lhs = "a"'))
    add("clm-side-unknown-key", c, run, scenario=replace('lhs = { case = "a", signal = "max"', 'lhs = { case = "a", sig = "max"'))

    # -- cases ---------------------------------------------------------------------------------
    c = "cases"
    add("case-name-parent", c, run, scenario=replace("[cases.b]", '[cases."../../x"]').__call__(BASE).replace('case = "b"', 'case = "../../x"'))
    add("case-name-absolute", c, run, scenario=replace("[cases.b]", '[cases."/abs/x"]').__call__(BASE).replace('case = "b"', 'case = "/abs/x"'))
    add("case-name-slash", c, run, scenario=replace("[cases.b]", '[cases."a/b"]').__call__(BASE).replace('case = "b"', 'case = "a/b"'))
    add("case-name-dotdot", c, run, scenario=replace("[cases.b]", '[cases.".."]').__call__(BASE).replace('case = "b"', 'case = ".."'))
    add("case-name-dot", c, run, scenario=replace("[cases.b]", '[cases."."]').__call__(BASE).replace('case = "b"', 'case = "."'))
    add("case-name-empty", c, run, scenario=replace("[cases.b]", '[cases.""]').__call__(BASE).replace('case = "b"', 'case = ""'))
    add("case-name-backslash", c, run, scenario=replace("[cases.b]", '[cases."a\\\\b"]').__call__(BASE).replace('case = "b"', 'case = "a\\\\b"'))
    add("case-not-a-table", c, run, scenario=lambda t: t.replace('[cases.b]\ntitle = "case b"\ncomponents.ctl.parameters = { Kp = 100.0 }\n', "").replace('[cases.a]', '[cases]\nb = 5\n\n[cases.a]'))
    add("case-unknown-key", c, run, scenario=replace('title = "case b"', 'title = "case b"\ntitel = "x"'))
    add("case-carry-from-unknown", c, run, scenario=replace('title = "case b"', 'title = "case b"\ncarry_from = "zz"\ncarry = { "ctl.Kp" = "ctl.x" }'))
    add("case-carry-loop", c, run, scenario=lambda t: t.replace('title = "case b"', 'title = "case b"\ncarry_from = "a"\ncarry = { "ctl.Kp" = "ctl.x" }').replace('title = "case a"', 'title = "case a"\ncarry_from = "b"\ncarry = { "ctl.Kp" = "ctl.x" }'))
    add("case-carry-unknown-output", c, run, scenario=replace('title = "case b"', 'title = "case b"\ncarry_from = "a"\ncarry = { "ctl.Kp" = "ctl.rule_base_out" }'),
        note="found only after case a ran, on main")
    add("case-carry-to-unknown-parameter", c, run, scenario=replace('title = "case b"', 'title = "case b"\ncarry_from = "a"\ncarry = { "ctl.nope" = "ctl.tau[1]" }'))
    add("case-title-number", c, run, scenario=replace('title = "case b"', "title = 5"))
    add("case-report-string", c, run, scenario=replace('title = "case b"', 'title = "case b"\nreport = "yes"'))

    # -- calibrate (docs/calibration.md) -------------------------------------------------------
    c = "calibrate"
    cal = ["calibrate", S, "--out", O, "--workers", "0"]
    good = ["--param", "ctl.Kp~[100, 300]", "--fit", "a"]
    add("calibrate-unknown-parameter", c, cal + ["--param", "ctl.Kq~[100, 300]", "--fit", "a"])
    add("calibrate-unknown-component", c, cal + ["--param", "nope.Kp~[100, 300]", "--fit", "a"])
    add("calibrate-empty-range", c, cal + ["--param", "ctl.Kp~[100, 100]", "--fit", "a"])
    add("calibrate-inverted-range", c, cal + ["--param", "ctl.Kp~[300, 100]", "--fit", "a"])
    add("calibrate-range-not-numbers", c, cal + ["--param", "ctl.Kp~[a, b]", "--fit", "a"])
    add("calibrate-log-range-from-zero", c, cal + ["--param", "ctl.Kp~log[0, 300]", "--fit", "a"])
    add("calibrate-range-below-minimum", c, cal + ["--param", "ctl.Kp~[-5, 300]", "--fit", "a"])
    add("calibrate-no-param", c, cal + ["--fit", "a"])
    add("calibrate-no-fit", c, cal + ["--param", "ctl.Kp~[100, 300]"])
    add("calibrate-fit-without-paper-figure", c, cal + ["--param", "ctl.Kp~[100, 300]", "--fit", "b"])
    add("calibrate-unknown-fit-case", c, cal + ["--param", "ctl.Kp~[100, 300]", "--fit", "zz"])
    add("calibrate-validate-is-fitted", c, cal + good + ["--validate", "a"])
    add("calibrate-validate-without-paper-figure", c, cal + good + ["--validate", "b"])
    add("calibrate-validate-unknown-scenario", c, cal + good + ["--validate", "nosuchscenario:a"])
    add("calibrate-budget-zero", c, cal + good + ["--budget", "0"])
    add("calibrate-unknown-method", c, cal + good + ["--method", "gradient-descent"])
    add("calibrate-unknown-study", c, ["calibrate", S, "nosuch", "--out", O])
    add("calibrate-resume-nothing", c, cal + good + ["--resume"])

    # -- saved results (show) ------------------------------------------------------------------
    c = "saved results"
    add("show-missing-path", c, ["show", "{tmp}/nothing"])
    add("show-empty-directory", c, ["show", "{tmp}/empty"], setup=lambda tmp: (tmp / "empty").mkdir())
    add("show-missing-timeseries", c, ["show", "{tmp}/result"], setup=_break("a/timeseries.parquet", None))
    add("show-missing-metrics", c, ["show", "{tmp}/result"], setup=_break("a/metrics.parquet", None))
    add("show-corrupt-parquet", c, ["show", "{tmp}/result"], setup=_break("a/timeseries.parquet", b"PAR1garbage"))
    add("show-corrupt-result-json", c, ["show", "{tmp}/result"], setup=_break("a/result.json", b"{not json"))
    add("show-result-json-list", c, ["show", "{tmp}/result"], setup=_break("a/result.json", b"[1, 2]"))
    add("show-corrupt-resultset-json", c, ["show", "{tmp}/result"], setup=_break("resultset.json", b"{"))
    add("show-resultset-missing-case", c, ["show", "{tmp}/result"],
        setup=_break("resultset.json", json.dumps({"scenario": "x", "cases": ["a", "zz"]}).encode()))
    add("show-resultset-case-traversal", c, ["show", "{tmp}/result"],
        setup=_break("resultset.json", json.dumps({"scenario": "x", "cases": ["../../etc"]}).encode()))
    add("show-truncated-csv", c, ["show", "{tmp}/result"], setup=_break("a/timeseries.csv", b"time,plant.q[1]\n0.0,0.0\n"))
    add("show-is-a-file", c, ["show", "{tmp}/afile"], setup=_file("afile"))
    add("show-not-utf8-json", c, ["show", "{tmp}/result"], setup=_break("a/result.json", b"\xff\xfe"))
    return cases


@dataclass
class Outcome:
    id: str
    category: str
    code: int | None
    stderr: str
    seconds: float
    simulated: bool
    wrote_out: bool
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def judge(item: BadInput, code: int | None, stderr: str, seconds: float, out: Path) -> Outcome:
    lines = [line for line in stderr.splitlines() if line.strip()]
    simulated = any(line.startswith("running ") for line in lines)
    messages = [line for line in lines if not line.startswith("running ")]
    wrote = out.exists() and any(out.iterdir()) if out.is_dir() else False
    outcome = Outcome(item.id, item.category, code, stderr, seconds, simulated, wrote)
    if code is None:
        outcome.problems.append("timed out")
    elif code in (134, 139, -6, -11):
        outcome.problems.append(f"crashed (exit {code})")
    elif code != 2:
        outcome.problems.append(f"exit {code}, not 2")
    if "Traceback" in stderr:
        outcome.problems.append("traceback")
    elif code == 2 and (not messages or not all(m.startswith("robocosim: error: ") for m in messages)):
        outcome.problems.append("not a one-line error")
    if simulated:
        outcome.problems.append("simulation started before the error")
    if wrote:
        outcome.problems.append("wrote into --out")
    return outcome


def _in_process(args: list[str], cwd: Path) -> tuple[int, str]:
    """Run the CLI in this process (fast, for the test suite); returns (exit code, stderr)."""
    import contextlib
    import io

    from cosim.cli import main as cli

    err, out = io.StringIO(), io.StringIO()
    previous = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                code = cli(args)
            except SystemExit as exit:  # argparse
                code = exit.code if isinstance(exit.code, int) else 2
            except BaseException:  # noqa: BLE001 -- what a user would see as a traceback
                import traceback

                traceback.print_exc(file=err)
                code = 1
    finally:
        os.chdir(previous)
    return code, err.getvalue()


def try_one(item: BadInput, command: list[str] | None, timeout: float) -> Outcome:
    tmp = Path(tempfile.mkdtemp(prefix="robocosim_bad_"))
    try:
        scenario = tmp / "scenario.toml"
        content = item.scenario if item.scenario is not None else BASE
        if callable(content):
            content = content(BASE)
        scenario.write_bytes(content if isinstance(content, bytes) else content.encode())
        if item.setup is not None:
            item.setup(tmp)
        out = tmp / "out"
        args = [a.replace("{scenario}", str(scenario)).replace("{tmp}", str(tmp)).replace("{out}", str(out))
                for a in item.args]
        env = dict(os.environ, ROBOCOSIM_FMU_DIR=os.environ.get("ROBOCOSIM_FMU_DIR", str(FMU_CACHE)))
        started = time.perf_counter()
        if command is None:
            code, stderr = _in_process(args, tmp)
            return judge(item, code, stderr, time.perf_counter() - started, out)
        try:
            proc = subprocess.run(command + args, check=False, cwd=tmp, env=env, capture_output=True, text=True,
                                  timeout=timeout, errors="replace", preexec_fn=_limit_memory)
            code, stderr = proc.returncode, proc.stderr
        except subprocess.TimeoutExpired as expired:
            code, stderr = None, (expired.stderr or b"").decode("utf-8", "replace") if isinstance(expired.stderr, bytes) else (expired.stderr or "")
        return judge(item, code, stderr, time.perf_counter() - started, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


FMU_CACHE = Path(tempfile.gettempdir()) / "robocosim_bad_inputs_fmus"


def _limit_memory() -> None:
    import resource

    limit = 6 * 1024**3  # a bad input must not take the machine down
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--command", default="robocosim", help="the CLI to try (default: robocosim on PATH)")
    parser.add_argument("--in-process", action="store_true", help="call cosim.cli.main in this process")
    parser.add_argument("--timeout", type=float, default=120.0)
    parser.add_argument("--json", help="write every outcome here")
    parser.add_argument("-k", help="only ids containing this text")
    args = parser.parse_args(argv)
    command = None if args.in_process else args.command.split()
    items = [c for c in catalogue() if not args.k or args.k in c.id]
    FMU_CACHE.mkdir(exist_ok=True)
    outcomes = []
    for item in items:
        outcome = try_one(item, command, args.timeout)
        outcomes.append(outcome)
        mark = "ok " if outcome.ok else "BAD"
        first = next((l for l in outcome.stderr.splitlines() if l.strip() and not l.startswith("running ")), "")
        print(f"{mark} {item.id:<40} exit {outcome.code!s:>4} {outcome.seconds:5.1f}s  "
              f"{'; '.join(outcome.problems) or first[:90]}", flush=True)
    print()
    categories: dict[str, list[Outcome]] = {}
    for outcome in outcomes:
        categories.setdefault(outcome.category, []).append(outcome)
    print(f"{'category':<24} {'inputs':>6} {'ok':>4} {'traceback':>9} {'wrong':>5}")
    for category, group in categories.items():
        tracebacks = sum("traceback" in o.problems for o in group)
        ok = sum(o.ok for o in group)
        print(f"{category:<24} {len(group):>6} {ok:>4} {tracebacks:>9} {len(group) - ok - tracebacks:>5}")
    total_ok = sum(o.ok for o in outcomes)
    total_tb = sum("traceback" in o.problems for o in outcomes)
    print(f"{'total':<24} {len(outcomes):>6} {total_ok:>4} {total_tb:>9} {len(outcomes) - total_ok - total_tb:>5}")
    if args.json:
        Path(args.json).write_text(json.dumps([o.__dict__ | {"ok": o.ok} for o in outcomes], indent=1))
    return 0 if total_ok == len(outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
