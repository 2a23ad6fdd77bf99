"""Metrics on small hand-made trajectories, checked against hand calculations."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import jobs
from pidlab.core.metrics import metrics

DT = 0.5


def _run(e_on, k_on=2, u=None, u0=(0.0,), w=None):
    """Metrics of a one-output trajectory whose error over the window is ``e_on``.

    Two samples before control start carry a large error that must be ignored.
    """
    e = np.concatenate([[100.0] * k_on, e_on])[:, None]
    n = e.shape[0]
    t = np.arange(n) * DT
    ref = np.zeros((n, 1))
    y = ref - e
    u = np.zeros((n, 1)) if u is None else np.asarray(u, dtype=float).reshape(n, -1)
    w = np.zeros_like(u) if w is None else np.asarray(w, dtype=float).reshape(n, -1)
    return metrics(t, y, u, ref, w, np.asarray(u0), k_on, DT)


def test_integrals_by_hand():
    m = _run([1.0, -2.0, 0.5, 0.0])
    # IAE = Σ|e|·dt = (1 + 2 + 0.5 + 0)·0.5
    assert_allclose(m["iae"], [1.75], rtol=1e-15)
    # ISE = Σe²·dt = (1 + 4 + 0.25)·0.5
    assert_allclose(m["ise"], [2.625], rtol=1e-15)
    # ITAE with t counted from control start: (0·1 + 0.5·2 + 1.0·0.5 + 1.5·0)·0.5
    assert_allclose(m["itae"], [0.75], rtol=1e-15)


def test_settling_time_is_the_first_time_inside_the_2_percent_band_for_good():
    # Peak |e| = 1; band 0.02. Last sample outside: 0.03 at window index 3 → t = 4·0.5.
    m = _run([1.0, -0.5, 0.01, 0.03, 0.019, -0.02, 0.0])
    assert m["settling_time"] == [2.0]


def test_settling_time_relative_to_peak_not_first_value():
    # The peak comes later (2.0), so the band is 0.04; 0.03 is already inside it.
    m = _run([0.5, 2.0, 0.03, 0.039, 0.0])
    assert m["settling_time"] == [1.0]


@pytest.mark.parametrize("e_on", [[1.0, 0.5, 0.25, 0.125], [0.0, 0.0, 0.0, 1.0], [1.0, -1.0, 1.0, -1.0]])
def test_settling_time_none_when_never_settled(e_on):
    assert _run(e_on)["settling_time"] == [None]


def test_settling_time_zero_without_error():
    assert _run([0.0, 0.0, 0.0])["settling_time"] == [0.0]


def test_effort_removes_operating_point_and_disturbance():
    u0 = 3.0
    w = np.array([0.0, 0.0, 1.0, -1.0, 2.0])
    command = np.array([9.0, 9.0, 1.5, -4.0, 0.5])  # first two are before control start
    m = _run([0.0, 0.0, 0.0], u=u0 + w + command, u0=(u0,), w=w)
    assert_allclose(m["max_abs_u"], [4.0], rtol=1e-15)
    # energy = Σ command²·dt over the window = (2.25 + 16 + 0.25)·0.5
    assert_allclose(m["control_energy"], [9.25], rtol=1e-15)


def test_several_outputs_and_inputs_are_separate():
    n, k_on = 4, 1
    t = np.arange(n) * DT
    ref = np.array([[1.0, 0.0]] * n)
    y = np.array([[0.0, 0.0], [0.5, 1.0], [1.0, -1.0], [1.0, 0.0]])
    u = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, -3.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    m = metrics(t, y, u, ref, np.zeros_like(u), np.zeros(3), k_on, DT)
    assert_allclose(m["iae"], [0.25, 1.0], rtol=1e-15)
    assert_allclose(m["max_abs_u"], [1.0, 2.0, 3.0], rtol=1e-15)
    assert len(m["settling_time"]) == 2 and len(m["control_energy"]) == 3


def test_trajectory_cut_before_control_start_has_zero_metrics():
    n = 3
    m = metrics(np.arange(n) * DT, np.ones((n, 2)), np.ones((n, 1)), np.zeros((n, 2)),
                np.zeros((n, 1)), np.zeros(1), 5, DT)
    assert m == {"iae": [0.0, 0.0], "ise": [0.0, 0.0], "itae": [0.0, 0.0],
                 "settling_time": [None, None], "max_abs_u": [0.0], "control_energy": [0.0]}


def test_simulation_metrics_match_a_recomputation_from_its_trajectory():
    body = {"plant": "catamaran", "controller": {"type": "lqr"}}
    result = jobs.run_simulation(body)
    t, y, u = (np.asarray(result[k]) for k in ("t", "y", "u"))
    on = t >= 5.0 - 1e-9
    e = -y[on]
    w = 5.0 * np.sin(2 * np.pi * 0.8 * t[on][:, None] + np.array([0.0, 1.0]))
    m = result["metrics"]
    assert_allclose(m["iae"], np.abs(e).sum(axis=0) * 0.01, rtol=1e-12)
    assert_allclose(m["ise"], (e**2).sum(axis=0) * 0.01, rtol=1e-12)
    assert_allclose(m["itae"], ((t[on] - 5.0)[:, None] * np.abs(e)).sum(axis=0) * 0.01, rtol=1e-9)
    assert_allclose(m["max_abs_u"], np.abs(u[on] - w).max(axis=0), rtol=1e-12)
