"""Every variable type recorded, set and connected: our C feedthrough FMU (FMI 2.0 and 3.0)
driven by the C bouncing ball's Integer and Boolean outputs, against closed forms."""
import math

import numpy as np
import pandas as pd
import pytest
from helpers.c_fmus import c_fmu

import robocosim
from cosim.cli import main

G, H0, E, V_MIN = 9.81, 1.0, 0.7, 0.1
STEP, STOP = 0.01, 3.0


def impact_times():
    t1 = math.sqrt(2 * H0 / G)
    times, speed = [t1], E * G * t1
    while speed >= V_MIN:
        times.append(times[-1] + 2 * speed / G)
        speed *= E
    return np.array(times)


def scenario(tmp_path, parameters="", extra_connections=""):
    path = tmp_path / "typed.toml"
    path.write_text(f'''
[experiment]
step = {STEP}
stop_time = {STOP}
[components.ball]
fmu = "{c_fmu("bouncing_ball", 2)}"
interface = "me"
[components.ft]
fmu = "{c_fmu("feedthrough", 2)}"
interface = "me"
{parameters}
[components.ft3]
fmu = "{c_fmu("feedthrough", 3)}"
interface = "me"
[connections]
"ball.bounces" = "ft.u_int"
"ball.resting" = "ft.u_bool"
"ball.h" = "ft.u_real"
"ft.y_int" = "ft3.u_i64"
"ft.y_bool" = "ft3.u_bool"
"ft.y_mode" = "ft3.u_mode"
"ft.y_real" = "ft3.u_f32"
"ft.y_text" = "ft3.u_text"
{extra_connections}
''')
    return path


def test_every_type_is_recorded_with_its_dtype_and_connected(tmp_path):
    out = tmp_path / "out"
    result = robocosim.run(scenario(tmp_path), out=out)["run"]
    series = result.timeseries
    assert series["ball.bounces"].dtype == "Int64" and series["ft3.y_i64"].dtype == "Int64"
    assert series["ball.resting"].dtype == "boolean" and series["ft3.y_bool"].dtype == "boolean"
    assert isinstance(series["ft.y_mode"].dtype, pd.CategoricalDtype)
    assert series["ft3.y_f32"].dtype == "float64" and series["ball.h"].dtype == "float64"
    t = series.index.to_numpy()
    impacts = impact_times()
    # closed form of the ball's Integer and Boolean outputs on the grid (impacts between grid points)
    bounces = np.searchsorted(impacts, t, side="right")
    resting = t >= impacts[-1]
    np.testing.assert_array_equal(series["ball.bounces"].to_numpy(dtype=int), bounces)
    np.testing.assert_array_equal(series["ball.resting"].to_numpy(dtype=bool), resting)
    # through the FMI 2.0 feedthrough (y_int = u + 1, y_bool = not u), then the FMI 3.0 one
    # (Int32 -> Int64: y_i64 = u - 1; y_bool = not u; Real -> Float32: y_f32 = u / 2)
    np.testing.assert_array_equal(series["ft.y_int"].to_numpy(dtype=int), bounces + 1)
    np.testing.assert_array_equal(series["ft.y_bool"].to_numpy(dtype=bool), ~resting)
    np.testing.assert_array_equal(series["ft3.y_i64"].to_numpy(dtype=int), bounces)
    np.testing.assert_array_equal(series["ft3.y_bool"].to_numpy(dtype=bool), resting)
    np.testing.assert_array_equal(series["ft3.y_f32"].to_numpy(),
                                  (series["ball.h"].to_numpy() * 2).astype(np.float32) / np.float32(2))
    assert set(series["ft3.y_mode"].astype(int)) == {1}
    assert result.text_outputs == {"ft.y_text": "hello:world", "ft3.y_text": "hello:hello:world"}
    # Strings: recorded per point as pandas strings, and connected (y_text = label + ":" + u_text)
    assert series["ft.y_text"].dtype == "string" and set(series["ft.y_text"]) == {"hello:world"}
    assert set(series["ft3.y_text"]) == {"hello:hello:world"}
    # a discrete input enters Event Mode only where it changed: at t0 and at each grid point
    # after an impact (the last impact and the rest share one)
    changes = 1 + len(np.unique(np.searchsorted(t, impacts, side="left")))
    assert result.metadata["events"]["ft"]["input"] == changes
    assert series["ft.updates"].iloc[-1] == changes
    # load_result gives the same typed frame back; the CSV has one column per output
    back = robocosim.load_result(out)["run"]
    pd.testing.assert_frame_equal(back.timeseries, series)
    assert pd.read_csv(out / "run" / "timeseries.csv").shape == (len(series), len(series.columns) + 1)


def test_parameters_of_every_type_are_set(tmp_path):
    result = robocosim.run(scenario(tmp_path, 'parameters = { offset = 5, invert = false, label = "hi" }'),
                           out=tmp_path / "out")["run"]
    series = result.timeseries
    np.testing.assert_array_equal(series["ft.y_int"].to_numpy(dtype=int),
                                  series["ball.bounces"].to_numpy(dtype=int) + 5)
    np.testing.assert_array_equal(series["ft.y_bool"].to_numpy(dtype=bool), series["ball.resting"].to_numpy(dtype=bool))
    assert result.text_outputs["ft.y_text"] == "hi:world"
    assert set(series["ft3.y_text"]) == {"hello:hi:world"}


@pytest.mark.parametrize("connection, message", [
    ('"ft3.y_bool" = "ft.u_i8"', "type mismatch: ft3.y_bool is Boolean, ft.u_i8 is Integer"),
    ('"ball.v" = "ft3.u_int"', "type mismatch: ball.v is Real, ft3.u_int is Integer"),
    ('"ft3.y_mode" = "ft.u_u16"', "type mismatch: ft3.y_mode is Enumeration, ft.u_u16 is Integer"),
    ('"ft3.y_text" = "ft.u_i8"', "type mismatch: ft3.y_text is String, ft.u_i8 is Integer"),
    ('"ft3.y_bool" = { to = "ft.u_f32", convert = true }', "convert = true takes an Integer or Enumeration output"),
])
def test_a_type_mismatch_in_a_connection_is_one_line_before_running(tmp_path, capsys, connection, message):
    path = scenario(tmp_path, extra_connections=connection)
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert message in err and err.count("\n") == 0
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("version", [2, 3])
def test_the_feedthrough_records_every_type_as_fmpy_does(tmp_path, version):
    """One feedthrough, model exchange, inputs at their start values and parameters set:
    each typed output column as fmpy's simulate_fmu records it."""
    from fmpy import simulate_fmu

    path = c_fmu("feedthrough", version)
    scenario = tmp_path / "ft.toml"
    scenario.write_text(f'[experiment]\nstep = {STEP}\nstop_time = 0.1\n[components.ft]\nfmu = "{path}"\n'
                        'interface = "me"\nparameters = { offset = 5, invert = false }\n')
    series = robocosim.run(scenario, out=tmp_path / "out")["run"].timeseries
    reference = simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=0.1, output_interval=STEP,
                             start_values={"offset": 5, "invert": False}, record_events=False)
    names = [n for n in reference.dtype.names if n not in ("time", "updates", "y_text")]
    assert {"y_int", "y_i8", "y_u16", "y_i64", "y_bool", "y_mode", "y_real", "y_f32"} <= set(names)
    for name in names:
        ours = series[f"ft.{name}"]
        ours = ours.astype(int) if isinstance(ours.dtype, pd.CategoricalDtype) else ours
        np.testing.assert_array_equal(ours.to_numpy(dtype=float), reference[name].astype(float), err_msg=name)
    assert series["ft.y_int"].iloc[-1] == 5 and not series["ft.y_bool"].iloc[-1]  # 0 + offset; False xor False


@pytest.mark.parametrize("version, interface", [(2, "cs"), (2, "me"), (3, "me")])
def test_start_values_of_unconnected_inputs_of_every_type_are_set(tmp_path, version, interface):
    path = tmp_path / "start.toml"
    path.write_text(f'[experiment]\nstep = {STEP}\nstop_time = 0.05\n[components.ft]\n'
                    f'fmu = "{c_fmu("feedthrough", version)}"\ninterface = "{interface}"\n'
                    'parameters = { u_int = 7, u_bool = true, u_mode = 3, u_text = "there", u_real = 1.5 }\n')
    result = robocosim.run(path, out=tmp_path / "out")["run"]
    last = result.timeseries.iloc[-1]
    assert last["ft.y_int"] == 8 and not last["ft.y_bool"] and last["ft.y_mode"] == 3  # 7 + 1; true xor true
    assert last["ft.y_real"] == 3.0 and last["ft.y_text"] == "hello:there"


def test_a_connected_input_given_a_start_value_is_one_line(tmp_path, capsys):
    path = scenario(tmp_path, 'parameters = { u_int = 7 }')  # ft.u_int is driven by ball.bounces
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0
    assert "input ft.u_int is connected from ball.bounces and given a start value in parameters" in err


def test_an_input_of_a_catalogue_model_takes_no_start_value(tmp_path, capsys):
    path = tmp_path / "scara.toml"
    path.write_text('[experiment]\nstep = 0.001\nstop_time = 0.01\n[components.plant]\nmodel = "scara"\n'
                    'parameters = { "tau[1]" = 1.0 }\n')
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0
    assert "plant.tau[1] is an input of scara: its value comes from a connection" in err
