"""robocosim: the seed papers' robots and controllers as FMUs, co-simulated with fmpy.

The public API for scripts::

    import robocosim
    results = robocosim.run("seed004_scara")          # a ResultSet (case -> Result)
    results["sim2"].metrics                            # pandas DataFrame, one row per joint
    same = robocosim.load_result("results/seed004_scara")
    robocosim.build_fmus(directory="fmus")             # FMUs for other tools
    robocosim.export_ssp("seed004_scara", "sim1", out="sim1.ssp")   # a whole system for other engines
    robocosim.reproduce(workers=2)                     # every paper scenario, results/report.html
    robocosim.report(["results"], "report.html")       # the report of results already on disk
    table = robocosim.sweep("seed004_scara", grid={"plant.fv": [0, 0.2, 0.4]})   # one DataFrame row per run
    found = robocosim.calibrate("seed001_continuum", "noise_level", out="cal")     # fit unknowns, test held-out cases
"""
from cosim.core.errors import ConfigurationError, RobocosimError, ScenarioError, SimulationError
from cosim.fmu.build import build_fmus, default_fmu_dir
from cosim.io.results import Result, ResultSet, load_result
from cosim.io.ssp import read_ssp
from cosim.presentation.report import build_report, reproduce_with_report
from cosim.study.calibration import calibrate, load_calibration
from cosim.study.export import export_scenario_ssp
from cosim.study.reproduce import Reproduction
from cosim.study.runner import run_scenario
from cosim.study.scenario import load_scenario, scenario_names
from cosim.study.sweep import load_sweep, sweep

run = run_scenario
export_ssp = export_scenario_ssp
report = build_report
reproduce = reproduce_with_report

__all__ = [
    "ConfigurationError",
    "Reproduction",
    "Result",
    "ResultSet",
    "RobocosimError",
    "ScenarioError",
    "SimulationError",
    "build_fmus",
    "calibrate",
    "default_fmu_dir",
    "export_ssp",
    "load_calibration",
    "load_result",
    "load_scenario",
    "load_sweep",
    "read_ssp",
    "report",
    "reproduce",
    "run",
    "run_scenario",
    "scenario_names",
    "sweep",
]
