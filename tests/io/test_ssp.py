"""SSP 1.0 export and import (cosim/io/ssp.py): schema, content, round trip, a third-party SSP, bad input."""
from __future__ import annotations

import math
import stat
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers.systems import SOURCE_INTO_MASSES
from helpers.third_party_fmus import (
    PD_DEFAULTS,
    PENDULUM_DEFAULTS,
    build_third_party_fmus,
    pd_torque,
    pendulum_derivatives,
    write_pendulum_ssp,
)
from scipy.integrate import solve_ivp

from cosim.core.errors import ConfigurationError
from cosim.engine.system import component_variables
from cosim.fmu.build import ensure_fmus, fmu_path
from cosim.io.ssp import ROBOCOSIM_NS, SSC_NS, SSD_NS, SSV_NS, read_ssp, validate_ssd, write_ssp
from cosim.io.system_file import system_from_dict
from cosim.study.export import export_scenario_ssp
from cosim.study.runner import simulate
from cosim.study.scenario import load_scenario

NS = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS, "rc": ROBOCOSIM_NS}
STOP = 0.3


def _case_system(case: str, **experiment):
    return load_scenario("seed004_scara", stop_time=STOP, cases=[case]).cases[case].system.with_experiment(**experiment)


@pytest.fixture(scope="module")
def sim3_ssp(fmu_dir, tmp_path_factory):
    return export_scenario_ssp("seed004_scara", "sim3", ["ctl.gamma=9000.0"], tmp_path_factory.mktemp("ssp") / "sim3.ssp",
                               fmu_dir=fmu_dir, stop_time=STOP)


def _ssd(path: Path):
    from lxml import etree

    with zipfile.ZipFile(path) as archive:
        return etree.fromstring(archive.read("SystemStructure.ssd"))


# -- export ---------------------------------------------------------------------------------------

def test_export_is_valid_ssp_1_0_for_fmpys_own_reader(sim3_ssp):
    """fmpy's read_ssd validates against the SSP 1.0 schema (fmpy/ssp/schema) and parses what we wrote."""
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(sim3_ssp), validate=True)
    assert ssd.version == "1.0"
    assert sorted(c.name for c in ssd.system.elements) == ["ctl", "dist", "plant", "ref"]
    assert {c.source for c in ssd.system.elements} == {
        "resources/robocosim_joint_reference_3.fmu", "resources/robocosim_scara_adaptive_fuzzy.fmu",
        "resources/robocosim_scara.fmu", "resources/robocosim_square_pulse_3.fmu"}
    with zipfile.ZipFile(sim3_ssp) as archive:
        assert sorted(n for n in archive.namelist() if n.startswith("resources/")) == sorted(
            c.source for c in ssd.system.elements)


def test_export_carries_components_connectors_connections_parameters_and_experiment(sim3_ssp, fmu_dir):
    system = _case_system("sim3")
    system.components["ctl"].parameters["gamma"] = 9000.0
    root = _ssd(sim3_ssp)
    validate_ssd(root, "sim3")
    components = {c.get("name"): c for c in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)}
    assert set(components) == set(system.components)
    connected = {c.target for c in system.connections}
    for name, element in components.items():
        variables = component_variables(system.components[name])
        connectors = {c.get("name"): c for c in element.iterfind("ssd:Connectors/ssd:Connector", NS)}
        outputs = {n for n, v in variables.items() if v.causality == "output" and v.type != "String"}
        inputs = {n for n, v in variables.items() if v.causality == "input" and (name, n) in connected}
        assert set(connectors) == outputs | inputs
        for cname, connector in connectors.items():
            assert connector.get("kind") == variables[cname].causality
            real = connector.find("ssc:Real", NS)
            assert real is not None and (real.get("unit") or "") == variables[cname].unit
        bound = {p.get("name"): p for p in element.iterfind(
            "ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS)}
        assert set(bound) == set(system.components[name].parameters)
        for pname, value in system.components[name].parameters.items():
            typed = next(iter(bound[pname]))
            if isinstance(value, str):
                assert typed.get("value") == value
            else:
                assert float(typed.get("value")) == float(value)  # exact: written with repr
    written = {((c.get("startElement"), c.get("startConnector")), (c.get("endElement"), c.get("endConnector")))
               for c in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)}
    assert written == {(c.source, c.target) for c in system.connections}
    experiment = root.find("ssd:DefaultExperiment", NS)
    assert float(experiment.get("startTime")) == 0.0 and float(experiment.get("stopTime")) == STOP
    step = experiment.find("ssd:Annotations/ssc:Annotation/{*}Algorithm/{*}FixedStepAlgorithm", NS)
    assert float(step.get("baseStepSize")) == 1e-3
    ours = root.find("ssd:Annotations/ssc:Annotation[@type='robocosim']/rc:Experiment", NS)
    assert ours.get("algorithm") == "gauss-seidel"
    assert '"case": "sim3"' in ours.find("rc:Data", NS).text
    with zipfile.ZipFile(sim3_ssp) as archive:
        text = archive.read("SystemStructure.ssd").decode()
    for own in ("max_abs_error", "tracking", "claims", "paper"):  # robocosim's figures stay out
        assert own not in text


def test_parameter_files_variant_reads_back_the_same(tmp_path, fmu_dir):
    from lxml import etree


    system = _case_system("sim2")
    built = ensure_fmus(sorted({s.model for s in system.components.values()}), fmu_dir)
    paths = {n: built[s.model] for n, s in system.components.items()}
    inline = write_ssp(system, paths, tmp_path / "inline.ssp")
    files = write_ssp(system, paths, tmp_path / "files.ssp", parameter_files=True)
    with zipfile.ZipFile(files) as archive:
        ssv = [n for n in archive.namelist() if n.endswith(".ssv")]
        assert sorted(ssv) == ["parameters/ctl.ssv", "parameters/plant.ssv", "parameters/ref.ssv"]
        for name in ssv:
            validate_ssd(etree.fromstring(archive.read(name)), name, "SystemStructureParameterValues.xsd")
    a = read_ssp(inline, tmp_path / "a").system
    b = read_ssp(files, tmp_path / "b").system
    for data in (a, b):
        for component in data["components"].values():
            component.pop("fmu")
    assert a == b
    assert a["components"]["ctl"]["parameters"]["m1"] == 9.0
    assert a["components"]["plant"]["parameters"]["fv[2]"] == 0.2


# -- import: round trip ---------------------------------------------------------------------------

@pytest.mark.parametrize("case, algorithm", [("sim1", "gauss-seidel"), ("sim1", "jacobi"), ("sim3", "gauss-seidel")])
def test_round_trip_gives_the_direct_runs_timeseries(case, algorithm, fmu_dir, tmp_path):
    """export-ssp, then read + run: the same numbers, bit for bit, as running the case directly."""
    direct = simulate(_case_system(case, algorithm=algorithm), fmu_dir=fmu_dir)
    path = export_scenario_ssp("seed004_scara", case, [], tmp_path / "case.ssp", fmu_dir=fmu_dir, stop_time=STOP)
    ssp = read_ssp(path, tmp_path / "extracted")
    assert ssp.system["experiment"] == {"algorithm": "gauss-seidel", "start_time": 0.0, "stop_time": STOP, "step": 1e-3}
    again = simulate(ssp.description(algorithm=algorithm))
    assert direct.error is None and again.error is None
    assert again.columns == direct.columns
    np.testing.assert_array_equal(again.time, direct.time)
    np.testing.assert_array_equal(again.values, direct.values)
    assert again.units == direct.units
    assert {k: v for k, v in ssp.units.items() if k in again.units} == {
        k: v for k, v in direct.units.items() if k in ssp.units}


def test_assignments_apply_to_an_imported_system(sim3_ssp, tmp_path):
    ssp = read_ssp(sim3_ssp, tmp_path / "x")
    assert ssp.system["components"]["ctl"]["parameters"]["gamma"] == 9000.0
    system = ssp.description(stop_time=0.1).with_parameters({"ctl": {"gamma": 123.0}})
    assert system.components["ctl"].parameters["gamma"] == 123.0 and system.stop_time == 0.1


# -- import: a third-party SSP --------------------------------------------------------------------

@pytest.fixture(scope="module")
def third_party(tmp_path_factory):
    return build_third_party_fmus(tmp_path_factory.mktemp("third_party"))


PLANT = {"theta0": 0.6, "d": 0.1, "l": 0.5}
CONTROLLER = {"Kp": 20.0, "Kd": 4.0, "theta_ref": 0.2}


def sampled_loop(step: float, steps: int, torque=lambda tau: tau) -> np.ndarray:
    """Independent truth: the pendulum integrated by scipy over each step with the torque held,
    the PD law sampled with one step of delay (Jacobi), its first sample from the consistent
    initial exchange: tau_0 = pd(y_0), tau_k = pd(y_{k-1})."""
    plant = {**PENDULUM_DEFAULTS, **PLANT}
    gains = {**PD_DEFAULTS, **CONTROLLER}
    physical = {k: plant[k] for k in ("m", "l", "g", "d")}
    y = np.zeros((steps + 1, 2))
    y[0] = plant["theta0"], plant["omega0"]
    for k in range(steps):
        tau = torque(pd_torque(*y[max(k - 1, 0)], **gains))
        solution = solve_ivp(lambda t, x: pendulum_derivatives(x[0], x[1], tau, **physical), (0.0, step), y[k],
                             method="DOP853", rtol=1e-12, atol=1e-12)
        y[k + 1] = solution.y[:, -1]
    return y


def test_third_party_ssp_runs_as_the_sampled_loop(third_party, tmp_path, monkeypatch):
    """A hand-written .ssd (inline binding, .ssv file, units) around two plain-pythonfmu FMUs,
    read by read_ssp and run by our master under Jacobi, equals the sampled loop to 1e-9."""
    step, steps = 0.01, 150
    path = write_pendulum_ssp(tmp_path / "pendulum.ssp", third_party, step=step, stop_time=steps * step,
                              plant=PLANT, controller=CONTROLLER)
    ssp = read_ssp(path, tmp_path / "extracted")
    assert ssp.system["components"]["pendulum"]["parameters"] == PLANT
    assert ssp.system["components"]["pd"]["parameters"] == CONTROLLER
    assert ssp.units == {"pendulum.tau": "N.m", "pendulum.theta": "rad", "pendulum.omega": "rad/s",
                         "pd.theta": "rad", "pd.omega": "rad/s", "pd.tau": "N.m"}
    assert ssp.system["experiment"] == {"algorithm": "jacobi", "start_time": 0.0, "stop_time": 1.5, "step": 0.01}
    recording = simulate(ssp.description())
    assert recording.error is None
    ours = recording.values[:, [recording.columns.index("pendulum.theta"), recording.columns.index("pendulum.omega")]]
    truth = sampled_loop(step, steps)
    assert abs(truth[-1, 0] - CONTROLLER["theta_ref"]) < 0.1  # the loop does control the pendulum
    np.testing.assert_allclose(ours, truth, rtol=0, atol=1e-9)


# -- bad input ------------------------------------------------------------------------------------

def _files(root: Path) -> set[Path]:
    return {p for p in root.rglob("*")}


def _zip(path: Path, entries: dict[str, bytes], symlinks: dict[str, str] | None = None) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
        for name, target in (symlinks or {}).items():
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            archive.writestr(info, target)
    return path


def _good_ssd(third_party: dict[str, Path], tmp_path: Path) -> str:
    path = write_pendulum_ssp(tmp_path / "good.ssp", third_party, step=0.01, stop_time=0.1, plant=PLANT,
                              controller=CONTROLLER)
    with zipfile.ZipFile(path) as archive:
        return archive.read("SystemStructure.ssd").decode()


def _variant(third_party, tmp_path, name, old, new, count=1):
    text = _good_ssd(third_party, tmp_path)
    assert text.count(old) >= count, old
    return write_pendulum_ssp(tmp_path / f"{name}.ssp", third_party, step=0.01, stop_time=0.1, plant=PLANT,
                              controller=CONTROLLER, ssd=text.replace(old, new, count))


BAD = {
    "not a zip": (lambda tp, d: (d / "x.ssp").write_bytes(b"PK? not really") and d / "x.ssp",
                  "is not an SSP archive"),
    "schema": (lambda tp, d: _variant(tp, d, "schema", 'kind="input"', 'kind="sideways"'),
               "does not validate against the SSP 1.0 schema"),
    "missing FMU": (lambda tp, d: _variant(tp, d, "missing", "resources/Pendulum.fmu", "resources/Nowhere.fmu"),
                    "FMU 'resources/Nowhere.fmu' is not in the SSP"),
    "unknown connector": (lambda tp, d: _variant(tp, d, "conn", 'startConnector="omega"', 'startConnector="speed"'),
                          "pendulum has no connector 'speed'"),
    "connector not in FMU": (lambda tp, d: _variant(tp, d, "notfmu", '<ssd:Connector name="omega" kind="output">',
                                                    '<ssd:Connector name="speed" kind="output">'),
                             "connector 'speed' is not a variable of its FMU"),
    "source leaves": (lambda tp, d: _variant(tp, d, "leave", "resources/Pendulum.fmu", "../../Pendulum.fmu"),
                      "leaves the SSP"),
    "absolute source": (lambda tp, d: _variant(tp, d, "abs", "resources/Pendulum.fmu", "file:///etc/passwd"),
                        "is not a path inside the SSP"),
    "unknown parameter": (lambda tp, d: _variant(tp, d, "param", '<ssv:Parameter name="Kd">',
                                                 '<ssv:Parameter name="Ki">'), "'Ki' names no variable of the FMU"),
    "parent entry": (lambda tp, d: _zip(d / "dots.ssp", {"SystemStructure.ssd": b"<x/>", "../../evil.txt": b"x"}),
                     "leaves the archive"),
    "absolute entry": (lambda tp, d: _zip(d / "abs.ssp", {"SystemStructure.ssd": b"<x/>", "/tmp/evil.txt": b"x"}),
                       "is not a relative path inside the archive"),
    "symlink entry": (lambda tp, d: _zip(d / "link.ssp", {"SystemStructure.ssd": b"<x/>"},
                                         {"resources/Pendulum.fmu": "/etc/passwd"}), "is a symbolic link"),
    "no ssd": (lambda tp, d: _zip(d / "empty.ssp", {"readme.txt": b"hello"}), "no SystemStructure.ssd"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_ssp_one_line_error_and_nothing_written_outside(case, third_party, tmp_path):
    make, expected = BAD[case]
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    path = make(third_party, inputs)
    extract = tmp_path / "deep" / "er" / "extract"
    before = _files(tmp_path)
    with pytest.raises(ConfigurationError) as error:
        read_ssp(path, extract)
    message = str(error.value)
    assert expected in message and "\n" not in message and str(path) in message
    outside = {p for p in _files(tmp_path) - before if extract not in p.parents and p != extract}
    assert outside <= {extract.parent, extract.parent.parent}  # only the folders leading to it
    if case in ("parent entry", "absolute entry", "symlink entry"):
        assert not any(extract.rglob("*")), "an unsafe archive is refused before anything is extracted"
        assert not (tmp_path / "deep" / "evil.txt").exists() and not Path("/tmp/evil.txt").exists()


def test_a_directory_ssp_is_read_in_place(third_party, tmp_path):
    path = write_pendulum_ssp(tmp_path / "p.ssp", third_party, step=0.01, stop_time=0.1, plant=PLANT,
                              controller=CONTROLLER)
    unpacked = tmp_path / "unpacked"
    with zipfile.ZipFile(path) as archive:
        archive.extractall(unpacked)
    before = _files(tmp_path)
    ssp = read_ssp(unpacked)
    assert _files(tmp_path) == before
    assert Path(ssp.system["components"]["pd"]["fmu"]) == (unpacked / "resources" / "PdController.fmu").resolve()


def test_transformations_are_applied_or_refused_on_request(third_party, tmp_path):
    """A LinearTransformation and a unit conversion on a connection reach the master as
    ``input = factor * output + offset``; with accept_transformations=False they are refused."""
    path = _variant(third_party, tmp_path, "lin", 'endConnector="tau"/>',
                    'endConnector="tau"><ssc:LinearTransformation factor="2" offset="0.5"/></ssd:Connection>')
    ssp = read_ssp(path, tmp_path / "x")
    (transformation,) = ssp.transformations
    assert (transformation.source, transformation.target) == ("pd.tau", "pendulum.tau")
    assert (transformation.factor, transformation.offset) == (2.0, 0.5)
    (connection,) = [c for c in ssp.description().connections if c.target == ("pendulum", "tau")]
    assert (connection.factor, connection.offset) == (2.0, 0.5)
    with pytest.raises(ConfigurationError, match=r"needs target = 2 \* source \+ 0.5 \(LinearTransformation\)"):
        read_ssp(path, tmp_path / "x2", accept_transformations=False)
    deg = _variant(third_party, tmp_path, "deg", '<ssd:Connector name="theta" kind="input"><ssc:Real unit="rad"/>',
                   '<ssd:Connector name="theta" kind="input"><ssc:Real unit="deg"/>')
    (conversion,) = read_ssp(deg, tmp_path / "y").transformations
    assert conversion.target == "pd.theta" and conversion.factor == pytest.approx(180 / math.pi, rel=1e-15)
    assert conversion.reason == "unit rad -> deg"
    with pytest.raises(ConfigurationError, match=r"\(unit rad -> deg\)"):
        read_ssp(deg, tmp_path / "y2", accept_transformations=False)


def test_a_transformed_connection_changes_the_loop_as_it_says(third_party, tmp_path):
    """The pendulum driven by 2 * tau + 0.5 of the PD controller: our master against the same
    sampled loop solved by scipy with that torque (Jacobi: one step of delay)."""
    path = _variant(third_party, tmp_path, "lin", 'endConnector="tau"/>',
                    'endConnector="tau"><ssc:LinearTransformation factor="2" offset="0.5"/></ssd:Connection>')
    recording = simulate(read_ssp(path, tmp_path / "x").description())
    assert recording.completed, recording.error
    expected = sampled_loop(0.01, 10, torque=lambda tau: 2.0 * tau + 0.5)
    ours = recording.values[:, [recording.columns.index("pendulum.theta"), recording.columns.index("pendulum.omega")]]
    np.testing.assert_allclose(ours, expected, rtol=0, atol=1e-9)
    plain = sampled_loop(0.01, 10)
    assert np.abs(plain - expected).max() > 1e-3  # the transformation does change the loop


def test_export_refuses_what_one_ssp_cannot_hold(fmu_dir, tmp_path):
    with pytest.raises(ConfigurationError, match="choose one with --case"):
        export_scenario_ssp("seed004_scara", None, [], tmp_path / "x.ssp", fmu_dir=fmu_dir)
    with pytest.raises(ConfigurationError, match="has no case 'sim9'"):
        export_scenario_ssp("seed004_scara", "sim9", [], tmp_path / "x.ssp", fmu_dir=fmu_dir)
    with pytest.raises(ConfigurationError, match="only FMI 2.0"):
        export_scenario_ssp("seed004_scara", "sim1", [], tmp_path / "x.ssp", fmi_version=3, fmu_dir=fmu_dir)
    chained = next(name for name in ("seed003_table5_5", "seed003_table5_2")
                   if any(c.carry_from for c in load_scenario(name).cases.values()))
    case = next(n for n, c in load_scenario(chained).cases.items() if c.carry_from)
    with pytest.raises(ConfigurationError, match="cannot be one SSP"):
        export_scenario_ssp(chained, case, [], tmp_path / "x.ssp", fmu_dir=fmu_dir)
    assert not any(tmp_path.iterdir())


SSC = "{http://ssp-standard.org/SSP1/SystemStructureCommon}"


def test_an_exported_transformation_is_the_ssp_linear_transformation_and_runs_back(fmu_dir, tmp_path):
    """ssp-export-transformation-swapped. SSP 1.0: ssc:LinearTransformation factor and offset
    mean target = factor * source + offset. The written attributes, what our reader makes of
    them, and the run of the SSP (free masses, as in the native test above) all agree."""
    from lxml import etree

    system = system_from_dict(SOURCE_INTO_MASSES)
    paths = {name: fmu_path(spec.model, fmu_dir) for name, spec in system.components.items()}
    path = write_ssp(system, paths, tmp_path / "masses.ssp")
    with zipfile.ZipFile(path) as archive:
        root = etree.fromstring(archive.read("SystemStructure.ssd"))
    (linear,) = root.iter(f"{SSC}LinearTransformation")
    assert (float(linear.get("factor")), float(linear.get("offset"))) == (2.0, 0.5)
    back = read_ssp(path, tmp_path / "x")
    (connection,) = [c for c in back.description().connections if c.target == ("plant", "tau[1]")]
    assert (connection.factor, connection.offset) == (2.0, 0.5)
    recording = simulate(back.description(), backend="fmu", fmu_dir=fmu_dir)
    t = recording.time
    np.testing.assert_allclose(recording.values[:, recording.columns.index("plant.q[1]")], 2.5 * t**2 / 2,
                               rtol=0, atol=1e-12)
