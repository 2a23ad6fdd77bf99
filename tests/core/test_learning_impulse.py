"""The impulse-response gradient ΔK = η Σ_j M_jᵀ W e(t_n) ξᵀ(t_{n−j}) (docs/paper.md §3).

References built here, sharing no code with pidlab: the catamaran's ZOH model by scipy's
matrix exponential, its Markov parameters C Φ^{j−1} Γ, a plain-numpy closed-loop
simulation of one episode with frozen gains, and central finite differences of its cost.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import jobs
from pidlab.core.errors import PidlabError

from .reference import CAT_A, CAT_B, CAT_C, CAT_DT, KD_EQ40, KP_EQ40, PAPER_WAVE, zoh_expm

PHI, GAMMA = zoh_expm(CAT_A, CAT_B, CAT_DT)
DURATION = 1.2
N = int(round(DURATION / CAT_DT)) + 1
W_P = np.array([100.0, 5000.0])
# Every lag an episode can see (N − 1), so the truncation at L leaves nothing out.
L = N - 1
MARKOV = np.stack([CAT_C @ np.linalg.matrix_power(PHI, j - 1) @ GAMMA for j in range(1, L + 1)])
T = np.arange(N) * CAT_DT
WAVE = 5.0 * np.sin(2 * np.pi * 0.8 * T[:, None] + np.array([0.0, 1.0]))


def episode(kp, kd, extra_u=None):
    """One episode from rest, control on from t_0: u = K_P e + K_D e_d (+ extra_u), e = −y,
    and the cost Σ_{k≥1} ½ eᵀ W_P e. Returns (cost, e (N, 2), u (N, 2))."""
    x = np.zeros(4)
    e_prev = np.zeros(2)
    cost = 0.0
    es, us = np.zeros((N, 2)), np.zeros((N, 2))
    for k in range(N):
        e = -(CAT_C @ x)
        ed = (e - e_prev) / CAT_DT if k else np.zeros(2)
        if k:
            cost += 0.5 * e @ (W_P * e)
        u = kp @ e + kd @ ed + (extra_u[k] if extra_u is not None else 0.0)
        es[k], us[k] = e, u
        x = PHI @ x + GAMMA @ (u + WAVE[k])
        e_prev = e
    return cost, es, us


def engine_gradient(kp0, kd0, eta):
    """One episode of the impulse-gradient session (exact M_1…M_L given): ΔK_P / η."""
    body = {
        "plant": "catamaran",
        "scenario": {"duration": DURATION, "control_start": 0.0, "disturbance": PAPER_WAVE},
        "weights": {"W_P": W_P.tolist(), "W_I": [0.0, 0.0], "W_D": [0.0, 0.0]},
        "eta": eta, "max_episodes": 1,
        "initial_gains": {"Kp": kp0.tolist(), "Kd": kd0.tolist()},
        "gradient": {"type": "impulse", "markov": MARKOV.tolist()},
    }
    run = jobs.prepare_session(body)
    (record,) = list(run)
    assert run.summary()["gradient"]["type"] == "impulse"
    return (np.asarray(record.gains.Kp) - kp0) / eta, run


def test_at_zero_gains_the_impulse_gradient_is_the_episode_costs_gradient():
    """K = 0: perturbing K_P[a, b] by ±ε in the frozen-gain closed loop changes the cost by
    ∓2ε g_ab + O(ε³) (central differences), where at K = 0 the loop is open and
    ∂u(t_m)/∂K_ab = e_b(t_m) exactly, so −∂J/∂K_P is Σ_n Σ_j M_jᵀ W e(t_n) eᵀ(t_{n−j}).
    The engine's ΔK_P/η over one episode at a tiny η (the gains move by ~1e-9 of their
    scale, an O(η) change) must match to 1e-6 relative: both error terms are orders below."""
    zero = np.zeros((2, 2))
    eta = 1e-9
    grad, _ = engine_gradient(zero, zero, eta)
    eps = 1e-5
    fd = np.zeros((2, 2))
    for a in range(2):
        for b in range(2):
            bump = np.zeros((2, 2))
            bump[a, b] = eps
            fd[a, b] = -(episode(bump, zero)[0] - episode(-bump, zero)[0]) / (2 * eps)
    assert np.abs(fd).max() > 0  # a real gradient
    assert_allclose(grad, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


def test_with_gains_it_is_the_gradient_with_the_regressor_held():
    """K ≠ 0 (the paper's eq. 40 PD gains): the impulse gradient leaves out the change of
    the regressor through the loop, so it is −∂J/∂K_P of the plant driven by
    u(t) + ε E_ab e_b(t), e the episode's own error: J is then exactly quadratic in ε
    (a linear plant) and central differences are exact up to rounding. The engine's run
    moves K by η·g ≈ 1e-6 of K itself (each tiny increment rounded at K's scale, and the
    O(η) feedback of the moving gains), so the tolerance is 1e-4 relative."""
    eta = 1e-6 * np.abs(KP_EQ40).max() / 1e3
    grad, _ = engine_gradient(KP_EQ40, KD_EQ40, eta)
    _, e_nom, u_nom = episode(KP_EQ40, KD_EQ40)

    def cost_open(extra):
        """Cost of the plant driven open loop by u_nom + extra (the regressor held)."""
        x = np.zeros(4)
        cost = 0.0
        for k in range(N):
            e = -(CAT_C @ x)
            if k:
                cost += 0.5 * e @ (W_P * e)
            x = PHI @ x + GAMMA @ (u_nom[k] + extra[k] + WAVE[k])
        return cost

    eps = 1e-3
    fd = np.zeros((2, 2))
    for a in range(2):
        for b in range(2):
            extra = np.zeros((N, 2))
            extra[:, a] = eps * e_nom[:, b]
            fd[a, b] = -(cost_open(extra) - cost_open(-extra)) / (2 * eps)
    assert np.abs(grad).max() * eta < 1e-5 * np.abs(KP_EQ40).max()  # slow learning indeed
    assert_allclose(grad, fd, rtol=1e-4, atol=1e-4 * np.abs(fd).max())
    # and it is not the one-step gradient: the first tap alone is far from it
    one_step = sum(np.outer(MARKOV[0].T @ (W_P * e_nom[k]), e_nom[k - 1]) for k in range(1, N))
    assert np.abs(one_step - fd).max() > 0.1 * np.abs(fd).max()


def numpy_impulse_session(episodes, markov, eta, weights, kp0):
    """Plain-numpy reading of the impulse law with every gain learning, paper-wave."""
    w_p, w_i, w_d = weights
    t = np.arange(int(round(15.0 / CAT_DT)) + 1) * CAT_DT
    w = 5.0 * np.sin(2 * np.pi * 0.8 * t[:, None] + np.array([0.0, 1.0]))
    k_on = int(round(5.0 / CAT_DT))
    kp, ki, kd = kp0.copy(), np.zeros((2, 2)), np.zeros((2, 2))
    costs = []
    for _ in range(episodes):
        x = np.zeros(4)
        e_prev = ei_prev = np.zeros(2)
        past = {}
        cost = 0.0
        for k in range(t.shape[0]):
            e = -(CAT_C @ x)
            if k >= k_on:
                ei = (ei_prev if k > k_on else np.zeros(2)) + e * CAT_DT
                ed = (e - e_prev) / CAT_DT
                if k > k_on:
                    cost += 0.5 * (e @ (w_p * e) + ei @ (w_i * ei) + ed @ (w_d * ed))
                    for j in range(1, markov.shape[0] + 1):
                        if k - j < k_on:
                            break
                        xe, xi, xd = past[k - j]
                        m = markov[j - 1].T
                        kp += eta * np.outer(m @ (w_p * e), xe)
                        ki += eta * np.outer(m @ (w_i * ei), xi)
                        kd += eta * np.outer(m @ (w_d * ed), xd)
                u = kp @ e + ki @ ei + kd @ ed
                past[k] = (e, ei, ed)
            else:
                ei, u = np.zeros(2), np.zeros(2)
            x = PHI @ x + GAMMA @ (u + w[k])
            e_prev, ei_prev = e, ei
        costs.append(cost)
    return costs, kp, ki, kd


def test_the_impulse_session_with_every_gain_equals_the_numpy_reading():
    markov = MARKOV[:12]
    weights = (np.array([100.0, 5000.0]), np.array([50.0, 2000.0]), np.array([100.0, 1.0]))
    eta = 0.02
    costs, kp, ki, kd = numpy_impulse_session(3, markov, eta, weights, np.zeros((2, 2)))
    body = {"plant": "catamaran", "eta": eta, "max_episodes": 3,
            "weights": {k: v.tolist() for k, v in zip(("W_P", "W_I", "W_D"), weights, strict=True)},
            "gradient": {"type": "impulse", "markov": markov.tolist()}}
    run = jobs.prepare_session(body)
    records = list(run)
    assert len(records) == 3
    assert_allclose([r.cost for r in records], costs, rtol=1e-10)
    for got, ref in zip((records[-1].gains.Kp, records[-1].gains.Ki, records[-1].gains.Kd),
                        (kp, ki, kd), strict=True):
        assert_allclose(got, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
    assert np.abs(kp).max() > 1.0


def test_the_impulse_session_from_the_probe_reports_its_markov_parameters():
    run = jobs.prepare_session({"plant": "catamaran", "max_episodes": 1, "eta": 0.001,
                                "gradient": {"type": "impulse", "L": 30}})
    doc = run.summary()
    assert doc["gradient"]["L"] == 30 and np.asarray(doc["gradient"]["markov"]).shape == (30, 2, 2)
    assert doc["probe"]["L"] == 30
    assert run.request["probe"]["method"] == "impulse" and run.request["probe"]["L"] == 30
    assert run.request["gradient"] == {"type": "impulse", "L": 30}
    # the echoed request prepares the same session
    again = jobs.prepare_session(run.request)
    assert np.array_equal(again.summary()["gradient"]["markov"], doc["gradient"]["markov"])
    # eq. 21 on the stacks: J Ĵᵀ = Σ_j M_j M̂_jᵀ with the model's M_j
    est = np.asarray(doc["gradient"]["markov"])
    mu = np.linalg.eigvals(sum(MARKOV[j] @ est[j].T for j in range(30)))
    assert run.convergence["spectral_radius"] == pytest.approx(np.max(np.abs(1 - 0.001 * mu)),
                                                               rel=1e-9)
    # a probe with method "impulse" and no gradient means the impulse gradient
    implied = jobs.prepare_session({"plant": "catamaran", "max_episodes": 1,
                                    "probe": {"method": "impulse", "L": 30}})
    assert implied.summary()["gradient"]["type"] == "impulse"


@pytest.mark.parametrize(("extra", "loc"), [
    ({"jacobian": [[1, 0], [0, 1]]}, ("jacobian",)),
    ({"horizon": 2}, ("horizon",)),
    ({"probe": {"method": "least-squares"}}, ("probe", "method")),
    ({"gradient": {"type": "impulse", "L": 5}, "probe": {"method": "impulse", "L": 6}},
     ("gradient", "L")),
    ({"gradient": {"type": "impulse", "markov": [[[1, 0], [0, 1]]]}, "probe": {}}, ("probe",)),
    ({"gradient": {"type": "impulse", "markov": [[[1, 0], [0, 1]], [[1, 0]]]}},
     ("gradient", "markov", 1)),
    ({"gradient": {"type": "impulse", "markov": [[[0, 0], [0, 0]]]}}, ("gradient", "markov")),
    ({"gradient": {"type": "impulse", "L": 201}}, ("gradient", "L")),
    ({"gradient": {"type": "jacobian"}, "probe": {"method": "impulse"}}, ("gradient", "type")),
])
def test_bad_impulse_sessions_are_refused_at_the_field(extra, loc):
    body = {"plant": "catamaran", "gradient": {"type": "impulse"}, **extra}
    with pytest.raises(PidlabError) as info:
        jobs.prepare_session(body)
    assert info.value.loc == loc
