"""Token buckets: requests per identity, wrong codes and new identities per address; the 429 error."""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable


def retry_after_seconds(wait: float) -> int:
    """A wait in seconds as ``Retry-After`` says it: whole seconds, rounded up, at least 1."""
    return max(1, math.ceil(wait))


class LimitExceeded(Exception):
    """A limit was hit: answer 429 with ``Retry-After`` and this sentence."""

    def __init__(self, message: str, retry_after: float) -> None:
        super().__init__(message)
        self.message = message
        self.retry_after = retry_after_seconds(retry_after)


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
        return self._take(key, 1.0)

    def peek(self, key: str) -> float:
        """Like ``acquire`` but takes nothing: the seconds until ``key`` has a token."""
        return self._take(key, 0.0)

    def _take(self, key: str, cost: float) -> float:
        now = self._clock()
        tokens, last = self._buckets.pop(key, (self.capacity, now))
        tokens = min(self.capacity, tokens + (now - last) * self.rate)
        wait = 0.0
        if tokens >= 1.0:
            tokens -= cost
        else:
            wait = (1.0 - tokens) / self.rate
        self._buckets[key] = (tokens, now)
        while len(self._buckets) > self._max_keys:
            self._buckets.popitem(last=False)
        return wait


class GuessLimiter:
    """Wrong access/instructor codes, wherever they are sent, per identity and per address.

    A code is only checked while both the caller's identity and its address have
    a guess left (``wait`` is 0); every wrong code then takes one from each. While
    blocked, right codes are refused too, or the refusal itself would tell a
    guesser which code is right. Dropping the identity cookie does not help: the
    address bucket is shared by everyone behind it (a lab behind one NAT shares it,
    so it is larger than the per-identity one; only wrong codes count).
    """

    PER_IDENTITY = 10
    PER_ADDRESS = 30

    def __init__(self, interval: float = 3.0, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        #: per identity: 10 wrong codes at once, then one every 2 * interval seconds
        self.per_identity = RateLimiter(rate=1 / (2 * interval), capacity=self.PER_IDENTITY,
                                        clock=clock)
        #: per address: 30 at once, then one every interval seconds
        self.per_address = RateLimiter(rate=1 / interval, capacity=self.PER_ADDRESS,
                                       clock=clock)

    def wait(self, address: str, identity: str | None) -> float:
        """Seconds until this caller may have a code checked (0.0: now)."""
        waits = [self.per_address.peek(address)]
        if identity:
            waits.append(self.per_identity.peek(identity))
        return max(waits)

    def failed(self, address: str, identity: str | None) -> None:
        """Count one wrong code."""
        self.per_address.acquire(address)
        if identity:
            self.per_identity.acquire(identity)
