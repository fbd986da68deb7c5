"""Where the recorded full runs of the shipped calibrations are.

A shipped calibration ``[calibrations.NAME]`` of scenario ``S`` has its full run's
``calibration.json`` at ``cosim/scenarios/calibrations/S.NAME.json`` (copied there from the
run's ``--out``; docs/calibration.md says how each was made). The report shows them
(:mod:`cosim.presentation.calibration`).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ["load_recorded", "recorded_dir", "recorded_path"]


def recorded_dir() -> Path:
    """Where the shipped calibrations' recorded runs are."""
    from cosim.study.scenario import _builtin_dir

    return _builtin_dir() / "calibrations"


def recorded_path(scenario: str, name: str) -> Path:
    return recorded_dir() / f"{scenario}.{name}.json"


def load_recorded(scenario: str, name: str) -> dict[str, Any] | None:
    """The recorded ``calibration.json`` of a shipped calibration, or None if it has none."""
    path = recorded_path(scenario, name)
    return json.loads(path.read_text()) if path.is_file() else None
