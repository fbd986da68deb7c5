"""Rows on disk as they arrive: a sweep directory that Ctrl-C or a crash leaves consistent, and --resume reads."""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any, Callable, Mapping

import pandas as pd

from cosim.core.errors import ConfigurationError
from cosim.io.storage import ResultWriter
from cosim.study.sweep.plan import plain_json
from cosim.study.sweep.table import SWEEP_FILE, load_sweep
from cosim.study.sweep_spec import plain

__all__ = ["SweepStore"]


# -- rows on disk ----------------------------------------------------------------------------

class SweepStore:
    """A sweep's files: rows kept on disk as they arrive, the result replaced whole at the end.

    The target directory (``sweep.parquet``, ``sweep.csv``, ``sweep.json``, ``runs/KEY/``
    with ``--keep-timeseries``, ``sweep.png``) is written through
    :class:`cosim.io.storage.ResultWriter`: staged beside it and swapped into place, under the
    writer's lock for the whole sweep. Until then every finished row is a file of its own in
    a journal beside the target (``.NAME.rows/rows/KEY.json``, written aside and renamed, and
    ``runs/KEY/`` for its time series), so neither Ctrl-C nor a crash of this process loses a
    finished run; the journal is removed once the target holds its rows. ``resume`` reads
    the rows of the target and of the journal back (:attr:`previous`) and refuses a target
    that holds another sweep.
    """

    def __init__(self, target: str | Path, settings: Mapping[str, Any], resume: bool = False) -> None:
        self.target = Path(target).absolute()
        self.settings = plain_json(dict(settings))
        self.resume = resume
        self.journal = self.target.parent / f".{self.target.name}.rows"
        self.previous: dict[str, dict[str, Any]] = {}
        self._writer: Any = None

    def __enter__(self) -> "SweepStore":

        self._writer = ResultWriter(self.target)
        self._writer.__enter__()
        try:
            if self.resume:
                self.previous = self._read_previous()
            else:
                shutil.rmtree(self.journal, ignore_errors=True)
            (self.journal / "rows").mkdir(parents=True, exist_ok=True)
            (self.journal / "runs").mkdir(exist_ok=True)
            _write_atomic(self.journal / SWEEP_FILE, json.dumps({"settings": self.settings}, indent=1))
        except BaseException:
            self._writer.__exit__(None, None, None)
            raise
        return self

    def _read_previous(self) -> dict[str, dict[str, Any]]:
        rows: dict[str, dict[str, Any]] = {}
        found = False
        if (self.target / SWEEP_FILE).is_file():
            found = True
            saved = load_sweep(self.target)
            self._check_settings(saved.attrs["sweep"].get("settings"), self.target)
            for record in saved.to_dict("records"):
                rows[record["key"]] = record
        if (self.journal / SWEEP_FILE).is_file():
            found = True
            self._check_settings(json.loads((self.journal / SWEEP_FILE).read_text()).get("settings"), self.journal)
            for path in sorted((self.journal / "rows").glob("*.json")):
                try:
                    row = json.loads(path.read_text())
                except ValueError:  # cannot happen (written aside, renamed), but a damaged row is a missing one
                    continue
                rows[row["key"]] = row
        if not found:
            raise ConfigurationError(f"--resume: {self.target} holds no sweep to resume")
        return rows

    def _check_settings(self, saved: Any, where: Path) -> None:
        if saved == self.settings:
            return
        saved = saved or {}
        differing = [k for k in self.settings if saved.get(k) != self.settings[k]]
        detail = "; ".join(f"{k}: {saved.get(k)!r} there, {self.settings[k]!r} now" for k in differing[:2])
        raise ConfigurationError(f"--resume: {where} holds another sweep ({detail}); "
                                 "run it with the same settings, or choose another --out")

    def add(self, row: Mapping[str, Any], result: Any = None) -> None:
        """Keep a finished row (and its Result, for ``--keep-timeseries``) on disk now."""
        key = row["key"]
        if result is not None:
            folder = self.journal / "runs" / key
            staging = self.journal / "runs" / f".{key}.tmp"
            shutil.rmtree(staging, ignore_errors=True)
            result.save(staging)
            shutil.rmtree(folder, ignore_errors=True)
            os.replace(staging, folder)
        _write_atomic(self.journal / "rows" / f"{key}.json", json.dumps(_json_row(row)))

    def finish(self, frame: pd.DataFrame, metadata: Mapping[str, Any],
               extra: Callable[[Path], Any] | None = None) -> Path:
        """Write the table and swap it into place; then drop the journal."""
        staging = self._writer.staging
        frame.to_parquet(staging / "sweep.parquet")
        frame.to_csv(staging / "sweep.csv", index=False)
        keys = set(frame["key"])
        runs = staging / "runs"
        for source in (self.journal / "runs", self.target / "runs"):  # this sweep's runs, then those kept
            if not source.is_dir():
                continue
            for folder in source.iterdir():
                if folder.name in keys and not (runs / folder.name).exists():
                    runs.mkdir(exist_ok=True)
                    if source.parent == self.journal:
                        os.replace(folder, runs / folder.name)
                    else:  # the current result stays whole until the swap: link, do not move
                        shutil.copytree(folder, runs / folder.name, copy_function=os.link)
        if extra is not None:
            extra(staging)
        meta = dict(metadata, settings=self.settings)
        (staging / SWEEP_FILE).write_text(json.dumps(plain_json(meta), indent=2) + "\n")
        self._writer.commit()
        shutil.rmtree(self.journal, ignore_errors=True)
        return self.target

    def __exit__(self, *exc: object) -> None:
        self._writer.__exit__(*exc)


def _json_row(row: Mapping[str, Any]) -> dict[str, Any]:
    return {k: plain(v) for k, v in row.items()}


def _write_atomic(path: Path, text: str) -> None:
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_text(text)
    os.replace(temporary, path)


