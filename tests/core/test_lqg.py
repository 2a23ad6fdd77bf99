"""The LQG baseline as a simulated controller: its Kalman gain against python-control's
``dlqe``, its episode against a numpy loop written here, its closed loop against one
assembled here, and the comparison's words about which information each baseline used."""

from __future__ import annotations

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import jobs
from pidlab.core.controllers import make_controller
from pidlab.core.plants.catalog import get_plant
from pidlab.core.scenario import make_scenario
from pidlab.core.simulate import LearningLaw, simulate

from .reference import CAT_A, CAT_B, CAT_C, CAT_DT, Q_EQ35, R_EQ35, zoh_expm

PHI, GAMMA = zoh_expm(CAT_A, CAT_B, CAT_DT)
NOISE = [0.002, 0.003]


def _noisy_scenario(**extra):
    plant = get_plant("catamaran")
    return plant, make_scenario(plant, {"noise_std": NOISE, "seed": 7, **extra})


def test_kalman_gain_is_dlqe_with_the_scenarios_noise_and_k_is_dlqr():
    plant, scenario = _noisy_scenario()
    ctrl = make_controller(plant, {"type": "lqg"}).for_scenario(plant, scenario)
    l_ref, _, _ = control.dlqe(PHI, GAMMA, CAT_C, np.eye(2), np.diag(np.square(NOISE)))
    k_ref, _, _ = control.dlqr(PHI, GAMMA, Q_EQ35, R_EQ35)
    assert_allclose(ctrl.to_dict()["L"], l_ref, rtol=1e-6, atol=1e-12)
    assert_allclose(ctrl.to_dict()["K"], k_ref, rtol=1e-6)
    qn, rn = [[2.0, 0.1], [0.1, 1.0]], [[1e-3, 0.0], [0.0, 5e-4]]
    given = make_controller(plant, {"type": "lqg", "Qn": qn, "Rn": rn}).for_scenario(plant, scenario)
    l_given, _, _ = control.dlqe(PHI, GAMMA, CAT_C, np.array(qn), np.array(rn))
    assert_allclose(given.to_dict()["L"], l_given, rtol=1e-6, atol=1e-12)
    again = make_controller(plant, given.to_dict())  # the echo reproduces the same law
    assert_allclose(again.to_dict()["L"], given.to_dict()["L"], rtol=0, atol=0)


def _numpy_lqg(scenario, K, L, w, *, integral_start="control_start", derivative="error",
               u_min=None, u_max=None):
    """The LQG episode written out again: predictor Kalman filter on the noisy y, u = u* − K(x̂ − x*),
    the plant x⁺ = Φx + Γ(u + w), and the cost of eqs. 23–25 (e_I held while clipped)."""
    ref, dist, noise = scenario.signals()
    N, k_on, dt = ref.shape[0], scenario.k_on, CAT_DT
    lhs = np.block([[PHI - np.eye(4), GAMMA], [CAT_C, np.zeros((2, 2))]])
    x, xh = np.array(scenario.x0, dtype=float), np.zeros(4)
    ys, us, cost = [], [], 0.0
    first = 0 if integral_start == "t0" else k_on
    ei_prev = np.zeros(2)
    ei = np.zeros(2)
    e_prev = y_prev = None
    for k in range(N):
        y = CAT_C @ x + noise[k]
        e = ref[k] - y
        if k == 0:
            e_prev, y_prev = e, y
        if k >= first:
            ei = e * dt if k == first else ei_prev + e * dt
        hold = False
        if k >= k_on:
            ed = -(y - y_prev) / dt if derivative == "measurement" else (e - e_prev) / dt
            if k > k_on:
                cost += 0.5 * np.sum(w[0] * e**2 + w[1] * ei**2 + w[2] * ed**2)
            sol = np.linalg.solve(lhs, np.concatenate([np.zeros(4), ref[k]]))
            u = sol[4:] - K @ (xh - sol[:4])
            if u_min is not None:
                clipped = np.clip(u, u_min, u_max)
                hold = bool(np.any(clipped != u))
                u = clipped
        else:
            u = np.zeros(2)
        if hold:
            ei = np.zeros(2) if k == first else ei_prev
        ys.append(y)
        us.append(u + dist[k])
        xh = PHI @ xh + GAMMA @ u + L @ (y - CAT_C @ xh)
        x = PHI @ x + GAMMA @ (u + dist[k])
        e_prev, y_prev, ei_prev = e, y, ei
    return np.array(ys), np.array(us), cost


@pytest.mark.parametrize("options", [
    {},
    {"integral_start": "t0", "derivative": "measurement"},
    {"u_min": [-2.0, -2.0], "u_max": [2.0, 2.0]},
])
def test_simulated_episode_equals_an_independent_numpy_loop(options):
    plant, scenario = _noisy_scenario(reference=[0.02, -0.01])
    sat = {k: options[k] for k in ("u_min", "u_max") if k in options}
    conv = {k: options[k] for k in ("integral_start", "derivative") if k in options}
    ctrl = make_controller(plant, {"type": "lqg", **sat}).for_scenario(plant, scenario)
    w = (np.array([100.0, 5000.0]), np.array([50.0, 20.0]), np.array([100.0, 1.0]))
    law = LearningLaw(np.ones((2, 2)), *w, 1.0)
    traj = simulate(plant, scenario, ctrl, law, **conv)
    K, L = np.array(ctrl.to_dict()["K"]), np.array(ctrl.to_dict()["L"])
    ys, us, cost = _numpy_lqg(scenario, K, L, w, **conv, **sat)
    assert not traj.diverged and traj.y.shape == ys.shape
    assert_allclose(traj.y, ys, rtol=1e-9, atol=1e-12)
    assert_allclose(traj.u, us, rtol=1e-9, atol=1e-12)
    assert traj.cost == pytest.approx(cost, rel=1e-9)
    if sat:  # the clip was active, so the check covered it
        assert np.max(np.abs(traj.u - scenario.signals()[1])) == pytest.approx(2.0)


def _session(**body):
    run = jobs.prepare_session({"plant": "catamaran", "max_episodes": 2,
                                "scenario": {"noise_std": NOISE, "seed": 7}, **body})
    for _ in run:
        pass
    return run, run.outcome()


def test_session_with_an_lqg_baseline_analyses_plant_plus_observer_as_assembled_here():
    run, doc = _session(baseline={"type": "lqg"})
    ctrl = doc["request"]["baseline"]
    K, L = np.array(ctrl["K"]), np.array(ctrl["L"])
    a = np.block([[PHI, -GAMMA @ K], [L @ CAT_C, PHI - GAMMA @ K - L @ CAT_C]])
    want = sorted(np.linalg.eigvals(a), key=lambda z: (-abs(z), -z.imag))
    got = [complex(*row["z"]) for row in doc["comparison"]["analysis"]["baseline"]["eigenvalues"]]
    assert_allclose(sorted(got, key=lambda z: (-abs(z), -z.imag)), want, atol=1e-9)
    assert doc["comparison"]["baseline"]["stable"] is True
    # its cost is the frozen run of the same scenario (same noise, same disturbance)
    w = tuple(np.array(run.request["weights"][k]) for k in ("W_P", "W_I", "W_D"))
    _, _, cost = _numpy_lqg(run.scenario, K, L, w)
    assert doc["comparison"]["baseline"]["cost"] == pytest.approx(cost, rel=1e-9)


def test_noisy_comparison_says_the_lqr_sees_the_true_state_and_offers_the_lqg():
    _, doc = _session()
    comp = doc["comparison"]
    assert "true plant state" in comp["information"]["baseline"]
    assert "noisy" not in comp["information"]["baseline"]
    assert "measurement noise" in comp["information"]["pid"]
    assert comp["equal_information_baseline"] == {"type": "lqg"}
    assert any("noise-free" in n and '"lqg"' in n for n in comp["notes"])
    assert "true state" in comp["labels"]["baseline"]
    _, lqg = _session(baseline={"type": "lqg"})
    comp = lqg["comparison"]
    assert "measured outputs" in comp["information"]["baseline"]
    assert comp["notes"] == [] and comp["equal_information_baseline"] is None


def test_simulation_request_runs_the_lqg_and_refuses_a_half_given_law():
    out = jobs.run_simulation({"plant": "catamaran", "controller": {"type": "lqg"},
                               "scenario": {"noise_std": NOISE}})
    assert out["status"] == "ok" and out["controller"]["type"] == "lqg"
    assert_allclose(out["controller"]["Rn"], np.diag(np.square(NOISE)), rtol=1e-12)
    with pytest.raises(ValueError) as err:
        jobs.run_simulation({"plant": "catamaran", "controller": {"type": "lqg", "K": [[0.0] * 4] * 2}})
    assert err.value.loc == ("controller", "L")
