"""Shared fixtures (FMUs built once per session) and the suite's markers.

Markers (registered in pyproject.toml):

``slow``
    A paper's full-length experiment (``tests/papers/test_papers.py``). CI runs them (``.ci/run``
    runs plain ``pytest``); ``pytest -m "not slow"`` leaves them out locally.
``consistency``
    A self-consistency check: the FMU path against the native path, a state, text or
    file round trip. Worth keeping (it catches a broken adapter or master), but it cannot
    catch a mistake in model code, because both sides run the same model class; so it is
    not counted as a check against independent truth. Tests in files owned by others are
    marked here, by node id, in :data:`CONSISTENCY`; the hook fails the session if one of
    them disappears (renamed or deleted), so the list cannot silently go stale.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

#: Self-consistency tests, by file and function name (parametrisations included).
CONSISTENCY: dict[str, tuple[str, ...]] = {
    "test_master.py": ("test_fmu_backend_reproduces_native", "test_fmu_state_round_trip"),
    "test_seed000_001.py": ("test_fmu_reproduces_native_with_the_noise_source",
                            "test_noise_is_reproducible_through_the_scenario_runner"),
    "test_seed003.py": ("test_fmu_reproduces_native_on_trajectory_v",
                        "test_rule_base_round_trips_through_the_fmu_string_parameter_and_text_output",
                        "test_the_learned_rule_base_is_the_fmu_state"),
    "test_seed004_afc.py": ("test_fmu_reproduces_native_with_the_compensator",
                            "test_adapted_theta_is_the_fmu_state"),
    "test_pid.py": ("test_state_round_trip",),
    "test_self_learning.py": ("test_rule_base_round_trip_through_parameter_and_text_output",
                              "test_get_state_set_state_continues_identically"),
    "test_self_tuning_backstepping.py": ("test_adapted_parameters_and_integrators_are_the_state",),
    "test_adaptive_fuzzy.py": ("test_state_is_theta_and_evaluate_does_not_change_it",),
}


@pytest.hookimpl(tryfirst=True)  # before -m / -k deselect, so -m consistency works
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    found: dict[tuple[str, str], bool] = {}
    collected_files = {item.path.name for item in items}
    for item in items:
        names = CONSISTENCY.get(item.path.name, ())
        function = item.originalname if isinstance(item, pytest.Function) else item.name
        if function in names:
            item.add_marker(pytest.mark.consistency)
            found[(item.path.name, function)] = True
    # only files that were collected whole can be checked (``pytest tests/test_x.py`` collects
    # one; ``pytest tests/test_x.py::test_y`` only part of it)
    partial = {Path(arg.split("::", 1)[0]).name for arg in config.args if "::" in arg}
    missing = [f"{file}::{name}" for file, names in CONSISTENCY.items()
               if file in collected_files and file not in partial
               for name in names if (file, name) not in found]
    if missing:
        raise pytest.UsageError(f"tests/conftest.py CONSISTENCY names tests that do not exist: {', '.join(missing)}")


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """A directory with freshly built FMUs of every catalogue model."""
    from cosim.fmu.build import build_fmus

    directory = tmp_path_factory.mktemp("fmus")
    build_fmus(directory=directory)
    return directory


@pytest.fixture
def package_copy(tmp_path):
    """A copy of the installed robocosim packages (no ``fmus/`` beside them, as after a
    non-editable install) in ``tmp_path / "site"``: put it first on a subprocess's
    PYTHONPATH to run, or edit, robocosim without touching the real sources."""
    import cosim

    installed = Path(cosim.__file__).resolve().parents[1]
    root = tmp_path / "site"
    for package in ("plant_models", "controller_models", "cosim", "robocosim"):
        shutil.copytree(installed / package, root / package, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return root
