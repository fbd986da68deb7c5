"""Shared by the benchmarks that compare code versions: another revision's tree, unpacked.

Kept free of robocosim imports: the benchmarks' child processes import one tree or the
other, and this module must not pull in either.
"""
from __future__ import annotations

import subprocess
import tarfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def unpack_revision(rev: str, target: Path, repo: Path = ROOT) -> Path:
    """The tree of git revision ``rev`` of ``repo`` (``git archive``), unpacked into
    ``target/code``; returns that folder."""
    target.mkdir(parents=True, exist_ok=True)
    archive = target / "code.tar"
    with archive.open("wb") as out:
        subprocess.run(["git", "-C", str(repo), "archive", rev], stdout=out, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(target / "code", filter="data")
    archive.unlink()
    return target / "code"


#: Where each name the version-comparing benchmarks use lives, newest layout first (issue 23
#: moved the flat modules into layer packages); a "before" tree of an older revision has the
#: flat one. (import_module here, not in cosim: the layer contract covers the package only.)
LOCATIONS: dict[str, tuple[str, ...]] = {
    "system_from_dict": ("cosim.io.system_file", "cosim.system"),
    "load_scenario": ("cosim.study.scenario", "cosim.scenario"),
    "get_model": ("cosim.core.catalog", "cosim.catalog"),
    "simulate": ("cosim.study.runner", "cosim.master"),
    "FmuCache": ("cosim.engine.components", "cosim.components"),
    "Fmi2CoSimulationComponent": ("cosim.engine.fmi2", "cosim.components:FmuComponent"),
    "ComponentSpec": ("cosim.engine.system", "cosim.system"),
    "component_variables": ("cosim.engine.system", "cosim.system"),
    "ensure_fmus": ("cosim.fmu.build", "cosim.export"),
}


def cosim_name(name: str):
    """``name`` from whichever tree this process imports (the new layout or an old flat one)."""
    import importlib
    import importlib.util

    import cosim

    tree = str(Path(cosim.__file__).resolve().parent)
    for location in LOCATIONS[name]:
        module, _, attribute = location.partition(":")
        try:
            spec = importlib.util.find_spec(module)
        except ModuleNotFoundError:
            continue
        # an editable install's finder resolves a module the tree lacks from the installed
        # checkout: such a module is not this tree's
        if spec is None or spec.origin is None or not str(Path(spec.origin).resolve()).startswith(tree):
            continue
        return getattr(importlib.import_module(module), attribute or name)
    raise ImportError(f"{name}: in none of {', '.join(LOCATIONS[name])} under {tree}")
