"""Property-based tests (hypothesis): whatever a user feeds the scenario loader, ``--set`` or
the result loader, it either works or is a one-line RobocosimError -- never another
exception. The corpus is kept small for CI (a few hundred examples in all)."""
from __future__ import annotations

import copy
import json
import shutil
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from test_reliability import bad_inputs

import robocosim
from cosim.core.errors import RobocosimError
from cosim.io.system_file import load_toml
from cosim.presentation.terminal import format_result_set, plot_result_set
from cosim.study.scenario import load_scenario, scenario_from_dict

BASE = tomllib.loads(bad_inputs.BASE)
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

toml_scalars = st.one_of(
    st.booleans(), st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.sampled_from(["scara", "ref.q_ref", "plant.q", "rk4", "< 1e-3", "max", "a", ""]))
toml_values = st.recursive(toml_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=3)), max_leaves=8)


def _paths(data: object, prefix: tuple = ()) -> list[tuple]:
    """Every key path of a nested dict/list."""
    found = [prefix] if prefix else []
    if isinstance(data, dict):
        for key, value in data.items():
            found += _paths(value, prefix + (key,))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            found += _paths(value, prefix + (i,))
    return found


PATHS = _paths(BASE)


@st.composite
def mutated_scenarios(draw):
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        parent = data
        try:
            for key in path[:-1]:
                parent = parent[key]
        except (KeyError, IndexError, TypeError):
            continue
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if not isinstance(parent, (dict, list)):
            continue
        key = path[-1]
        try:
            if action == "replace":
                parent[key] = draw(toml_values)
            elif action == "delete":
                del parent[key]
            elif isinstance(parent, dict):
                parent[draw(st.text(min_size=1, max_size=10))] = draw(toml_values)
        except (KeyError, IndexError, TypeError):
            continue
    return data


@FAST
@given(mutated_scenarios())
def test_any_scenario_loads_or_is_a_robocosim_error(data):
    try:
        scenario_from_dict(data, "fuzz.toml")
    except RobocosimError as error:
        assert str(error).strip(), "an error must say something"
        assert all(line.strip() for line in str(error).splitlines())


@FAST
@given(st.text(max_size=40), st.sampled_from(["ctl", "plant", "ref", "nope", ""]),
       st.sampled_from(["Kp", "Kd", "m1", "fv", "q0[2]", "substeps", "integrator", "profile", "Kp[9]", "x"]))
def test_any_set_value_loads_or_is_a_robocosim_error(tmp_path_factory, value, instance, parameter):
    path = tmp_path_factory.getbasetemp() / "set.toml"
    if not path.exists():
        path.write_text(bad_inputs.BASE)
    try:
        load_scenario(path, assignments=[f"{instance}.{parameter}={value}"])
    except RobocosimError as error:
        assert str(error).strip()


@FAST
@given(st.binary(max_size=300))
def test_any_bytes_as_toml_read_or_are_a_robocosim_error(tmp_path_factory, raw):
    path = tmp_path_factory.getbasetemp() / "raw.toml"
    path.write_bytes(raw)
    try:
        load_toml(path)
    except RobocosimError as error:
        assert "\n" not in str(error)


@pytest.fixture(scope="module")
def good_result(tmp_path_factory):
    directory = tmp_path_factory.mktemp("good")
    scenario = directory / "s.toml"
    scenario.write_text(bad_inputs.BASE.replace("stop_time = 0.5", "stop_time = 0.1"))
    robocosim.run(scenario, backend="native", out=directory / "result")
    return directory / "result"


FILES = ["resultset.json", "resultset.json", "resultset.json", "metrics.csv", "comparison.csv", "a/result.json", "a/timeseries.parquet",
         "a/timeseries.csv", "a/metrics.parquet", "a/metrics.csv", "b/result.json", "b/timeseries.parquet"]


@FAST
@given(st.sampled_from(FILES), st.sampled_from(["delete", "truncate", "garbage", "json"]),
       st.integers(0, 4000), st.binary(max_size=40), toml_values)
def test_any_damaged_result_loads_or_is_a_robocosim_error(tmp_path_factory, good_result, name, action, cut,
                                                          garbage, value):
    copy_dir = tmp_path_factory.mktemp("damaged") / "result"
    shutil.copytree(good_result, copy_dir)
    target = copy_dir / name
    if action == "delete":
        target.unlink()
    elif action == "truncate":
        target.write_bytes(target.read_bytes()[:cut])
    elif action == "garbage":
        data = target.read_bytes()
        target.write_bytes(data[:cut] + garbage + data[cut + len(garbage):])
    elif name.endswith(".json"):
        data = json.loads(target.read_text())
        key = sorted(data)[cut % len(data)]
        data[key] = value
        target.write_text(json.dumps(data))
    try:
        loaded = robocosim.load_result(copy_dir)
        format_result_set(loaded)  # what `robocosim show` prints
    except RobocosimError as error:
        assert "\n" not in str(error)
    shutil.rmtree(copy_dir.parent)


SET_KEYS = ["title", "source", "description", "paper", "case_titles", "reported", "report_metrics", "claims",
            "backend", "tracking", "cases", "scenario", "statuses", "status"]
CASE_KEYS = ["scenario", "case", "title", "backend", "algorithm", "step", "start_time", "stop_time", "components",
             "connections", "units", "text_outputs", "status", "error", "recorded_until", "wall_time_s",
             "versions", "rows", "metric_rows", "warnings"]


@FAST
@given(st.sampled_from([("resultset.json", k) for k in SET_KEYS] + [("a/result.json", k) for k in CASE_KEYS]),
       toml_values)
@example(("resultset.json", "status"), "\x1e\r")  # found by hypothesis: a line break inside the message
def test_any_field_of_the_metadata_loads_or_is_a_robocosim_error(tmp_path_factory, good_result, where, value):
    copy_dir = tmp_path_factory.mktemp("fields") / "result"
    shutil.copytree(good_result, copy_dir)
    name, key = where
    data = json.loads((copy_dir / name).read_text())
    data[key] = value
    (copy_dir / name).write_text(json.dumps(data))
    try:
        loaded = robocosim.load_result(copy_dir)
        format_result_set(loaded)
        plot_result_set(loaded, copy_dir / "plot.png")
    except RobocosimError as error:  # one complete line per problem
        assert str(error).strip() and all(line.strip() for line in str(error).splitlines())
    shutil.rmtree(copy_dir.parent)


def test_the_base_scenario_is_valid():
    """The property tests mutate a scenario that is valid to begin with."""
    assert scenario_from_dict(BASE, Path("base.toml")).cases.keys() == {"a", "b"}
