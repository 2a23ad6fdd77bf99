"""The compiled engine (pidlab.core.engine) against a plain numpy loop written from docs/paper.md.

The loop below reads the paper's equations one sample at a time (eq. 22 law, eqs. 23-25
cost, eqs. 27/29/31 updates) with numpy matrix products, so it shares no code and not
even the summation order with the engine; it covers both conventions of each option:
the integral from control start or from t₀, the derivative of the error or of −y.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import engine
from pidlab.core.engine import EpisodeStatus

from .reference import CAT_A, CAT_B, CAT_C, CAT_DT, J_EQ33, KD_EQ40, KP_EQ40, zoh_expm

PHI, GAMMA = zoh_expm(CAT_A, CAT_B, CAT_DT)
N = 1001
K_ON = 200
T = np.arange(N) * CAT_DT
#: a reference that steps at t = 4 s, so e_d of the error and of −y differ there
REF = np.where(T[:, None] >= 4.0, np.array([0.05, -0.1]), np.array([0.02, 0.03]))
DIST = 2.0 * np.sin(2 * np.pi * 0.8 * T[:, None] + np.array([0.0, 1.0]))
NOISE = np.random.default_rng(5).standard_normal((N, 2)) * np.array([1e-4, 1e-3])
X0 = np.array([0.01, 0.0, -0.02, 0.0])
U0 = np.array([0.5, -0.5])
W_P, W_I, W_D = np.array([100.0, 5000.0]), np.array([50.0, 500.0]), np.array([100.0, 1.0])
ETA = 1.0


def numpy_episode(kp, ki, kd, integral_start="control_start", derivative="error", learn=True):
    """One episode as docs/paper.md §2-3 write it; returns y, u, cost and the final gains."""
    kp, ki, kd = kp.copy(), ki.copy(), kd.copy()
    jt = J_EQ33.T
    x = X0.copy()
    ys, us, cost = [], [], 0.0
    e_prev = y_prev = ei_prev = ed_prev = None
    ei_prev = np.zeros(2)
    first = 0 if integral_start == "t0" else K_ON
    for k in range(N):
        y = CAT_C @ x + NOISE[k]
        e = REF[k] - y
        if k == 0:
            e_prev, y_prev, ed_prev = e, y, np.zeros(2)
        ei = (e * CAT_DT if k == first else ei_prev + e * CAT_DT) if k >= first else np.zeros(2)
        if k >= K_ON:
            ed = -(y - y_prev) / CAT_DT if derivative == "measurement" else (e - e_prev) / CAT_DT
            if k > K_ON:
                cost += 0.5 * (e @ (W_P * e) + ei @ (W_I * ei) + ed @ (W_D * ed))
                if learn:
                    kp = kp + ETA * np.outer(jt @ (W_P * e), e_prev)
                    ki = ki + ETA * np.outer(jt @ (W_I * ei), ei_prev)
                    kd = kd + ETA * np.outer(jt @ (W_D * ed), ed_prev)
            u = U0 + kp @ e + ki @ ei + kd @ ed
        else:
            ed = np.zeros(2)
            u = U0.copy()
        u = u + DIST[k]
        ys.append(y)
        us.append(u)
        x = PHI @ x + GAMMA @ u
        e_prev, y_prev, ei_prev, ed_prev = e, y, ei, ed
    return np.array(ys), np.array(us), cost, (kp, ki, kd)


def engine_episode(kp, ki, kd, integral_start="control_start", derivative="error", learn=True):
    plant = engine.PlantArrays(engine.LinearDynamics(PHI, GAMMA), CAT_C.copy(),
                               np.full(2, -np.inf), np.full(2, np.inf), CAT_DT)
    signals = engine.Signals(X0, U0, REF.copy(), DIST.copy(), NOISE.copy(), K_ON)
    law = engine.ControlLaw(np.zeros((2, 4)), np.zeros(4), U0, np.zeros(2), np.zeros(2),
                            False, False)
    learning = engine.Learning(np.ascontiguousarray(J_EQ33.T), W_P, W_I, W_D, ETA, learn)
    conventions = engine.Conventions(integral_from_t0=integral_start == "t0",
                                     derivative_on_measurement=derivative == "measurement")
    gains = engine.WorkingGains.copy_of(kp, ki, kd)
    record = engine.Record(np.zeros((N, 2)), np.zeros((N, 2)))
    status, k_end, cost = engine.run_episode(plant, signals, law, learning, conventions,
                                             engine.Limits(1e6, 1e300), gains, record)
    assert status == EpisodeStatus.OK and k_end == N
    return record.Y, record.U, cost, gains


START_GAINS = (KP_EQ40 / 4, np.array([[2.0, -1.0], [1.0, 3.0]]), KD_EQ40 / 4)


@pytest.mark.parametrize("integral_start", ["control_start", "t0"])
@pytest.mark.parametrize("derivative", ["error", "measurement"])
def test_engine_equals_the_numpy_loop_for_every_convention(integral_start, derivative):
    want_y, want_u, want_cost, want_gains = numpy_episode(*START_GAINS, integral_start, derivative)
    y, u, cost, gains = engine_episode(*START_GAINS, integral_start, derivative)
    assert_allclose(y, want_y, rtol=1e-12, atol=1e-14)
    assert_allclose(u, want_u, rtol=1e-12, atol=1e-12)
    assert_allclose(cost, want_cost, rtol=1e-12)
    for got, want in zip(gains, want_gains, strict=True):
        assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # the gains did learn, and the caller's arrays were not touched
    assert np.abs(gains.Ki - START_GAINS[1]).max() > 1e-3
    assert np.array_equal(START_GAINS[1], np.array([[2.0, -1.0], [1.0, 3.0]]))


def test_the_conventions_change_the_episode():
    # Independent of the engine: what each option changes in the numpy loop itself, so
    # the test above compares four genuinely different episodes.
    base = numpy_episode(*START_GAINS)
    t0 = numpy_episode(*START_GAINS, integral_start="t0")
    meas = numpy_episode(*START_GAINS, derivative="measurement")
    assert abs(t0[2] - base[2]) > 1e-3 * base[2]
    # the derivative of −y skips the reference step's kick: u differs at t = 4 s only at first
    step = int(round(4.0 / CAT_DT))
    assert_allclose(meas[1][:step], base[1][:step], rtol=1e-12, atol=1e-12)
    assert np.abs(meas[1][step] - base[1][step]).max() > 1.0


def test_integral_from_t0_holds_the_open_loop_error_at_switch_on():
    # Frozen gains, K_I only: at control start the t0 integral already holds Σ e Δt of the
    # open-loop samples, the default one only e(t_on) Δt.
    ki = np.eye(2)
    zero = np.zeros((2, 2))
    _, u_t0, _, _ = engine_episode(zero, ki, zero, "t0", learn=False)
    y, u_cs, _, _ = engine_episode(zero, ki, zero, "control_start", learn=False)
    e = REF - y  # identical up to switch-on
    assert_allclose(u_cs[K_ON], U0 + e[K_ON] * CAT_DT + DIST[K_ON], rtol=1e-12)
    assert_allclose(u_t0[K_ON], U0 + e[: K_ON + 1].sum(axis=0) * CAT_DT + DIST[K_ON], rtol=1e-10)
