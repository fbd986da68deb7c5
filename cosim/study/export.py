"""A scenario's case as an SSP 1.0 archive (``robocosim export-ssp``): the study-level export.

The case's system, its catalogue models' FMUs (built where missing) and where it came from
(scenario, case, assignments) go to :func:`cosim.io.ssp.write_ssp`; tracking, the paper's
figures and claims stay robocosim's own.
"""
from __future__ import annotations

import os
from pathlib import Path

from cosim.core.errors import ConfigurationError
from cosim.io.ssp import write_ssp
from cosim.study.runner import fmus_of
from cosim.study.scenario import load_scenario

__all__ = ["export_scenario_ssp"]


def export_scenario_ssp(scenario: str | os.PathLike, case: str | None = None, assignments: list[str] | None = None,
                        out: str | os.PathLike | None = None, fmi_version: int = 2, *, fmu_dir: Path | None = None,
                        stop_time: float | None = None, step: float | None = None,
                        parameter_files: bool = False, standalone: bool = False) -> Path:
    """Export one case of a scenario as an SSP 1.0 archive (``robocosim export-ssp``).

    Parameters
    ----------
    scenario : str or path
        A shipped scenario name or a scenario file.
    case : str, optional
        The case to export; may be omitted when the scenario has one case.
    assignments : list of str, optional
        ``"inst.param=value"`` overrides, as for ``robocosim run --set``.
    out : path
        The ``.ssp`` file to write.
    fmi_version : {2}
        FMI version of the FMUs to ship (FMI 3.0 FMUs are not built yet).
    fmu_dir : path, optional
        Where catalogue FMUs are (built when missing or stale).
    stop_time, step : float, optional
        Override the experiment's stop time and communication step.
    parameter_files : bool
        Parameter bindings as ``.ssv`` files instead of inline.
    standalone : bool
        Ship the catalogue models' standalone C FMUs (:mod:`cosim.fmu.standalone`) instead of
        their Python FMUs; built where missing or stale, with every FMI 2.0 platform's binary.

    Returns
    -------
    Path
        ``out``.
    """
    if out is None:
        raise ConfigurationError("export-ssp needs the .ssp file to write (-o FILE.ssp)")
    loaded = load_scenario(scenario, assignments=assignments, stop_time=stop_time, step=step,
                           cases=[case] if case else None)
    if case is None:
        if len(loaded.cases) != 1:
            raise ConfigurationError(
                f"scenario {loaded.name} has {len(loaded.cases)} cases; choose one with --case: {', '.join(loaded.cases)}")
        case = next(iter(loaded.cases))
    if loaded.cases[case].carry_from is not None:
        raise ConfigurationError(
            f"scenario {loaded.name}, case {case} takes parameters from the run of case "
            f"{loaded.cases[case].carry_from}; such a chain of runs cannot be one SSP")
    if fmi_version != 2:
        raise ConfigurationError(f"--fmi {fmi_version}: only FMI 2.0 FMUs can be exported so far")
    system = loaded.cases[case].system
    fmu_paths = fmus_of(system, fmu_dir, standalone=standalone, every_platform=True)
    origin = {"scenario": loaded.name, "case": case, "title": loaded.cases[case].title,
              "assignments": list(assignments or [])}
    return write_ssp(system, fmu_paths, out, extra_annotation=origin, parameter_files=parameter_files,
                     name=f"{loaded.name}_{case}")
