"""Which waiting session runs next: one per owner, cheapest first, aging, an express slot.

The pool has ``slots`` regular places and one **express** place. A session's cost is
``states × samples per episode × episodes`` (the work of its kernel, up to a constant).

1. **One running session per owner.** A session whose owner already has one running waits,
   whatever the free capacity; so one person's sessions never take both slots.
2. **Cheapest first, with aging.** Among the sessions that may start, the one with the
   smallest ``cost / 2 ** (waited / AGING_SECONDS)`` goes first: light sessions overtake
   heavy ones, and a heavy one's priority doubles every ``AGING_SECONDS`` it waits, so it
   is not starved by a stream of light ones. Ties go to the earlier submission.
3. **Express place.** A session of cost at most ``light_cost`` may also start on the
   express place when the regular places are all busy, so a light session never waits
   behind classmates' heavy ones, only behind at most one other light session.

The scheduler is plain data (no threads); the session manager calls it under its lock
whenever a place frees or a session arrives, and hands what it picks to its executor.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

AGING_SECONDS = 30.0
#: Sessions of at most this cost (about 0.1 s of one core) may use the express place.
LIGHT_COST = 2_000_000.0


@dataclass(eq=False)
class Ticket:
    """A waiting session as the scheduler sees it."""

    id: str
    owner: str
    cost: float
    submitted: float  # monotonic seconds
    seq: int = 0
    express: bool = False  # set when it is started on the express place


@dataclass
class FairScheduler:
    """Waiting tickets and the places in use."""

    slots: int
    light_cost: float
    clock: Callable[[], float]
    _waiting: list[Ticket] = field(default_factory=list)
    _running: dict[str, Ticket] = field(default_factory=dict)
    _seq: int = 0

    # -- state -----------------------------------------------------------------
    @property
    def n_waiting(self) -> int:
        return len(self._waiting)

    @property
    def n_running(self) -> int:
        return len(self._running)

    def add(self, ticket: Ticket) -> None:
        self._seq += 1
        ticket.seq = self._seq
        self._waiting.append(ticket)

    def discard(self, ticket_id: str) -> bool:
        """Forget a waiting ticket (stopped or deleted before it started)."""
        for i, t in enumerate(self._waiting):
            if t.id == ticket_id:
                del self._waiting[i]
                return True
        return False

    def done(self, ticket_id: str) -> None:
        """A started session ended: its place is free."""
        self._running.pop(ticket_id, None)

    def is_waiting(self, ticket_id: str) -> bool:
        return any(t.id == ticket_id for t in self._waiting)

    def is_running(self, ticket_id: str) -> bool:
        """Picked to run and not done yet."""
        return ticket_id in self._running

    # -- decisions ---------------------------------------------------------------
    def _priority(self, t: Ticket, now: float) -> tuple[float, int]:
        waited = max(0.0, now - t.submitted)
        return t.cost / 2.0 ** (waited / AGING_SECONDS), t.seq

    def order(self) -> list[Ticket]:
        """Waiting tickets in the order they would start if every owner were free."""
        now = self.clock()
        return sorted(self._waiting, key=lambda t: self._priority(t, now))

    def position(self, ticket_id: str) -> int | None:
        """1-based place in :meth:`order`, or ``None`` if not waiting."""
        for i, t in enumerate(self.order(), start=1):
            if t.id == ticket_id:
                return i
        return None

    def pick(self) -> list[Ticket]:
        """Start what may start now; the picked tickets are marked running."""
        busy_owners = {t.owner for t in self._running.values()}
        regular = sum(1 for t in self._running.values() if not t.express)
        express = self.n_running - regular
        picked = []
        for t in self.order():
            if t.owner in busy_owners:
                continue
            if regular < self.slots:
                regular += 1
            elif express < 1 and t.cost <= self.light_cost:
                t.express = True
                express += 1
            else:
                continue
            picked.append(t)
            busy_owners.add(t.owner)
        for t in picked:
            self._waiting.remove(t)
            self._running[t.id] = t
        return picked

    def owner_cost(self, owner: str) -> float:
        """Total cost of ``owner``'s waiting and running sessions."""
        return sum(t.cost for t in self._tickets() if t.owner == owner)

    def owner_count(self, owner: str) -> int:
        return sum(1 for t in self._tickets() if t.owner == owner)

    def _tickets(self) -> Iterable[Ticket]:
        yield from self._waiting
        yield from self._running.values()
