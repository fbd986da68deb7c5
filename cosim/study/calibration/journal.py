"""The journal of a calibration: one JSON line per evaluation, written as it arrives.

``journal.jsonl`` in the calibration's directory: a first line with the settings (what a
``--resume`` must share), then one line per finished evaluation (a point of the unknowns with
the figures of its runs and its loss) or held-out run. Each line is written whole, flushed and
synced before the next evaluation is counted, so a Ctrl-C or a killed process loses at most
the evaluations still running; a last line cut short by a crash is ignored on reading.
"""
from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigurationError

__all__ = ["JOURNAL_FILE", "Journal", "check_directory"]

JOURNAL_FILE = "journal.jsonl"


def _safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_safe(v) for v in value]
    if hasattr(value, "item"):
        return value.item()
    return value


def check_directory(directory: str | Path, resume: bool) -> None:
    """Raise a one-line ConfigurationError unless ``directory`` can hold this calibration: new or
    empty, or (``resume``) a calibration's directory; checked before anything is loaded."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise ConfigurationError(f"--out {directory} exists and is not a directory")
    holds = directory.is_dir() and any(directory.iterdir())
    journal = (directory / JOURNAL_FILE).is_file()
    if resume and not journal:
        raise ConfigurationError(f"--resume: {directory} holds no calibration journal ({JOURNAL_FILE})")
    if not resume and journal:
        raise ConfigurationError(f"{directory} already holds a calibration; add --resume to go on with it, "
                                 "or choose another --out")
    if not resume and holds:
        raise ConfigurationError(f"--out {directory} is a directory of other files, not a calibration; "
                                 "refusing to write into it (choose a new or empty directory)")


class Journal:
    """Append-only record of a calibration's evaluations in ``directory``.

    Parameters
    ----------
    directory : path
        Where ``journal.jsonl`` lives (created).
    settings : mapping
        The calibration's settings; a resumed journal must hold the same.
    resume : bool
        Read the journal's entries back (:attr:`entries`) instead of starting a new one.
    """

    def __init__(self, directory: str | Path, settings: Mapping[str, Any], resume: bool = False) -> None:
        self.directory = Path(directory)
        self.path = self.directory / JOURNAL_FILE
        self.settings = json.loads(json.dumps(_safe(dict(settings))))
        self.entries: list[dict[str, Any]] = []
        if resume:
            self._read()
        else:
            check_directory(self.directory, resume=False)
            self.directory.mkdir(parents=True, exist_ok=True)
            self._append({"kind": "settings", "settings": self.settings})

    def _read(self) -> None:
        if not self.path.is_file():
            raise ConfigurationError(f"--resume: {self.directory} holds no calibration journal ({JOURNAL_FILE})")
        lines = self.path.read_bytes().split(b"\n")
        records = []
        for number, line in enumerate(lines):
            if not line.strip():
                continue
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                if number < len(lines) - 2 or (number == len(lines) - 2 and lines[-1].strip()):
                    raise ConfigurationError(f"{self.path}: line {number + 1} is corrupt") from None
                # the last line, cut short by a crash: that evaluation is run again
        if not records or records[0].get("kind") != "settings":
            raise ConfigurationError(f"{self.path} does not start with the calibration's settings")
        if records[0]["settings"] != self.settings:
            theirs, ours = records[0]["settings"], self.settings
            differing = sorted(k for k in set(theirs) | set(ours) if theirs.get(k) != ours.get(k))
            raise ConfigurationError(f"--resume: {self.directory} holds another calibration (its "
                                     f"{', '.join(differing)} differ); use the same command, or another --out")
        self.entries = records[1:]
        if lines and lines[-1].strip():  # a torn last line: start the next record on a new line
            with open(self.path, "ab") as file:
                file.write(b"\n")

    def _append(self, record: Mapping[str, Any]) -> None:
        text = json.dumps(_safe(dict(record)), separators=(",", ":"))
        with open(self.path, "a", encoding="utf-8") as file:
            file.write(text + "\n")
            file.flush()
            os.fsync(file.fileno())

    def add(self, record: Mapping[str, Any]) -> None:
        """Write one entry (an evaluation or a held-out run) at once."""
        self._append(record)
        self.entries.append(json.loads(json.dumps(_safe(dict(record)))))
