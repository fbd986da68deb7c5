"""Signals during a run (cosim/engine/interrupts.py)."""
from __future__ import annotations

import signal

from cosim.engine import interrupts


def test_sigterm_is_deferred_during_a_run_and_the_handlers_are_restored_after():
    """interrupts-sigterm-not-deferred, interrupts-handlers-not-restored (in-process, no timing):
    inside a run both signals only set the pending flag; afterwards the previous handlers
    receive them again."""
    received: list[int] = []
    previous = {s: signal.signal(s, lambda number, frame: received.append(number))
                for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with interrupts.deferred():
            signal.raise_signal(signal.SIGTERM)
            assert interrupts.pending() == signal.SIGTERM and received == []
        interrupts.clear()
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGTERM)
        assert received == [signal.SIGINT, signal.SIGTERM]
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        interrupts.clear()
