"""Errors that robocosim reports to users as one line (the CLI prints them, no traceback)."""
from __future__ import annotations

from typing import Any

__all__ = [
    "RobocosimError", "ConfigurationError", "ScenarioError", "BuildError", "SimulationError",
    "RunInterrupted", "ResultError",
]


class RobocosimError(Exception):
    """Base class: the message is a complete, one-line explanation for the user.

    An error about an input with several problems carries one line per problem
    (:attr:`problems`); its message is those lines joined by newlines.
    """

    def __init__(self, message: str = "", *args: Any) -> None:
        super().__init__(message, *args)
        self.problems: list[str] = [line for line in str(message).splitlines() if line.strip()] or [str(message)]

    @classmethod
    def from_problems(cls, problems: list[str]) -> "RobocosimError":
        """One error for several problems (each a complete line)."""
        return cls("\n".join(problems))

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class ConfigurationError(RobocosimError):
    """A system description that cannot be run: unknown model, bad connection, bad value."""


class ScenarioError(ConfigurationError):
    """A scenario that does not exist or whose file cannot be read."""


class BuildError(RobocosimError):
    """An FMU that could not be built."""


class SimulationError(RobocosimError):
    """A run that stopped before its stop time.

    Attributes
    ----------
    result : object
        What was recorded up to the failure (a :class:`cosim.io.results.Result` or
        :class:`cosim.io.results.ResultSet`), or None if nothing was.
    """

    def __init__(self, message: str, result: Any = None) -> None:
        super().__init__(message)
        self.result = result


class RunInterrupted(SimulationError, KeyboardInterrupt):
    """A run stopped by SIGINT or SIGTERM; what it finished and recorded is in ``result``.

    It is a :class:`KeyboardInterrupt` too, so a script's ``except KeyboardInterrupt`` sees
    the Ctrl-C it expects. ``signal`` is the signal number; :attr:`exit_status` is the
    shell's ``128 + signal`` (130 for SIGINT, 143 for SIGTERM).
    """

    def __init__(self, message: str, result: Any = None, signal: int = 2) -> None:
        super().__init__(message, result)
        self.signal = signal

    @property
    def exit_status(self) -> int:
        return 128 + self.signal


class ResultError(RobocosimError):
    """A saved result that is missing, incomplete, corrupt or being written."""
