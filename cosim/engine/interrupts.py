"""SIGINT and SIGTERM as a flag that the master checks between steps, never an exception inside an FMU.

Python's default SIGINT handler raises KeyboardInterrupt wherever the main thread happens
to be -- very often inside an FMU's Python code, called from pythonfmu's C++ wrapper,
which then reports an FMU failure or corrupts the process (docs/architecture.md). While a
run is on, :func:`deferred` replaces the handlers of SIGINT and SIGTERM with one that only
records the signal; the master checks :func:`pending` between communication steps (and the
runner between cases and FMU builds) and stops cleanly: every FMU terminated and freed,
what was recorded saved and marked ``interrupted``.

Where no FMU code can be running (building FMUs, say), :func:`immediate` lets a signal
stop the work at once by raising :class:`cosim.core.errors.RunInterrupted` from the handler.
A second signal while one is pending means "stop now": the previous handler's behaviour
is restored for it (KeyboardInterrupt, or termination for SIGTERM).
"""
from __future__ import annotations

import contextlib
import signal
import threading
from typing import Any, Iterator

from cosim.core.errors import RunInterrupted

__all__ = ["deferred", "immediate", "pending", "clear", "SIGNAL_NAMES"]

SIGNAL_NAMES = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}
_state: dict[str, Any] = {"signal": None, "depth": 0, "immediate": None}


def pending() -> int | None:
    """The signal received since the run started, or None."""
    return _state["signal"]


def clear() -> None:
    _state["signal"] = None


def _handler(signum: int, frame: Any) -> None:
    if _state["signal"] is not None:  # the second Ctrl-C: give up on a clean stop
        previous = _state["previous"].get(signum)
        if callable(previous):
            previous(signum, frame)
            return
        if previous == signal.SIG_DFL:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            signal.signal(signum, signal.SIG_DFL)
            signal.raise_signal(signum)
        return
    _state["signal"] = signum
    if _state["immediate"] is not None:

        raise RunInterrupted(f"interrupted by {SIGNAL_NAMES[signum]} {_state['immediate']}", signal=signum)


@contextlib.contextmanager
def immediate(doing: str) -> Iterator[None]:
    """Within this block a signal raises RunInterrupted at once ("interrupted by SIGINT
    {doing}"); only for work that runs no FMU code."""
    previous, _state["immediate"] = _state["immediate"], doing
    try:
        if _state["signal"] is not None:

            raise RunInterrupted(f"interrupted by {SIGNAL_NAMES[_state['signal']]} {doing}",
                                 signal=_state["signal"])
        yield
    finally:
        _state["immediate"] = previous


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Within this block, SIGINT and SIGTERM set :func:`pending` instead of interrupting.

    Re-entrant; does nothing outside the main thread (where signals cannot be handled, as in
    a Dask worker's task thread).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _state["depth"] == 0:
        _state["previous"] = {s: signal.getsignal(s) for s in SIGNAL_NAMES}
        _state["signal"] = None
        for s in SIGNAL_NAMES:
            signal.signal(s, _handler)
    _state["depth"] += 1
    try:
        yield
    finally:
        _state["depth"] -= 1
        if _state["depth"] == 0:
            for s, previous in _state["previous"].items():
                signal.signal(s, previous)
