"""Closed-loop analysis against loops assembled here, python-control called directly, the paper's
poles and the growth rate of pidlab's own simulation."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.linalg import expm

from pidlab.core import analysis
from pidlab.core.controllers import make_controller
from pidlab.core.errors import PidlabError
from pidlab.core.plants.catalog import get_plant
from pidlab.core.scenario import make_scenario
from pidlab.core.simulate import simulate
from pidlab.encoding import dumps

from .reference import (
    CAT_A,
    CAT_B,
    CAT_C,
    CAT_DT,
    K_EQ36,
    KD_EQ40,
    KP_EQ40,
    LQR_POLES,
    PD_POLES_EQ40,
    TANK_POINTS,
    continuous_pd_matrix,
    numerical_jacobian,
    tank_rhs,
    tank_steady_state,
    zoh_expm,
)

PHI, GAMMA = zoh_expm(CAT_A, CAT_B, CAT_DT)
#: issue 9: eq. 40 as pidlab runs it (backward difference, Δt = 0.01 s), as ln z / Δt
EQ40_SAMPLED = np.array([-0.23 + 156j, -0.23 - 156j, -10.9, -18.7 + 12.9j, -18.7 - 12.9j, -176.5])
PID_EQ40 = {"type": "pid", "Kp": KP_EQ40.tolist(), "Kd": KD_EQ40.tolist()}


def engine_pid_step(phi, gamma, c, kp, ki, kd, dt):
    """One sample of plant + PID written from the engine's equations (core/_kernel.py).

    State (x, e_I(t−1), e(t−1)) with r = 0: e = −y, e_I = e_I(t−1) + e Δt,
    e_d = (e − e(t−1)) / Δt, u = K_P e + K_I e_I + K_D e_d, x⁺ = Φx + Γu.
    """
    def step(x, ei_prev, e_prev, r=0.0, w=0.0):
        e = r - c @ x
        ei = ei_prev + e * dt
        ed = (e - e_prev) / dt
        u = kp @ e + ki @ ei + kd @ ed + w
        return phi @ x + gamma @ u, ei, e, u
    return step


def matrix_of(step, n, q):
    """The closed-loop matrix of a linear one-step map, column by column."""
    size = n + 2 * q
    cols = []
    for k in range(size):
        v = np.zeros(size)
        v[k] = 1.0
        xn, ei, e, _ = step(v[:n], v[n:n + q], v[n + q:])
        cols.append(np.concatenate([xn, ei, e]))
    return np.array(cols).T


def sorted_eig(values):
    return np.array(sorted(values, key=lambda z: (round(z.real, 6), round(z.imag, 6))))


def result_s(res):
    return np.array([complex(*row["s"]) for row in res["eigenvalues"]])


def test_eq40_with_an_ideal_derivative_has_the_papers_continuous_poles():
    mine = np.linalg.eigvals(continuous_pd_matrix(CAT_A, CAT_B, CAT_C, KP_EQ40, KD_EQ40))
    assert_allclose(sorted_eig(mine), sorted_eig(PD_POLES_EQ40), atol=0.5)
    res = analysis.analyse_request({"plant": "catamaran", "controller": PID_EQ40})
    theirs = np.array([complex(*s) for s in res["continuous"]["eigenvalues"]])
    assert_allclose(sorted_eig(theirs), sorted_eig(mine), atol=1e-6)


def test_eq40_as_pidlab_runs_it_shows_the_lightly_damped_pair():
    step = engine_pid_step(PHI, GAMMA, CAT_C, KP_EQ40, np.zeros((2, 2)), KD_EQ40, CAT_DT)
    a = matrix_of(step, 4, 2)
    z_mine = np.linalg.eigvals(a)
    res = analysis.analyse_request({"plant": "catamaran", "controller": PID_EQ40})
    z_theirs = np.array([complex(*row["z"]) for row in res["eigenvalues"]])
    # the engine's e_I of a PD (K_I = 0) feeds nothing back: its two z = 1 modes are not the loop's
    z_loop = z_mine[np.abs(z_mine - 1) > 1e-9]
    assert_allclose(sorted_eig(z_theirs), sorted_eig(z_loop), atol=1e-9)
    assert_allclose(sorted_eig(result_s(res)), sorted_eig(EQ40_SAMPLED), atol=0.15)
    pair = [row for row in res["eigenvalues"] if abs(row["s"][1]) > 100]
    assert len(pair) == 2 and all(abs(row["abs"] - 0.998) < 5e-4 for row in pair)
    assert res["stable"] is True and res["spectral_radius"] == pytest.approx(max(abs(z_loop)))


def test_eq36_lqr_poles_continuous_and_sampled():
    res = analysis.analyse_request({"plant": "catamaran"})  # the default baseline is eq. 36
    cont = np.array([complex(*s) for s in res["continuous"]["eigenvalues"]])
    assert_allclose(sorted_eig(cont), sorted_eig(LQR_POLES), atol=0.15)
    z = np.linalg.eigvals(PHI - GAMMA @ K_EQ36)
    assert max(abs(z)) == pytest.approx(0.955, abs=5e-4)
    assert res["spectral_radius"] == pytest.approx(max(abs(z)), rel=1e-9)
    assert res["margins"]["output"] is None and "plant input only" in res["margins"]["note"]


def _growth_per_second(y, dt, window=1.0):
    """Slope of log(max |y| per window): the decay or growth rate of the dominant mode."""
    k = int(round(window / dt))
    peaks = [np.max(np.abs(y[i:i + k])) for i in range(0, len(y) - k + 1, k)]
    t = np.arange(len(peaks)) * window
    return np.polyfit(t, np.log(peaks), 1)[0]


@pytest.mark.parametrize("scale", [1.0, 1.05])
def test_spectral_radius_matches_the_growth_rate_of_a_simulation(scale):
    """Eq. 40 (decaying slowly) and a stiffer derivative (unstable): what the engine shows."""
    plant = get_plant("catamaran")
    spec = {"type": "pid", "Kp": KP_EQ40.tolist(), "Kd": (scale * KD_EQ40).tolist()}
    res = analysis.analyse_request({"plant": "catamaran", "controller": spec})
    rate = math.log(res["spectral_radius"]) / CAT_DT
    scen = make_scenario(plant, {"duration": 5.0, "control_start": 0.0, "x0": [1e-4, 0, 1e-4, 0],
                                 "disturbance": {"type": "none"}})
    traj = simulate(plant, scen, make_controller(plant, spec))
    assert not traj.diverged  # the whole run is used
    y = traj.y[int(1 / CAT_DT):]  # after the fast modes have gone
    measured = _growth_per_second(y[:, 1], CAT_DT)
    assert measured == pytest.approx(rate, abs=0.03 + 0.02 * abs(rate))
    assert res["stable"] is (rate < 0)


def test_unstable_loop_has_finite_eigenvalues_and_null_margins():
    spec = {"type": "pid", "Kp": KP_EQ40.tolist(), "Kd": (1.3 * KD_EQ40).tolist()}
    res = analysis.analyse_request({"plant": "catamaran", "controller": spec})
    assert res["stable"] is False and res["spectral_radius"] > 1
    assert res["margins"]["input"] is None and res["margins"]["output"] is None
    assert res["margins"]["note"] == "unstable loop: margins undefined"
    assert res["step"] is None and res["sensitivity"] is None
    assert all(math.isfinite(v) for row in res["eigenvalues"] for v in row["z"])
    dumps(res)  # refuses NaN and infinities


def _pid_loop_ss(kp, ki, kd, dt):
    """Plant P (u → y) and the engine's PID as K (e → u), as python-control systems."""
    plant = control.ss(PHI, GAMMA, CAT_C, np.zeros((2, 2)), dt)
    # controller states: e_I(t−1) (2), e(t−1) (2); input e(t), output u(t)
    a = np.block([[np.eye(2), np.zeros((2, 2))], [np.zeros((2, 2)), np.zeros((2, 2))]])
    b = np.vstack([dt * np.eye(2), np.eye(2)])
    c = np.hstack([ki, -kd / dt])
    d = kp + dt * ki + kd / dt
    return plant, control.ss(a, b, c, d, dt)


def test_step_info_matches_python_control_on_an_independent_loop():
    ki = np.array([[20.0, 0.0], [0.0, 10.0]])
    spec = {"type": "pid", "Kp": KP_EQ40.tolist(), "Ki": ki.tolist(), "Kd": KD_EQ40.tolist()}
    res = analysis.analyse_request({"plant": "catamaran", "controller": spec})
    plant, ctrl = _pid_loop_ss(KP_EQ40, ki, KD_EQ40, CAT_DT)
    # y = P K (r − y): the loop from r to y, assembled by python-control's interconnection
    loop = control.feedback(plant * ctrl, np.eye(2))
    t = np.arange(res["step"]["samples"]) * CAT_DT
    resp = control.step_response(loop, t, squeeze=False)
    for j in range(2):
        got = res["step"]["reference"][j]["outputs"][j]
        info = control.step_info(resp.outputs[j, j], t)
        assert got["rise_time"] == pytest.approx(info["RiseTime"], abs=1e-9)
        assert got["settling_time"] == pytest.approx(info["SettlingTime"], abs=1e-9)
        assert got["overshoot"] == pytest.approx(info["Overshoot"], rel=1e-6, abs=1e-9)
        assert got["peak"] == pytest.approx(info["Peak"], rel=1e-6)
        assert got["steady_state"] == pytest.approx(1.0, abs=1e-3)  # integral action
    # input-disturbance step on input 0: y = (I + P K)⁻¹ P w
    dist = control.feedback(plant, ctrl)
    resp_w = control.step_response(dist, t, squeeze=False)
    traces = res["step"]["disturbance"][0]["y"]
    idx = np.unique(np.linspace(0, t.size - 1, len(res["step"]["t"])).round().astype(int))
    assert_allclose(traces[0], resp_w.outputs[0, 0, idx], atol=1e-9)
    assert_allclose(traces[1], resp_w.outputs[1, 0, idx], atol=1e-9)


def test_disk_margins_match_python_control_on_an_independent_loop():
    res = analysis.analyse_request({"plant": "catamaran", "controller": PID_EQ40})
    omega = np.array(res["sensitivity"]["omega"])
    plant, ctrl = _pid_loop_ss(KP_EQ40, np.zeros((2, 2)), KD_EQ40, CAT_DT)
    for where, loop in (("output", plant * ctrl), ("input", ctrl * plant)):
        dm, dgm, dpm = control.disk_margins(loop, omega, skew=0.0)
        got = res["margins"][where]
        assert got["disk_margin"] == pytest.approx(dm, rel=1e-6)
        assert got["gain_margin_db"] == pytest.approx(dgm, rel=1e-6)
        assert got["phase_margin_deg"] == pytest.approx(dpm, rel=1e-6)
        # S and T from python-control's frequency response of the same loop
        mag, phase, _ = control.feedback(control.ss([], [], [], np.eye(2), CAT_DT), loop
                                         ).frequency_response(omega)
        s_resp = (mag * np.exp(1j * phase)).transpose(2, 0, 1)
        sv = np.linalg.svd(s_resp, compute_uv=False)
        assert_allclose(res["sensitivity"][where]["S"], sv, rtol=1e-6)


def test_lqr_input_margins_match_python_control():
    res = analysis.analyse_request({"plant": "catamaran"})
    omega = np.array(res["sensitivity"]["omega"])
    loop = control.ss(PHI, GAMMA, K_EQ36, np.zeros((2, 2)), CAT_DT)  # L_i = K (zI − Φ)⁻¹ Γ
    dm, _, _ = control.disk_margins(loop, omega)
    assert res["margins"]["input"]["disk_margin"] == pytest.approx(dm, rel=1e-6)


@pytest.mark.parametrize("op", ["P-", "P+"])
def test_nonlinear_plant_is_analysed_at_its_linearisation_and_says_so(op):
    v, k, gamma, _ = TANK_POINTS[op]
    h0 = tank_steady_state(v, k, gamma)
    a = numerical_jacobian(lambda h: tank_rhs(h, np.array(v), k, gamma), h0)
    b = numerical_jacobian(lambda u: tank_rhs(h0, u, k, gamma), np.array(v, dtype=float))
    phi = expm(a * 1.0)
    res = analysis.analyse_request({"plant": {"id": "quadruple-tank", "params": {"operating_point": op}},
                                    "controller": {"type": "none"}})
    assert res["plant"]["linearized"] is True and res["plant"]["operating_point"]["u0"] == list(v)
    assert "linearisation" in res["notes"][0]
    z = np.array([complex(*row["z"]) for row in res["eigenvalues"]])
    assert_allclose(sorted_eig(z), sorted_eig(np.linalg.eigvals(phi)), rtol=1e-5)
    assert b.shape == (4, 2)
    assert res["margins"]["note"].startswith("no controller")


@pytest.mark.parametrize(("controller", "loc"), [
    ({"type": "pid", "Kp": [[1.0, 2.0, 3.0]]}, ("controller", "Kp")),
    ({"type": "lqr", "K": [[1.0, 0.0]]}, ("controller", "K")),
    ({"type": "lqr", "Q": np.eye(3).tolist()}, ("controller", "Q")),
    ({"type": "lqg", "Rn": [[1.0]]}, ("controller", "Rn")),
    ({"type": "lqr", "design": "sampled"}, ("controller", "design")),
    ({"type": "bang-bang"}, ("controller", "type")),
])
def test_a_loop_that_cannot_be_formed_names_the_field(controller, loc):
    with pytest.raises(PidlabError) as err:
        analysis.analyse_request({"plant": "catamaran", "controller": controller})
    assert err.value.loc == loc


def test_engine_controllers_are_read_as_the_engine_runs_them():
    """A PID, the eq. 36 LQR and an LQI mapped onto the engine give the loops built above."""
    from pidlab.core import baselines
    from pidlab.core.loop import sampled_plant

    plant = get_plant("catamaran")
    sp = sampled_plant(plant)
    pid = make_controller(plant, PID_EQ40)
    direct = analysis.analyse_request({"plant": "catamaran", "controller": PID_EQ40})
    summary = analysis.stability_summary(plant, np.zeros(2), pid)
    assert summary["spectral_radius"] == pytest.approx(direct["spectral_radius"], rel=1e-12)
    assert summary["disk_margin_output"] == pytest.approx(direct["margins"]["output"]["disk_margin"])
    lqr = analysis.stability_summary(plant, np.zeros(2), make_controller(plant, None))
    assert lqr["spectral_radius"] == pytest.approx(max(abs(np.linalg.eigvals(PHI - GAMMA @ K_EQ36))))
    law = analysis.law_for(plant, sp, {"type": "lqi"})
    mapped = analysis.stability_summary(plant, np.zeros(2), baselines.engine_controller(sp, law))
    z_law = np.linalg.eigvals(analysis.close_loop(sp, law).A)
    z_mapped = np.array([complex(*row["z"]) for row in mapped["eigenvalues"]])
    assert_allclose(sorted_eig(z_mapped), sorted_eig(z_law), atol=1e-9)


def test_derivative_on_the_measurement_keeps_the_loop_and_removes_the_kick():
    """Same eigenvalues (r is constant), but a reference step no longer kicks u by K_D/Δt."""
    from pidlab.core.loop import close_loop, pid_law, sampled_plant

    sp = sampled_plant(get_plant("catamaran"))
    on_error = pid_law(sp, KP_EQ40, np.zeros((2, 2)), KD_EQ40)
    on_y = pid_law(sp, KP_EQ40, np.zeros((2, 2)), KD_EQ40, derivative_on_measurement=True)
    a, b = close_loop(sp, on_error), close_loop(sp, on_y)
    assert_allclose(sorted_eig(np.linalg.eigvals(a.A)), sorted_eig(np.linalg.eigvals(b.A)), atol=1e-9)
    # the first input sample after a unit reference step on heave: K_P + K_D/Δt vs K_P only
    assert_allclose(a.D_ur[:, 0], KP_EQ40[:, 0] + KD_EQ40[:, 0] / CAT_DT)
    assert_allclose(b.D_ur[:, 0], KP_EQ40[:, 0])
    # and an independent recursion of e_d = −(y − y_prev)/Δt gives the same step response
    x, y_prev = np.zeros(4), np.zeros(2)
    r = np.array([1.0, 0.0])
    xi = np.zeros(b.A.shape[0])
    for _ in range(50):
        y = CAT_C @ x
        u = KP_EQ40 @ (r - y) - KD_EQ40 @ (y - y_prev) / CAT_DT
        x, y_prev = PHI @ x + GAMMA @ u, y
        xi = b.A @ xi + b.B_r @ r
    assert_allclose(b.C_y @ xi, CAT_C @ x, atol=1e-12)


def test_session_analysis_names_each_gain_set_and_the_baseline():
    from pidlab.core.controllers import Gains

    plant = get_plant("catamaran")
    eq40 = Gains(KP_EQ40, np.zeros((2, 2)), KD_EQ40)
    wild = Gains(KP_EQ40, np.zeros((2, 2)), 1.3 * KD_EQ40)
    doc = analysis.session_analysis(plant, np.zeros(2), {"best": eq40, "final": wild},
                                    make_controller(plant, None))
    assert doc["best"]["stable"] is True and doc["final"]["stable"] is False
    assert doc["final"]["margins_note"] == "unstable loop: margins undefined"
    assert "POST /api/analysis" in doc["best"]["margins_note"]
    assert doc["baseline"]["spectral_radius"] == pytest.approx(
        max(abs(np.linalg.eigvals(PHI - GAMMA @ K_EQ36))))
    dumps(doc)


def test_a_sessions_comparison_calls_stable_what_the_closed_loop_is():
    """An unstable PID that does not blow up within a short episode is not stable (issue 9)."""
    from pidlab.core import jobs

    kd = (1.05 * KD_EQ40).tolist()
    run = jobs.prepare_session({
        "plant": "catamaran", "max_episodes": 1, "eta": 1e-12,
        "initial_gains": {"Kp": KP_EQ40.tolist(), "Kd": kd},
        "scenario": {"duration": 1.0, "control_start": 0.0,
                     "disturbance": {"type": "step", "time": 0.0, "amplitude": [0.01, 0.0]}}})
    for _ in run:
        pass
    comparison = run.outcome()["comparison"]
    pid = comparison["pid"]
    expected = analysis.analyse_request({"plant": "catamaran", "controller": {
        "type": "pid", "Kp": KP_EQ40.tolist(), "Kd": kd}})["spectral_radius"]
    assert pid["blew_up"] is False and pid["stable"] is False
    assert pid["spectral_radius"] == pytest.approx(expected, rel=1e-6)
    assert comparison["baseline"]["stable"] is True and comparison["baseline"]["blew_up"] is False
    assert set(comparison["analysis"]) >= {"best", "final", "baseline", "meaning"}
    dumps(comparison)
