"""Session statuses: the one list shared by the core, the service, the API and the page.

A session is ``queued`` until a worker takes it, ``running`` while its episodes run, and
then ends in exactly one of the terminal statuses. The values are the strings of the
public contract (``docs/api.md``); the page keeps the same list in
``frontend/js/status.js``, and a test keeps the two equal.
"""

from __future__ import annotations

from enum import Enum


class SessionStatus(str, Enum):
    QUEUED = "queued"
    RUNNING = "running"
    CONVERGED = "converged"
    MAX_EPISODES = "max_episodes"
    STOPPED = "stopped"
    DIVERGED = "diverged"
    FAILED = "failed"

    def __str__(self) -> str:  # so f-strings and JSON show the contract's word
        return self.value

    @property
    def terminal(self) -> bool:
        return self not in (SessionStatus.QUEUED, SessionStatus.RUNNING)


TERMINAL = frozenset(s for s in SessionStatus if s.terminal)
