"""Standalone FMUs: the catalogue models as C FMUs generated from their own Python code.

:mod:`~cosim.fmu.standalone.codegen` traces a model to CasADi SX and writes its C;
:mod:`~cosim.fmu.standalone.build` compiles it with Zig for every FMI platform and packages
it with its sources. The generic C (FMI shell, parameters, integrators) is in ``runtime/``.
"""
from cosim.fmu.standalone.build import (
    DEFAULT_PLATFORMS,
    PLATFORMS,
    STANDALONE_MODELS,
    build_standalone_fmu,
    build_standalone_fmus,
    ensure_standalone_fmus,
    standalone_fmu_path,
    standalone_fmu_state,
    standalone_identifier,
    standalone_state,
)

__all__ = [
    "DEFAULT_PLATFORMS",
    "PLATFORMS",
    "STANDALONE_MODELS",
    "build_standalone_fmu",
    "build_standalone_fmus",
    "ensure_standalone_fmus",
    "standalone_fmu_path",
    "standalone_fmu_state",
    "standalone_identifier",
    "standalone_state",
]
