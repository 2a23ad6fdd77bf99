"""Packed episode frames: the text a reader gets is exactly the JSON of the frame's values."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
from tests.service.test_hub import run_loop

from pidlab.core import jobs
from pidlab.encoding import NonFiniteError, dumps, loads
from pidlab.service.hub import Hub
from pidlab.service.store import EpisodeRow, Store, new_id
from pidlab.service.store import frames as stored
from pidlab.service.store.frames import PackedFrame, pack, unpack


@pytest.fixture(scope="module")
def episode_frames() -> list[dict]:
    """Real frames of a short catamaran session, the first ones with per-sample gains."""
    run = jobs.prepare_session({"plant": "catamaran", "max_episodes": 4}, sample_gains=True)
    return [record.to_frame() for record in run]


def test_a_packed_frame_reads_back_as_the_json_of_its_values(episode_frames) -> None:
    for values in episode_frames:
        expected = dumps(values).decode()
        assert stored.text(pack(values)) == expected
        assert PackedFrame(values).text == expected
        back = unpack(pack(values))
        assert list(back) == list(values)  # key order: the text's order
        for key in ("t", "y", "u"):
            assert back[key].dtype == values[key].dtype
            np.testing.assert_array_equal(back[key], values[key])
    assert "sample_gains" in episode_frames[0]  # the nested arrays were covered too


def test_the_live_text_is_the_stored_text_without_the_per_sample_gains(episode_frames) -> None:
    """What the live stream sends: ``episode_text`` of the stored frame, byte for byte,
    made without formatting the gains (nor the stored text) when the frame carries them."""
    from pidlab.service.pacing import episode_text

    plain = {k: v for k, v in episode_frames[-1].items() if k != "sample_gains"}
    for values in [*episode_frames, plain]:
        live_first = PackedFrame(values)
        live = live_first.live
        assert live == episode_text(dumps(values).decode())
        assert "sample_gains" not in loads(live)
        if "sample_gains" in values:
            assert live_first._text is None  # the stored text was not made for it
        text_first = PackedFrame(values)
        assert text_first.text == dumps(values).decode() and text_first.live == live
    assert all("sample_gains" in v for v in episode_frames)


def test_packed_is_under_half_the_text(episode_frames) -> None:
    for values in episode_frames:
        assert len(pack(values)) < 0.5 * len(dumps(values))


def test_nested_dicts_lists_and_odd_arrays_round_trip() -> None:
    values = {"type": "episode", "index": 3, "gains": {"Kp": [[1.5, -2.0]], "Ki": [[0.0, 1e-9]]},
              "t": np.arange(5.0)[::2], "empty": np.zeros((0, 2)), "ints": np.arange(6).reshape(2, 3),
              "deep": {"a": {"b": np.array([[0.25]], dtype=np.float32)}}, "word": "text", "none": None}
    back = unpack(pack(values))
    assert dumps(back) == dumps(values)
    assert back["empty"].shape == (0, 2) and back["ints"].dtype == np.int64


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_a_non_finite_number_is_refused_when_packed(bad) -> None:
    with pytest.raises(NonFiniteError):
        pack({"y": np.array([[0.0, bad]], dtype=np.float32)})
    with pytest.raises(NonFiniteError):
        pack({"cost": bad, "y": np.zeros(2)})


def test_bytes_that_are_not_a_packed_frame_are_refused() -> None:
    blob = pack({"t": np.arange(4.0)})
    for broken in (b"XXXX" + blob[4:], blob[:-3], blob + b"\0"):
        with pytest.raises(ValueError):
            unpack(broken)


def test_text_frames_of_earlier_versions_are_read_as_they_are() -> None:
    assert stored.text('{"type":"episode","index":1}') == '{"type":"episode","index":1}'


def test_the_store_keeps_packed_frames_as_blobs_and_reads_them_as_text(tmp_path: Path,
                                                                       episode_frames) -> None:
    store = Store(tmp_path / "db.sqlite3")
    try:
        sid = new_id()
        store.sessions.create(sid, owner="alice", plant="catamaran", created_at=1.0,
                              summary={"request": {}})
        old_text = dumps(episode_frames[0]).decode()  # a frame stored as text, as before
        rows = [EpisodeRow(1, 1.0, {}, old_text)] + [
            EpisodeRow(i + 1, 1.0, {}, pack(v)) for i, v in enumerate(episode_frames[1:], 1)]
        store.sessions.save(sid, updated_at=2.0, episodes=rows)
        expected = [dumps(v).decode() for v in episode_frames]
        assert store.sessions.frames(sid) == expected
        assert [f for page in store.sessions.frame_pages(sid, count=-1, page=2)
                for _, f in page] == expected
        conn = sqlite3.connect(store.path)
        kinds = [k for (k,) in conn.execute(
            "SELECT typeof(frame) FROM episodes WHERE session_id = ? ORDER BY idx", (sid,))]
        conn.close()
        assert kinds == ["text"] + ["blob"] * (len(episode_frames) - 1)
    finally:
        store.close()


class _Counted:
    """A frame that counts how often its texts are made."""

    def __init__(self, text: str) -> None:
        self._text, self.made = text, 0

    @property
    def text(self) -> str:
        self.made += 1
        return self._text

    @property
    def live(self) -> str:
        self.made += 1
        return self._text


def test_the_hub_makes_a_frames_text_only_for_readers() -> None:
    async def main() -> None:
        hub = Hub()
        unread = _Counted('{"n":1}')
        hub.publish(unread)  # nobody subscribed: the text is not made
        assert unread.made == 0
        watcher = hub.watch()  # a paced reader reads by position, later: still not made
        hub.publish(_Counted('{"n":2}'))
        _, texts, _ = hub.snapshot(1, limit=1)
        assert texts == ['{"n":2}'] and unread.made == 0
        hub.unsubscribe(watcher)
        _, backlog, sub = hub.subscribe(limit=10)  # a late subscriber gets the backlog,
        assert unread.made == 0  # whose texts are made as each is sent
        assert [frame.live for frame in backlog] == ['{"n":1}', '{"n":2}'] and unread.made == 1
        read = _Counted('{"n":3}')
        hub.publish(read)  # made on the publishing thread for the subscriber
        assert read.made == 1
        assert await sub.next() == ('{"n":3}', False)
        hub.close('{"type":"end"}')
        assert await sub.next() == ('{"type":"end"}', True)

    run_loop(main)


def test_a_packed_frame_is_encoded_once_for_many_readers(episode_frames) -> None:
    async def main() -> None:
        hub = Hub()
        subs = [hub.subscribe(limit=10)[2] for _ in range(3)]
        frame = PackedFrame(episode_frames[1])
        hub.publish(frame)
        texts = [(await sub.next())[0] for sub in subs]
        assert texts[0] is texts[1] is texts[2]  # one string, made once
        assert loads(texts[0])["index"] == episode_frames[1]["index"]

    run_loop(main)


def _records(body: dict) -> list:
    return list(jobs.prepare_session(body, sample_gains=True))


@pytest.mark.parametrize("body", [
    {"plant": "catamaran", "max_episodes": 14},  # the first ten keep per-sample gains
    {"plant": "quadruple-tank", "max_episodes": 3},
    {"plant": "catamaran", "max_episodes": 2,  # fewer samples than the display's 300
     "scenario": {"duration": 2.0, "control_start": 0.5}},
])
def test_an_episode_packed_by_the_compiled_loop_is_the_general_packing(body) -> None:
    from pidlab.service.store.frames import pack_episode

    records = _records(body)
    assert any("sample_gains" in r.to_frame() for r in records)
    for record in records:
        assert record.trajectory.frame_block(300) is not None  # the compiled way was taken
        fast, general = pack_episode(record), PackedFrame(record.to_frame())
        assert fast.blob == general.blob
        made, unpacked = fast._frame(), unpack(fast.blob)  # its values, made without unpack
        assert list(made) == list(unpacked)
        for key in ("t", "y", "u"):
            assert made[key].dtype == unpacked[key].dtype
            np.testing.assert_array_equal(made[key], unpacked[key])
        assert fast.text == general.text and fast.live == general.live
        assert pack_episode(record).live == general.live  # the live text made first, too


def test_an_episode_the_compiled_loop_cannot_pack_goes_the_general_way() -> None:
    from pidlab.service.store.frames import pack_episode

    record = _records({"plant": "catamaran", "max_episodes": 1})[0]
    traj = record.trajectory
    big = traj.sample_gains.copy()
    big[0, 0, 0, 0] = 1e300  # past single precision: the frame keeps these gains in double
    record.trajectory = type(traj)(**{**traj.__dict__, "sample_gains": big})
    assert record.trajectory.frame_block(300) is None
    assert pack_episode(record).blob == pack(record.to_frame())
    assert unpack(pack_episode(record).blob)["sample_gains"]["Kp"].dtype == np.float64
    y = traj.y.copy()
    y[5, 0] = np.nan
    record.trajectory = type(traj)(**{**traj.__dict__, "y": y})
    assert record.trajectory.frame_block(300) is None
    with pytest.raises(NonFiniteError):
        pack_episode(record)
