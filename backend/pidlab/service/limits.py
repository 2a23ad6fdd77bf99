"""Token-bucket request rate limiting per identity, and the limit error the API turns into 429."""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable


class LimitExceeded(Exception):
    """A limit was hit: answer 429 with ``Retry-After`` and this sentence."""

    def __init__(self, message: str, retry_after: float) -> None:
        super().__init__(message)
        self.message = message
        self.retry_after = max(1, math.ceil(retry_after))


class RateLimiter:
    """Token buckets keyed by identity: ``rate`` tokens per second, up to ``capacity``.

    Not thread-safe: it is used from the event loop only. Buckets idle long
    enough to be full again carry no information, so the least recently used
    ones are forgotten past ``max_keys``.
    """

    def __init__(
        self,
        rate: float,
        capacity: float,
        *,
        clock: Callable[[], float] = time.monotonic,
        max_keys: int = 50_000,
    ) -> None:
        self.rate = rate
        self.capacity = capacity
        self._clock = clock
        self._max_keys = max_keys
        self._buckets: OrderedDict[str, tuple[float, float]] = OrderedDict()

    def acquire(self, key: str) -> float:
        """Take one token for ``key``: 0.0 if allowed, else the seconds until one is free."""
        now = self._clock()
        tokens, last = self._buckets.pop(key, (self.capacity, now))
        tokens = min(self.capacity, tokens + (now - last) * self.rate)
        wait = 0.0
        if tokens >= 1.0:
            tokens -= 1.0
        else:
            wait = (1.0 - tokens) / self.rate
        self._buckets[key] = (tokens, now)
        while len(self._buckets) > self._max_keys:
            self._buckets.popitem(last=False)
        return wait
