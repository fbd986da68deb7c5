"""cosim.core.ecos: the one place that loads ecos, with the TBB that PyPI's ``tbb`` wheel installs."""
from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.core import ecos

ROOT = Path(__file__).resolve().parents[2]


def test_ecos_loads_with_the_tbb_of_this_environment_in_a_fresh_interpreter():
    """The pip path: in a new interpreter, loading ecos maps the ``libtbb.so.12`` that lies under
    ``sys.prefix`` (the wheel's), not a system one, so this holds on a machine with a system
    TBB too. Skips only where the environment has no TBB wheel (a user's install without
    ``[test]``/``[ecos]``)."""
    if ecos.environment_tbb() is None:
        pytest.skip(f"no {ecos.TBB} under {sys.prefix}: the tbb wheel is not installed here")
    probe = ("import sys\nfrom cosim.core import ecos\necospy = ecos.binding()\n"
             "maps = [line.split()[-1] for line in open('/proc/self/maps') if 'libtbb.so' in line]\n"
             "print(sys.prefix); print(sorted(set(maps))); print(ecospy.__name__)")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    prefix, maps, name = done.stdout.strip().splitlines()
    loaded = ast.literal_eval(maps)
    assert name == "ecospy"
    assert loaded and all(Path(p).resolve().is_relative_to(Path(prefix).resolve()) for p in loaded), loaded


def test_a_missing_tbb_is_one_line_that_says_what_to_install(tmp_path):
    """Where neither the environment nor the system has TBB, loading ecos fails with one line
    naming the library and the install commands (simulated: an interpreter whose prefix has no
    TBB and whose loader cannot find one)."""
    probe = ("import sys, ctypes\n"
             "sys.prefix = sys.argv[1]\n"
             "real = ctypes.CDLL\n"
             "class Refusing(real):\n"
             "    def __init__(self, name, *a, **k):\n"
             "        if 'tbb' in str(name): raise OSError(f'{name}: cannot open shared object file')\n"
             "        super().__init__(name, *a, **k)\n"
             "ctypes.CDLL = Refusing\n"
             "from cosim.core import ecos\n"
             "try:\n    ecos.binding()\nexcept ecos.EcosUnavailable as error:\n    print(error)\n"
             "else:\n    print('loaded')\n")
    done = subprocess.run([sys.executable, "-c", probe, str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    message = done.stdout.strip()
    assert "\n" not in message and message.startswith("ecos needs libtbb.so.12")
    assert "pip install tbb" in message and "apt-get install libtbb12" in message


def test_the_command_line_gets_the_environment_lib_folder_on_its_library_path():
    if ecos.unavailable():
        pytest.skip(ecos.unavailable())
    command, environment = ecos.cli_command(Path("x.ssp"), 1e-3, 10)
    assert Path(command[0]).name == "ecos" and command[1] == "simulate"
    assert command[command.index("--stopTime") + 1] == repr(10 * 1e-3)
    if ecos.environment_tbb() is not None:
        assert environment["LD_LIBRARY_PATH"].split(":")[0] == str(ecos.environment_tbb().parent)
    assert environment["LD_PRELOAD"] == str(ecos.libpython())
    done = subprocess.run([command[0], "--version"], capture_output=True, text=True, env=environment, timeout=60)
    assert done.returncode == 0, done.stderr


def test_nothing_else_imports_ecospy_or_starts_the_ecos_executable():
    """One place loads ecos: every other file of the checkout goes through cosim.core.ecos."""
    own = ROOT / "cosim" / "core" / "ecos.py"
    offenders = []
    pattern = re.compile(r"^\s*(import ecospy|from ecospy\b)|binaries[\"' /]+ecos", re.M)
    for folder in ("cosim", "robocosim", "tests", "benchmarks", "tools", "examples"):
        for path in (ROOT / folder).rglob("*.py"):
            if path.resolve() != own.resolve() and path.resolve() != Path(__file__).resolve() and pattern.search(path.read_text()):
                offenders.append(str(path.relative_to(ROOT)))
    assert offenders == []
