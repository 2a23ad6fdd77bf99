"""The fair scheduler, as plain data with a hand-driven clock."""

from __future__ import annotations

from pidlab.service.scheduler import AGING_SECONDS, FairScheduler, Ticket

from .fakes import FakeClock


def make(slots: int = 2, light: float = 10.0) -> tuple[FairScheduler, FakeClock]:
    clock = FakeClock(0.0)
    return FairScheduler(slots, light, clock.monotonic), clock


def ids(tickets: list[Ticket]) -> list[str]:
    return [t.id for t in tickets]


def test_one_running_session_per_owner() -> None:
    s, clock = make(slots=2)
    s.add(Ticket("a1", "alice", 100, clock.now))
    s.add(Ticket("a2", "alice", 100, clock.now))
    assert ids(s.pick()) == ["a1"]  # a free place stays free rather than alice taking both
    assert s.n_running == 1 and s.n_waiting == 1
    s.add(Ticket("b1", "bob", 500, clock.now))
    assert ids(s.pick()) == ["b1"]
    s.done("a1")
    assert ids(s.pick()) == ["a2"]


def test_cheapest_first_and_positions() -> None:
    s, clock = make(slots=1, light=0)
    s.add(Ticket("run", "zed", 1, clock.now))
    s.pick()
    for name, cost in (("heavy", 1000), ("mid", 100), ("light", 1)):
        s.add(Ticket(name, name, cost, clock.now))
    assert [s.position(n) for n in ("light", "mid", "heavy", "run")] == [1, 2, 3, None]
    s.done("run")
    assert ids(s.pick()) == ["light"]


def test_aging_lets_a_heavy_session_through() -> None:
    s, clock = make(slots=1, light=0)
    s.add(Ticket("run", "zed", 1, clock.now))
    s.pick()
    s.add(Ticket("heavy", "hal", 64.0, clock.now))
    clock.advance(6 * AGING_SECONDS)  # its priority doubled six times: 64 → 1
    s.add(Ticket("light", "lea", 2.0, clock.now))
    assert s.position("heavy") == 1
    s.done("run")
    assert ids(s.pick()) == ["heavy"]


def test_express_place_for_light_sessions_only() -> None:
    s, clock = make(slots=1, light=10.0)
    s.add(Ticket("h1", "alice", 1000, clock.now))
    s.add(Ticket("h2", "bob", 1000, clock.now))
    s.add(Ticket("l1", "carol", 5, clock.now))
    s.add(Ticket("l2", "dave", 5, clock.now))
    started = ids(s.pick())
    # the light one first on the regular place, the next light one on the express place
    assert started == ["l1", "l2"]
    s.done("l1")
    s.done("l2")
    assert ids(s.pick()) == ["h1"]  # h2 may not take the express place: it is heavy
    s.add(Ticket("l3", "erin", 5, clock.now))
    assert ids(s.pick()) == ["l3"]  # a light one never waits behind the heavy ones
    assert s.n_running == 2 and s.n_waiting == 1


def test_owner_totals_and_discard() -> None:
    s, clock = make()
    s.add(Ticket("a1", "alice", 100, clock.now))
    s.add(Ticket("a2", "alice", 50, clock.now))
    s.pick()
    assert s.owner_cost("alice") == 150 and s.owner_count("alice") == 2
    # the cheaper one runs; the other waits and may be discarded, once
    assert s.discard("a1") and not s.discard("a1") and not s.discard("a2")
    assert s.owner_count("alice") == 1
