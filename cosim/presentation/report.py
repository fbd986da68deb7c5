"""The reproduction report: one self-contained HTML file of every paper's claims, figures,
tables and plots beside ours, rendered from ``cosim/presentation/templates/report.html.j2`` (Jinja2).

:func:`build_report` reads result-set directories (what ``robocosim run`` or ``robocosim
reproduce`` saved), builds the page's data (:func:`report_context`) and writes the file.
The top table has one row per claim (``[[claims]]``) and per paper figure (``[paper]``) of
every scenario, with the verdict ``robocosim run`` prints for it: ``holds`` or ``fails`` for
a claim or a bound, ``value`` for a figure the paper states as a number (no verdict stated in
the paper: ours and the ratio are shown), ``n/a`` where ours is not finite.
"""
from __future__ import annotations

import datetime
import math
import os
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.analysis.claims import Claim, evaluate_claims
from cosim.core.errors import ResultError, RunInterrupted
from cosim.io.results import PaperFigure, ResultSet, load_result
from cosim.presentation import figures
from cosim.presentation.calibration import recorded_calibrations
from cosim.presentation.papers import OTHER, FigureSpec, TableSpec, group_by_paper
from cosim.presentation.terminal import SHORT, format_number
from cosim.study.reproduce import REPORT_FILE, Reproduction, reproduce

__all__ = [
    "FIDELITY_DOC",
    "Row",
    "build_report",
    "claim_rows",
    "fidelity_doc",
    "fidelity_sections",
    "figure_rows",
    "load_result_sets",
    "render",
    "report_context",
    "slug",
]

#: docs/fidelity.md, shipped with the package: in a checkout ``cosim/presentation/fidelity.md`` is a
#: symbolic link to it, which the wheel turns into a copy (package data), so a plain install
#: embeds and links the same text
FIDELITY_DOC = Path(__file__).with_name("fidelity.md")


def fidelity_doc() -> Path:
    """docs/fidelity.md to embed in the report: the package's copy, else the working directory's."""
    for candidate in (FIDELITY_DOC, Path.cwd() / "docs" / "fidelity.md"):
        if candidate.is_file():
            return candidate
    return FIDELITY_DOC


VERDICT_TEXT = {"holds": "holds", "fails": "fails", "value": "no bound stated", "n/a": "n/a",
                "not run": "not run"}

#: the report's names of the metrics (the terminal's short names where they are clear enough)
METRIC_NAMES = {**SHORT, "rise_time_s": "rise time [s]", "settling_time_s": "settling time [s]",
                "steady_state_error": "steady-state error", "steady_state_std": "fluctuation (std of e, last 5 %)",
                "rms_error": "RMS error", "mean_error": "m (mean e)", "mean_abs_error": "|m| (mean |e|)"}
#: the thesis' column heads (seed 003, tables 5-1 ... 5-5)
THESIS_NAMES = {"mean_error": "m", "mean_abs_error": "|m|", "rms_error": "σ (RMS)", "max_abs_error": "max |e|"}
#: metrics in the unit of their signal (the others carry their own: %, s, the control's unit)
IN_SIGNAL_UNITS = frozenset({"steady_state_error", "steady_state_std", "rms_error", "max_abs_error",
                             "mean_error", "mean_abs_error"})


def slug(heading: str) -> str:
    """The anchor GitHub gives a Markdown heading (lower case, punctuation dropped, spaces to -)."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


# -- the rows of the top table ------------------------------------------------------------------

@dataclass
class Row:
    """One claim or paper figure, ours beside it, and the verdict."""

    paper: str
    scenario: str
    kind: str  # "claim" or "figure"
    where: str
    text: str
    detail: str
    paper_value: str
    ours: str
    verdict: str  # holds, fails, value, n/a, not run
    ratio: str = ""
    reason: str | None = None
    fidelity: str | None = None
    case: str = ""
    signal: str = ""
    metric: str = ""

    @property
    def verdict_text(self) -> str:
        return VERDICT_TEXT.get(self.verdict, self.verdict)


def _where(results: ResultSet, case: str | None, own: str | None) -> str:
    if own:
        return own
    if case and results.metadata.get("case_where", {}).get(case):
        return results.metadata["case_where"][case]
    source = results.metadata.get("source", "")
    return source.split(", ", 1)[1] if ", " in source else source


def claim_rows(results: ResultSet, paper: str) -> list[Row]:
    """One row per claim of the set, with the verdict of :func:`cosim.analysis.claims.evaluate_claims`."""
    rows = []
    for data in results.metadata.get("claims", []):
        claim = Claim.from_dict(data)
        table = evaluate_claims([claim], results.metrics_by_case())
        first = claim.cases[0] if claim.cases else None
        row = Row(paper=paper, scenario=results.scenario, kind="claim", where=_where(results, first, claim.where),
                  text=claim.text, detail=claim.test_text(),
                  paper_value=f"lhs {claim.op} " + (f"{claim.factor:g} x " if claim.factor != 1.0 else "") + "rhs",
                  ours="",
                  verdict="not run", reason=claim.reason, fidelity=claim.fidelity)
        if len(table):
            found = table.iloc[0]
            row.ours, row.verdict, row.ratio = f"{found['lhs']} vs {found['rhs']}", found["verdict"], found["ratio"]
        rows.append(row)
    return rows


def figure_rows(results: ResultSet, paper: str) -> list[Row]:
    """One row per figure of the paper in the set (as :meth:`ResultSet.comparison` expands
    them: a ``"*"`` figure once per signal), with :meth:`PaperFigure.verdict`."""
    rows = []
    titles = results.metadata.get("case_titles", {})
    for case, by_signal in results.metadata.get("paper", {}).items():
        result = results.results.get(case)
        for key, by_metric in by_signal.items():
            if result is not None:
                signals = list(result.metrics.index) if key == "*" else [key]
            else:
                signals = [key]
            for signal in signals:
                for metric, raw in by_metric.items():
                    figure = PaperFigure.parse(raw)
                    unit = ""
                    ours = math.nan
                    verdict = "not run"
                    if result is not None and signal in result.metrics.index:
                        unit = str(result.metrics.at[signal, "unit"])
                        ours = float(result.metrics.at[signal, metric])
                        verdict = figure.verdict(ours)
                    ratio = ""
                    if verdict not in ("holds", "fails", "n/a", "not run"):
                        ratio, verdict = verdict.removeprefix("x"), "value"  # PaperFigure.verdict: "x1.23"
                    name = METRIC_NAMES.get(metric, metric)
                    rows.append(Row(
                        paper=paper, scenario=results.scenario, kind="figure", where=_where(results, case, figure.where),
                        text=f"{case}: {signal}, {name}" + (f" [{unit}]" if unit and metric in IN_SIGNAL_UNITS else ""),
                        detail=titles.get(case, case), paper_value=figure.text, ours=format_number(ours), verdict=verdict,
                        ratio=ratio, reason=figure.reason, fidelity=figure.fidelity, case=case, signal=signal,
                        metric=metric))
    return rows


# -- the paper's tables in its layout -------------------------------------------------------------

def _cell(results: ResultSet, case: str, signal: str, metric: str) -> dict[str, Any]:
    result = results.results.get(case)
    ours = float(result.metrics.at[signal, metric]) if result is not None and signal in result.metrics.index else math.nan
    figures_of_case = results.metadata.get("paper", {}).get(case, {})
    raw = figures_of_case.get(signal, {}).get(metric, figures_of_case.get("*", {}).get(metric))
    cell = {"ours": format_number(ours), "paper": "", "verdict": ""}
    if raw is not None:
        figure = PaperFigure.parse(raw)
        verdict = figure.verdict(ours)
        cell["paper"] = figure.text
        cell["verdict"] = verdict if verdict in ("holds", "fails", "n/a") else "value"
    return cell


def _reported(results: ResultSet) -> list[str]:
    return [c for c in results.metadata.get("reported", list(results)) if c in results.results]


def _labels(results: ResultSet) -> list[str]:
    for case in _reported(results):
        if len(results[case].metrics):
            return list(results[case].metrics.index)
    return []


def _units(results: ResultSet) -> dict[str, str]:
    for case in _reported(results):
        if len(results[case].metrics):
            return {s: str(u) for s, u in results[case].metrics["unit"].items()}
    return {}


def table_context(results: ResultSet, spec: TableSpec) -> dict[str, Any]:
    """Data of one table: ``by_signal`` (a grid per metric: cases x signals) or ``thesis``
    (a block per case: signals x metrics, paper | ours)."""
    labels, units = _labels(results), _units(results)
    titles = results.metadata.get("case_titles", {})
    cases = _reported(results)
    metrics = list(spec.metrics) or _paper_metrics(results)
    out: dict[str, Any] = {"kind": spec.kind, "caption": spec.caption, "signals": labels, "units": units,
                           "metric_names": {m: SHORT.get(m, m) for m in metrics}, "metrics": metrics}
    if spec.kind == "by_signal":
        out["grids"] = [{"metric": m, "name": METRIC_NAMES.get(m, m),
                         "rows": [{"case": c, "title": titles.get(c, c),
                                   "cells": [_cell(results, c, s, m) for s in labels]} for c in cases]}
                        for m in metrics]
    else:
        out["metric_names"] = {**out["metric_names"], **THESIS_NAMES}
        out["blocks"] = [{"case": c, "title": titles.get(c, c),
                          "rows": [{"signal": s, "unit": units.get(s, ""),
                                    "cells": [_cell(results, c, s, m) for m in metrics]} for s in labels]}
                         for c in cases]
    return out


def _paper_metrics(results: ResultSet) -> list[str]:
    metrics: list[str] = []
    for by_signal in results.metadata.get("paper", {}).values():
        for by_metric in by_signal.values():
            metrics.extend(m for m in by_metric if m not in metrics)
    return metrics or list(results.metadata.get("report_metrics", []))[:3]


def figure_context(results: ResultSet, spec: FigureSpec) -> dict[str, Any] | None:
    cases = [c for c in spec.cases if c in results.results] or _reported(results)[:4]
    titles = results.metadata.get("case_titles", {})
    draw = figures.step_figure if spec.kind == "step" else figures.error_figure
    image = draw(results, cases, {c: c for c in cases})
    if image is None:
        return None
    missing = [c for c in spec.cases if c not in results.results]
    return {"caption": spec.caption, "image": image, "legend": [(c, titles.get(c, c)) for c in cases],
            "missing": missing}


# -- the environment ---------------------------------------------------------------------------

def environment_context(sets: list[ResultSet], run_info: dict[str, Any] | None) -> dict[str, Any]:
    versions: dict[str, set[str]] = {}
    cases = []
    for results in sets:
        for name, result in results.results.items():
            meta = result.metadata
            for package, version in (meta.get("versions") or {}).items():
                versions.setdefault(package, set()).add(str(version))
            components = meta.get("components") or {}
            interfaces = sorted({(c.get("interface") or "cs").upper() for c in components.values()
                                 if c.get("interface") or c.get("model")})
            plant = next((c for n, c in components.items() if n == "plant"), None)
            cases.append({
                "scenario": results.scenario, "case": name, "status": result.status,
                "backend": meta.get("backend", ""),
                "fmi": meta.get("fmi_version") or "",
                "interface": ((plant.get("interface") or "cs").upper() if plant else "/".join(interfaces)),
                "algorithm": meta.get("algorithm", ""), "step": meta.get("step"),
                "stop_time": meta.get("stop_time"), "wall_time": meta.get("wall_time_s"),
                "error": meta.get("error") or "",
            })
    total = sum(c["wall_time"] or 0.0 for c in cases)
    return {"versions": [(p, ", ".join(sorted(v))) for p, v in sorted(versions.items())], "cases": cases,
            "simulated_wall_time": total, "run": run_info or {}}


# -- docs/fidelity.md ----------------------------------------------------------------------------

def fidelity_sections(path: Path = FIDELITY_DOC) -> list[dict[str, Any]]:
    """docs/fidelity.md split at its headings: ``{"anchor", "level", "heading", "text"}`` each,
    the anchor as GitHub makes it (``[]`` if the file is not there)."""
    if not path.is_file():
        return []
    sections: list[dict[str, Any]] = []
    current: dict[str, Any] | None = None
    fenced = False
    seen: dict[str, int] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            fenced = not fenced
        heading = re.match(r"^(#{1,6})\s+(.*)$", line) if not fenced else None
        if heading:
            anchor = slug(heading.group(2))
            seen[anchor] = seen.get(anchor, -1) + 1
            if seen[anchor]:  # GitHub numbers a repeated heading's anchor: name, name-1, name-2
                anchor = f"{anchor}-{seen[anchor]}"
            current = {"anchor": anchor, "level": len(heading.group(1)),
                       "heading": heading.group(2).strip(), "lines": []}
            sections.append(current)
        elif current is not None:
            current["lines"].append(line)
    for section in sections:
        section["text"] = "\n".join(section.pop("lines")).strip("\n")
    return sections


# -- the whole page ------------------------------------------------------------------------------

def load_result_sets(paths: Iterable[str | Path]) -> list[tuple[Path, ResultSet]]:
    """Result sets from ``paths``: each a result-set directory, or a directory of them (its
    sub-directories that hold one, in name order). ResultError if none is found."""
    found: list[tuple[Path, ResultSet]] = []
    for path in map(Path, paths):
        if (path / "resultset.json").is_file():
            candidates = [path]
        elif path.is_dir():
            candidates = sorted(p for p in path.iterdir() if (p / "resultset.json").is_file())
            if not candidates:
                raise ResultError(f"{path} holds no robocosim result set (resultset.json), nor do its sub-directories")
        else:
            raise ResultError(f"{path} does not exist" if not path.exists() else f"{path} is not a result directory")
        for candidate in candidates:
            results = load_result(candidate)
            if not isinstance(results, ResultSet):
                raise ResultError(f"{candidate} is one case's result, not a result set")
            found.append((candidate, results))
    names = [r.scenario for _, r in found]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ResultError(f"scenario {duplicates[0]} is given twice; give each scenario's results once")
    return found


def report_context(sets: list[ResultSet], run_info: dict[str, Any] | None = None,
                   fidelity_path: Path | None = None) -> dict[str, Any]:
    """Everything the template shows, as plain data (``fidelity_path``: the docs/fidelity.md
    to embed, default :func:`fidelity_doc`)."""
    by_name = {r.scenario: r for r in sets}
    sections = fidelity_sections(fidelity_path or fidelity_doc())
    anchors = {s["anchor"] for s in sections}
    rows: list[Row] = []
    papers_out = []
    for paper, names in group_by_paper(by_name):
        paper_rows: list[Row] = []
        scenarios = []
        for name in names:
            results = by_name[name]
            paper_rows += claim_rows(results, paper.label) + figure_rows(results, paper.label)
            tables = [table_context(results, t) for t in paper.tables if t.scenario == name]
            specs = [f for f in paper.figures if f.scenario == name]
            if paper is OTHER:
                tables = [table_context(results, TableSpec(scenario=name, kind="by_signal"))]
                specs = [FigureSpec(scenario=name, kind="error")]
            figures_out = [f for f in (figure_context(results, s) for s in specs) if f is not None]
            scenarios.append({"name": name, "title": results.metadata.get("title", name),
                              "calibrations": recorded_calibrations(name),
                              "source": results.metadata.get("source", ""),
                              "description": results.metadata.get("description", "").strip(),
                              "status": results.status, "tables": tables, "figures": figures_out,
                              "cases": [(c, results.metadata.get("case_titles", {}).get(c, c), results[c].status)
                                        for c in results.results]})
        for row in paper_rows:
            row.fidelity = row.fidelity or paper.fidelity
        rows += paper_rows
        papers_out.append({"paper": paper, "scenarios": scenarios, "summary": _summary(paper_rows)})
    link = {}
    for row in rows:
        anchor = (row.fidelity or "").lstrip("#")
        link[id(row)] = anchor if anchor in anchors else None
    return {
        "title": "robocosim: the seed papers reproduced",
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "rows": [{"row": r, "anchor": link[id(r)]} for r in rows],
        "summary": _summary(rows), "papers": papers_out,
        "environment": environment_context(sets, run_info),
        "fidelity": sections, "fidelity_path": "docs/fidelity.md",
    }


def _summary(rows: list[Row]) -> dict[str, int]:
    counts = {k: 0 for k in ("claims", "holds", "fails", "value", "other")}
    for row in rows:
        counts["claims"] += row.kind == "claim"
        key = row.verdict if row.verdict in ("holds", "fails", "value") else "other"
        counts[key] += 1
    counts["rows"] = len(rows)
    return counts


def render(context: dict[str, Any]) -> str:
    """The page: ``cosim/presentation/templates/report.html.j2`` rendered with ``context``."""
    import jinja2

    environment = jinja2.Environment(loader=jinja2.PackageLoader("cosim.presentation", "templates"),
                                     autoescape=jinja2.select_autoescape(["html", "j2"]),
                                     undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    environment.filters["number"] = format_number
    return environment.get_template("report.html.j2").render(**context)


def build_report(paths: Iterable[str | Path], out: str | Path, run_info: dict[str, Any] | None = None) -> Path:
    """Write the report of the result sets in ``paths`` (see :func:`load_result_sets`) to ``out``.

    Parameters
    ----------
    paths : iterable of path
        Result-set directories, or directories of them (``robocosim reproduce``'s ``--out``).
    out : path
        The HTML file to write (replaced atomically: a reader sees the old or the new page).
    run_info : dict, optional
        What ``robocosim reproduce`` knows of the run (workers, wall time, load); by default
        read from ``reproduce.json`` beside the result sets if there is one.

    Returns
    -------
    Path
        ``out``.
    """
    found = load_result_sets(paths)
    if run_info is None:
        parents = {p.parent for p, _ in found}
        info_file = next(iter(parents)) / "reproduce.json" if len(parents) == 1 else None
        if info_file is not None and info_file.is_file():
            import json

            try:
                run_info = json.loads(info_file.read_text())
            except (OSError, ValueError):
                run_info = None
    page = render(report_context([r for _, r in found], run_info))
    out = Path(out)
    if out.is_dir():
        raise ResultError(f"-o {out} is a directory; give the HTML file to write")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        staging = out.with_name(f".{out.name}.{os.getpid()}.tmp")
        staging.write_text(page, encoding="utf-8")
        os.replace(staging, out)
    except OSError as error:
        raise ResultError(f"cannot write {out}: {error.strerror or error}") from None
    return out


def reproduce_with_report(scenarios: Iterable[str] | None = None, out: str | Path = "results",
                          workers: int | None = None, stop_time: float | None = None, backend: str = "fmu",
                          fmu_dir: str | Path | None = None, progress: bool = False, report: bool = True,
                          on_scenario: Callable[[ResultSet, Path], None] | None = None) -> Reproduction:
    """:func:`cosim.study.reproduce.reproduce`, then ``OUT/report.html`` of what it saved.

    ``robocosim.reproduce`` and ``robocosim reproduce``. With ``report`` the report is
    written also when the run is interrupted (for the scenarios saved by then), before the
    interrupt is raised again; ``Reproduction.report`` is its path.
    """

    try:
        done = reproduce(scenarios, out=out, workers=workers, stop_time=stop_time, backend=backend,
                         fmu_dir=fmu_dir, progress=progress, on_scenario=on_scenario)
    except RunInterrupted as error:
        partial = error.result
        if report and isinstance(partial, Reproduction) and partial.results:
            partial.report = build_report(partial.directories, partial.out / REPORT_FILE, partial.info)
        raise
    if report and done.results:
        done.report = build_report(done.directories, done.out / REPORT_FILE, done.info)
    return done
