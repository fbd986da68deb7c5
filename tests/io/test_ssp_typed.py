"""Typed variables through co-simulation and SSP: our C ticker (Integer, Boolean, Real,
Enumeration and String outputs, closed forms of time) drives our C feedthrough of every type,
both FMI 2.0 co-simulation FMUs; run by us against the closed form and fmpy, exported to SSP
with typed connectors, read back, and run in libcosim with our numbers."""
import math
import zipfile

import numpy as np
import pytest
from fmpy import simulate_fmu
from helpers.c_fmus import c_fmu
from lxml import etree

from cosim.core.errors import ConfigurationError
from cosim.engine.master import simulate
from cosim.io.ssp import read_ssp, write_ssp
from cosim.io.ssp.common import NSMAP, SSD_FILE
from cosim.io.system_file import system_from_dict

STEP, STEPS, PERIOD, OFFSET = 0.05, 20, 0.1, 5


def typed_system(with_mode=False):
    connections = {"tick.count": "ft.u_int", "tick.odd": "ft.u_bool", "tick.level": "ft.u_real",
                   "tick.label": "ft.u_text"}
    if with_mode:
        connections["tick.mode"] = "ft.u_mode"
    return system_from_dict({
        "experiment": {"step": STEP, "stop_time": STEPS * STEP, "algorithm": "jacobi"},
        "components": {"tick": {"fmu": str(c_fmu("ticker", 2))},
                       "ft": {"fmu": str(c_fmu("feedthrough", 2)), "parameters": {"offset": OFFSET}}},
        "connections": connections,
    }, "typed.toml")


def closed_form(t):
    k = np.floor(t / PERIOD + 1e-9).astype(int)
    return k, k % 2 == 1, 1 + k % 3


def test_every_type_goes_through_co_simulation_as_the_closed_form_and_fmpy_say():
    recording = simulate(typed_system(with_mode=True))
    assert recording.completed, recording.error
    frame = recording.frame()
    t = frame.index.to_numpy()
    k, odd, mode = closed_form(t)
    assert frame["tick.count"].dtype == "Int64" and frame["ft.y_bool"].dtype == "boolean"
    np.testing.assert_array_equal(frame["tick.count"].to_numpy(dtype=int), k)
    np.testing.assert_array_equal(frame["tick.mode"].astype(int).to_numpy(), mode)
    # Jacobi: ft sees at t_k what tick gave at t_(k-1) (its start values at t_0)
    np.testing.assert_array_equal(frame["ft.y_int"].to_numpy(dtype=int)[1:], k[:-1] + OFFSET)
    np.testing.assert_array_equal(frame["ft.y_bool"].to_numpy(dtype=bool)[1:], ~odd[:-1])  # invert = true
    np.testing.assert_array_equal(frame["ft.y_mode"].astype(int).to_numpy()[1:], mode[:-1])
    np.testing.assert_allclose(frame["ft.y_real"].to_numpy()[1:], 2 * t[:-1], rtol=0, atol=1e-15)
    assert recording.text_outputs["tick.label"] == f"tick {k[-1]}"
    assert list(frame["tick.label"]) == [f"tick {n}" for n in k] and frame["ft.y_text"].dtype == "string"
    assert list(frame["ft.y_text"])[1:] == [f"hello:tick {n}" for n in k[:-1]]
    reference = simulate_fmu(str(c_fmu("ticker", 2)), fmi_type="CoSimulation", stop_time=STEPS * STEP,
                             output_interval=STEP, output=["count", "odd", "level", "mode"])
    for name in ("count", "odd", "mode"):
        np.testing.assert_array_equal(frame[f"tick.{name}"].astype(int).to_numpy(), reference[name].astype(int))
    np.testing.assert_allclose(frame["tick.level"].to_numpy(), reference["level"], rtol=0, atol=1e-14)


def _connector_types(ssd):
    return {(c.getparent().getparent().get("name"), c.get("name")): etree.QName(c[0]).localname
            + (f":{c[0].get('name')}" if c[0].get("name") else "")
            for c in ssd.iterfind(".//ssd:Connector", NSMAP)}


def test_an_ssp_of_a_typed_system_carries_the_types_and_comes_back(tmp_path):
    path = write_ssp(typed_system(with_mode=True), {}, tmp_path / "typed.ssp")
    with zipfile.ZipFile(path) as archive:
        ssd = etree.fromstring(archive.read(SSD_FILE))
    types = _connector_types(ssd)
    assert types[("tick", "count")] == "Integer" and types[("ft", "u_int")] == "Integer"
    assert types[("tick", "odd")] == "Boolean" and types[("ft", "u_bool")] == "Boolean"
    assert types[("ft", "y_f32")] == "Real" and types[("ft", "y_i8")] == "Integer"  # SSP 1.0's mapping
    assert types[("tick", "mode")] == "Enumeration:Mode" and types[("ft", "u_mode")] == "Enumeration:Mode"
    assert types[("tick", "label")] == "String" and types[("ft", "u_text")] == "String"
    items = ssd.findall("ssd:Enumerations/ssc:Enumeration[@name='Mode']/ssc:Item", NSMAP)
    assert [(i.get("name"), i.get("value")) for i in items] == [("off", "1"), ("slow", "2"), ("fast", "3")]
    back = read_ssp(path, tmp_path / "x").description(step=STEP, stop_time=STEPS * STEP, algorithm="jacobi")
    again = simulate(back)
    direct = simulate(typed_system(with_mode=True))
    assert again.columns == direct.columns
    np.testing.assert_array_equal(again.values, direct.values)
    assert again.frame()["ft.y_mode"].dtype == "category"


def test_libcosim_runs_the_typed_ssp_with_our_numbers(tmp_path):
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    system = typed_system()  # libcosim 0.11 cannot parse an ssc:Enumeration connector: no mode here
    path = write_ssp(system, {}, tmp_path / "typed.ssp")
    ours = simulate(system)
    assert ours.completed, ours.error
    log_output_level(CosimLogLevel.ERROR)
    unpacked = tmp_path / "unpacked"
    with zipfile.ZipFile(path) as archive:
        archive.extractall(unpacked)
    execution = CosimExecution.from_ssp_file(str(unpacked))
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    ft = index["ft"]
    reference = {v.name.decode(): v.reference for v in execution.slave_variables(ft)}
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    integers, booleans, reals = ["y_int", "y_i8", "y_i64", "updates"], ["y_bool"], ["y_real", "y_f32"]
    rows, texts = [], []
    for _ in range(STEPS):
        execution.step(1)
        texts.append(observer.last_string_values(ft, [reference["y_text"]])[0])
        rows.append([*observer.last_integer_values(ft, [reference[n] for n in integers]),
                     *observer.last_boolean_values(ft, [reference[n] for n in booleans]),
                     *observer.last_real_values(ft, [reference[n] for n in reals])])
    execution.stop()
    theirs = np.array(rows, dtype=float)
    columns = [ours.columns.index(f"ft.{n}") for n in integers + booleans + reals]
    np.testing.assert_array_equal(theirs[:, :5], ours.values[1:, columns[:5]])  # Integer, Boolean: exact
    # Real: to round-off (libcosim's time is k * step in integer nanoseconds, ours t + h)
    np.testing.assert_allclose(theirs[:, 5:], ours.values[1:, columns[5:]], rtol=0, atol=1e-14)
    ours_texts = ours.frame()["ft.y_text"].tolist()[1:]
    assert [t.decode() if isinstance(t, bytes) else t for t in texts] == ours_texts
    k, odd, _ = closed_form(np.arange(STEPS + 1) * STEP)
    assert math.isclose(theirs[-1, 0], k[-2] + OFFSET) and bool(theirs[-1, 4]) == (not odd[-2])


def _converting_system(target):
    return system_from_dict({
        "experiment": {"step": STEP, "stop_time": STEPS * STEP, "algorithm": "jacobi"},
        "components": {"tick": {"fmu": str(c_fmu("ticker", 2))}, "ft": {"fmu": str(c_fmu("feedthrough", 2))}},
        "connections": {"tick.count": target, "tick.mode": {"to": "ft.u_f32", "convert": True, "factor": 2.0}},
    }, "convert.toml")


def test_an_integer_drives_a_real_only_where_asked_and_keeps_that_through_ssp(tmp_path):
    system = _converting_system({"to": "ft.u_real", "convert": True})
    recording = simulate(system)
    frame = recording.frame()
    k, _, mode = closed_form(frame.index.to_numpy())
    np.testing.assert_array_equal(frame["ft.y_real"].to_numpy()[1:], 2.0 * k[:-1])  # y_real = 2 u_real
    np.testing.assert_array_equal(frame["ft.y_f32"].to_numpy()[1:], mode[:-1].astype(float))  # 2 mode / 2
    path = write_ssp(system, {}, tmp_path / "convert.ssp")
    back = read_ssp(path, tmp_path / "x").description(step=STEP, stop_time=STEPS * STEP, algorithm="jacobi")
    assert {c.target[1]: c.convert for c in back.connections} == {"u_real": True, "u_f32": True}
    np.testing.assert_array_equal(simulate(back).values, recording.values)


@pytest.mark.parametrize("target, message", [
    ("ft.u_real", "type mismatch: tick.count is Integer, ft.u_real is Real (a connection joins variables of one "
                  "kind) (convert = true passes its value as a Real)"),
    ({"to": "ft.u_int", "convert": True}, "convert = true takes an Integer or Enumeration output to a Real input"),
])
def test_a_conversion_not_asked_for_or_not_possible_is_one_line(target, message):
    with pytest.raises(ConfigurationError) as error:
        _converting_system(target)
    assert message in str(error.value) and "\n" not in str(error.value)
