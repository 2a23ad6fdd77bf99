"""The session manager with a fake run, a hand-driven clock and a real SQLite store."""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from pidlab.core.errors import ParameterError
from pidlab.service import sessions as sessions_module
from pidlab.service.buffer import FLUSH_SECONDS
from pidlab.service.limits import LimitExceeded
from pidlab.service.sessions import REASON_STOPPED_QUEUED, WRITER_BATCH_SECONDS, SessionManager
from pidlab.service.settings import Settings
from pidlab.service.store import Store

from .fakes import FakeClock, FakeRun, wait_for


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    s = Store(tmp_path / "db.sqlite3")
    yield s
    s.close()


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


def manager(store: Store, clock: FakeClock, writer_batch: float = 0.0,
            **settings: Any) -> SessionManager:
    """A manager on ``clock``; by default every episode goes to the writer at once (the
    fake clock stands still while a fake episode runs, so a batch would wait for the end)."""
    values: dict[str, Any] = {"data_dir": store.path.parent, "max_running": 1}
    values.update(settings)
    return SessionManager(store, Settings(**values), clock=clock, light_cost=1000.0,
                          writer_batch=writer_batch)


def columns(store: Store, sid: str) -> tuple[str, str, int]:
    conn = sqlite3.connect(store.path)
    try:
        row = conn.execute("SELECT setup, progress, n_episodes FROM sessions WHERE id = ?",
                           (sid,)).fetchone()
        return str(row[0]), str(row[1]), int(row[2])
    finally:
        conn.close()


def test_flush_policy_on_the_injected_clock(store: Store, clock: FakeClock) -> None:
    m = manager(store, clock)
    run = FakeRun(episodes=6, gated=True)
    s = m.submit(run, owner="alice")
    setup, _, _ = columns(store, s.id)
    run.step(3)
    wait_for(lambda: s.hub.n_frames == 3)
    assert columns(store, s.id)[2] == 0  # the clock has not moved: nothing flushed yet
    assert m.view(s.id).n_episodes == 3  # type: ignore[union-attr]  # but readers see them
    clock.advance(FLUSH_SECONDS)
    run.step()
    wait_for(lambda: s.hub.n_frames == 4)
    wait_for(lambda: columns(store, s.id)[2] == 4)  # due: all four committed at once
    setup_after, progress, _ = columns(store, s.id)
    assert setup_after == setup  # the setup was written once, at creation
    assert '"request"' in setup and '"request"' not in progress
    assert '"best_episode":4' in progress
    run.step(2)
    assert s.ended.wait(30)
    assert columns(store, s.id)[2] == 6  # the end commits the rest
    view = m.view(s.id)
    assert view is not None and view.status == "max_episodes"
    assert [e["index"] for e in view.document["episodes"]] == [1, 2, 3, 4, 5, 6]
    assert view.document["comparison"] == {"pid": {"iae": [1.0]}}
    assert store.sessions.best_trajectory(s.id) is not None
    m.shutdown()


def test_frames_reach_the_writer_in_batches_on_the_injected_clock(store: Store,
                                                                  clock: FakeClock) -> None:
    m = manager(store, clock, writer_batch=WRITER_BATCH_SECONDS)
    run = FakeRun(episodes=7, gated=True)
    s = m.submit(run, owner="alice")
    run.step()
    wait_for(lambda: s.hub.n_frames == 1)  # the first episode is handed over at once
    run.step(2)
    wait_for(lambda: run.produced == 3)
    run.step()  # the fourth runs; the clock has not moved: frames 2 to 4 are held
    wait_for(lambda: run.waiting == 5)  # the worker has taken the fourth and asks for more
    m._writer.submit(lambda: None).result()  # and the writer has done all it was handed
    assert s.hub.n_frames == 1
    # the episodes themselves are kept as they end: a reader sees all four
    assert [e["index"] for e in m.view(s.id).document["episodes"]] == [1, 2, 3, 4]  # type: ignore[union-attr]
    clock.advance(WRITER_BATCH_SECONDS)
    run.step()  # the fifth ends a batch's time after the first: 2 to 5 go together
    wait_for(lambda: s.hub.n_frames == 5)
    assert [e["index"] for e in m.view(s.id).document["episodes"]] == [1, 2, 3, 4, 5]  # type: ignore[union-attr]
    clock.advance(10 * WRITER_BATCH_SECONDS)  # a long episode is handed over when it ends
    run.step()
    wait_for(lambda: s.hub.n_frames == 6)
    run.step()  # the last one, held, goes with the end of the episodes
    assert s.ended.wait(30)
    view = m.view(s.id)
    assert view is not None and view.status == "max_episodes"
    assert [e["index"] for e in view.document["episodes"]] == [1, 2, 3, 4, 5, 6, 7]
    assert store.sessions.frames(s.id) == [
        f'{{"type":"episode","index":{i},"cost":{100.0 / i},"gains":{{"Kp":[[{float(i)}]]}},'
        '"t":[0.0],"y":[[0.0]],"u":[[0.0]]}' for i in range(1, 8)]
    m.shutdown()


def test_a_flush_falling_due_is_handed_to_the_writer_at_once(store: Store,
                                                              clock: FakeClock) -> None:
    m = manager(store, clock, writer_batch=WRITER_BATCH_SECONDS)
    run = FakeRun(episodes=5, gated=True)
    s = m.submit(run, owner="alice")
    run.step(2)
    wait_for(lambda: run.waiting == 3)
    m._writer.submit(lambda: None).result()
    assert s.hub.n_frames == 1 and columns(store, s.id)[2] == 0  # frame 2 held, none committed
    clock.advance(FLUSH_SECONDS / 2)  # a batch's time, not a flush's: frames 2 and 3 go
    run.step()
    wait_for(lambda: s.hub.n_frames == 3)
    assert columns(store, s.id)[2] == 0
    clock.advance(FLUSH_SECONDS)
    run.step()  # the fourth makes a flush due: committed and published with its frame
    wait_for(lambda: columns(store, s.id)[2] == 4)
    wait_for(lambda: s.hub.n_frames == 4)
    run.step()
    assert s.ended.wait(30)
    assert columns(store, s.id)[2] == 5
    assert len(store.sessions.frames(s.id)) == 5
    m.shutdown()


def test_a_read_as_the_episodes_end_waits_for_the_end(store: Store, clock: FakeClock,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sessions_module, "FINISH_WAIT_SECONDS", 30.0)
    m = manager(store, clock)
    hold = threading.Event()
    run = FakeRun(episodes=2, hold_outcome=hold)
    s = m.submit(run, owner="alice")
    assert run.in_outcome.wait(30)  # the episodes are over; the comparison is being made
    live = m.view(s.id)  # a view of the live session does not wait
    assert live is not None and live.status == "running" and live.n_episodes == 2
    got: list[Any] = []
    reader = threading.Thread(target=lambda: got.append(m.ended_document(s.id)))
    reader.start()
    reader.join(0.2)
    assert reader.is_alive()  # waiting (without the wait it returns None at once)
    hold.set()  # the end comes while the read waits: it gets the ended document
    reader.join(30)
    assert got and got[0] is not None
    head, body = got[0]
    assert head.status == "max_episodes" and b'"comparison":{"pid":{"iae":[1.0]}}' in body
    m.shutdown()


def test_a_read_waits_a_bounded_time_and_not_for_a_boundary_measurement(
        store: Store, clock: FakeClock, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sessions_module, "FINISH_WAIT_SECONDS", 0.01)
    m = manager(store, clock, max_running=2)
    hold = threading.Event()
    slow = FakeRun(episodes=1, hold_outcome=hold)
    boundary = FakeRun(episodes=1, hold_outcome=hold, measure_boundary=True)
    a, b = m.submit(slow, owner="alice"), m.submit(boundary, owner="bob")
    assert slow.in_outcome.wait(30) and boundary.in_outcome.wait(30)
    assert m.ended_document(a.id) is None  # still not ended after the wait: ask view()
    assert m._finish_wait(a) == 0.01 and m._finish_wait(b) == 0.0
    assert m.ended_document(b.id) is None
    hold.set()
    assert a.ended.wait(30) and b.ended.wait(30)
    assert m.ended_document(a.id) is not None and m.ended_document(b.id) is not None
    m.shutdown()


def test_ended_documents_are_kept_within_a_byte_budget(store: Store, clock: FakeClock,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    m = manager(store, clock)
    ids = []
    for _ in range(9):
        s = m.submit(FakeRun(episodes=2), owner="alice")
        assert s.ended.wait(30)
        assert s.id in m._ended  # kept as it ended (see the next test)
        ids.append(s.id)
    size = len(m.ended_document(ids[0])[1])  # type: ignore[index]  # all nine the same size
    for sid in ids:
        m._forget_ended(sid)
    assert m._ended_bytes == 0
    monkeypatch.setattr(sessions_module, "ENDED_DOCUMENT_BYTES", 8 * size)  # room for eight
    for sid in ids:  # each read keeps its document; the ninth pushes out the first
        assert m.ended_document(sid) is not None
    assert list(m._ended) == ids[1:] and m._ended_bytes == 8 * size
    kept = m._ended[ids[1]][1]
    assert m.ended_document(ids[1])[1] is kept  # type: ignore[index]  # served from memory
    assert m.ended_document(ids[0]) is not None  # read again: the least recently read goes
    assert list(m._ended) == [*ids[3:], ids[1], ids[0]] and m._ended_bytes == 8 * size
    monkeypatch.setattr(sessions_module, "ENDED_DOCUMENT_BYTES", 4 * size)  # an eighth < size
    m._forget_ended(ids[0])
    assert m.ended_document(ids[0]) is not None  # still answered, but not kept
    assert ids[0] not in m._ended
    assert m.delete(ids[1]) and ids[1] not in m._ended and m._ended_bytes == 6 * size
    m.shutdown()


def test_a_sessions_document_is_kept_as_it_ends(store: Store, clock: FakeClock) -> None:
    """Encoded from memory as it ends, before ``ended`` is set, so the first reader (its
    owner's page, a polling client) is answered from memory, with the bytes the store's
    copy gives."""
    m = manager(store, clock)
    s = m.submit(FakeRun(episodes=3), owner="alice")
    assert s.ended.wait(30)
    assert s.id in m._ended
    kept = m._ended[s.id][1]
    m._forget_ended(s.id)
    fresh = m.ended_document(s.id)  # read back from the store and encoded again
    assert fresh is not None and fresh[1] == kept and fresh[1] is not kept
    assert b'"status":"max_episodes"' in kept and kept.count(b'"index":') == 3
    assert b'"comparison":{"pid":{"iae":[1.0]}}' in kept  # the final summary's progress
    m.shutdown()


def test_a_real_sessions_kept_document_is_the_stored_copys(store: Store, clock: FakeClock
                                                            ) -> None:
    """A real catamaran session (gains as numpy arrays, a comparison with LQR, numpy
    numbers in the summary): the document kept from memory has the bytes a read of the
    store makes, key order included."""
    from pidlab.core import jobs
    m = manager(store, clock)
    s = m.submit(jobs.prepare_session({"plant": "catamaran", "max_episodes": 4},
                                      sample_gains=True), owner="alice")
    assert s.ended.wait(60)
    kept = m._ended[s.id][1]
    m._forget_ended(s.id)
    fresh = m.ended_document(s.id)
    assert fresh is not None and fresh[1] == kept
    assert kept.count(b'"index":') == 4 and b'"comparison":' in kept
    m.shutdown()


def test_the_kept_document_is_handed_on_once_the_end_is_announced(store: Store,
                                                                  clock: FakeClock) -> None:
    """``on_document_kept`` gets the kept document, with the version the store holds,
    after ``ended`` is set (a reader is not held up by what it does); one that fails
    changes nothing for the session."""
    m = manager(store, clock)
    calls: list[tuple[str, float, bytes, bool]] = []

    def kept(session_id: str, updated_at: float, body: bytes) -> None:
        calls.append((session_id, updated_at, body, live.ended.is_set()))

    m.on_document_kept = kept
    live = m.submit(FakeRun(episodes=3), owner="alice")
    assert live.ended.wait(30)
    wait_for(lambda: calls)
    head = store.sessions.head(live.id)
    assert head is not None
    assert calls == [(live.id, head.updated_at, m._ended[live.id][1], True)]

    def broken(session_id: str, updated_at: float, body: bytes) -> None:
        raise RuntimeError("a bug in the API's preparation")

    m.on_document_kept = broken
    live = m.submit(FakeRun(episodes=2), owner="alice")
    assert live.ended.wait(30) and live.id in m._ended
    found = m.ended_document(live.id)
    assert found is not None and found[0].status == "max_episodes"
    m.shutdown()


def test_a_document_too_large_to_keep_is_not_handed_on(store: Store, clock: FakeClock,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Its readers encode it from the store each time: nothing is prepared for them."""
    monkeypatch.setattr(sessions_module, "ENDED_DOCUMENT_BYTES", 8 * 100)  # kept: 100 bytes
    m = manager(store, clock)
    calls: list[str] = []
    m.on_document_kept = lambda session_id, updated_at, body: calls.append(session_id)
    live = m.submit(FakeRun(episodes=3), owner="alice")
    assert live.ended.wait(30)
    found = m.ended_document(live.id)
    assert found is not None and len(found[1]) > 100  # a real document, over the bound
    assert live.id not in m._ended and calls == []
    m.shutdown()


@pytest.mark.parametrize(("setup", "progress", "episodes", "reason"), [
    ({"request": {"plant": "x"}, "jacobian": [[1.0]]}, {"gains": {"Kp": [[2.0]]}, "best_cost": None},
     [{"index": 1, "cost": 0.5, "gains": {"Kp": [[1.0]]}}], None),
    ({}, {"comparison": {"pid": {"iae": [1.0], "why": None}}}, [], "stopped by the user"),
    ({"request": {}}, {}, [{"index": 1, "cost": 2.0, "gains": {}}], None),
    ({}, {}, [], None),
])
def test_the_finished_document_is_the_whole_documents_encoding(setup, progress, episodes, reason
                                                               ) -> None:
    """Joined from the parts as the store encodes them, it is byte for byte what encoding
    ``session_document`` gives, empty parts included."""
    from pidlab.core import jobs
    from pidlab.core.status import SessionStatus
    from pidlab.encoding import dumps
    from pidlab.service.sessions import finished_document
    from pidlab.service.store.sessions import progress_text
    status = SessionStatus.STOPPED if reason else SessionStatus.MAX_EPISODES
    got = finished_document("s1", status, reason, episodes, dumps(setup),
                            progress_text(progress).encode())
    assert got == dumps(jobs.session_document("s1", status=status.value, reason=reason,
                                              episodes=episodes, summary={**setup, **progress}))


def test_a_setup_whose_keys_clash_with_the_documents_is_not_joined(store: Store,
                                                                   clock: FakeClock) -> None:
    """A summary with a ``status`` of its own (the document's value would be replaced by
    it): nothing is kept, and a read encodes the stored copy as a whole."""
    m = manager(store, clock)
    run = FakeRun(episodes=2)
    real_summary = run.summary
    run.summary = lambda: {**real_summary(), "status": "odd"}  # type: ignore[method-assign]
    s = m.submit(run, owner="alice")
    assert s.setup is None and s.ended.wait(30) and s.id not in m._ended
    fresh = m.ended_document(s.id)
    assert fresh is not None and b'"status":"odd"' in fresh[1]
    m.shutdown()


def test_a_session_deleted_as_it_ends_keeps_no_document(store: Store, clock: FakeClock,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """A delete between the end's commit and the keeping of its document: nothing is kept
    for a session that is gone."""
    m = manager(store, clock)
    keep = m._keep_finished

    def deleted_first(s: Any, *args: Any) -> None:
        assert m.delete(s.id)
        keep(s, *args)

    monkeypatch.setattr(m, "_keep_finished", deleted_first)
    s = m.submit(FakeRun(episodes=2), owner="alice")
    assert s.ended.wait(30)
    assert s.id not in m._ended and m._ended_bytes == 0 and m.ended_document(s.id) is None
    m.shutdown()


def test_fair_order_and_queue_positions(store: Store, clock: FakeClock) -> None:
    m = manager(store, clock, max_running=1, max_per_user=3)
    heavy = FakeRun(episodes=3, samples=1000, gated=True)  # cost 4 × 1000 × 3
    a1 = m.submit(heavy, owner="alice")
    wait_for(heavy.started.is_set)
    alice_next = FakeRun(episodes=3, samples=2000, gated=True)
    a2 = m.submit(alice_next, owner="alice")
    clock.advance(1.0)
    bob = FakeRun(episodes=3, samples=3000, gated=True)
    b1 = m.submit(bob, owner="bob")
    # alice's second waits although it came first and is cheaper: alice already runs one
    assert (m.queue_position(a2.id), m.queue_position(b1.id)) == (1, 2)
    assert m.view(a2.id).queue_position == 1  # type: ignore[union-attr]
    light = FakeRun(episodes=2, samples=10, gated=True)  # cost 80: the express place
    c1 = m.submit(light, owner="carol")
    wait_for(light.started.is_set)
    assert m.counts() == (2, 2)
    light.step(2)
    assert c1.ended.wait(30)  # finished while the heavy ones wait and run
    heavy.step(3)
    assert a1.ended.wait(30)
    wait_for(lambda: alice_next.started.is_set() or bob.started.is_set())
    # the place went to the cheapest that may run: alice's (cost 24000 < 36000)
    assert alice_next.started.is_set() and not bob.started.is_set()
    assert m.queue_position(b1.id) == 1 and m.view(b1.id).status == "queued"  # type: ignore[union-attr]
    assert m.stop(b1.id)
    assert m.view(b1.id).reason == REASON_STOPPED_QUEUED  # type: ignore[union-attr]
    alice_next.step(3)
    assert a2.ended.wait(30)
    m.shutdown()


def test_cost_caps(store: Store, clock: FakeClock) -> None:
    m = manager(store, clock, max_session_cost=10_000, max_owner_cost=15_000, max_per_user=3)
    with pytest.raises(ParameterError) as too_big:
        m.submit(FakeRun(episodes=3, samples=1000), owner="alice")  # 12 000 > 10 000 · no
    assert too_big.value.loc == ("max_episodes",) or "max_episodes" in str(too_big.value.loc)
    first = FakeRun(episodes=2, samples=1000, gated=True)  # 8000
    m.submit(first, owner="alice")
    with pytest.raises(LimitExceeded, match="states × samples"):
        m.submit(FakeRun(episodes=2, samples=1000), owner="alice")  # 16 000 held > 15 000
    m.submit(FakeRun(episodes=2, samples=1000, gated=True), owner="bob")  # bob has his own cap
    first.step(2)
    m.shutdown()


def test_counts_never_wait_for_a_database_write(store: Store, clock: FakeClock) -> None:
    m = manager(store, clock, max_running=1)
    blocker = sqlite3.connect(store.path, isolation_level=None, timeout=30)
    blocker.execute("BEGIN IMMEDIATE")  # another writer holds the database
    submitted = threading.Event()

    def submit() -> None:
        m.submit(FakeRun(episodes=1), owner="alice")
        submitted.set()

    t = threading.Thread(target=submit)
    t.start()
    answers = []
    for _ in range(50):  # the submit is stuck writing its row; the counts still answer
        answers.append(m.counts())
    assert not submitted.is_set() and answers[-1] == (0, 0)
    blocker.execute("ROLLBACK")
    blocker.close()
    t.join(60)
    assert submitted.is_set()
    m.shutdown()


def test_delete_while_running_writes_nothing_more(store: Store, clock: FakeClock) -> None:
    m = manager(store, clock)
    run = FakeRun(episodes=5, gated=True)
    s = m.submit(run, owner="alice")
    run.step()
    wait_for(lambda: s.hub.n_frames == 1)
    assert m.delete(s.id)
    run.step(4)
    assert s.ended.wait(30)
    wait_for(lambda: m.counts() == (0, 0))
    assert store.sessions.get(s.id) is None and store.sessions.episodes(s.id) == []
    m.shutdown()


def test_shutdown_ends_queued_and_running(store: Store, clock: FakeClock) -> None:
    m = manager(store, clock, max_running=1)
    running = FakeRun(episodes=100, gated=True)
    r = m.submit(running, owner="alice")
    wait_for(running.started.is_set)
    q = m.submit(FakeRun(episodes=2, samples=10_000), owner="bob")
    running.step()
    wait_for(lambda: r.hub.n_frames == 1)
    m.shutdown(timeout=30)
    rows = {sid: store.sessions.get(sid) for sid in (r.id, q.id)}
    assert rows[r.id].status == "stopped" and "shut down" in rows[r.id].reason  # type: ignore[union-attr,operator]
    assert rows[r.id].n_episodes == 1  # type: ignore[union-attr]
    assert rows[q.id].status == "stopped" and "before" in rows[q.id].reason  # type: ignore[union-attr,operator]
    with pytest.raises(LimitExceeded, match="shutting down"):
        m.submit(FakeRun(), owner="carol")


def test_an_impulse_gradient_session_is_priced_by_its_taps() -> None:
    """The impulse-response gradient sums L delayed regressors per sample: its price (and so
    its place in the queue and the caps) is L times the one-step session on the same plant."""
    from pidlab.core import jobs
    from pidlab.service.sessions import session_cost

    body = {"plant": "catamaran", "max_episodes": 3}
    one_step = jobs.prepare_session(body)
    impulse = jobs.prepare_session({**body, "gradient": {"type": "impulse", "L": 12}})
    horizon = jobs.prepare_session({**body, "horizon": 2})
    plant, scenario = one_step.plant, one_step.scenario
    assert session_cost(one_step) == plant.n_states * scenario.n_samples * 3
    assert session_cost(impulse) == 12 * session_cost(one_step)
    assert session_cost(horizon) == session_cost(one_step)  # one lag: one regressor
