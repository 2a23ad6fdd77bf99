"""A fake session run and a hand-driven clock for the manager's tests.

The fake stands in for the core's ``SessionRun`` (the numerical work, not ours to test
here); everything else in these tests is the real manager, scheduler, buffer and SQLite.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any


@dataclass
class FakeClock:
    """Wall and monotonic time that move only when the test says so."""

    now: float = 1_700_000_000.0

    def time(self) -> float:
        return self.now

    def monotonic(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


@dataclass
class FakeRecord:
    index: int
    cost: float

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "cost": self.cost, "gains": {"Kp": [[float(self.index)]]}}

    def to_frame(self, max_points: int = 300) -> dict[str, Any]:  # as EpisodeRecord's
        return {"type": "episode", **self.to_dict(), "t": [0.0], "y": [[0.0]], "u": [[0.0]]}


@dataclass
class FakeRun:
    """``episodes`` episodes of cost 100/index; with ``gated``, each waits for :meth:`step`."""

    episodes: int = 3
    states: int = 4
    samples: int = 100
    gated: bool = False
    #: set: :meth:`outcome` waits until it is released (a session held in its last step)
    hold_outcome: threading.Event | None = None
    measure_boundary: bool = False
    plant: Any = None
    scenario: Any = None
    request: dict[str, Any] = field(default_factory=dict)
    started: threading.Event = field(default_factory=threading.Event)
    in_outcome: threading.Event = field(default_factory=threading.Event)
    produced: int = 0
    waiting: int = 0
    _gate: threading.Semaphore = field(default_factory=lambda: threading.Semaphore(0))
    _stop: threading.Event = field(default_factory=threading.Event)
    _status: str = "running"
    _reason: str | None = None

    def __post_init__(self) -> None:
        self.plant = SimpleNamespace(n_states=self.states, id="fake", name="Fake plant",
                                     inputs=(), outputs=())
        self.scenario = SimpleNamespace(n_samples=self.samples)
        self.request = {"plant": "fake", "max_episodes": self.episodes, "eta": 1.0}

    def step(self, n: int = 1) -> None:
        """Let ``n`` more episodes run."""
        for _ in range(n):
            self._gate.release()

    def __iter__(self) -> Iterator[FakeRecord]:
        self.started.set()
        for index in range(1, self.episodes + 1):
            self.waiting = index  # asked for this episode: the ones before it are consumed
            while self.gated and not self._gate.acquire(timeout=0.01):
                if self._stop.is_set():
                    break
            if self._stop.is_set():
                self._status, self._reason = "stopped", f"stopped after {index - 1} episodes"
                return
            self.produced = index
            yield FakeRecord(index, 100.0 / index)
        self._status, self._reason = "max_episodes", f"reached {self.episodes} episodes"

    def stop(self) -> None:
        self._stop.set()

    @property
    def status(self) -> str:
        return self._status

    @property
    def reason(self) -> str | None:
        return self._reason

    def summary(self) -> dict[str, Any]:
        best = self.produced
        return {"gains": {"Kp": [[float(best)]]}, "best_episode": best or None,
                "best_cost": 100.0 / best if best else None, "comparison": None,
                "request": self.request, "jacobian": [[1.0]], "plant": "fake"}

    def outcome(self) -> dict[str, Any]:
        if self.hold_outcome is not None:
            self.in_outcome.set()
            self.hold_outcome.wait(30)
        return {**self.summary(), "comparison": {"pid": {"iae": [1.0]}}}

    def best_trajectory(self) -> dict[str, Any] | None:
        return {"t": [0.0, 0.1], "y": [[0.0], [1.0]], "u": [[0.0], [0.5]]} if self.produced else None


def wait_for(predicate: Any, seconds: float = 30.0) -> None:
    """Poll until ``predicate()`` is true (a bounded wait, never an assertion on time)."""
    end = time.monotonic() + seconds
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError("condition not reached")
        time.sleep(0.002)
