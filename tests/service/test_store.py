"""The SQLite store's repositories: round trips, ordering, recovery, quotas, concurrent writers."""

from __future__ import annotations

import sqlite3
import threading
from pathlib import Path

import pytest

from pidlab.core.status import SessionStatus
from pidlab.service.store import EpisodeRow, QuotaExceeded, Store, new_id


@pytest.fixture
def store(tmp_path: Path):
    s = Store(tmp_path / "db.sqlite3")
    yield s
    s.close()


SUMMARY = {"request": {"plant": "catamaran", "eta": 1.0}, "jacobian": [[1.0, 2.0], [3.0, 4.0]],
           "gains": {"Kp": [[0.0]]}, "best_episode": None, "best_cost": None, "comparison": None}


def _make(store: Store, owner: str = "alice", at: float = 1.0) -> str:
    sid = new_id()
    store.sessions.create(sid, owner=owner, plant="catamaran", created_at=at, summary=SUMMARY)
    return sid


def _columns(store: Store, sid: str) -> tuple[str, str]:
    conn = sqlite3.connect(store.path)
    try:
        row = conn.execute("SELECT setup, progress FROM sessions WHERE id = ?", (sid,)).fetchone()
        return str(row[0]), str(row[1])
    finally:
        conn.close()


def test_session_ids_are_long_and_distinct() -> None:
    ids = {new_id() for _ in range(1000)}
    assert len(ids) == 1000
    assert all(len(i) >= 32 for i in ids)  # 24 bytes of randomness in base64


def test_a_save_of_more_rows_than_one_insert_holds_keeps_them_all_in_order(store: Store
                                                                         ) -> None:
    """Rows go in as multi-row INSERTs of ``INSERT_ROWS``: 2 full ones and a last row here,
    text and packed frames mixed, every value where it belongs."""
    from pidlab.service.store.sessions import INSERT_ROWS
    sid = _make(store)
    n = 2 * INSERT_ROWS + 1
    eps = [EpisodeRow(i, 0.5 * i, {"Kp": [[float(i)]]},
                      f'{{"index":{i}}}' if i % 2 else bytes([i % 256]) * 3) for i in range(1, n + 1)]
    store.sessions.save(sid, updated_at=2.0, episodes=eps[:7])  # and a second save appends
    store.sessions.save(sid, updated_at=3.0, episodes=eps[7:])
    row = store.sessions.get(sid)
    assert row is not None and row.n_episodes == n and row.updated_at == 3.0
    assert store.sessions.episodes(sid) == [
        {"index": i, "cost": 0.5 * i, "gains": {"Kp": [[float(i)]]}} for i in range(1, n + 1)]
    conn = sqlite3.connect(store.path)
    try:
        frames = [r[0] for r in conn.execute(
            "SELECT frame FROM episodes WHERE session_id = ? ORDER BY idx", (sid,))]
    finally:
        conn.close()
    assert frames == [e.frame for e in eps]


def test_session_round_trip(store: Store) -> None:
    sid = _make(store)
    row = store.sessions.get(sid)
    assert row is not None
    assert (row.owner, row.status, row.reason, row.n_episodes) == ("alice", "queued", None, 0)
    assert row.summary == SUMMARY
    setup_before, _ = _columns(store, sid)
    eps = [EpisodeRow(i, 10.0 - i, {"Kp": [[float(i)]]}, f'{{"index":{i}}}') for i in (1, 2, 3)]
    progress = {**SUMMARY, "gains": {"Kp": [[2.0]]}, "best_episode": 3, "best_cost": 7.0}
    store.sessions.save(sid, updated_at=2.0, episodes=eps, status=SessionStatus.RUNNING,
                        best=(3, 7.0), progress=progress)
    row = store.sessions.get(sid)
    assert row is not None
    assert (row.status, row.n_episodes, row.best_cost, row.best_episode) == ("running", 3, 7.0, 3)
    assert row.summary == progress
    setup_after, progress_text = _columns(store, sid)
    assert setup_after == setup_before  # the setup is written once, at creation
    assert "request" not in progress_text and "jacobian" not in progress_text
    assert store.sessions.frames(sid, limit=2) == ['{"index":1}', '{"index":2}']
    assert store.sessions.frames(sid, after=2) == ['{"index":3}']
    assert store.sessions.episodes(sid) == [
        {"index": i, "cost": 10.0 - i, "gains": {"Kp": [[float(i)]]}} for i in (1, 2, 3)
    ]
    store.sessions.save(sid, status=SessionStatus.CONVERGED, reason="done", updated_at=3.0,
                        episodes=[EpisodeRow(4, 1.0, {"Kp": [[3.0]]}, "{}")],
                        best_trajectory={"t": [0.0, 0.1]}, best=(4, 1.0))
    row = store.sessions.get(sid)
    assert row is not None
    assert (row.status, row.reason, row.n_episodes, row.best_episode) == ("converged", "done", 4, 4)
    assert store.sessions.best_trajectory(sid) == {"t": [0.0, 0.1]}
    assert store.sessions.owner(sid) == "alice"
    assert store.sessions.delete(sid)
    assert store.sessions.get(sid) is None and store.sessions.episodes(sid) == []
    assert not store.sessions.delete(sid)


def test_frames_are_read_in_pages(store: Store) -> None:
    sid = _make(store)
    store.sessions.save(sid, updated_at=2.0, episodes=[
        EpisodeRow(i, 1.0, {}, f"f{i}") for i in range(1, 11)])
    pages = list(store.sessions.frame_pages(sid, count=-1, page=3))
    assert [len(p) for p in pages] == [3, 3, 3, 1]
    assert [f for p in pages for _, f in p] == [f"f{i}" for i in range(1, 11)]
    assert [f for p in store.sessions.frame_pages(sid, count=5, page=3) for _, f in p] == \
        [f"f{i}" for i in range(1, 6)]
    assert list(store.sessions.frame_pages(sid, count=0)) == []


def test_listing_is_newest_first_and_per_owner(store: Store) -> None:
    a1 = _make(store, "alice", 1.0)
    b1 = _make(store, "bob", 2.0)
    a2 = _make(store, "alice", 3.0)
    assert [s.id for s in store.sessions.recent(owner="alice", limit=10)] == [a2, a1]
    assert [s.id for s in store.sessions.recent(owner=None, limit=10)] == [a2, b1, a1]
    assert [s.id for s in store.sessions.recent(owner=None, limit=1)] == [a2]


def test_recovery_marks_unfinished_sessions_failed(tmp_path: Path) -> None:
    store = Store(tmp_path / "db.sqlite3")
    running, queued, done = _make(store), _make(store), _make(store)
    store.sessions.save(running, updated_at=2.0, status=SessionStatus.RUNNING)
    store.sessions.save(done, status=SessionStatus.MAX_EPISODES, reason="52 episodes",
                        updated_at=2.0)
    store.close()
    store = Store(tmp_path / "db.sqlite3")  # a new server on the same data dir
    assert store.sessions.recover_interrupted(now=5.0, running_reason="r", queued_reason="q") == 2
    rows = {sid: store.sessions.get(sid) for sid in (running, queued, done)}
    states = {sid: (r.status, r.reason) for sid, r in rows.items() if r is not None}
    assert states == {running: ("failed", "r"), queued: ("failed", "q"),
                      done: ("max_episodes", "52 episodes")}
    store.close()


def test_secret_is_stable_across_restarts(tmp_path: Path) -> None:
    s1 = Store(tmp_path / "db.sqlite3")
    first = s1.secret()
    s1.close()
    s2 = Store(tmp_path / "db.sqlite3")
    assert s2.secret() == first and len(first) == 32
    s2.close()


def test_saved_results_and_names(store: Store) -> None:
    store.results.save("probe", "p1", owner="alice", plant="catamaran", created_at=1.0,
                       result={"jacobian": [[1.0]]})
    store.results.save("simulation", "s1", owner="bob", plant="catamaran", created_at=2.0,
                       result={"t": [0.0]})
    found = store.results.get("probe", "p1")
    assert found is not None and found[0].owner == "alice" and found[1] == '{"jacobian":[[1.0]]}'
    assert store.results.get("simulation", "p1") is None
    assert store.results.owner("probe", "p1") == "alice"
    assert store.results.usage("alice") == (1, len('{"jacobian":[[1.0]]}'))
    assert [r.id for r in store.results.recent("probe", owner=None, limit=5)] == ["p1"]
    assert store.results.recent("simulation", owner="alice", limit=5) == []
    assert store.results.delete("probe", "p1") and not store.results.delete("probe", "p1")
    store.names.set("alice", "Alice", now=1.0)
    store.names.set("alice", "Alice B", now=2.0)
    assert store.names.get("alice") == "Alice B"
    assert store.names.many(["alice", "bob"]) == {"alice": "Alice B"}
    store.names.set("alice", None, now=3.0)
    assert store.names.get("alice") is None


def test_result_quotas_per_owner(tmp_path: Path) -> None:
    store = Store(tmp_path / "db.sqlite3", max_results_per_owner=2, max_result_bytes_per_owner=100)
    body = {"x": "a" * 30}  # 38 bytes of JSON
    store.results.save("probe", "1", owner="alice", plant="p", created_at=1.0, result=body)
    store.results.save("probe", "2", owner="alice", plant="p", created_at=1.0, result=body)
    with pytest.raises(QuotaExceeded) as count:
        store.results.save("probe", "3", owner="alice", plant="p", created_at=1.0, result=body)
    assert count.value.status == 429 and "(2)" in count.value.message
    store.results.save("probe", "4", owner="bob", plant="p", created_at=1.0, result=body)  # own quota
    with pytest.raises(QuotaExceeded) as big:
        store.results.save("probe", "5", owner="carol", plant="p", created_at=1.0,
                           result={"x": "a" * 200})
    assert big.value.status == 413
    store.results.delete("probe", "1")
    with pytest.raises(QuotaExceeded) as total:  # 38 + 70 bytes > 100
        store.results.save("probe", "6", owner="alice", plant="p", created_at=1.0,
                           result={"x": "a" * 62})
    assert total.value.status == 413 and "MB" in total.value.message
    assert store.results.usage("alice")[0] == 1
    store.close()


def test_space_is_reclaimed_after_deletes(store: Store) -> None:
    sid = _make(store)
    frame = "x" * 50_000
    store.sessions.save(sid, updated_at=2.0,
                        episodes=[EpisodeRow(i, 1.0, {}, frame) for i in range(1, 201)])
    big = store.path.stat().st_size + Path(f"{store.path}-wal").stat().st_size
    store.sessions.delete(sid)
    assert store.db.reclaim() > 0  # there were free pages
    conn = sqlite3.connect(store.path)
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    free = conn.execute("PRAGMA freelist_count").fetchone()[0]
    conn.close()
    assert free == 0
    assert store.path.stat().st_size < big / 10  # 10 MB of frames gone from the file


def test_many_threads_writing_and_reading_never_lock(store: Store) -> None:
    errors: list[BaseException] = []
    ids = [_make(store) for _ in range(8)]

    def work(sid: str) -> None:
        try:
            for i in range(1, 41):
                store.sessions.save(sid, updated_at=float(i),
                                    episodes=[EpisodeRow(i, 1.0, {}, "{}")])
                store.sessions.get(sid)
                store.sessions.recent(owner=None, limit=50)
        except BaseException as exc:  # noqa: BLE001 - collected and asserted below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(sid,)) for sid in ids]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert [store.sessions.get(sid).n_episodes for sid in ids] == [40] * 8  # type: ignore[union-attr]
    assert store.integrity_check() == "ok"


def test_database_uses_wal(store: Store) -> None:
    conn = sqlite3.connect(store.path)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("PRAGMA auto_vacuum").fetchone()[0] == 2  # incremental
    conn.close()


def test_the_best_trajectory_is_stored_packed_and_read_as_its_json(store: Store) -> None:
    """A real full-resolution run comes back as the lists its JSON would give, exactly;
    one stored as text by an earlier version reads as it is; NaN is refused."""
    import json

    from pidlab.core import jobs
    from pidlab.encoding import NonFiniteError, dumps

    run = jobs.prepare_session({"plant": "catamaran", "max_episodes": 2})
    for _ in run:
        pass
    run.outcome()
    trajectory = run.best_trajectory()
    assert trajectory is not None and trajectory["y"].dtype.kind == "f"
    sid = _make(store)
    store.sessions.save(sid, updated_at=2.0, best_trajectory=trajectory)
    assert store.sessions.best_trajectory(sid) == json.loads(dumps(trajectory))
    conn = sqlite3.connect(store.path)
    try:
        kind, size = conn.execute("SELECT typeof(best_trajectory), length(best_trajectory) "
                                  "FROM sessions WHERE id = ?", (sid,)).fetchone()
        assert kind == "blob" and size < 0.6 * len(dumps(trajectory))
        conn.execute("UPDATE sessions SET best_trajectory = ? WHERE id = ?",
                     ('{"t":[0.0,0.5],"y":[[1.0],[2.0]]}', sid))
        conn.commit()
    finally:
        conn.close()
    assert store.sessions.best_trajectory(sid) == {"t": [0.0, 0.5], "y": [[1.0], [2.0]]}
    with pytest.raises(NonFiniteError):
        store.sessions.save(sid, updated_at=3.0,
                            best_trajectory={**trajectory, "y": trajectory["y"] * float("nan")})


def test_closing_leaves_a_borrowed_reader_open_until_it_is_given_back(tmp_path: Path) -> None:
    """A worker may still be reading when the server closes the store: its query finishes
    (closing the connection under it crashed the interpreter), then the connection is
    closed, and nothing more is lent."""
    s = Store(tmp_path / "db.sqlite3")
    sid = _make(s)
    borrowed, closed, done = threading.Event(), threading.Event(), []

    def reader() -> None:
        with s.db.read() as conn:
            borrowed.set()
            closed.wait(30)
            done.append(conn.execute("SELECT id FROM sessions").fetchone()[0])
        done.append(conn)

    t = threading.Thread(target=reader)
    t.start()
    assert borrowed.wait(30)
    with s.db.read():
        pass  # an idle reader in the pool, closed by close()
    s.close()
    closed.set()
    t.join(30)
    assert done[0] == sid
    with pytest.raises(sqlite3.ProgrammingError):  # closed once given back
        done[1].execute("SELECT 1")
    with pytest.raises(RuntimeError, match="closed"), s.db.read():
        pass
    assert s.db._all_readers == []
