"""The package layout's contract (pyproject.toml, ``[tool.importlinter]``; docs/architecture.md,
"Layers"): ``lint-imports`` keeps it, a wrong-way import breaks it, nothing gets around it."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cosim", "plant_models", "controller_models", "robocosim")
LINT = [sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"]


def _lint(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run(LINT, cwd=root, env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(root)},
                          capture_output=True, text=True, timeout=300)


def _copy(tmp_path: Path) -> Path:
    for package in PACKAGES:
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copy2(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def test_the_layer_contracts_are_kept():
    run = _lint(ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    assert f"Contracts: {len(contracts)} kept, 0 broken." in run.stdout
    # nothing is exempted: no ignore_imports, no unmatched-import allowances
    assert all(set(c) <= {"name", "type", "layers", "ancestors", "source_modules", "forbidden_modules"}
               for c in contracts), contracts


def test_a_wrong_way_import_breaks_the_contract(tmp_path):
    """The engine importing the study layer (the circle issue 23 removed: the engine building
    FMUs through the runner) and the adapter importing the engine both fail lint-imports."""
    copy = _copy(tmp_path)
    master = copy / "cosim" / "engine" / "master.py"
    master.write_text(master.read_text() + "\nfrom cosim.study import runner  # noqa: E402\n")
    slave = copy / "cosim" / "adapter" / "fmi2.py"
    slave.write_text(slave.read_text() + "\nimport cosim.engine.master  # noqa: E402\n")
    run = _lint(copy)
    assert run.returncode != 0
    assert "cosim's layers import only downward BROKEN" in run.stdout
    assert "what runs inside an FMU imports only the adapter itself and the models BROKEN" in run.stdout
    assert "cosim.engine.master -> cosim.study.runner" in run.stdout


def test_no_import_is_spelled_as_a_string_to_get_around_the_contract():
    """importlib.import_module / __import__ hide an import from lint-imports; the one use is
    the catalogue's discovery of model modules inside plant_models and controller_models."""
    found = []
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            for number, line in enumerate(path.read_text().splitlines(), 1):
                if re.search(r"\bimport_module\(|__import__\(", line):
                    found.append(f"{path.relative_to(ROOT)}:{number}")
    assert found == ["cosim/core/catalog.py:26"], found
    line = (ROOT / "cosim/core/catalog.py").read_text().splitlines()[25]
    assert "importlib.import_module(info.name)" in line  # info: pkgutil.walk_packages over the model packages
