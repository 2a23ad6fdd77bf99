"""A running session's episodes between commits: kept for readers, flushed in batches."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pidlab.service.store import EpisodeRow

#: Buffered episodes are committed at least this often (and at every status change).
FLUSH_SECONDS = 0.5
FLUSH_EPISODES = 200


@dataclass
class Flush:
    """What one commit writes: the new episodes and the summary as of the last one."""

    episodes: list[EpisodeRow]
    summary: dict[str, Any]
    best: tuple[int, float] | None


@dataclass
class EpisodeBuffer:
    """Every episode of a live session, and which of them are not committed yet.

    The policy: a flush is due when ``FLUSH_EPISODES`` are waiting or ``FLUSH_SECONDS``
    have passed (on the injected ``clock``) since the last one; the manager also flushes
    at every status change. Not thread-safe: the session's lock guards it.
    """

    clock: Callable[[], float]
    summary: dict[str, Any]
    flush_seconds: float = FLUSH_SECONDS
    flush_episodes: int = FLUSH_EPISODES
    episodes: list[dict[str, Any]] = field(default_factory=list)
    _pending: list[EpisodeRow] = field(default_factory=list)
    _committed_summary: dict[str, Any] = field(default_factory=dict)
    _last_flush: float = 0.0

    def __post_init__(self) -> None:
        self._committed_summary = self.summary
        self._last_flush = self.clock()

    @property
    def n_committed(self) -> int:
        return len(self.episodes) - len(self._pending)

    def add(self, episode: dict[str, Any], frame: str | bytes, summary: dict[str, Any]) -> bool:
        """Keep one episode (and the summary after it); return whether a flush is due."""
        self.episodes.append(episode)
        self._pending.append(EpisodeRow(int(episode["index"]), float(episode["cost"]),
                                        episode["gains"], frame))
        self.summary = summary
        return self.due()

    def due(self) -> bool:
        return bool(self._pending) and (
            len(self._pending) >= self.flush_episodes
            or self.clock() - self._last_flush >= self.flush_seconds
        )

    def take(self) -> Flush:
        """What to commit now; call :meth:`committed` once it is written."""
        return Flush(list(self._pending), self.summary, self.best())

    def committed(self, flush: Flush) -> None:
        del self._pending[: len(flush.episodes)]
        self._committed_summary = flush.summary
        self._last_flush = self.clock()

    def rollback(self) -> None:
        """Forget what could not be committed: back to the last commit."""
        del self.episodes[self.n_committed:]
        self._pending.clear()
        self.summary = self._committed_summary

    def best(self) -> tuple[int, float] | None:
        """(episode, cost) of the best episode so far, from the summary."""
        best = self.summary.get("best_episode")
        cost = self.summary.get("best_cost")
        if best is None or cost is None or not math.isfinite(cost):
            return None
        return int(best), float(cost)
