"""On Wood–Berry, with its dead times, the horizon and the impulse learners converge and cut
the IAE at least five-fold from the initial gains (issue 10), and the paper's one-step
gradient has nothing to learn from.

The IAE is computed here from the simulated trajectories (Σ |r − y| Δt over the window,
numpy), not taken from the session's own comparison; the sessions are the presets of
docs/paper.md §11 (examples/gradient-wood-berry-*.json).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pidlab.core import jobs
from pidlab.core.errors import PidlabError

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _body(name: str) -> dict:
    body = json.loads((EXAMPLES / name).read_text())
    body.pop("kind")
    return body


def _iae(gains: dict) -> float:
    res = jobs.run_simulation({"plant": "wood-berry", "controller": {"type": "pid", **gains}})
    assert res["status"] == "ok"
    y, t = np.asarray(res["y"]), np.asarray(res["t"])
    r = np.array([1.0, 0.0])  # the default scenario's setpoint, control on from t = 0
    return float(np.abs(r - y).sum() * (t[1] - t[0]))


@pytest.mark.parametrize("name", ["gradient-wood-berry-horizon.json",
                                  "gradient-wood-berry-impulse.json"])
def test_delay_aware_gradients_converge_and_cut_the_iae_fivefold(name):
    run = jobs.prepare_session(_body(name))
    costs = [record.to_dict()["cost"] for record in run]
    assert run.status == "converged", run.reason
    assert len(costs) < run.request["max_episodes"]
    zero = {k: np.zeros((2, 2)).tolist() for k in ("Kp", "Ki", "Kd")}
    start = _iae(zero)
    best = _iae({k: np.asarray(v).tolist() for k, v in run.best_gains().items()})
    assert start / best >= 5.0, (start, best)


def test_the_one_step_gradient_is_zero_on_wood_berry():
    with pytest.raises(PidlabError) as info:
        jobs.prepare_session(_body("gradient-wood-berry-one-step.json"))
    assert info.value.loc[:2] == ("probe", "horizon")
    assert "within one sample: it has a dead time" in info.value.msg
