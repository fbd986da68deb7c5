"""Directories robocosim writes into (FMU directories, result folders)."""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["writable_directory_problem"]


def writable_directory_problem(directory: Path) -> str | None:
    """Create ``directory`` (with its parents) if it is missing; None if files can then be
    written in it, else why not, worded to follow the path: "is not a directory", "cannot be
    created: Permission denied", "is not writable"."""
    if directory.exists() and not directory.is_dir():
        return "is not a directory"
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        return f"cannot be created: {error.strerror}"
    if not os.access(directory, os.W_OK | os.X_OK):
        return "is not writable"
    return None
