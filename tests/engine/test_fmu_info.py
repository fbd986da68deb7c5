"""Clocks and scheduled execution stay out: refused in one line that names what the FMU offers
(our C stair FMU, FMI 3.0, its modelDescription given a clock or only ScheduledExecution)."""
import zipfile

import pytest
from helpers.c_fmus import c_fmu

from cosim.cli import main
from cosim.engine.fmu_info import read_fmu

CLOCK = ('    <Clock name="tick" valueReference="99" causality="input" variability="discrete" '
         'intervalVariability="constant" intervalDecimal="0.1"/>\n  </ModelVariables>')


def rewritten(tmp_path, change):
    source = c_fmu("stair", 3)
    target = tmp_path / "clocked.fmu"
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for item in old.infolist():
            data = old.read(item)
            if item.filename == "modelDescription.xml":
                data = change(data.decode()).encode()
            new.writestr(item, data)
    return target


def with_clock(text):
    return text.replace("  </ModelVariables>", CLOCK)


def scheduled_only(text):
    start = text.index("  <ModelExchange")
    end = text.index("/>", start) + 2
    return text[:start] + '  <ScheduledExecution modelIdentifier="stair"/>' + text[end:]


@pytest.mark.parametrize("change, interface, message", [
    (with_clock, "me", "m (clocked.fmu) declares clocks (tick): clocks and scheduled execution are not supported "
                       "(it offers ModelExchange)"),
    (with_clock, "cs", "m (clocked.fmu) declares clocks (tick)"),
    (scheduled_only, "cs", "m (clocked.fmu) offers ScheduledExecution only: robocosim runs CoSimulation and "
                           "ModelExchange"),
])
def test_clocks_and_scheduled_execution_are_one_line_before_running(tmp_path, capsys, change, interface, message):
    path = rewritten(tmp_path, change)
    info = read_fmu(path)
    assert info.clocks == (("tick",) if change is with_clock else ())
    scenario = tmp_path / "clocked.toml"
    scenario.write_text(f'[experiment]\nstep = 0.01\nstop_time = 1.0\n[components.m]\nfmu = "{path}"\n'
                        f'interface = "{interface}"\n')
    code = main(["run", str(scenario), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and err.count("\n") == 0
