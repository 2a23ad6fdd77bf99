"""Paced delivery of a session's stream: ``step`` frames at a pace a student can follow.

A session is computed at full speed on its worker; what it produced (the episode frames,
at display resolution) is kept in memory while it runs and in SQLite afterwards. Pacing
happens here, per subscriber, on the event loop: each episode frame is cut into ``step``
frames sent about :data:`FRAMES_PER_SECOND` times a second of wall time, then the episode
frame itself closes the episode. Nothing here holds a compute slot, and the step frames
are a pure function of the stored frame and the pace, so a live subscriber, a late one
and a replay of a finished session get the same frames.

Pace (the ``pace`` query parameter of the stream), a comma-separated schedule of parts
``SPEC[:N]``, each for the next ``N`` episodes (the last part for the rest):

- ``instant``: no step frames, every frame as soon as it can be sent;
- ``<f>x``: real time times ``f`` (``1x`` = one simulated second per wall second);
- ``<f>eps``: ``f`` episodes per second;
- ``<f>s``: ``f`` seconds of wall time per episode, whatever its simulated length;
- ``lab``: the page's default, ``3s:2,3eps``: the first two episodes step by step, three
  seconds each, then three episodes a second (the paper session in about 23 s).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pidlab.core.errors import ParameterError
from pidlab.core.learning import SAMPLE_GAINS
from pidlab.encoding import dumps

#: Step frames per second of wall time while an episode is delivered (fewer when the
#: episode has fewer samples at display resolution than that).
FRAMES_PER_SECOND = 25
#: Named paces.
NAMED = {"lab": "3s:2,3eps"}
MAX_FACTOR = 1e4
MAX_RATE = 1e3
MAX_SECONDS = 3600.0
_PART = re.compile(r"^(?P<value>\d+(?:\.\d*)?|\.\d+)(?P<unit>x|eps|s)(?::(?P<count>\d+))?$")


@dataclass(frozen=True)
class Part:
    """``unit`` ``"x"`` (real-time factor), ``"eps"`` (episodes per second), ``"s"`` (seconds
    per episode) or ``"instant"``."""

    unit: str
    value: float
    count: int | None


@dataclass(frozen=True)
class Pace:
    """A parsed pace: its parts in order, and how it was written (normalised)."""

    text: str
    parts: tuple[Part, ...]

    @property
    def instant(self) -> bool:
        return all(p.unit == "instant" for p in self.parts)

    def part(self, index: int) -> Part:
        """The part that paces episode ``index`` (from 1)."""
        seen = 0
        for p in self.parts:
            if p.count is None:
                return p
            seen += p.count
            if index <= seen:
                return p
        return self.parts[-1]

    def wall_seconds(self, index: int, span: float, duration: float) -> float:
        """Wall time for episode ``index`` covering ``span`` of an episode of ``duration`` s."""
        p = self.part(index)
        if p.unit == "x":
            return max(span, 0.0) / p.value
        if p.unit in ("eps", "s"):  # a diverging episode, cut short, takes its share
            share = min(1.0, max(span, 0.0) / duration) if duration > 0 else 1.0
            return share / p.value if p.unit == "eps" else share * p.value
        return 0.0


def parse_pace(text: str | None) -> Pace:
    """Parse a ``pace`` value; raise :class:`ParameterError` (``loc`` ``pace``) if malformed."""
    raw = (text or "instant").strip().lower()
    spec = NAMED.get(raw, raw)
    parts: list[Part] = []
    items = [s.strip() for s in spec.split(",")]
    for i, item in enumerate(items):
        last = i == len(items) - 1
        if item == "instant" or item.startswith("instant:"):
            count = item.partition(":")[2]
            parts.append(Part("instant", 0.0, int(count) if count.isdigit() and not last else None))
            continue
        m = _PART.match(item)
        if m is None:
            raise ParameterError(
                f"pace {text!r} is not understood: give instant, a real-time factor like 10x, "
                "episodes per second like 2eps, seconds per episode like 3s, or a schedule "
                "like 3s:2,3eps", ("pace",))
        value, unit = float(m["value"]), m["unit"]
        top = {"x": MAX_FACTOR, "eps": MAX_RATE, "s": MAX_SECONDS}[unit]
        if not 0 < value <= top:
            raise ParameterError(f"pace {item!r}: the number must be above 0 and at most {top:g}",
                                 ("pace",))
        count = m["count"]
        if count is not None and int(count) < 1:
            raise ParameterError(f"pace {item!r}: the episode count must be at least 1", ("pace",))
        parts.append(Part(unit, value, None if last or count is None else int(count)))
    return Pace(raw, tuple(parts))


def errors(y: Sequence[Sequence[float]], reference: Sequence[float]) -> list[list[float]]:
    """e = r − y per sample (the reference of a scenario is constant)."""
    return [[r - v for r, v in zip(reference, row, strict=False)] for row in y]


def with_errors(traj: dict[str, Any] | None, reference: Sequence[float]) -> dict[str, Any] | None:
    """``{t, y, u, e}`` of a display trajectory (``None`` stays ``None``)."""
    if traj is None:
        return None
    return {"t": traj.get("t", []), "y": traj.get("y", []), "u": traj.get("u", []),
            "e": errors(traj.get("y", []), reference)}


def span_of(t: Sequence[float]) -> float:
    """Simulated seconds a display trajectory covers, first sample to last."""
    if not t:
        return 0.0
    return float(t[-1]) - float(t[0])


def chunks(n_samples: int, wall: float) -> list[tuple[int, int]]:
    """(start, stop) sample ranges of the step frames of one episode delivered in ``wall`` s."""
    if n_samples <= 0:
        return []
    n = max(1, min(n_samples, math.ceil(wall * FRAMES_PER_SECOND)))
    bounds = [round(i * n_samples / n) for i in range(n + 1)]
    return [(a, b) for a, b in zip(bounds, bounds[1:], strict=False) if b > a]


def step_frame(episode: int, traj: dict[str, Any], e: list[list[float]], a: int, b: int,
               n: int) -> str:
    """One ``step`` frame: samples ``a:b`` of episode ``episode`` (``n`` samples in all).

    With the stored frame's per-sample gains (a learning episode's, :data:`SAMPLE_GAINS`)
    it carries ``gains``: ``{"Kp", "Ki", "Kd"}``, each the ``b − a`` matrices at its samples.
    """
    frame = {"type": "step", "episode": episode, "start": a, "n": n,
             "t": traj["t"][a:b], "y": traj["y"][a:b], "u": traj["u"][a:b], "e": e[a:b]}
    gains = traj.get(SAMPLE_GAINS)
    if isinstance(gains, dict) and all(len(gains.get(k) or ()) == n for k in _GAIN_NAMES):
        frame["gains"] = {k: gains[k][a:b] for k in _GAIN_NAMES}
    return dumps(frame).decode()


_GAIN_NAMES = ("Kp", "Ki", "Kd")
#: How a stored episode frame's per-sample gains begin: its last key (``to_frame``), and
#: nowhere else in a frame (its other keys are fixed names, its values numbers).
_SAMPLE_GAINS_AT = f',"{SAMPLE_GAINS}":'


def episode_text(stored: str) -> str:
    """The ``episode`` frame as sent, from the frame as stored: without the per-sample
    gains (the step frames carry them), so the frame is the one docs/api.md lists. Any
    other frame (and an episode frame stored before they were kept) is returned as is."""
    at = stored.rfind(_SAMPLE_GAINS_AT)
    return stored if at < 0 else stored[:at] + "}"
