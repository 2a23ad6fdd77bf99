"""The SQLite store: round trips, ordering, recovery, concurrent writers."""

from __future__ import annotations

import sqlite3
import threading
from pathlib import Path

import pytest

from pidlab.service.store import EpisodeRow, Store, new_id


@pytest.fixture
def store(tmp_path: Path):
    s = Store(tmp_path / "db.sqlite3")
    yield s
    s.close()


def _make(store: Store, owner: str = "alice", at: float = 1.0) -> str:
    sid = new_id()
    store.create_session(
        sid, owner=owner, plant="catamaran", created_at=at,
        summary={"request": {"plant": "catamaran", "eta": 1.0},
                 "jacobian": [[1.0, 2.0], [3.0, 4.0]]},
    )
    return sid


def test_session_ids_are_long_and_distinct() -> None:
    ids = {new_id() for _ in range(1000)}
    assert len(ids) == 1000
    assert all(len(i) >= 32 for i in ids)  # 24 bytes of randomness in base64


def test_session_round_trip(store: Store) -> None:
    sid = _make(store)
    row = store.get_session(sid)
    assert row is not None
    assert (row.owner, row.status, row.reason, row.n_episodes) == ("alice", "queued", None, 0)
    assert row.summary == {"request": {"plant": "catamaran", "eta": 1.0},
                           "jacobian": [[1.0, 2.0], [3.0, 4.0]]}
    eps = [EpisodeRow(i, 10.0 - i, {"Kp": [[float(i)]]}, f'{{"index":{i}}}') for i in range(3)]
    store.record_progress(sid, updated_at=2.0, episodes=eps, status="running",
                          best=(2, 8.0), summary={"gains": 2})
    row = store.get_session(sid)
    assert row is not None
    assert (row.status, row.n_episodes, row.best_cost, row.best_episode) == ("running", 3, 8.0, 2)
    assert row.summary == {"gains": 2}
    assert store.frames(sid, limit=2) == ['{"index":0}', '{"index":1}']
    assert store.episodes(sid) == [
        {"index": i, "cost": 10.0 - i, "gains": {"Kp": [[float(i)]]}} for i in range(3)
    ]
    assert store.frames(sid) == [f'{{"index":{i}}}' for i in range(3)]
    store.finish_session(sid, status="converged", reason="done", updated_at=3.0,
                         episodes=[EpisodeRow(3, 1.0, {"Kp": [[3.0]]}, "{}")],
                         document={"id": sid, "status": "converged"},
                         best_trajectory={"t": [0.0, 0.1]}, best=(3, 1.0), summary={})
    row = store.get_session(sid)
    assert row is not None
    assert (row.status, row.reason, row.n_episodes, row.best_episode) == ("converged", "done", 4, 3)
    assert row.document == {"id": sid, "status": "converged"}
    assert store.best_trajectory(sid) == {"t": [0.0, 0.1]}
    assert store.delete_session(sid)
    assert store.get_session(sid) is None and store.episodes(sid) == []
    assert not store.delete_session(sid)


def test_listing_is_newest_first_and_per_owner(store: Store) -> None:
    a1 = _make(store, "alice", 1.0)
    b1 = _make(store, "bob", 2.0)
    a2 = _make(store, "alice", 3.0)
    assert [s.id for s in store.list_sessions(owner="alice", limit=10)] == [a2, a1]
    assert [s.id for s in store.list_sessions(owner=None, limit=10)] == [a2, b1, a1]
    assert [s.id for s in store.list_sessions(owner=None, limit=1)] == [a2]


def test_recovery_marks_unfinished_sessions_failed(tmp_path: Path) -> None:
    store = Store(tmp_path / "db.sqlite3")
    running, queued, done = _make(store), _make(store), _make(store)
    store.record_progress(running, updated_at=2.0, status="running")
    store.finish_session(done, status="max_episodes", reason="52 episodes", updated_at=2.0,
                         episodes=[], document=None, best_trajectory=None, best=None,
                         summary={})
    store.close()
    store = Store(tmp_path / "db.sqlite3")  # a new server on the same data dir
    assert store.recover_interrupted(now=5.0, running_reason="r", queued_reason="q") == 2
    states = {sid: (store.get_session(sid).status, store.get_session(sid).reason)  # type: ignore[union-attr]
              for sid in (running, queued, done)}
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
    store.save_result("probe", "p1", owner="alice", plant="catamaran", created_at=1.0,
                      result={"jacobian": [[1.0]]})
    store.save_result("simulation", "s1", owner="bob", plant="catamaran", created_at=2.0,
                      result={"t": [0.0]})
    found = store.get_result("probe", "p1")
    assert found is not None and found[0].owner == "alice" and found[1] == '{"jacobian":[[1.0]]}'
    assert store.get_result("simulation", "p1") is None
    assert [r.id for r in store.list_results("probe", owner=None, limit=5)] == ["p1"]
    assert store.list_results("simulation", owner="alice", limit=5) == []
    assert store.delete_result("probe", "p1") and not store.delete_result("probe", "p1")
    store.set_display_name("alice", "Alice", now=1.0)
    store.set_display_name("alice", "Alice B", now=2.0)
    assert store.display_name("alice") == "Alice B"
    assert store.display_names(["alice", "bob"]) == {"alice": "Alice B"}
    store.set_display_name("alice", None, now=3.0)
    assert store.display_name("alice") is None


def test_many_threads_writing_and_reading_never_lock(store: Store) -> None:
    errors: list[BaseException] = []
    ids = [_make(store) for _ in range(8)]

    def work(sid: str) -> None:
        try:
            for i in range(40):
                store.record_progress(sid, updated_at=float(i),
                                      episodes=[EpisodeRow(i, 1.0, {}, "{}")])
                store.get_session(sid)
                store.list_sessions(owner=None, limit=50)
        except BaseException as exc:  # noqa: BLE001 - collected and asserted below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(sid,)) for sid in ids]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert all(store.get_session(sid).n_episodes == 40 for sid in ids)  # type: ignore[union-attr]
    assert store.integrity_check() == "ok"


def test_database_uses_wal(store: Store) -> None:
    conn = sqlite3.connect(store.path)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    conn.close()
