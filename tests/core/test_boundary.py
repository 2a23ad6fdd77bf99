"""The measured η boundary against a brute-force scan of η, and the honest eq. 21 label."""

from __future__ import annotations

import numpy as np
import pytest

from pidlab.core import boundary, jobs
from pidlab.core.learning import Learner
from pidlab.core.simulate import LearningLaw

BODIES = {
    "paper": {"plant": "catamaran"},
    "paper-10deg-wave": {"plant": "catamaran", "scenario": {
        "disturbance": {"type": "wave", "amplitude": [10.0, 10.0], "frequency": 0.8,
                        "phase": [0.0, 1.0]}}},
    "tank-P+": {"plant": {"id": "quadruple-tank", "params": {"operating_point": "P+"}},
                "max_episodes": 20},
}


def diverges(run, eta: float) -> tuple[bool, int]:
    """Brute force: a fresh learner at η, counted episode by episode (not boundary's helper)."""
    law = LearningLaw(run.law.jacobian, run.law.W_P, run.law.W_I, run.law.W_D, eta)
    learner = Learner(run.plant, run.scenario, run.learner.pid, law, run.learner.rule)
    episodes = sum(1 for _ in learner)
    return learner.status == "diverged", episodes + 1


#: Cases whose divergence is monotone in η near the boundary (checked by the scan below);
#: the tank at P+ with integral action flips back and forth just above it.
MONOTONE = {"paper": True, "paper-10deg-wave": True, "tank-P+": False}


@pytest.mark.parametrize("name", list(BODIES))
def test_measured_boundary_agrees_with_a_brute_force_scan(name):
    run = jobs.prepare_session(BODIES[name])
    res = boundary.measure(run)
    lo, hi = res["eta_boundary"], res["diverges_at"]["eta"]
    assert lo < hi <= lo * (1 + boundary.RESOLUTION) + 1e-12
    assert res["relative_width"] == pytest.approx(hi / lo - 1)
    # a brute-force scan of 30 η values over two decades up to the boundary: none diverges,
    # and the first divergence of a finer scan above it is within a few per cent of it
    for eta in np.geomspace(lo / 100, lo, 30):
        assert not diverges(run, float(eta))[0], f"η = {eta:.4g} below the boundary {lo:.4g} diverged"
    scan = [(float(eta), diverges(run, float(eta))[0]) for eta in np.geomspace(lo, 2 * hi, 60)]
    first = next(eta for eta, div in scan if div)
    flips = any(not div for eta, div in scan if eta > first)
    assert flips is not MONOTONE[name]
    if MONOTONE[name]:
        assert lo < first <= hi * 1.0001
    else:  # the bracket is one place where divergence starts; the note says so
        assert lo < first <= hi * (1 + 2 * boundary.RESOLUTION)
        assert "flip back and forth" in res["note"]
    assert diverges(run, hi) == (True, res["diverges_at"]["episode"])
    assert res["inside"] == (not diverges(run, run.law.eta)[0])
    assert res["seconds"] > 0


def test_paper_session_matches_the_issue_and_eq21_is_labelled_honestly():
    run = jobs.prepare_session({"plant": "catamaran"})
    res = boundary.measure(run)
    # issue 9: η = 5 diverges in episode 40, η = 1 (the paper's) does not
    assert 1.0 <= res["eta_boundary"] < 5.0 and res["inside"] is True
    assert diverges(run, 5.0) == (True, 40)
    conv = run.convergence
    assert conv["eta_max"] > 1e6  # eq. 21 allows far more than the measured boundary
    assert "neither guarantees nor rules out" in conv["label"]
    assert "not a promise about the gain learning" in conv["verdict"]


def test_a_ladder_that_never_diverges_up_to_its_cap_says_so():
    run = jobs.prepare_session({"plant": "quadruple-tank", "max_episodes": 5})
    res = boundary.measure(run, decades=1)
    assert res["capped"] is True and res["diverges_at"] is None
    assert res["eta_boundary"] == pytest.approx(10.0)
    assert "above the cap" in res["verdict"]
    assert [t["diverged"] for t in res["trials"]] == [False, False]


def test_a_ladder_that_diverges_at_its_floor_says_so():
    run = jobs.prepare_session({"plant": "catamaran", "eta": 1e4})
    res = boundary.measure(run, decades=1)
    assert res["floored"] is True and res["eta_boundary"] is None and res["inside"] is False
    assert "no η tried is safe" in res["verdict"] and "outside the boundary" in res["verdict"]
