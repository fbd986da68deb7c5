"""Small pieces of wording and identity that every layer's messages and records share."""
from __future__ import annotations

__all__ = ["article", "robocosim_version"]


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
