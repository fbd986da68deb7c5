"""Small pieces of wording, identity and command-line text that every layer shares."""
from __future__ import annotations

import tomllib
from typing import Any

__all__ = ["article", "robocosim_version", "option_value"]


def article(word: str) -> str:
    """The indefinite article for ``word`` ("an" before a vowel): "an input", "a parameter"."""
    return "an" if word[:1].lower() in "aeiou" else "a"


def robocosim_version() -> str:
    """The installed robocosim's version (``0+unknown`` when run from an uninstalled tree)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("robocosim")
    except PackageNotFoundError:
        return "0+unknown"


def option_value(raw: str) -> Any:
    """A value as ``--set`` and ``--grid`` take it: TOML syntax (``1e-3``, ``[1, 2]``,
    ``"text"``, ``true``), else the bare word itself as a string."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw
