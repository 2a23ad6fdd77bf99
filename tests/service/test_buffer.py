"""The episode buffer's flush policy on a hand-driven clock (no sleeping)."""

from __future__ import annotations

from pidlab.service.buffer import FLUSH_EPISODES, FLUSH_SECONDS, EpisodeBuffer

from .fakes import FakeClock, FakeRecord


def add(buf: EpisodeBuffer, index: int) -> bool:
    record = FakeRecord(index, 100.0 / index)
    return buf.add(record.to_dict(), "{}", {"best_episode": index, "best_cost": 100.0 / index})


def test_flush_after_flush_seconds() -> None:
    clock = FakeClock()
    buf = EpisodeBuffer(clock.monotonic, {})
    assert not add(buf, 1)  # the clock has not moved: not due yet
    clock.advance(FLUSH_SECONDS / 2)
    assert not add(buf, 2)
    clock.advance(FLUSH_SECONDS / 2)
    assert add(buf, 3)
    flush = buf.take()
    assert [e.index for e in flush.episodes] == [1, 2, 3] and flush.best == (3, 100.0 / 3)
    buf.committed(flush)
    assert buf.n_committed == 3 and not buf.due()
    clock.advance(10 * FLUSH_SECONDS)
    assert not buf.due()  # nothing waiting: nothing to flush, however long


def test_flush_after_flush_episodes() -> None:
    clock = FakeClock()
    buf = EpisodeBuffer(clock.monotonic, {})
    due = [add(buf, i) for i in range(1, FLUSH_EPISODES + 1)]
    assert due == [False] * (FLUSH_EPISODES - 1) + [True]


def test_rollback_keeps_what_was_committed() -> None:
    clock = FakeClock()
    buf = EpisodeBuffer(clock.monotonic, {"best_episode": None})
    add(buf, 1)
    flush = buf.take()
    buf.committed(flush)
    add(buf, 2)
    add(buf, 3)
    buf.rollback()
    assert [e["index"] for e in buf.episodes] == [1] and buf.summary["best_episode"] == 1
