"""Hub fan-out between a worker thread and event loops, and the per-identity stream cap."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable, Coroutine
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pytest

from pidlab.service.hub import Draining, Hub, StreamLimit, SubscriberDropped


def run_loop(main: Callable[[], Coroutine[Any, Any, None]]) -> None:
    """Run ``main()`` on a fresh event loop in its own thread: the browser tests' Playwright
    keeps a loop running in the main thread for the whole session, and asyncio.run refuses
    to start inside it."""
    with ThreadPoolExecutor(max_workers=1) as pool:
        pool.submit(lambda: asyncio.run(main())).result()


async def _drain(sub) -> list[str]:  # type: ignore[no-untyped-def]
    out = []
    while True:
        text, end = await sub.next()
        out.append(text)
        if end:
            return out


def test_hub_backlog_then_live_frames_in_order() -> None:
    async def main() -> None:
        hub = Hub()
        hub.publish("f0")
        n_stored, backlog, early = hub.subscribe(limit=100)
        assert (n_stored, [f.live for f in backlog]) == (0, ["f0"])

        def worker() -> None:
            for i in range(1, 50):
                hub.publish(f"f{i}")
            hub.close("end")

        t = threading.Thread(target=worker)
        t.start()
        got = await _drain(early)
        t.join()
        assert got == [f"f{i}" for i in range(1, 50)] + ["end"]
        hub.persisted(30)  # the store has the first 30: the hub lets them go
        n_stored, late_backlog, late = hub.subscribe(limit=1)  # after the end: backlog + end
        assert n_stored == 30 and [f.live for f in late_backlog] == [f"f{i}" for i in range(30, 50)]
        assert hub.n_frames == 50
        assert await _drain(late) == ["end"]

    run_loop(main)


def test_hub_drops_a_full_subscriber_without_blocking_others() -> None:
    async def main() -> None:
        hub = Hub()
        *_, slow = hub.subscribe(limit=3)
        *_, fast = hub.subscribe(limit=1000)

        def worker() -> None:  # publishing never waits for a reader
            for i in range(20):
                hub.publish(f"f{i}")
            hub.close("end")

        t = threading.Thread(target=worker)
        t.start()
        t.join()  # finished although nobody has read anything yet
        got = await _drain(fast)  # the slow one never reads, the fast one still gets all
        assert got == [f"f{i}" for i in range(20)] + ["end"]
        with pytest.raises(SubscriberDropped):
            await slow.next()

    run_loop(main)


def test_stream_limit_per_identity() -> None:
    limit = StreamLimit(2)
    assert limit.open("alice") and limit.open("alice")
    assert not limit.open("alice")  # the third is refused and not counted
    assert limit.open("bob")
    limit.close("alice")
    assert limit.count("alice") == 1 and limit.open("alice")
    for _ in range(3):
        limit.close("bob")  # closing more than opened never goes negative
    assert limit.count("bob") == 0 and limit.open("bob")


def test_ready_hands_over_what_is_waiting_without_waiting() -> None:
    """The live stream takes a waiting frame without a task: ``ready`` is ``next`` that
    does not wait (None when nothing waits)."""
    async def main() -> None:
        hub = Hub()
        *_, sub = hub.subscribe(limit=10)
        *_, small = hub.subscribe(limit=1)
        assert sub.ready() is None
        hub.publish("f0")
        hub.publish("f1")
        await asyncio.sleep(0)  # the offers run on this loop
        assert sub.ready() == ("f0", False)
        assert await sub.next() == ("f1", False)
        assert sub.ready() is None
        hub.close("end")
        await asyncio.sleep(0)
        assert sub.ready() == ("end", True) and sub.ready() == ("end", True)
        with pytest.raises(SubscriberDropped):  # two frames for a queue of one
            small.ready()

    run_loop(main)


def test_frames_published_together_arrive_in_order_with_one_wake_up_each() -> None:
    """A batch of episodes is handed over at once: one call on each reader's loop, frames in
    order, and a reader whose queue the batch overflows is dropped, as with single frames."""
    async def main() -> None:
        hub = Hub()
        *_, sub = hub.subscribe(limit=10)
        *_, small = hub.subscribe(limit=2)
        loop = asyncio.get_running_loop()
        calls = []
        original = loop.call_soon_threadsafe

        def counting(callback, *args):  # type: ignore[no-untyped-def]
            calls.append(callback.__name__)
            return original(callback, *args)

        loop.call_soon_threadsafe = counting  # type: ignore[method-assign]
        try:
            hub.publish("f0", "f1", "f2")
            hub.publish()  # nothing: no wake-up
        finally:
            loop.call_soon_threadsafe = original  # type: ignore[method-assign]
        assert calls == ["_offer", "_offer"]  # one per reader, for three frames
        assert [await sub.next() for _ in range(3)] == [("f0", False), ("f1", False),
                                                         ("f2", False)]
        assert hub.n_frames == 3
        with pytest.raises(SubscriberDropped):
            await small.next()

    run_loop(main)


def test_an_end_watcher_wakes_once_at_the_end_and_not_for_frames() -> None:
    """A read waiting for a session's end (``?wait=``) is woken by the end only: frames
    published meanwhile make no call on its loop; one forgotten before the end never wakes."""
    async def main() -> None:
        hub = Hub()
        watcher, forgotten = hub.watch_end(), hub.watch_end()
        hub.unsubscribe(forgotten)
        loop = asyncio.get_running_loop()
        calls = []
        original = loop.call_soon_threadsafe

        def counting(callback, *args):  # type: ignore[no-untyped-def]
            calls.append(callback)
            return original(callback, *args)

        loop.call_soon_threadsafe = counting  # type: ignore[method-assign]
        try:
            worker = threading.Thread(target=lambda: [hub.publish(f"f{i}") for i in range(20)])
            worker.start()
            worker.join()
            assert calls == [] and not watcher.wakeup.is_set()
            closing = threading.Thread(target=hub.close, args=("end",))
            closing.start()
            closing.join()
        finally:
            loop.call_soon_threadsafe = original  # type: ignore[method-assign]
        await asyncio.wait_for(watcher.wakeup.wait(), 10)
        assert calls == [watcher.wakeup.set]  # one call, for the one still watching
        assert not forgotten.wakeup.is_set()
        assert hub.watch_end().wakeup.is_set()  # after the end: set at once

    run_loop(main)


def test_draining_wakes_whoever_waits_now_or_later() -> None:
    async def main() -> None:
        draining = Draining()
        waiting, gone = asyncio.Event(), asyncio.Event()
        draining.add(waiting)
        draining.add(gone)
        draining.discard(gone)
        assert not waiting.is_set()
        draining.start()
        assert waiting.is_set() and not gone.is_set()
        late = asyncio.Event()
        draining.add(late)  # the shutdown has started: set at once
        assert late.is_set()

    run_loop(main)
