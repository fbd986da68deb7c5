"""Editing built FMUs in tests."""
from __future__ import annotations

import zipfile
from pathlib import Path


def rewritten(source: Path, target: Path, edit) -> Path:
    """A copy of the FMU ``source`` with its modelDescription.xml passed through ``edit``."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for item in old.infolist():
            data = old.read(item.filename)
            if item.filename == "modelDescription.xml":
                edited = edit(data.decode())
                assert edited != data.decode()
                data = edited.encode()
            new.writestr(item, data)
    return target
