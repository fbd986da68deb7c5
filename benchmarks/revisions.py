"""Shared by the benchmarks that compare code versions: another revision's tree, unpacked.

Kept free of robocosim imports: the benchmarks' child processes import one tree or the
other, and this module must not pull in either.
"""
from __future__ import annotations

import subprocess
import tarfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def unpack_revision(rev: str, target: Path, repo: Path = ROOT) -> Path:
    """The tree of git revision ``rev`` of ``repo`` (``git archive``), unpacked into
    ``target/code``; returns that folder."""
    target.mkdir(parents=True, exist_ok=True)
    archive = target / "code.tar"
    with archive.open("wb") as out:
        subprocess.run(["git", "-C", str(repo), "archive", rev], stdout=out, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(target / "code", filter="data")
    archive.unlink()
    return target / "code"
