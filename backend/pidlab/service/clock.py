"""The time the service reads: wall time for timestamps, monotonic time for intervals.

Injected into the session manager so that tests drive time by hand (flush policy,
scheduler aging) instead of sleeping.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def time(self) -> float:
        """Seconds since the epoch (timestamps shown to people)."""
        ...

    def monotonic(self) -> float:
        """Seconds on a clock that never goes back (intervals)."""
        ...


class SystemClock:
    """The real clocks."""

    def time(self) -> float:
        return time.time()

    def monotonic(self) -> float:
        return time.monotonic()


SYSTEM_CLOCK: Clock = SystemClock()
