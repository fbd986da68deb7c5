"""FMI 3.0 arrays: our C state-space FMU (x' = A x + B u, y = C x + D u, 2 x 2 matrices,
the size from a structural parameter), recorded element by element, set from TOML matrices,
connected whole; against the matrix exponential of the sampled (zero-order-hold) system."""
import numpy as np
import pytest
from helpers.c_fmus import c_fmu
from scipy.linalg import expm

import robocosim
from cosim.cli import main
from cosim.engine.fmu_info import read_fmu

STEP, STOP = 0.01, 1.0
A1 = np.array([[-1.0, 0.5], [0.0, -2.0]])  # not symmetric: a transposed A gives other numbers


def zoh(a, b, c, h):
    """The exact sampled system over one step with the input held: x+ = F x + G u, y = C x."""
    f = expm(a * h)
    g = np.linalg.solve(a, (f - np.eye(len(a))) @ b)
    return f, g, c


def test_array_elements_are_named_row_major_from_1_with_their_start_values():
    variables = read_fmu(c_fmu("state_space", 3)).variables
    names = [n for n in variables if n.startswith(("A[", "u[", "y["))]
    assert names == ["A[1,1]", "A[1,2]", "A[2,1]", "A[2,2]", "u[1]", "u[2]", "y[1]", "y[2]"]
    assert [variables[n].start for n in names[:6]] == [-1.0, 0.0, 0.0, -1.0, 1.0, 2.0]
    assert [variables[n].index for n in names[:4]] == [0, 1, 2, 3]
    assert variables["n"].causality == "structuralParameter" and variables["n"].start == 2


def test_a_cascade_of_two_state_space_models_matches_the_matrix_exponential(tmp_path):
    path = c_fmu("state_space", 3)
    scenario = tmp_path / "ss.toml"
    scenario.write_text(f'''
[experiment]
step = {STEP}
stop_time = {STOP}
substeps = 20
[components.ss1]
fmu = "{path}"
interface = "me"
parameters = {{ A = [[-1.0, 0.5], [0.0, -2.0]] }}
[components.ss2]
fmu = "{path}"
interface = "me"
parameters = {{ C = [[0.0, 1.0], [1.0, 0.0]] }}
[connections]
"ss1.y" = "ss2.u"
''')
    out = tmp_path / "out"
    result = robocosim.run(scenario, out=out)["run"]
    series = result.timeseries
    assert [c for c in series.columns if c.startswith("ss1.")] == ["ss1.x[1]", "ss1.x[2]", "ss1.y[1]", "ss1.y[2]"]
    # truth: ss1 from x0 = 0 with its inputs at their start values u = [1, 2]; ss2 (A = -I, B = I, C swapped) sampled:
    # its input over [t_k, t_k + h) is ss1's output at t_k (Gauss-Seidel, one component feeding the next)
    f1, g1, c1 = zoh(A1, np.eye(2), np.eye(2), STEP)
    f2, g2, c2 = zoh(-np.eye(2), np.eye(2), np.array([[0.0, 1.0], [1.0, 0.0]]), STEP)
    x1, x2 = np.zeros(2), np.zeros(2)
    expected = []
    for _ in range(len(series)):
        y1 = c1 @ x1
        expected.append(np.concatenate([x1, y1, x2, c2 @ x2]))
        x1, x2 = f1 @ x1 + g1 @ np.array([1.0, 2.0]), f2 @ x2 + g2 @ y1
    np.testing.assert_allclose(series.to_numpy(dtype=float), np.array(expected), rtol=0, atol=1e-10)
    back = robocosim.load_result(out)["run"]
    assert back.timeseries.equals(series)


@pytest.mark.parametrize("parameters, message", [
    ("{ A = [1.0, 2.0, 3.0] }", "ss.A has 4 elements, got 3 values"),
    ("{ A = [1.0, 2.0, 3.0, 4.0] }", "ss.A is a matrix, got a 1-d array"),
    ("{ A = [[1.0, 2.0, 3.0, 4.0]] }", "ss.A is 2 x 2, got 1 x 4 values"),
    ("{ n = 3 }", "ss.n is a structural parameter (it sizes arrays): robocosim reads it at its start value 2 "
                  "and cannot set it"),
])
def test_an_array_of_the_wrong_shape_is_one_line_before_running(tmp_path, capsys, parameters, message):
    scenario = tmp_path / "ss.toml"
    scenario.write_text(f'[experiment]\nstep = {STEP}\nstop_time = {STOP}\n[components.ss]\n'
                        f'fmu = "{c_fmu("state_space", 3)}"\ninterface = "me"\nparameters = {parameters}\n')
    code = main(["run", str(scenario), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and err.count("\n") == 0


@pytest.mark.parametrize("solver, tolerance", [("rk4", 1e-9), ("cvode", 1e-7)])
def test_one_state_space_model_matches_fmpy_and_the_matrix_exponential(tmp_path, solver, tolerance):
    from fmpy import simulate_fmu

    path = c_fmu("state_space", 3)
    scenario = tmp_path / "ss.toml"
    scenario.write_text(f'[experiment]\nstep = {STEP}\nstop_time = {STOP}\nsolver = "{solver}"\nrtol = 1e-10\n'
                        f'atol = 1e-10\n[components.ss]\nfmu = "{path}"\ninterface = "me"\n'
                        'parameters = { A = [[-1.0, 0.5], [0.0, -2.0]] }\n')
    series = robocosim.run(scenario, out=tmp_path / "out")["run"].timeseries
    reference = simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                             output_interval=STEP, stop_time=STOP, record_events=False,
                             start_values={"A": [-1.0, 0.5, 0.0, -2.0]})
    np.testing.assert_allclose(series[["ss.y[1]", "ss.y[2]"]].to_numpy(), reference["y"], rtol=0, atol=1e-7)
    f, g, _ = zoh(A1, np.eye(2), np.eye(2), STEP)
    x, exact = np.zeros(2), []
    for _ in range(len(series)):
        exact.append(x)
        x = f @ x + g @ np.array([1.0, 2.0])
    np.testing.assert_allclose(series[["ss.x[1]", "ss.x[2]"]].to_numpy(), np.array(exact), rtol=0, atol=tolerance)


def test_one_element_of_an_array_input_connected_leaves_the_others_at_their_start(tmp_path):
    """ss2.u[2] = ss1.y[1]; ss2.u[1] stays 1 (its start), set with the array whole."""
    path = c_fmu("state_space", 3)
    scenario = tmp_path / "ss.toml"
    scenario.write_text(f'[experiment]\nstep = {STEP}\nstop_time = {STOP}\nsubsteps = 20\n'
                        f'[components.ss1]\nfmu = "{path}"\ninterface = "me"\n'
                        f'[components.ss2]\nfmu = "{path}"\ninterface = "me"\n'
                        '[connections]\n"ss1.y[1]" = "ss2.u[2]"\n')
    series = robocosim.run(scenario, out=tmp_path / "out")["run"].timeseries
    f, g, _ = zoh(-np.eye(2), np.eye(2), np.eye(2), STEP)  # both at A = -I, B = C = I
    x1, x2, expected = np.zeros(2), np.zeros(2), []
    for _ in range(len(series)):
        expected.append(np.concatenate([x1, x2]))
        x1, x2 = f @ x1 + g @ np.array([1.0, 2.0]), f @ x2 + g @ np.array([1.0, x1[0]])
    np.testing.assert_allclose(series[["ss1.x[1]", "ss1.x[2]", "ss2.x[1]", "ss2.x[2]"]].to_numpy(),
                               np.array(expected), rtol=0, atol=1e-10)


def test_arrays_of_three_types_through_fmi3_co_simulation_against_fmpy(tmp_path):
    """Our stateless C gain (FMI 3.0 CS): y = K u (Float64[2]), n_out = 2 n_in (Int32[2]),
    positive = u > 0 (Boolean[2]); g1's arrays drive g2's whole."""
    from fmpy import simulate_fmu

    path = c_fmu("gain", 3)
    scenario = tmp_path / "gain.toml"
    scenario.write_text(f'[experiment]\nstep = {STEP}\nstop_time = 0.1\n'
                        f'[components.g1]\nfmu = "{path}"\nparameters = {{ K = [[1.0, 2.0], [3.0, 4.0]] }}\n'
                        f'[components.g2]\nfmu = "{path}"\n'
                        '[connections]\n"g1.y" = "g2.u"\n"g1.n_out" = "g2.n_in"\n')
    series = robocosim.run(scenario, out=tmp_path / "out")["run"].timeseries
    assert series["g1.n_out[1]"].dtype == "Int64" and series["g2.positive[2]"].dtype == "boolean"
    last = series.iloc[-1]
    assert [last[f"g1.y[{i}]"] for i in (1, 2)] == [-3.0, -5.0]  # [[1, 2], [3, 4]] @ [1, -2]
    assert [last[f"g2.y[{i}]"] for i in (1, 2)] == [-3.0, -5.0]  # K = I
    assert [last[f"g1.n_out[{i}]"] for i in (1, 2)] == [6, -8] and [last[f"g2.n_out[{i}]"] for i in (1, 2)] == [12, -16]
    assert [last[f"g1.positive[{i}]"] for i in (1, 2)] == [True, False]
    assert [last[f"g2.positive[{i}]"] for i in (1, 2)] == [False, False]
    reference = simulate_fmu(str(path), stop_time=0.1, output_interval=STEP, start_values={"K": [1.0, 2.0, 3.0, 4.0]})
    np.testing.assert_array_equal(series[["g1.y[1]", "g1.y[2]"]].to_numpy(), reference["y"])
    np.testing.assert_array_equal(series[["g1.n_out[1]", "g1.n_out[2]"]].to_numpy(dtype=int), reference["n_out"])
    np.testing.assert_array_equal(series[["g1.positive[1]", "g1.positive[2]"]].to_numpy(dtype=bool),
                                  reference["positive"])
