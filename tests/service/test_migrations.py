"""Ordered migrations: a database written by the v1 code opens, migrates and reads the same.

``fixtures/v1.sqlite`` was written by the store and session manager of schema version 1
(``fixtures/make_v1.py``, run on that code); ``v1.expected.json`` holds what that code
read back from it. The test copies the file, opens it with today's code and compares.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sqlite3
from pathlib import Path
from typing import Any

import pytest

from pidlab.core import jobs
from pidlab.service.sessions import stored_view
from pidlab.service.store import Store, migrations

FIXTURES = Path(__file__).resolve().parent / "fixtures"


def digest(value: object) -> str:
    text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@pytest.fixture
def v1(tmp_path: Path) -> Path:
    path = tmp_path / "pidlab.sqlite3"
    shutil.copyfile(FIXTURES / "v1.sqlite", path)
    return path


@pytest.fixture
def expected() -> dict[str, Any]:
    data: dict[str, Any] = json.loads((FIXTURES / "v1.expected.json").read_text())
    return data


def test_fixture_is_a_version_1_database(v1: Path) -> None:
    conn = sqlite3.connect(v1)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == 1
    columns = {r[1] for r in conn.execute("PRAGMA table_info(sessions)")}
    assert {"summary", "document"} <= columns
    conn.close()


def test_v1_database_migrates_and_reads_everything(v1: Path, expected: dict[str, Any]) -> None:
    store = Store(v1)
    try:
        conn = sqlite3.connect(v1)
        assert conn.execute("PRAGMA user_version").fetchone()[0] == migrations.LATEST
        assert conn.execute("PRAGMA auto_vacuum").fetchone()[0] == 2
        assert conn.execute("PRAGMA page_size").fetchone()[0] == 16384
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        columns = {r[1] for r in conn.execute("PRAGMA table_info(sessions)")}
        assert "document" not in columns and "summary" not in columns  # no full copy kept
        episodes_sql = conn.execute(
            "SELECT sql FROM sqlite_master WHERE type = 'table' AND name = 'episodes'").fetchone()[0]
        assert "WITHOUT ROWID" not in episodes_sql.upper()  # step 8: a rowid table
        assert [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE tbl_name = "
                                           "'episodes' AND type = 'index'")] \
            == ["sqlite_autoindex_episodes_1"]  # its (session_id, idx) key, unique
        assert conn.execute("PRAGMA freelist_count").fetchone()[0] == 0  # freed pages given back
        conn.close()
        assert store.integrity_check() == "ok"
        assert store.secret().hex() == expected["secret"]
        for sid, old in expected["sessions"].items():
            row = store.sessions.get(sid)
            assert row is not None
            old_row = old["row"]
            for name in ("owner", "plant", "status", "reason", "created_at", "updated_at",
                         "n_episodes", "best_cost", "best_episode"):
                assert getattr(row, name) == old_row[name], (sid, name)
            assert store.sessions.episodes(sid) == old["episodes"]
            assert digest(store.sessions.frames(sid)) == old["frames_sha256"]
            assert digest(store.sessions.best_trajectory(sid)) == old["best_trajectory_sha256"]
            # the session document: v1 stored the ended ones whole; now it is assembled
            old_doc = old_row["document"]
            doc = stored_view(row, store).document
            if old_doc is not None:
                assert doc == old_doc
            else:  # v1 rebuilt it from the summary and the episodes, as now
                assert doc == jobs.session_document(
                    sid, status=old_row["status"], reason=old_row["reason"],
                    episodes=old["episodes"], summary=old_row["summary"])
                assert row.summary == old_row["summary"]
        finished = store.sessions.get(expected["finished"])
        assert finished is not None and finished.summary["comparison"] is not None
        for kind, rid in (("probe", "probe-1"), ("simulation", "sim-1")):
            found = store.results.get(kind, rid)  # type: ignore[arg-type]
            assert found is not None and json.loads(found[1]) == expected["results"][rid]
        assert store.results.usage("alice") == (1, len(store.results.get("probe", "probe-1")[1]))  # type: ignore[index]
        assert store.names.get("alice") == expected["names"]["alice"]
    finally:
        store.close()
    again = Store(v1)  # opening a migrated database applies nothing
    again.close()


def test_migration_steps_apply_in_order_once(tmp_path: Path) -> None:
    conn = sqlite3.connect(tmp_path / "x.sqlite3", isolation_level=None)
    seen: list[int] = []
    steps = tuple(migrations.Step(v, f"step {v}", lambda c, v=v: seen.append(v)) for v in (1, 2, 3))
    assert migrations.migrate(conn, steps[:2]) == [1, 2]
    assert migrations.migrate(conn, steps) == [3]
    assert migrations.migrate(conn, steps) == []
    assert seen == [1, 2, 3] and migrations.version(conn) == 3
    conn.close()


def test_a_failing_step_leaves_the_previous_version(tmp_path: Path) -> None:
    conn = sqlite3.connect(tmp_path / "x.sqlite3", isolation_level=None)

    def broken(c: sqlite3.Connection) -> None:
        c.execute("CREATE TABLE half_done (x)")
        raise RuntimeError("boom")

    steps = (migrations.Step(1, "one", lambda c: None), migrations.Step(2, "broken", broken))
    with pytest.raises(RuntimeError):
        migrations.migrate(conn, steps)
    assert migrations.version(conn) == 1
    assert conn.execute("SELECT name FROM sqlite_master WHERE name = 'half_done'").fetchone() is None
    conn.close()


def test_a_newer_database_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "x.sqlite3"
    conn = sqlite3.connect(path)
    conn.execute(f"PRAGMA user_version = {migrations.LATEST + 1}")
    conn.close()
    with pytest.raises(migrations.NewerDatabase, match="newer"):
        Store(path)


def test_v1_database_gains_the_grid_jobs_table(v1: Path) -> None:
    """Step 6: finished sweeps and studies are kept (``store.grid``); a v1 file gets the table."""
    store = Store(v1)
    try:
        doc = {"kind": "sweep", "status": "finished", "rows": [{"index": 0, "best_cost": 0.5}]}
        store.grid.save("g1", kind="sweep", owner="alice", status="finished", created_at=1.0,
                        updated_at=2.0, document=doc)
        row = store.grid.get("g1")
        assert row is not None and row.document == doc and row.owner == "alice"
        assert store.grid.delete("g1") and store.grid.get("g1") is None
    finally:
        store.close()
