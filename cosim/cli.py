"""``robocosim``: build FMUs, list what there is, run the papers' experiments.

A thin layer over the library (FMPy's manner): every command calls library functions
that return data, and only this module prints. Errors are one line on stderr (one per
problem) with a non-zero exit -- 2 for bad input, 1 for a run that stopped early, 130 and
143 for a run interrupted by SIGINT and SIGTERM -- never a traceback.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from cosim.core.errors import RobocosimError, RunInterrupted, SimulationError
from plant_models.base import ParameterError

DEFAULT_SCENARIO = "seed004_scara"


def _build(args: argparse.Namespace) -> int:
    from fmpy.validation import validate_fmu

    from cosim.core.catalog import get_model, models
    from cosim.core.errors import ConfigurationError
    from cosim.fmu.build import build_fmus, default_fmu_dir
    from cosim.study.runner import check_fmu_dir

    directory = Path(args.out) if args.out else default_fmu_dir()
    if args.standalone:
        from cosim.fmu.standalone import DEFAULT_PLATFORMS, STANDALONE_MODELS, build_standalone_fmus

        names = args.models or list(models())
    else:
        names = args.models or list(models())
        if args.platform:
            raise ConfigurationError("--platform chooses the binaries of standalone FMUs: add --standalone")
    for name in names:
        get_model(name)  # unknown model: one line, before building anything
    check_fmu_dir(directory)
    problems = 0
    if args.standalone:
        from cosim.core.errors import BuildError

        if len(names) == 1:  # one model asked for: its error is the command's one line
            paths = build_standalone_fmus(names, directory, fmi_version=args.fmi,
                                          platforms=args.platform or DEFAULT_PLATFORMS)
        else:  # several: build what generates, one line on stderr for each model that does not
            paths = []
            for name in names:
                try:
                    paths += build_standalone_fmus([name], directory, fmi_version=args.fmi,
                                                   platforms=args.platform or DEFAULT_PLATFORMS)
                except BuildError as error:
                    problems += 1
                    print(f"robocosim: {error}".splitlines()[0], file=sys.stderr)
            if problems:
                print(f"robocosim: {problems} of {len(names)} model(s) not generated as standalone FMUs "
                      f"(those that generate: {', '.join(n for n in STANDALONE_MODELS if n in names)})",
                      file=sys.stderr)
    else:
        paths = build_fmus(names, directory, force=True, progress=not args.quiet, fmi_version=args.fmi)
    for path in paths:
        issues = validate_fmu(str(path))
        problems += len(issues)
        status = "ok" if not issues else f"{len(issues)} validation problem(s): {issues[0]}"
        print(f"{path}  {status}")
    print(f"built {len(paths)} FMU(s) in {directory}")
    return 1 if problems else 0


def _list(args: argparse.Namespace) -> int:
    from cosim.core.catalog import models
    from cosim.fmu.build import default_fmu_dir, fmu_path, fmu_state
    from cosim.study.scenario import load_scenario, scenario_names

    show_all = not (args.scenarios or args.models)
    if args.scenarios or show_all:
        names = scenario_names()
        width = max(map(len, names), default=0)
        print("scenarios (robocosim run NAME; robocosim info NAME for its cases):")
        for name in names:
            scenario = load_scenario(name)
            print(f"  {name:<{width}}  {len(scenario.cases):>2} case{'s' if len(scenario.cases) > 1 else ' '}  "
                  f"{scenario.title}")
    if args.models or show_all:
        directory = Path(args.fmu_dir) if args.fmu_dir else default_fmu_dir()
        catalogue = models()
        width = max(map(len, catalogue), default=0)
        from cosim.fmu.standalone import standalone_state

        print(f"models (FMU robocosim_<name>.fmu in {directory}, then its standalone C FMU robocosim_<name>_c.fmu, "
              "n/a: not generated yet; robocosim info NAME for its variables):")
        for name, cls in catalogue.items():
            state = fmu_state(fmu_path(name, directory)).replace("missing", "-")
            c_state = standalone_state(name, directory).replace("missing", "-")
            print(f"  {name:<{width}}  {cls.kind:<11} {state:<8} c:{c_state:<8}  {cls.description}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from cosim.core.catalog import models
    from cosim.study.scenario import load_scenario

    if args.name in models():
        from cosim.engine.fmu_info import model_interfaces
        from cosim.fmu.build import model_identifier

        cls = models()[args.name]
        print(f"{cls.name} ({cls.kind}): {cls.description}")
        names = {"cs": "co-simulation", "me": "model exchange"}
        for version, interfaces in model_interfaces(cls).items():
            identifier = model_identifier(cls, 3 if version == "FMI 3.0" else 2)
            print(f"{version}: {identifier}.fmu, {' and '.join(names[i] for i in interfaces)}")
        from cosim.fmu.build import default_fmu_dir
        from cosim.fmu.standalone import STANDALONE_MODELS, standalone_identifier, standalone_state

        if args.name in STANDALONE_MODELS:
            state = standalone_state(args.name, default_fmu_dir())
            print(f"standalone C: {standalone_identifier(cls)}.fmu, FMI 2.0 co-simulation ({state} in "
                  f"{default_fmu_dir()}; robocosim build --standalone {args.name})")
        else:
            print("standalone C: not generated yet (robocosim build --standalone says why)")
        for title, ports in (("inputs", cls.inputs), ("outputs", cls.outputs)):
            print(f"{title}:")
            for port in ports:
                units = port.unit if isinstance(port.unit, str) else ", ".join(port.unit)
                print(f"  {port.name}[1..{port.size}]  [{units}]  {port.description}")
        print("parameters:")
        for param in cls.parameters:
            default = param.default if not param.shape else list(param.scalar_defaults())
            units = param.unit if isinstance(param.unit, str) else ", ".join(param.unit)
            print(f"  {param.name:<12} = {default!s:<28} [{units}]  {param.description}")
        return 0
    scenario = load_scenario(args.name)
    print(f"{scenario.name}: {scenario.title}")
    if scenario.source:
        print(f"source: {scenario.source}")
    if scenario.description:
        print(scenario.description.strip())
    print("components:")
    any_case = next(iter(scenario.cases.values()))
    for instance, spec in any_case.system.components.items():
        print(f"  {instance:<10} {spec.label}")
    print("cases:")
    for case in scenario.cases.values():
        print(f"  {case.name:<14} {case.title}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from cosim.io.storage import check_target
    from cosim.presentation.terminal import format_result_set, plot_result_set
    from cosim.study.runner import run_scenario
    from cosim.study.scenario import load_scenario, scenario_path

    name = scenario_path(args.scenario).stem
    out = Path(args.out) if args.out else Path("results") / name
    check_target(out)  # before loading: a bad --out costs nothing
    scenario = load_scenario(args.scenario, assignments=args.set, stop_time=args.stop_time, step=args.step,
                             algorithm=args.algorithm, cases=args.case, interface=args.interface,
                             solver=args.solver, rtol=args.rtol, atol=args.atol, max_step=args.max_step)
    progress = not args.quiet

    def announce(case_name: str, case: object) -> None:
        if progress:
            print(f"running {scenario.name} / {case_name} ...", file=sys.stderr, flush=True)

    try:
        results = run_scenario(scenario, cases=args.case or None, backend=args.backend,
                               fmu_dir=Path(args.fmu_dir) if args.fmu_dir else None, out=out,
                               progress=progress, on_case=announce, fmi_version=args.fmi)
    except SimulationError as error:
        if error.result is not None and len(error.result):
            print(format_result_set(error.result))
            _warn(error.result)
        raise
    print(format_result_set(results))
    _warn(results)
    if args.plot:
        path = plot_result_set(results, out / "tracking.png")
        print(f"\nplot: {path}")
    print(f"\nresults: {out}  (robocosim.load_result({str(out)!r}))")
    return 0


def _warn(results: object) -> None:
    warnings = dict.fromkeys(w for r in results.results.values() for w in r.metadata.get("warnings", []))
    for warning in warnings:
        print(f"robocosim: warning: {warning}", file=sys.stderr)
    for case, result in results.results.items():  # the events of model-exchange components
        for name, counts in (result.metadata.get("events") or {}).items():
            if any(counts.values()):
                told = ", ".join(f"{n} {kind}" for kind, n in counts.items() if n)
                print(f"events: {case}: {name}: {told}")


def _sweep(args: argparse.Namespace) -> int:
    import shlex

    from cosim.io.results import STATUSES
    from cosim.io.storage import check_target
    from cosim.study.scenario import scenario_path
    from cosim.study.sweep import signal_values, sweep

    name = scenario_path(args.scenario).stem
    out = Path(args.out) if args.out else Path("results") / f"{name}.{args.name or 'sweep'}"
    check_target(out)  # before loading: a bad --out costs nothing
    command = shlex.join(["robocosim", *args.argv]) if args.argv is not None else ""
    frame = sweep(args.scenario, args.name, cases=args.case, grid=args.grid, random=args.random,
                  samples=args.samples, seed=args.seed, assignments=args.set, stop_time=args.stop_time,
                  step=args.step, backend=args.backend, fmu_dir=args.fmu_dir, workers=args.workers,
                  scheduler=args.scheduler, out=out, keep_timeseries=args.keep_timeseries, resume=args.resume,
                  plot=args.plot, progress=not args.quiet, command=command)
    info = frame.attrs["sweep"]
    counts = {s: int((frame["status"] == s).sum()) for s in STATUSES}
    seed = f", seed {info['seed']}" if info.get("seed") is not None else ""
    print(f"{info['scenario']} / {info['name']}: {len(frame)} runs, {counts['completed']} completed, "
          f"{counts['failed']} failed{seed}")
    metric, signal = info["metric"], info["signal"]
    done = frame[frame["status"] == "completed"]
    if len(done) and info["labels"]:
        values = signal_values(done, metric, signal, info["labels"])
        print(f"{metric} ({signal} over signals):" if signal in ("max", "mean") else f"{metric} ({signal}):")
        for case, group in values.groupby(done["case"], sort=False):
            print(f"  {case:<16} median {group.median():.4g}   min {group.min():.4g}   max {group.max():.4g}"
                  f"   ({len(group)} runs)")
    failed = frame[frame["status"] == "failed"]
    for _, row in failed.head(10).iterrows():
        values = " ".join(f"{t}={row[t]}" for t in info["targets"])
        print(f"  failed: {row['case']} {values}: {row['error']}", file=sys.stderr)
    if len(failed) > 10:
        print(f"  ... and {len(failed) - 10} more failed runs (status column of the table)", file=sys.stderr)
    if args.plot:
        print(f"plot: {out / 'sweep.png'}")
    print(f"table: {out / 'sweep.parquet'}  (robocosim.load_sweep({str(out)!r}))")
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    import shlex

    from cosim.study.calibration import calibrate
    from cosim.study.calibration.journal import check_directory
    from cosim.study.scenario import scenario_path

    name = scenario_path(args.scenario).stem
    out = Path(args.out) if args.out else Path("results") / f"{name}.calibration.{args.name or 'calibration'}"
    check_directory(out, args.resume)  # before loading: a bad --out costs nothing
    command = shlex.join(["robocosim", *args.argv]) if args.argv is not None else ""
    found = calibrate(args.scenario, args.name, parameters=args.param or None, fit=args.fit or None,
                      validate=args.validate or None, method=args.method, budget=args.budget, seed=args.seed,
                      workers=args.workers, scheduler=args.scheduler, out=out, resume=args.resume, plot=args.plot,
                      progress=not args.quiet, backend=args.backend, fmu_dir=args.fmu_dir, assignments=args.set,
                      stop_time=args.stop_time, ci=args.ci, command=command)
    info = found.summary
    print(f"{info['scenario']} / {info['name']}: {info['evaluations']} evaluations ({info['method']}, "
          f"budget {info['budget']}, seed {info['seed']}), {info['wall_time_s']:.1f} s")
    for target, value in found.values.items():
        print(f"  {target} = {value:.6g}  (fitted)")
    print(f"loss of the fitted figures: {found.loss_before:.4g} -> {found.loss:.4g}")
    held = info["held_out_loss"]
    if held["before"] is not None:
        print(f"loss of the held-out figures: {held['before']:.4g} -> {held['after']:.4g} ({info['held_out_change']})")
    figures = found.figures
    if len(figures):
        width = max(len(t) for t in figures["term"])
        print(f"  {'figure':<{width}}  {'paper':>9}  {'before':>10}  {'after':>10}")
        for _, row in figures.iterrows():
            tag = "" if row["role"] == "fitted" else f"  [held out, {row['scenario']}]"
            print(f"  {row['term']:<{width}}  {row['paper']:>9}  {row['ours_before']:>10.4g}  "
                  f"{row['ours_after']:>10.4g}{tag}")
    if args.plot:
        print(f"plots: {out / 'loss.png'}" + (f", {out / 'landscape.png'}" if (out / "landscape.png").exists() else ""))
    print(f"files: {out / 'calibration.json'}, {out / 'evaluations.parquet'}, {out / 'figures.csv'}")
    return 0


def _export_ssp(args: argparse.Namespace) -> int:
    from cosim.study.export import export_scenario_ssp

    path = export_scenario_ssp(args.scenario, args.case, args.set, Path(args.out), args.fmi,
                               fmu_dir=Path(args.fmu_dir) if args.fmu_dir else None, stop_time=args.stop_time,
                               step=args.step, parameter_files=args.ssv, standalone=args.standalone)
    print(f"{path}  (run it here with: robocosim run {path}; docs/ssp.md for libcosim, ecos, fmpy)")
    return 0


def _show(args: argparse.Namespace) -> int:
    from cosim.io.results import ResultSet, load_result
    from cosim.presentation.terminal import format_result_set, plot_result_set

    results = load_result(args.path)
    if not isinstance(results, ResultSet):
        print(results.metrics.to_string())
        return 0
    print(format_result_set(results))
    if args.plot:
        print(f"plot: {plot_result_set(results, Path(args.path) / 'tracking.png')}")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from cosim.presentation.report import reproduce_with_report as reproduce

    progress = not args.quiet

    def saved(results: object, directory: Path) -> None:
        if progress:
            print(f"saved {results.scenario} ({results.status}): {directory}", file=sys.stderr, flush=True)

    done = reproduce(args.scenarios or None, out=Path(args.out), workers=args.workers, stop_time=args.stop_time,
                     backend=args.backend, fmu_dir=Path(args.fmu_dir) if args.fmu_dir else None,
                     progress=progress, on_scenario=saved)
    cases = sum(len(r) for r in done.results.values())
    print(f"{len(done.results)} scenario(s), {cases} case(s) in {done.wall_time:.1f} s on {done.workers} "
          f"worker(s); results in {done.out}")
    if done.report is not None:
        print(f"report: {done.report}")
    failed = [o for o in done.outcomes if o.status != "completed"]
    for outcome in failed:
        print(f"robocosim: error: {outcome.key}: {outcome.error}", file=sys.stderr)
    return 1 if failed else 0


def _report(args: argparse.Namespace) -> int:
    from cosim.presentation.report import build_report

    path = build_report(args.paths, Path(args.output))
    print(f"report: {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="robocosim",
        description="Robot plants and controllers of published papers as FMUs, co-simulated with fmpy.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("build", help="build the FMUs of the catalogue models")
    p.add_argument("models", nargs="*", help="model names (default: all)")
    p.add_argument("--out", help="directory for the FMUs (default: fmus/ of the checkout, or the user cache)")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="FMI version: 2 (co-simulation, robocosim_<model>.fmu) or 3 (co-simulation, and model "
                        "exchange for plants, robocosim_<model>_fmi3.fmu)")
    p.add_argument("--standalone", action="store_true",
                   help="build standalone C FMUs (robocosim_<model>_c.fmu: no Python needed to run them; "
                        "needs robocosim[standalone])")
    p.add_argument("--platform", action="append", metavar="NAME",
                   help="with --standalone: a platform to compile for (repeatable; default: linux64, win64, "
                        "darwin64)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_build)

    p = sub.add_parser("list", help="list scenarios and models (one line each)")
    p.add_argument("--scenarios", action="store_true", help="only scenarios")
    p.add_argument("--models", action="store_true", help="only models and their FMUs")
    p.add_argument("--fmu-dir", help="FMU directory to report on")
    p.set_defaults(func=_list)

    p = sub.add_parser("info", help="describe a model (ports, parameters) or a scenario")
    p.add_argument("name")
    p.set_defaults(func=_info)

    p = sub.add_parser("run", help="run a scenario and print our figures beside the paper's")
    p.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO,
                   help=f"scenario name, .toml file or .ssp file (default: {DEFAULT_SCENARIO})")
    p.add_argument("--case", action="append", help="run only this case (repeatable)")
    p.add_argument("--set", action="append", default=[], metavar="INST.PARAM=VALUE",
                   help="override a parameter in every case (repeatable), e.g. ctl.Kp=100")
    p.add_argument("--stop-time", type=float, help="stop time T (s)")
    p.add_argument("--step", type=float, help="communication step H (s)")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"),
                   help="master algorithm for every case (default: the scenario's, else gauss-seidel)")
    p.add_argument("--interface", choices=("cs", "me"),
                   help="me: every plant as its FMI 3.0 model-exchange FMU, integrated by the master")
    p.add_argument("--solver", choices=("rk4", "cvode"),
                   help="integrator of model-exchange plants (default rk4, with the plant's substeps)")
    p.add_argument("--rtol", type=float, help="CVODE relative tolerance")
    p.add_argument("--atol", type=float, help="CVODE absolute tolerance (scaled by each state's nominal)")
    p.add_argument("--max-step", type=float, help="CVODE's largest internal step (s)")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="run the models' FMI 2.0 (default) or FMI 3.0 co-simulation FMUs")
    p.add_argument("--out", help="result directory (default: results/<scenario>)")
    p.add_argument("--backend", choices=("fmu", "native", "standalone"), default="fmu",
                   help="run the Python FMUs (default), the same models natively, or their standalone C FMUs")
    p.add_argument("--fmu-dir", help="FMU directory (built there when missing or stale)")
    p.add_argument("--plot", action="store_true", help="also write tracking.png")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_run)

    p = sub.add_parser("sweep", help="run variants of a scenario's cases (grids, Monte Carlo) on Dask workers; "
                                     "one table row per run")
    p.add_argument("scenario", help="scenario name or .toml file")
    p.add_argument("name", nargs="?", help="a study of the scenario ([sweeps.NAME] table); the options add to it")
    p.add_argument("--case", action="append", help="run this case (repeatable; default: the study's, else all)")
    p.add_argument("--grid", action="append", default=[], metavar="INST.PARAM=V1,V2,...",
                   help="values of a parameter (repeatable; grids combine as a product): plant.fv=0,0.2,0.4, "
                        "plant.fv[2]=..., ctl.model_scale=linspace(0.7,1,7), dist.power_scale=0.5,1,2")
    p.add_argument("--random", action="append", default=[], metavar="INST.PARAM~DIST",
                   help="a parameter drawn --samples times (repeatable): plant.m2~uniform(5,20), "
                        "~normal(mu,sigma), dist.seed~integers(0,100000)")
    p.add_argument("--samples", type=int, help="random samples per grid point and case")
    p.add_argument("--seed", type=int, help="seed of the random draws (default: drawn, recorded in sweep.json)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, help="local worker processes (default: one per core; 0: no Dask)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (tcp://host:8786)")
    p.add_argument("--set", action="append", default=[], metavar="INST.PARAM=VALUE",
                   help="override a parameter in every run (repeatable)")
    p.add_argument("--stop-time", type=float, help="stop time T (s) of every run")
    p.add_argument("--step", type=float, help="communication step H (s) of every run")
    p.add_argument("--backend", choices=("fmu", "native", "standalone"), default="fmu",
                   help="run the Python FMUs (default), the same models natively, or their standalone C FMUs")
    p.add_argument("--fmu-dir", help="FMU directory (built there when missing or stale)")
    p.add_argument("--out", help="result directory (default: results/<scenario>.<study or 'sweep'>)")
    p.add_argument("--keep-timeseries", action="store_true", help="keep each run's time series (out/runs/KEY)")
    p.add_argument("--resume", action="store_true", help="run only the runs --out does not hold as completed")
    p.add_argument("--plot", action="store_true", help="also write sweep.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_sweep)

    p = sub.add_parser("calibrate", help="fit unknown parameters to some cases' paper figures and test them on "
                                         "held-out cases (docs/calibration.md)")
    p.add_argument("scenario", help="scenario name or .toml file")
    p.add_argument("name", nargs="?", help="a calibration of the scenario ([calibrations.NAME] table); "
                                           "the options replace its entries")
    p.add_argument("--param", action="append", default=[], metavar="INST.PARAM~[LO, HI]",
                   help="an unknown and its range (repeatable): ctl.GE~[0.5, 2], dist.power_scale~log[1e-4, 1], "
                        "plant.k[2]~[..], ctl.model_scale~[0.8, 1.2]")
    p.add_argument("--fit", action="append", default=[], metavar="CASE",
                   help="a case whose paper figures are fitted (repeatable)")
    p.add_argument("--validate", action="append", default=[], metavar="[SCENARIO:]CASE",
                   help="a held-out case, run before and after (repeatable)")
    p.add_argument("--method", choices=("differential-evolution", "least-squares", "nelder-mead"),
                   help="search method (default: differential-evolution, then a least-squares polish)")
    p.add_argument("--budget", type=int, help="evaluations of the search (default: the table's, else 120)")
    p.add_argument("--seed", type=int, help="seed of the search (default: the table's, else 0)")
    p.add_argument("--ci", action="store_true", help="the table's short form (its ci_budget)")
    p.add_argument("--stop-time", type=float, help="stop every run at T s (a quick check, not the papers' runs)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, help="local worker processes (default: one per core; 0: no Dask)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (tcp://host:8786)")
    p.add_argument("--set", action="append", default=[], metavar="INST.PARAM=VALUE",
                   help="override a parameter in every run (repeatable)")
    p.add_argument("--backend", choices=("fmu", "native", "standalone"), default="fmu",
                   help="run the Python FMUs (default), the same models natively, or their standalone C FMUs")
    p.add_argument("--fmu-dir", help="FMU directory (built there when missing or stale)")
    p.add_argument("--out", help="calibration directory (default: results/<scenario>.calibration.<name>)")
    p.add_argument("--resume", action="store_true", help="go on with the journal in --out (no point is run twice)")
    p.add_argument("--plot", action="store_true", help="also write loss.png and, for 1-2 unknowns, landscape.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_calibrate)

    p = sub.add_parser("export-ssp", help="write one case of a scenario as an SSP 1.0 archive for other engines")
    p.add_argument("scenario", help="scenario name or .toml file")
    p.add_argument("--case", help="the case to export (needed when the scenario has several)")
    p.add_argument("--set", action="append", default=[], metavar="INST.PARAM=VALUE",
                   help="override a parameter (repeatable)")
    p.add_argument("--stop-time", type=float, help="stop time T (s)")
    p.add_argument("--step", type=float, help="communication step H (s)")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version of the FMUs inside (default 2)")
    p.add_argument("--fmu-dir", help="FMU directory (built there when missing or stale)")
    p.add_argument("--ssv", action="store_true", help="parameter values in .ssv files instead of inline")
    p.add_argument("--standalone", action="store_true",
                   help="ship the models' standalone C FMUs (robocosim_<model>_c.fmu, every FMI 2.0 platform) "
                        "instead of the Python FMUs")
    p.add_argument("-o", "--out", required=True, help="the .ssp file to write")
    p.set_defaults(func=_export_ssp)

    p = sub.add_parser("reproduce", help="run every paper scenario (cases in parallel) and write one HTML report")
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="scenario names or files (default: every seed* scenario)")
    p.add_argument("--workers", type=int, help="local worker processes (default: the usable cores; 0: in this process)")
    p.add_argument("--out", default="results",
                   help="directory for <scenario>/ results, report.html, reproduce.json (default: results)")
    p.add_argument("--stop-time", type=float, help="stop every case at T s (a short check, not the papers' runs)")
    p.add_argument("--backend", choices=("fmu", "native", "standalone"), default="fmu",
                   help="run the Python FMUs (default), the same models natively, or their standalone C FMUs")
    p.add_argument("--fmu-dir", help="FMU directory (built there when missing or stale)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_reproduce)

    p = sub.add_parser("report", help="write the HTML report of saved results")
    p.add_argument("paths", nargs="+", metavar="RESULT_DIR",
                   help="result-set directories, or a directory of them (e.g. reproduce's --out)")
    p.add_argument("-o", "--output", default="report.html", help="the HTML file to write (default: report.html)")
    p.set_defaults(func=_report)

    p = sub.add_parser("show", help="print (and plot) a saved result")
    p.add_argument("path")
    p.add_argument("--plot", action="store_true", help="also write tracking.png")
    p.set_defaults(func=_show)
    return parser


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one line, like every other error of the CLI."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"robocosim: error: {message} (see {self.prog} --help)\n")


def _error(error: BaseException) -> None:
    problems = getattr(error, "problems", None) or str(error).splitlines() or [type(error).__name__]
    for line in problems:
        print(f"robocosim: error: {line}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robocosim`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    try:
        return args.func(args)
    except RunInterrupted as error:
        print(f"robocosim: {error}", file=sys.stderr)
        return error.exit_status
    except SimulationError as error:
        _error(error)
        return 1
    except (RobocosimError, ParameterError) as error:
        _error(error)
        return 2
    except KeyboardInterrupt:
        print("robocosim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `robocosim run ... | head`: the reader left; say nothing more
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
