"""``Retry-After``: one rounding for every 429 (the gate's, the limits', the session queue's)."""

from __future__ import annotations

import pytest

from pidlab.api.problems import retry_after_header
from pidlab.service.limits import LimitExceeded, retry_after_seconds


@pytest.mark.parametrize(("wait", "seconds"), [
    (0.0, 1), (0.001, 1), (0.5, 1), (1.0, 1), (1.0001, 2), (2.5, 3), (59.99, 60), (-3.0, 1),
])
def test_whole_seconds_rounded_up_at_least_one(wait: float, seconds: int) -> None:
    assert retry_after_seconds(wait) == seconds
    assert retry_after_header(wait) == {"Retry-After": str(seconds)}
    assert LimitExceeded("busy", wait).retry_after == seconds
