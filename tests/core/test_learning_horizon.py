"""The delayed-regressor learning law (docs/paper.md §3): ΔK = η Ĵ_hᵀ W e(t_n) ξᵀ(t_{n−h}),
with a per-pair horizon h_ij. Checked against a plain-numpy reading of the law written here
(sharing no code with pidlab), and h = 1 against the paper's one-step law bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import jobs
from pidlab.core.errors import PidlabError
from pidlab.core.learning import Learner, StopRule
from pidlab.core.simulate import LearningLaw

from .reference import CAT_A, CAT_B, CAT_C, CAT_DT, J_EQ33, paper_session_body, zoh_expm
from .test_transfer_function import WOOD_BERRY

WB_PROBE = {"u0": [0.0, 0.0], "delta_u": [1.0, 1.0], "settle_time": 0.0, "spacing": 500.0}

W_P, W_I, W_D = np.array([100.0, 5000.0]), np.array([50.0, 2000.0]), np.array([100.0, 1.0])


def numpy_delayed_session(episodes, horizon, jacobian=J_EQ33, eta=1.0, amplitude=5.0,
                          control_start=5.0, duration=15.0):
    """Matrix PID learning on the catamaran's paper-wave with the delayed-regressor law, one
    sample at a time in plain numpy.

    At sample k (control on since k_on, learning from k_on + 1), for each pair (i, a) of Ĵ:
    K[a, :] += η Ĵ[i, a] W_i e_i(t_k) ξ(t_{k − h_ia}), ξ = e, e_I, e_d for K_P, K_I, K_D,
    skipped while t_{k − h_ia} is before control start (the gains did not act then).
    """
    phi, gamma = zoh_expm(CAT_A, CAT_B, CAT_DT)
    t = np.arange(int(round(duration / CAT_DT)) + 1) * CAT_DT
    w = amplitude * np.sin(2 * np.pi * 0.8 * t[:, None] + np.array([0.0, 1.0]))
    k_on = int(round(control_start / CAT_DT))
    hor = np.broadcast_to(np.asarray(horizon), (2, 2))
    kp, ki, kd = np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2))
    costs = []
    for _ in range(episodes):
        x = np.zeros(4)
        e_prev = ei_prev = np.zeros(2)
        past: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        cost = 0.0
        for k in range(t.shape[0]):
            e = -(CAT_C @ x)
            if k >= k_on:
                ei = (ei_prev if k > k_on else np.zeros(2)) + e * CAT_DT
                ed = (e - e_prev) / CAT_DT
                if k > k_on:
                    cost += 0.5 * (e @ (W_P * e) + ei @ (W_I * ei) + ed @ (W_D * ed))
                    for i in range(2):
                        for a in range(2):
                            s = k - hor[i, a]
                            if s < k_on:
                                continue
                            xe, xi, xd = past[s]
                            kp[a] += eta * jacobian[i, a] * W_P[i] * e[i] * xe
                            ki[a] += eta * jacobian[i, a] * W_I[i] * ei[i] * xi
                            kd[a] += eta * jacobian[i, a] * W_D[i] * ed[i] * xd
                u = kp @ e + ki @ ei + kd @ ed
                past[k] = (e, ei, ed)
            else:
                ei = np.zeros(2)
                u = np.zeros(2)
            x = phi @ x + gamma @ (u + w[k])
            e_prev, ei_prev = e, ei
        costs.append(cost)
    return costs, kp, ki, kd


def body(episodes, **extra):
    b = paper_session_body(max_episodes=episodes, **extra)
    b["weights"] = {"W_P": W_P.tolist(), "W_I": W_I.tolist(), "W_D": W_D.tolist()}
    return b


def run(b):
    session = jobs.prepare_session(b)
    records = list(session)
    return session, records


def gains_of(record):
    return [np.asarray(m) for m in (record.gains.Kp, record.gains.Ki, record.gains.Kd)]


# -- h = 1: today's sessions, bit for bit ---------------------------------------------------

def test_horizon_one_given_explicitly_is_the_default_bit_for_bit():
    _, default = run(body(6))
    session, explicit = run(body(6, horizon=1))
    assert [r.cost for r in explicit] == [r.cost for r in default]
    for a, b in zip(gains_of(explicit[-1]), gains_of(default[-1]), strict=True):
        assert np.array_equal(a, b)
    assert session.summary()["gradient"]["type"] == "jacobian"
    assert np.all(np.asarray(session.summary()["gradient"]["horizon"]) == 1)
    _, per_pair_ones = run(body(6, horizon=[[1, 1], [1, 1]]))
    assert [r.cost for r in per_pair_ones] == [r.cost for r in default]


def test_probe_horizon_one_is_the_default_probe_session_bit_for_bit():
    a = jobs.prepare_session({"plant": "catamaran", "max_episodes": 3})
    b = jobs.prepare_session({"plant": "catamaran", "max_episodes": 3, "probe": {"horizon": 1}})
    ra, rb = list(a), list(b)
    assert [r.cost for r in ra] == [r.cost for r in rb]
    assert np.array_equal(ra[-1].gains.Kp, rb[-1].gains.Kp)
    assert a.summary()["probe"] == b.summary()["probe"]


def test_one_tap_at_lag_one_through_the_delayed_loop_is_the_one_step_law_bit_for_bit():
    """The delayed-regressor loop (ring buffer, taps) with the single tap (1, Ĵ) against the
    engine's one-step ``learn``: the same arithmetic in the same order, so the same bits."""
    session = jobs.prepare_session(body(8))
    law = session.law
    assert law.taps is None
    tapped = LearningLaw(law.jacobian, law.W_P, law.W_I, law.W_D, law.eta,
                         (np.array([1]), law.jacobian[None].copy()))
    runs = []
    for used in (law, tapped):
        learner = Learner(session.plant, session.scenario, session.learner.pid, used,
                          StopRule(8, 0.0, 1000))
        runs.append(list(learner))
    assert [r.cost for r in runs[0]] == [r.cost for r in runs[1]]
    for a, b in zip(gains_of(runs[0][-1]), gains_of(runs[1][-1]), strict=True):
        assert np.array_equal(a, b)
    assert np.abs(runs[0][-1].gains.Kp).max() > 1.0


def test_horizon_one_equals_the_numpy_reading_of_eqs_27_29_31():
    costs, kp, ki, kd = numpy_delayed_session(4, 1)
    _, records = run(body(4))
    assert_allclose([r.cost for r in records], costs, rtol=1e-12)
    for got, ref in zip(gains_of(records[-1]), (kp, ki, kd), strict=True):
        assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


# -- h > 1 and per pair ------------------------------------------------------------------

@pytest.mark.parametrize("horizon", [3, [[2, 5], [1, 4]]], ids=["h=3", "per-pair"])
def test_delayed_law_equals_the_numpy_reference(horizon):
    costs, kp, ki, kd = numpy_delayed_session(4, horizon)
    session, records = run(body(4, horizon=horizon))
    assert session.law.taps is not None
    assert_allclose([r.cost for r in records], costs, rtol=1e-10)
    for got, ref in zip(gains_of(records[-1]), (kp, ki, kd), strict=True):
        assert_allclose(got, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
    assert np.abs(kp).max() > 1.0  # the gains moved
    # and the delayed law is not the one-step one
    one_step, _, _, _ = numpy_delayed_session(4, 1)
    assert abs(costs[-1] - one_step[-1]) > 1e-6 * one_step[-1]


def test_horizon_session_reports_its_gradient_and_eq21_at_the_horizon():
    session, _ = run(body(1, horizon=[[2, 5], [1, 4]]))
    grad = session.summary()["gradient"]
    assert grad["type"] == "jacobian"
    assert np.array_equal(grad["horizon"], [[2, 5], [1, 4]])
    assert "per pair 1…5" in grad["label"]
    assert session.request["horizon"] == [[2, 5], [1, 4]]
    # eq. 21 compares Ĵ with the model's Markov parameter of each pair at its horizon
    phi, gamma = zoh_expm(CAT_A, CAT_B, CAT_DT)
    true = np.array([[(CAT_C @ np.linalg.matrix_power(phi, h - 1) @ gamma)[i, j]
                      for j, h in enumerate(row)] for i, row in enumerate([[2, 5], [1, 4]])])
    mu = np.linalg.eigvals(true @ J_EQ33.T)
    assert session.convergence["spectral_radius"] == pytest.approx(np.max(np.abs(1 - mu)), rel=1e-9)


def test_the_learner_uses_the_probes_auto_horizon():
    """A probe session with horizon "auto" learns with the probe's per-pair matrix (on
    Wood–Berry: each pair's dead time + 1); on the catamaran, which has no dead time, auto
    is h = 1 everywhere and the session is the paper's one-step law."""
    session = jobs.prepare_session({"plant": WOOD_BERRY, "max_episodes": 1,
                                    "probe": {**WB_PROBE, "horizon": "auto"}})
    hor = np.asarray(session.summary()["probe"]["horizon"])
    assert np.array_equal(hor, np.asarray(WOOD_BERRY["delay"]) + 1)
    assert np.array_equal(np.asarray(session.summary()["gradient"]["horizon"]), hor)
    lags, mats = session.law.taps
    assert sorted(lags.tolist()) == sorted(set(hor.ravel().tolist()))
    assert_allclose(mats.sum(axis=0), session.jacobian)
    flat = jobs.prepare_session({"plant": "catamaran", "max_episodes": 1,
                                 "probe": {"horizon": "auto"}})
    assert flat.law.taps is None
    assert np.all(np.asarray(flat.summary()["gradient"]["horizon"]) == 1)


@pytest.mark.parametrize(("extra", "loc"), [
    ({"horizon": "auto"}, ("horizon",)),
    ({"horizon": [[1, 2]]}, ("horizon",)),
    ({"horizon": 0}, ("horizon",)),
    ({"jacobian": "probe", "horizon": 2, "probe": {"horizon": 3}}, ("horizon",)),
    ({"jacobian": "probe", "horizon": 400}, ("probe", "horizon")),
])
def test_bad_horizons_are_refused_at_the_field(extra, loc):
    with pytest.raises((PidlabError, ValueError)) as info:
        jobs.prepare_session(body(1, **extra))
    err = info.value
    if isinstance(err, PidlabError):
        assert err.loc == loc
    else:  # the contract's own refusal (pydantic), located by the API as a 422
        assert "horizon" in str(err)
