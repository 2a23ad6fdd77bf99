"""The measured learning-rate boundary: the largest η whose session does not diverge.

Eq. 21 (``learning.convergence``) is the paper's condition for correcting the *output* with
unit weights; it ignores W and the size of the signals, so it neither guarantees nor rules
out convergence of the *gain* learning. This module measures instead: it runs the session's
own learning (same plant, scenario, weights, Ĵ, initial gains, episode budget and guard)
at a ladder of η values, ×10 up or down from the session's η, then bisects geometrically
between the last η that did not diverge and the first that did, to a few per cent.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

from pidlab.core import learning

#: Ladder step, number of rungs each way, and the relative width bisection stops at.
LADDER = 10.0
DECADES = 6
RESOLUTION = 0.05

EQ21_LABEL = learning.EQ21_LABEL


@dataclass(frozen=True)
class Trial:
    """One learning run at ``eta``: whether it diverged, in which episode, how it ended."""

    eta: float
    diverged: bool
    episode: int | None  # the episode that diverged (from 1), None when none did
    episodes: int  # episodes that finished
    status: str

    def to_dict(self) -> dict[str, Any]:
        return {"eta": self.eta, "diverged": self.diverged, "episode": self.episode,
                "episodes": self.episodes, "status": self.status}


def run_learning(run: Any, eta: float) -> Trial:
    """The session's learning at learning rate ``eta`` (a fresh learner; ``run`` is not changed).

    ``run`` is a prepared session (:func:`pidlab.core.jobs.prepare_session`).
    """
    law = replace(run.law, eta=float(eta))  # the same gradient (taps included)
    learner = learning.Learner(run.plant, run.scenario, run.learner.pid, law, run.learner.rule,
                               integral_start=run.learner.integral_start,
                               derivative=run.learner.derivative)
    done = 0
    for _ in learner:
        done += 1
    diverged = learner.status == "diverged"
    return Trial(float(eta), diverged, done + 1 if diverged else None, done, learner.status)


def measure(run: Any, *, ladder: float = LADDER, decades: int = DECADES,
            resolution: float = RESOLUTION, time_limit: float | None = None) -> dict[str, Any]:
    """The measured η boundary of a prepared session.

    ``time_limit`` (seconds, optional) stops the search early: the result then says so
    and gives the bracket reached (``time_limited``).

    Returns
    -------
    dict
        ``eta_boundary``: the largest η tried that did not diverge within the episode budget
        (None when even the lowest rung diverged); ``diverges_at``: ``{"eta", "episode"}``
        of the smallest η tried above it that diverged (None when the ladder never diverged up
        to its cap); ``relative_width`` between them; ``eta`` and ``inside`` (whether the
        session's own η does not diverge); ``trials`` in the order run; ``seconds`` taken;
        ``verdict`` in words.
    """
    started = time.perf_counter()
    eta0 = float(run.law.eta)
    budget = int(run.learner.rule.max_episodes)
    trials: list[Trial] = []

    def at(eta: float) -> Trial:
        trial = run_learning(run, eta)
        trials.append(trial)
        return trial

    def out_of_time() -> bool:
        return time_limit is not None and time.perf_counter() - started > time_limit

    first = at(eta0)
    lo: Trial | None = None if first.diverged else first
    hi: Trial | None = first if first.diverged else None
    for k in range(1, decades + 1):
        if (lo is not None and hi is not None) or out_of_time():
            break
        if hi is None:  # no divergence yet: climb
            t = at(eta0 * ladder**k)
            if t.diverged:
                hi = t
            else:
                lo = t
        else:  # diverged at η0: descend
            t = at(eta0 / ladder**k)
            if t.diverged:
                hi = t
            else:
                lo = t
    while (lo is not None and hi is not None and hi.eta / lo.eta > 1 + resolution
           and not out_of_time()):
        t = at(math.sqrt(lo.eta * hi.eta))
        if t.diverged:
            hi = t
        else:
            lo = t
    seconds = time.perf_counter() - started
    limited = out_of_time()
    inside = not first.diverged
    if limited and (lo is None or hi is None or hi.eta / lo.eta > 1 + resolution):
        verdict = (f"the search stopped after {seconds:.1f} s (its time limit) before it "
                   "bracketed the boundary to the resolution asked; ")
    else:
        verdict, limited = "", False
    if hi is None:
        assert lo is not None
        verdict += (f"learning did not diverge within {budget} episodes for any η tried, up to "
                    + (f"η = {lo.eta:.4g}" if limited else
                       f"the ladder's cap η = {lo.eta:.4g}: the boundary is above the cap"))
    elif lo is None:
        lowest = "lowest η tried" if limited else "ladder's lowest η"
        verdict += (f"learning diverged even at the {lowest}, {hi.eta:.4g} (episode "
                    f"{hi.episode}): no η tried is safe for these settings")
    else:
        verdict += (f"learning does not diverge within {budget} episodes for η up to "
                    f"{lo.eta:.4g}; at η = {hi.eta:.4g} it diverges in episode {hi.episode}")
    where = "inside" if inside else "outside"
    verdict += (f". The chosen η = {eta0:g} is {where} the boundary"
                + ("" if inside else f" (it diverges in episode {first.episode})") + ".")
    return {
        "eta": eta0,
        "inside": inside,
        "eta_boundary": lo.eta if lo is not None else None,
        "diverges_at": {"eta": hi.eta, "episode": hi.episode} if hi is not None else None,
        "relative_width": (hi.eta / lo.eta - 1) if lo is not None and hi is not None else None,
        "capped": hi is None and not limited,
        "floored": lo is None and not limited,
        "time_limited": limited,
        "episode_budget": budget,
        "trials": [t.to_dict() for t in trials],
        "seconds": seconds,
        "verdict": verdict,
        "note": ("every η tried below eta_boundary did not diverge. Close to the boundary, whether "
                 "a session diverges within its budget can flip back and forth with η (the stop "
                 "rule ends some runs early), so this is one bracket of where it starts; a "
                 "chosen η well below it is the safe side."),
        "method": (f"the session's own learning run at η ×{ladder:g} up (or down) from the chosen η, "
                   f"at most {decades} rungs, then geometric bisection to {resolution:.0%}; "
                   "diverged means the episode guard stopped the session"),
    }
