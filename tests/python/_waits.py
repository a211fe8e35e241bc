"""Waiting on an event, not a fixed sleep: the hardware tests' one polling helper."""

from __future__ import annotations

import time


def wait_for(pred, timeout: float = 5.0, step: float = 0.005) -> bool:
    """True as soon as ``pred()`` is, polling every ``step`` s; ``pred()``'s last value after
    ``timeout`` s otherwise."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())
