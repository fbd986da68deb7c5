"""Reproduction of the seed papers: ``robocosim reproduce`` (:mod:`.reproduce`) and its HTML
report (:mod:`.html`, figures in :mod:`.figures`, the papers' layout in :mod:`.papers`).

``cosim.report`` keeps the terminal tables and ``tracking.png`` of ``robocosim run``/``show``.
"""
from __future__ import annotations

from typing import Any

__all__ = ["reproduce", "build_report", "Reproduction"]


def __getattr__(name: str) -> Any:  # lazy: the CLI imports this package for one command only
    if name in ("reproduce", "Reproduction"):
        from cosim.reporting import reproduce as module

        return getattr(module, name)
    if name == "build_report":
        from cosim.reporting.html import build_report

        return build_report
    raise AttributeError(name)
