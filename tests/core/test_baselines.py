"""Baseline designs against python-control called directly, and loops simulated independently."""

from __future__ import annotations

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import analysis, baselines
from pidlab.core.loop import sampled_plant
from pidlab.core.plants.catalog import get_plant, resolve
from pidlab.core.scenario import make_scenario
from pidlab.core.simulate import simulate

from .reference import CAT_A, CAT_B, CAT_C, CAT_DT, K_EQ36, Q_EQ35, R_EQ35, zoh_expm

PHI, GAMMA = zoh_expm(CAT_A, CAT_B, CAT_DT)


def _analyse(controller, plant="catamaran"):
    return analysis.analyse_request({"plant": plant, "controller": controller})


def test_continuous_design_reproduces_eq36_and_discrete_design_is_dlqr():
    cont = _analyse({"type": "lqr", "design": "continuous"})  # eq. 35 weights by default
    assert_allclose(cont["controller"]["K"], K_EQ36, atol=0.02)
    k_c, _, _ = control.lqr(CAT_A, CAT_B, Q_EQ35, R_EQ35)
    assert_allclose(cont["controller"]["K"], k_c, rtol=1e-6)
    disc = _analyse({"type": "lqr", "design": "discrete"})
    k_d, _, _ = control.dlqr(PHI, GAMMA, Q_EQ35, R_EQ35)
    assert_allclose(disc["controller"]["K"], k_d, rtol=1e-6)
    z = np.linalg.eigvals(PHI - GAMMA @ k_d)
    assert disc["spectral_radius"] == pytest.approx(max(abs(z)), rel=1e-9)
    assert disc["continuous"] is not None  # the same K's continuous poles, for comparison


def _fast_double_integrator():
    return {"type": "state-space", "A": [[0.0, 1.0], [0.0, 0.0]], "B": [[0.0], [1.0]],
            "C": [[1.0, 0.0]], "dt": 1.0}


def test_a_continuous_design_unstable_once_sampled_says_so_and_names_the_discrete_one():
    weights = {"Q": [[1e4, 0.0], [0.0, 1.0]], "R": [[1e-2]]}
    cont = _analyse({"type": "lqr", "design": "continuous", **weights}, _fast_double_integrator())
    k_c, _, _ = control.lqr([[0, 1], [0, 0]], [[0], [1]], weights["Q"], weights["R"])
    phi, gamma = zoh_expm(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), 1.0)
    rho_c = max(abs(np.linalg.eigvals(phi - gamma @ k_c)))
    assert rho_c > 1 and cont["stable"] is False
    assert cont["spectral_radius"] == pytest.approx(rho_c, rel=1e-9)
    note = " ".join(cont["notes"])
    assert "unstable once sampled" in note and '"design": "discrete"' in note
    k_d, _, _ = control.dlqr(phi, gamma, weights["Q"], weights["R"])
    rho_d = max(abs(np.linalg.eigvals(phi - gamma @ k_d)))
    assert cont["controller"]["discrete_alternative"]["spectral_radius"] == pytest.approx(rho_d)
    disc = _analyse({"type": "lqr", "design": "discrete", **weights}, _fast_double_integrator())
    assert disc["stable"] is True and rho_d < 1


def test_discrete_domain_plant_has_only_the_discrete_design():
    plant = {**_fast_double_integrator(), "domain": "discrete", "A": [[1.0, 1.0], [0.0, 1.0]],
             "B": [[0.5], [1.0]]}
    res = _analyse({"type": "lqr"}, plant)
    assert res["controller"]["design"] == "discrete"
    with pytest.raises(ValueError) as err:
        _analyse({"type": "lqr", "design": "continuous"}, plant)
    assert err.value.loc == ("controller", "design")


def test_lqg_kalman_gain_is_dlqe_and_the_loop_separates():
    qn, rn = np.diag([2.0, 3.0]), np.diag([1e-3, 4e-3])
    res = _analyse({"type": "lqg", "Qn": qn.tolist(), "Rn": rn.tolist()})
    l_ref, p_ref, _ = control.dlqe(PHI, GAMMA, CAT_C, qn, rn)
    k_ref, _, _ = control.dlqr(PHI, GAMMA, Q_EQ35, R_EQ35)
    assert_allclose(res["controller"]["L"], l_ref, rtol=1e-6, atol=1e-12)
    assert_allclose(res["controller"]["K"], k_ref, rtol=1e-6)
    z = np.array([complex(*row["z"]) for row in res["eigenvalues"]])
    expected = np.concatenate([np.linalg.eigvals(PHI - GAMMA @ k_ref),
                               np.linalg.eigvals(PHI - l_ref @ CAT_C)])
    key = lambda v: (round(v.real, 8), round(v.imag, 8))  # noqa: E731
    assert_allclose(sorted(z, key=key), sorted(expected, key=key), atol=1e-9)
    assert res["margins"]["output"] is not None  # an output-feedback law: both loops exist


def test_lqg_estimator_error_has_the_dlqe_covariance_in_an_independent_simulation():
    """x̂⁺ = Φx̂ + Γu + L(y − Hx̂) with noise of covariance Qn (input) and Rn (output):
    the estimation error's covariance is dlqe's P."""
    qn, rn = np.diag([1.0, 1.0]), np.diag([1e-4, 1e-3])
    res = _analyse({"type": "lqg", "Qn": qn.tolist(), "Rn": rn.tolist()})
    L, K = np.array(res["controller"]["L"]), np.array(res["controller"]["K"])
    _, p_ref, _ = control.dlqe(PHI, GAMMA, CAT_C, qn, rn)
    rng = np.random.default_rng(3)
    x, xh = np.zeros(4), np.zeros(4)
    errs = []
    for k in range(40_000):
        y = CAT_C @ x + rng.multivariate_normal(np.zeros(2), rn)
        u = -K @ xh
        w = rng.multivariate_normal(np.zeros(2), qn)
        x, xh = PHI @ x + GAMMA @ (u + w), PHI @ xh + GAMMA @ u + L @ (y - CAT_C @ xh)
        if k > 500:
            errs.append(x - xh)
    cov = np.cov(np.array(errs).T)
    assert np.trace(cov) == pytest.approx(np.trace(p_ref), rel=0.1)


def test_lqg_reference_step_matches_an_independent_recursion():
    res = _analyse({"type": "lqg"})
    L, K = np.array(res["controller"]["L"]), np.array(res["controller"]["K"])
    # steady state holding r = e_0: Φx* + Γu* = x*, Cx* = r (square: solved exactly)
    lhs = np.block([[PHI - np.eye(4), GAMMA], [CAT_C, np.zeros((2, 2))]])
    sol = np.linalg.solve(lhs, np.concatenate([np.zeros(4), [1.0, 0.0]]))
    xs, us = sol[:4], sol[4:]
    x, xh = np.zeros(4), np.zeros(4)
    ys = []
    for _ in range(res["step"]["samples"]):
        ys.append(CAT_C @ x)
        u = us - K @ (xh - xs)
        x, xh = PHI @ x + GAMMA @ u, PHI @ xh + GAMMA @ u + L @ (CAT_C @ x - CAT_C @ xh)
    ys = np.array(ys)
    idx = np.unique(np.linspace(0, len(ys) - 1, len(res["step"]["t"])).round().astype(int))
    assert_allclose(np.array(res["step"]["reference"][0]["y"]).T, ys[idx], atol=1e-9)


def test_lqi_is_dlqr_of_the_augmented_model_and_removes_a_constant_disturbance():
    res = _analyse({"type": "lqi", "Q_I": [[100.0, 0.0], [0.0, 100.0]]})
    a_aug = np.block([[PHI, np.zeros((4, 2))], [-CAT_DT * CAT_C, np.eye(2)]])
    b_aug = np.vstack([GAMMA, np.zeros((2, 2))])
    q_aug = np.block([[Q_EQ35, np.zeros((4, 2))], [np.zeros((2, 4)), 100.0 * np.eye(2)]])
    k_ref, _, _ = control.dlqr(a_aug, b_aug, q_aug, R_EQ35)
    assert_allclose(res["controller"]["K_x"], k_ref[:, :4], rtol=1e-6)
    assert_allclose(res["controller"]["K_z"], k_ref[:, 4:], rtol=1e-6)
    for row in res["step"]["disturbance"]:  # integral action: the output returns to 0
        assert all(o["returns_to_zero"] and abs(o["steady_state"]) < 0.01 * abs(o["peak"])
                   for o in row["outputs"])
    assert res["step"]["reference"][0]["outputs"][0]["steady_state"] == pytest.approx(1.0, abs=1e-4)


def test_lqi_runs_in_the_engine_as_the_analysis_predicts():
    plant = get_plant("catamaran")
    sp = sampled_plant(plant)
    law = analysis.law_for(plant, sp, {"type": "lqi"})
    ctrl = baselines.engine_controller(sp, law)
    res = analysis.analyse(plant, sp, law)
    n = res["step"]["samples"]
    scen = make_scenario(plant, {"duration": (n - 1) * CAT_DT, "control_start": 0.0,
                                 "reference": [0.1, 0.0], "disturbance": {"type": "none"}})
    traj = simulate(plant, scen, ctrl)
    idx = np.unique(np.linspace(0, n - 1, len(res["step"]["t"])).round().astype(int))
    predicted = 0.1 * np.array(res["step"]["reference"][0]["y"]).T
    assert_allclose(traj.y[idx], predicted, atol=1e-9)


def test_default_weights_come_from_the_plant():
    q, r = baselines.default_weights(get_plant("catamaran"))
    assert_allclose(q, Q_EQ35) and assert_allclose(r, R_EQ35)
    tank = resolve("quadruple-tank")
    q, r = baselines.default_weights(tank)
    assert_allclose(q, np.diag([10.0, 10.0, 1.0, 1.0]))


def test_lqi_and_a_designed_lqr_are_controllers_the_engine_runs():
    """Registered types: simulations and session baselines take them, and documents round-trip."""
    from pidlab.core import jobs
    from pidlab.core.controllers import make_controller

    plant = get_plant("catamaran")
    for spec in ({"type": "lqi"}, {"type": "lqr", "design": "discrete"}):
        first = make_controller(plant, spec)
        again = make_controller(plant, first.to_dict())
        assert again.to_dict() == first.to_dict()
        assert_allclose(again.K, first.K, rtol=0, atol=0)
    disc = make_controller(plant, {"type": "lqr", "design": "discrete"})
    k_d, _, _ = control.dlqr(PHI, GAMMA, Q_EQ35, R_EQ35)
    assert_allclose(disc.K, k_d, rtol=1e-6)
    # LQI under a constant input disturbance: the outputs return to the reference
    res = jobs.run_simulation({"plant": "catamaran", "controller": {"type": "lqi"}, "scenario": {
        "duration": 30.0, "control_start": 0.0, "reference": [0.05, 0.0],
        "disturbance": {"type": "step", "time": 5.0, "amplitude": [2.0, -1.0]}}})
    assert res["status"] == "ok"
    assert_allclose(np.asarray(res["y"])[-1], [0.05, 0.0], atol=1e-4)
    run = jobs.prepare_session({"plant": "catamaran", "max_episodes": 1,
                                "baseline": {"type": "lqr", "design": "discrete"}})
    for _ in run:
        pass
    assert run.outcome()["comparison"]["baseline"]["stable"] is True


def test_a_designed_lqr_unstable_once_sampled_is_said_in_its_document():
    from pidlab.core.controllers import make_controller

    plant = resolve(_fast_double_integrator())
    ctrl = make_controller(plant, {"type": "lqr", "design": "continuous",
                                   "Q": [[1e4, 0.0], [0.0, 1.0]], "R": [[1e-2]]})
    doc = ctrl.to_dict()
    assert doc["design"] == "continuous" and "unstable once sampled" in doc["notes"][0]
