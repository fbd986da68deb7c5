"""The seed papers as the report presents them: scenarios, set-up, layout of tables and figures.

The data live in ``papers.toml`` beside this module (one ``[papers.NAME]`` table per paper);
:func:`papers` reads them into frozen objects. A scenario that no paper lists is reported
under :data:`OTHER`, with a default layout.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from typing import Iterable

__all__ = ["Paper", "TableSpec", "FigureSpec", "papers", "group_by_paper", "OTHER", "TABLE_KINDS", "FIGURE_KINDS"]

TABLE_KINDS = ("by_signal", "thesis")
FIGURE_KINDS = ("error", "step")


@dataclass(frozen=True)
class TableSpec:
    """A table of a paper: ``kind`` (see :data:`TABLE_KINDS`), the metrics it shows."""

    scenario: str
    kind: str
    metrics: tuple[str, ...] = ()
    caption: str = ""


@dataclass(frozen=True)
class FigureSpec:
    """A figure of a paper: ``kind`` (see :data:`FIGURE_KINDS`), the cases drawn in it."""

    scenario: str
    kind: str
    cases: tuple[str, ...] = ()
    caption: str = ""


@dataclass(frozen=True)
class Paper:
    """One seed paper: the scenarios that reproduce it, its set-up, its tables and figures."""

    name: str
    label: str
    title: str
    source: str = ""
    scenarios: tuple[str, ...] = ()
    fidelity: str | None = None
    plant: str = ""
    controller: str = ""
    ours: tuple[str, ...] = ()
    tables: tuple[TableSpec, ...] = field(default_factory=tuple)
    figures: tuple[FigureSpec, ...] = field(default_factory=tuple)


#: the group of scenarios that no paper of ``papers.toml`` lists
OTHER = Paper(name="other", label="other", title="Other scenarios")


def papers() -> list[Paper]:
    """The papers of ``papers.toml``, in file order."""
    data = tomllib.loads(resources.files("cosim.presentation").joinpath("papers.toml").read_text(encoding="utf-8"))
    out = []
    for name, table in data["papers"].items():
        tables = tuple(TableSpec(scenario=t["scenario"], kind=t["kind"], metrics=tuple(t.get("metrics", ())),
                                 caption=t.get("caption", "")) for t in table.get("tables", ()))
        figures = tuple(FigureSpec(scenario=f["scenario"], kind=f["kind"], cases=tuple(f.get("cases", ())),
                                   caption=f.get("caption", "")) for f in table.get("figures", ()))
        for spec in tables + figures:
            kinds = TABLE_KINDS if isinstance(spec, TableSpec) else FIGURE_KINDS
            if spec.kind not in kinds or spec.scenario not in table["scenarios"]:
                raise ValueError(f"papers.toml: papers.{name}: {spec.kind!r} table/figure of {spec.scenario!r}: "
                                 f"kind must be one of {', '.join(kinds)}, scenario one of the paper's")
        out.append(Paper(name=name, label=table["label"], title=table["title"], source=table.get("source", ""),
                         scenarios=tuple(table["scenarios"]), fidelity=table.get("fidelity"),
                         plant=table.get("plant", ""), controller=table.get("controller", ""),
                         ours=tuple(table.get("ours", ())), tables=tables, figures=figures))
    return out


def group_by_paper(scenarios: Iterable[str]) -> list[tuple[Paper, list[str]]]:
    """The given scenario names grouped by paper, in the papers' order (then :data:`OTHER`);
    papers none of whose scenarios are given are left out."""
    given = list(dict.fromkeys(scenarios))
    groups: list[tuple[Paper, list[str]]] = []
    claimed: set[str] = set()
    for paper in papers():
        mine = [s for s in paper.scenarios if s in given]
        claimed.update(mine)
        if mine:
            groups.append((paper, mine))
    rest = [s for s in given if s not in claimed]
    if rest:
        groups.append((OTHER, rest))
    return groups
