"""Sweeps: each grid point is exactly the session its body describes; bad axes are located."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pidlab.core import jobs, sweep
from pidlab.core.errors import PidlabError

REPO = Path(__file__).resolve().parents[2]


def paper_body() -> dict[str, Any]:
    body = json.loads((REPO / "examples" / "paper-learning.json").read_text())
    body.pop("kind")
    body["max_episodes"] = 20
    return body


def run_by_hand(body: dict[str, Any]) -> dict[str, Any]:
    run = jobs.prepare_session(body)
    n = sum(1 for _ in run)
    out = run.outcome()
    return {"n": n, "status": str(run.status), "outcome": out}


def test_points_equal_individual_sessions_bit_for_bit() -> None:
    base = paper_body()
    base.pop("weights")  # the W_P axis must expand the plant's default weights
    spec = {"base": base, "axes": [{"path": "eta", "values": [0.5, 4.0]},
                                   {"path": "weights.W_P.1", "values": [1000.0, 20000.0]}]}
    doc = sweep.run_sweep(spec)
    assert doc["n_points"] == doc["done"] == 4
    defaults = {"W_P": [100.0, 5000.0], "W_I": [0.0, 0.0], "W_D": [100.0, 1.0]}  # docs/paper.md eq. 39
    for row in doc["rows"]:
        eta, wp1 = row["coords"]
        assert row["index"] == [0.5, 4.0].index(eta) * 2 + [1000.0, 20000.0].index(wp1)
        body = copy.deepcopy(base)
        body["eta"] = eta
        body["weights"] = {**defaults, "W_P": [100.0, wp1]}
        ref = run_by_hand(body)
        out = ref["outcome"]
        assert row["status"] == ref["status"]
        assert row["episodes"] == ref["n"]
        assert row["best_cost"] == out["best_cost"]
        assert row["best_episode"] == out["best_episode"]
        for k in ("Kp", "Ki", "Kd"):
            assert np.array_equal(np.array(row["gains"][k]), np.asarray(out["gains"][k]))
        assert row["iae"] == list(out["comparison"]["pid"]["iae"])
        assert row["max_abs_u"] == list(out["comparison"]["pid"]["max_abs_u"])
        assert row["stable"] == out["comparison"]["pid"]["stable"]
        assert row["diverged_at"] == (ref["n"] + 1 if ref["status"] == "diverged" else None)


def test_divergent_point_reports_the_episode() -> None:
    base = paper_body()
    base["max_episodes"] = 52
    doc = sweep.run_sweep({"base": base, "axes": [{"path": "eta", "values": [3.0]},
                                                  {"path": "weights.W_P.1", "values": [50000.0]}]})
    (row,) = doc["rows"]
    ref = run_by_hand({**base, "eta": 3.0,
                       "weights": {**base["weights"], "W_P": [100, 50000.0]}})
    assert row["status"] == ref["status"]
    if ref["status"] == "diverged":
        assert row["diverged_at"] == ref["n"] + 1


def test_logspace_and_linspace_values() -> None:
    base = paper_body()
    p = sweep.plan({"base": base, "axes": [{"path": "eta", "logspace": [0.01, 10, 4]},
                                           {"path": "scenario.duration", "linspace": [10, 12, 3]}]})
    assert p.shape == (4, 3)
    assert np.allclose(p.axes[0].values, [0.01, 0.1, 1.0, 10.0], rtol=1e-12)
    assert p.axes[0].values[0] == 0.01 and p.axes[0].values[-1] == 10
    assert list(p.axes[1].values) == [10.0, 11.0, 12.0]
    point = p.point(5)  # row-major: eta index 1, duration index 2
    assert point.coords == (p.axes[0].values[1], 12.0)
    assert point.body["scenario"]["duration"] == 12.0
    assert point.body["scenario"]["disturbance"] == base["scenario"]["disturbance"]


@pytest.mark.parametrize(("axis", "loc", "words"), [
    ({"path": "etaa", "values": [1.0]}, ["axes", 1, "path"], "unknown field"),
    ({"path": "weights.W_P", "values": [1.0]}, ["axes", 1, "path"], "not a number"),
    ({"path": "weights.W_P.7", "values": [1.0]}, ["axes", 1, "path"], "past the end"),
    ({"path": "eta", "values": []}, ["axes", 1, "values"], "empty"),
    ({"path": "eta", "values": [1.0, float("nan")]}, ["axes", 1, "values", 1], "finite"),
    ({"path": "eta", "values": [1.0, float("inf")]}, ["axes", 1, "values", 1], "finite"),
    ({"path": "eta", "logspace": [1, 10, 0]}, ["axes", 1, "logspace", 2], "at least 1"),
    ({"path": "eta", "values": [1.0, -2.0]}, ["axes", 1, "values", 1], "positive"),
    ({"path": "eta", "linspace": [0.1, 1, 2000]}, ["axes"], "at most"),
])
def test_bad_axes_are_located(axis: dict[str, Any], loc: list[Any], words: str) -> None:
    spec = {"base": paper_body(), "axes": [{"path": "weights.W_D.0", "values": [1, 2, 3, 4, 5, 6]},
                                          axis]}
    with pytest.raises(PidlabError) as info:
        sweep.plan(spec)
    assert list(info.value.loc) == loc
    assert words in info.value.msg


def test_bad_base_is_located_in_base() -> None:
    with pytest.raises(PidlabError) as info:
        sweep.plan({"base": {**paper_body(), "eta": -1}, "axes": [{"path": "eta", "values": [1]}]})
    assert info.value.loc == ("base", "eta")
