"""ecos, the C++ co-simulation engine, loaded in one place: its Python binding and its command line.

ecos is one of the independent engines our SSPs and FMUs are checked against (docs/ssp.md).
Its library links Intel TBB (``libtbb.so.12``), which Debian ships as ``libtbb12`` but PyPI
serves too: the ``tbb`` wheel (in the ``[test]`` and ``[ecos]`` extras) installs it into the
environment's ``lib/``, a folder the dynamic loader does not search. So:

* :func:`binding` loads the environment's TBB first (``RTLD_GLOBAL``, so that ecospy's library
  finds the symbols already loaded), falls back on a system TBB, and only then imports
  ``ecospy``; when neither TBB loads it raises :class:`EcosUnavailable` with one line that says
  what to install.
* :func:`cli_command` gives the ``ecos`` command line and the environment to start it with: the
  environment's ``lib/`` on ``LD_LIBRARY_PATH`` (the TBB again, for a separate process), and, for
  Python FMUs, libpython preloaded and this interpreter's ``sys.path`` as ``PYTHONPATH``.

Nothing else imports ``ecospy`` or starts the ecos executable (tests and benchmarks included);
``tests/core/test_ecos.py`` checks that.
"""
from __future__ import annotations

import ctypes
import functools
import os
import shutil
import stat
import sys
import sysconfig
from pathlib import Path
from types import ModuleType

__all__ = ["EcosUnavailable", "binding", "unavailable", "environment_tbb", "executable", "cli_environment",
           "cli_command", "libpython"]

TBB = "libtbb.so.12"
INSTALL_HINT = "pip install tbb (or robocosim[ecos]), or apt-get install libtbb12"


class EcosUnavailable(RuntimeError):
    """ecos cannot be loaded here (ecospy missing, or no TBB library for it)."""


def environment_tbb() -> Path | None:
    """The TBB library that PyPI's ``tbb`` wheel put into this environment, if it is there."""
    candidate = Path(sys.prefix) / "lib" / TBB
    return candidate if candidate.is_file() else None


@functools.lru_cache(maxsize=None)
def _load_tbb() -> str:
    """Load a TBB for ecospy, the environment's before the system's; the path or name loaded."""
    if not sys.platform.startswith("linux"):
        return ""  # ecospy's wheels for other systems carry or find their own
    own = environment_tbb()
    errors = []
    for candidate in ([str(own)] if own else []) + [TBB]:
        try:
            ctypes.CDLL(candidate, mode=ctypes.RTLD_GLOBAL)
        except OSError as error:
            errors.append(str(error))
        else:
            return candidate
    raise EcosUnavailable(f"ecos needs {TBB}, found neither in {Path(sys.prefix) / 'lib'} nor on the system: {INSTALL_HINT}")


@functools.lru_cache(maxsize=None)
def binding() -> ModuleType:
    """The ``ecospy`` module, with its TBB loaded first.

    Raises
    ------
    EcosUnavailable
        ecospy is not installed, or no TBB library loads for it.
    """
    _load_tbb()
    try:
        import ecospy
    except ImportError as error:
        raise EcosUnavailable(f"ecospy is not installed ({error}): pip install robocosim[ecos]") from None
    except OSError as error:
        raise EcosUnavailable(f"ecospy's library does not load: {error}; {INSTALL_HINT}") from None
    return ecospy


def unavailable() -> str | None:
    """None if ecos can run here, else the one-line reason why not."""
    try:
        binding()
    except EcosUnavailable as error:
        return str(error)
    return None


def libpython() -> Path:
    """This interpreter's shared libpython (what a C++ host preloads to run Python FMUs)."""
    return Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")


def executable(directory: Path | None = None) -> Path:
    """The ``ecos`` command-line tool: on ``PATH``, else the one ecospy ships.

    The wheel installs its executable without the executable bit; where the file is not ours to
    change, a copy in ``directory`` is made executable instead.
    """
    found = shutil.which("ecos")
    if found:
        return Path(found)
    shipped = Path(binding().__file__).parent / "binaries" / "ecos"
    if not shipped.is_file():
        raise EcosUnavailable(f"ecospy ships no ecos executable for this platform ({shipped})")
    target = shipped
    if not os.access(shipped, os.X_OK):
        try:
            shipped.chmod(shipped.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
        except OSError:
            if directory is None:
                raise EcosUnavailable(f"{shipped} is not executable and no folder was given for a copy") from None
            target = Path(directory) / "ecos"
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(shipped, target)
            target.chmod(target.stat().st_mode | stat.S_IXUSR)
    return target


def cli_environment(base: dict[str, str] | None = None, python_fmus: bool = True) -> dict[str, str]:
    """The environment to start the ecos command line with (``base``: ``os.environ`` by default).

    The environment's ``lib/`` goes first on ``LD_LIBRARY_PATH`` (where the ``tbb`` wheel put
    TBB); for Python FMUs, libpython is preloaded and this interpreter's ``sys.path`` becomes
    ``PYTHONPATH``, so that the FMUs find numpy and the model packages.
    """
    environment = dict(os.environ if base is None else base)
    own = environment_tbb()
    if own is not None:
        environment["LD_LIBRARY_PATH"] = os.pathsep.join(
            p for p in (str(own.parent), environment.get("LD_LIBRARY_PATH", "")) if p)
    if python_fmus:
        environment["LD_PRELOAD"] = str(libpython())
        environment["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    return environment


def cli_command(ssp: Path, step: float, steps: int, parameter_set: str = "robocosim",
                directory: Path | None = None, python_fmus: bool = True) -> tuple[list[str], dict[str, str]]:
    """The ``ecos simulate`` command line and environment that run ``ssp`` for ``steps`` steps."""
    command = [str(executable(directory)), "simulate", "--path", str(ssp), "--stepSize", repr(step),
               "--stopTime", repr(steps * step), "--parameterSet", parameter_set, "--noParallel"]
    return command, cli_environment(python_fmus=python_fmus)
