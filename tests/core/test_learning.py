"""The learner: eqs. 27/29/31 against the benchmark's plain-numpy reading of the paper, the
paper's experiment (§7), the eq. 21 convergence indicator, the divergence guard, stop rules."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab import cli, encoding
from pidlab.core import jobs
from pidlab.core.learning import convergence
from pidlab.core.plants import catalog

from .reference import (
    CAT_A,
    CAT_B,
    CAT_C,
    CAT_DT,
    IAE_LQR,
    IAE_PD,
    J_EQ33,
    discrete_pd_matrix,
    paper_session_body,
    wave_body,
    zoh_expm,
)

CAT_J = CAT_C @ zoh_expm(CAT_A, CAT_B, CAT_DT)[1]


# -- against bench/learning.py's numpy_reference_session ----------------------------------

REFERENCE_CASES = {
    "paper": {},
    "bigger wave": {"amplitude": 8.0},
    "earlier control": {"control_start": 3.0},
    "exact jacobian": {"jacobian": CAT_J},
}


@pytest.mark.parametrize("case", list(REFERENCE_CASES))
def test_learning_equals_the_numpy_reference(bench, case):
    kwargs = REFERENCE_CASES[case]
    episodes = 10
    costs, kp, ki, kd = bench.numpy_reference_session(episodes, **kwargs)
    amplitude = kwargs.get("amplitude", 5.0)
    body = paper_session_body(
        max_episodes=episodes,
        jacobian=np.asarray(kwargs.get("jacobian", J_EQ33)).tolist(),
        scenario={"duration": 15.0, "control_start": kwargs.get("control_start", 5.0),
                  "disturbance": {"type": "wave", "amplitude": [amplitude, amplitude],
                                  "frequency": 0.8, "phase": [0.0, 1.0]}},
    )
    run = jobs.prepare_session(body)
    records = list(run)
    assert run.status == "max_episodes"
    assert [r.index for r in records] == list(range(1, episodes + 1))
    assert_allclose([r.cost for r in records], costs, rtol=1e-9)
    final = records[-1].gains
    assert_allclose(final.Kp, kp, rtol=1e-9, atol=1e-12)
    assert_allclose(final.Ki, ki, rtol=1e-9, atol=1e-12)
    assert_allclose(final.Kd, kd, rtol=1e-9, atol=1e-12)
    assert np.abs(kp).max() > 1.0  # the gains did move: the comparison is not of zeros


def test_learning_with_integral_weight_equals_the_numpy_reference(bench):
    w_i = np.array([50.0, 2000.0])
    costs, kp, ki, kd = bench.numpy_reference_session(10, weights=(bench.W_P, w_i, bench.W_D))
    body = paper_session_body(max_episodes=10)
    body["weights"] = {**body["weights"], "W_I": w_i.tolist()}
    records = list(jobs.prepare_session(body))
    assert_allclose([r.cost for r in records], costs, rtol=1e-9)
    final = records[-1].gains
    assert_allclose(final.Kp, kp, rtol=1e-9, atol=1e-12)
    assert_allclose(final.Ki, ki, rtol=1e-9, atol=1e-12)
    assert_allclose(final.Kd, kd, rtol=1e-9, atol=1e-12)
    assert np.abs(ki).max() > 0.1  # the integral path was exercised


# -- the paper's experiment (docs/paper.md §7) ------------------------------------------------

@pytest.fixture(scope="module")
def paper_run():
    run = jobs.prepare_session(paper_session_body())
    records = list(run)
    return run, records, run.outcome()


def test_paper_experiment_cost_falls_more_than_tenfold(paper_run):
    run, records, _ = paper_run
    assert run.status == "max_episodes"
    assert len(records) == 52
    costs = np.array([r.cost for r in records])
    assert costs[0] / costs[-1] > 10
    assert np.all(np.isfinite(costs)) and np.all(costs > 0)


def test_paper_experiment_pd_beats_the_eq36_lqr(paper_run):
    _, _, outcome = paper_run
    pid, lqr = outcome["comparison"]["pid"], outcome["comparison"]["baseline"]
    assert pid["stable"] and lqr["stable"]
    iae_pid, iae_lqr = np.array(pid["iae"]), np.array(lqr["iae"])
    assert np.all(iae_pid < iae_lqr)
    # docs/paper.md §7 says "about 0.25 vs 0.63 m·s heave, 0.10 vs 1.1 °·s pitch" (2 digits);
    # measured 0.258/0.110 and 0.632/1.109. 15 % covers two-digit rounding of "about".
    assert_allclose(iae_pid, IAE_PD, rtol=0.15)
    assert_allclose(iae_lqr, IAE_LQR, rtol=0.15)
    # §7: the learned PD uses much larger foil angles than the LQR.
    assert np.all(np.array(pid["max_abs_u"]) > np.array(lqr["max_abs_u"]))
    assert_allclose(outcome["comparison"]["baseline_controller"]["K"],
                    catalog.get_plant("catamaran").defaults()["lqr"]["K"], rtol=0, atol=0)


def test_best_gains_are_the_ones_that_entered_the_best_episode(paper_run):
    run, records, outcome = paper_run
    costs = [r.cost for r in records]
    best = int(np.argmin(costs)) + 1
    assert outcome["best_episode"] == best
    assert outcome["best_cost"] == costs[best - 1]
    entering = records[best - 2].gains.to_dict() if best > 1 else \
        {"Kp": [[0.0] * 2] * 2, "Ki": [[0.0] * 2] * 2, "Kd": [[0.0] * 2] * 2}
    assert outcome["gains"] == entering


def test_paper_experiment_learned_gains_close_a_stable_loop(paper_run):
    _, _, outcome = paper_run
    phi, gamma = zoh_expm(CAT_A, CAT_B, CAT_DT)
    g = outcome["gains"]
    a_aug = discrete_pd_matrix(phi, gamma, CAT_C, np.array(g["Kp"]), np.array(g["Kd"]), CAT_DT)
    assert np.abs(np.linalg.eigvals(a_aug)).max() < 1.0
    assert_allclose(g["Ki"], np.zeros((2, 2)), rtol=0, atol=0)  # W_I = 0: Ki never moves


def test_episode_records(paper_run):
    _, records, _ = paper_run
    record = records[3]
    assert record.to_dict() == {"index": 4, "cost": record.cost, "gains": record.gains.to_dict()}
    frame = record.to_frame(max_points=100)
    assert frame["type"] == "episode" and frame["index"] == 4
    assert len(frame["t"]) <= 100 and frame["t"][0] == 0.0 and frame["t"][-1] == pytest.approx(15.0)
    # Records own their gains: later learning does not change an earlier record.
    assert not np.array_equal(records[3].gains.Kp, records[4].gains.Kp)


# -- eq. 21: the convergence indicator ------------------------------------------------------

J_TOY = np.array([[1.0, 0.5], [0.2, 2.0]])


@pytest.mark.parametrize("J", [J_TOY, CAT_J], ids=["toy", "catamaran"])
def test_exact_jacobian_gives_eta_max_two_over_lambda_max(J):
    lam = np.linalg.eigvalsh(J @ J.T)
    eta = 0.3 / lam.max()
    result = convergence(J, J, eta)
    assert_allclose(result["eta_max"], 2 / lam.max(), rtol=1e-10)
    assert_allclose(result["spectral_radius"], np.max(np.abs(1 - eta * lam)), rtol=1e-10)
    assert result["spectral_radius"] < 1
    assert "converges" in result["verdict"]


@pytest.mark.parametrize("column", [0, 1])
def test_sign_flipped_jacobian_column_cannot_converge(column):
    est = CAT_J.copy()
    est[:, column] *= -1
    result = convergence(CAT_J, est, 1.0)
    assert result["eta_max"] == 0.0
    assert result["spectral_radius"] > 1
    assert "no learning rate converges" in result["verdict"]
    assert "signs" in result["verdict"]


ETA_FRACTIONS = [0.01, 0.5, 0.99, 1.01, 1.5, 3.0]


@pytest.mark.parametrize("fraction", ETA_FRACTIONS)
@pytest.mark.parametrize("est", [J_TOY, J_TOY + np.array([[0.3, -0.2], [0.1, 0.4]])],
                         ids=["exact", "perturbed"])
def test_spectral_radius_below_one_exactly_inside_the_eta_range(est, fraction):
    eta_max = convergence(J_TOY, est, 1.0)["eta_max"]
    assert eta_max > 0
    eta = fraction * eta_max
    result = convergence(J_TOY, est, eta)
    # ρ computed directly from the matrix of eq. 21, not from the eigenvalues of J Ĵᵀ.
    rho = np.max(np.abs(np.linalg.eigvals(np.eye(2) - eta * J_TOY @ est.T)))
    assert_allclose(result["spectral_radius"], rho, rtol=1e-10)
    assert (rho < 1) == (fraction < 1)
    assert ("converges" in result["verdict"]) == (fraction < 1)


def test_paper_session_reports_its_convergence(paper_run):
    run, _, outcome = paper_run
    m = CAT_J @ J_EQ33.T
    rho = np.max(np.abs(np.linalg.eigvals(np.eye(2) - m)))
    mu = np.linalg.eigvals(m)
    assert_allclose(outcome["convergence"]["spectral_radius"], rho, rtol=1e-12)
    assert_allclose(outcome["convergence"]["eta_max"], np.min(2 * mu.real / np.abs(mu) ** 2), rtol=1e-6)
    # eq. 33 has the right signs: η = 1 is far inside the range (J Ĵᵀ ~ 1e-7).
    assert outcome["convergence"]["eta_max"] > 1e6


# -- the divergence guard -----------------------------------------------------------------

@pytest.fixture(scope="module", params=[10.0, 20.0], ids=["10deg", "20deg"])
def strong_wave(request):
    body = wave_body(request.param)
    return body, cli.run_spec({"kind": "session", **body})


def test_strong_wave_ends_diverged_with_a_reason(strong_wave):
    _, doc = strong_wave
    assert doc["status"] == "diverged"
    index = len(doc["episodes"]) + 1
    assert f"episode {index}" in doc["reason"]
    assert "exceeded" in doc["reason"]
    assert f"episode {doc['best_episode']}" in doc["reason"]
    assert 1 <= doc["best_episode"] <= len(doc["episodes"]) < 52


def test_strong_wave_document_is_finite_json(strong_wave):
    _, doc = strong_wave
    data = encoding.dumps(doc)  # raises on any NaN or infinity
    parsed = encoding.loads(data)
    numbers: list[float] = []

    def walk(value):
        if isinstance(value, dict):
            for v in value.values():
                walk(v)
        elif isinstance(value, list):
            for v in value:
                walk(v)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            numbers.append(float(value))

    walk(parsed)
    assert len(numbers) > 100
    assert np.isfinite(numbers).all()
    assert parsed["comparison"]["pid"]["stable"] is True


def test_strong_wave_best_gains_are_stable(strong_wave):
    body, doc = strong_wave
    g = doc["gains"]
    for name in ("Kp", "Ki", "Kd"):
        assert np.isfinite(g[name]).all()
    sim = jobs.run_simulation({"plant": "catamaran", "scenario": body["scenario"],
                               "controller": {"type": "pid", **g}})
    assert sim["status"] == "ok"
    phi, gamma = zoh_expm(CAT_A, CAT_B, CAT_DT)
    a_aug = discrete_pd_matrix(phi, gamma, CAT_C, np.array(g["Kp"]), np.array(g["Kd"]), CAT_DT)
    assert np.abs(np.linalg.eigvals(a_aug)).max() < 1.0


# -- stop rules ---------------------------------------------------------------------------

def test_stop_before_iterating_ends_stopped():
    run = jobs.prepare_session(paper_session_body())
    run.stop()
    assert list(run) == []
    assert run.status == "stopped"
    assert "after 0 episodes" in run.reason
    assert run.outcome()["comparison"]["pid"]["stable"]  # the initial (zero) gains


def test_stop_while_iterating_ends_stopped():
    run = jobs.prepare_session(paper_session_body())
    seen = []
    for record in run:
        seen.append(record.index)
        if record.index == 3:
            run.stop()
    assert seen == [1, 2, 3]
    assert run.status == "stopped"
    assert "after 3 episodes" in run.reason


def test_huge_tolerance_ends_converged():
    run = jobs.prepare_session(paper_session_body(tolerance=1e9, patience=3))
    records = list(run)
    # Every change counts as flat; the rule needs 3 flat steps after the first episode.
    assert len(records) == 4
    assert run.status == "converged"
    assert "stopped changing" in run.reason


def test_max_episodes_bounds_the_run():
    run = jobs.prepare_session(paper_session_body(max_episodes=2))
    assert len(list(run)) == 2
    assert run.status == "max_episodes"


def test_divergence_in_the_first_episode_keeps_the_initial_gains():
    # η = 1e6 makes the first few updates huge: the loop blows up within episode 1.
    doc = cli.run_spec({"kind": "session", **paper_session_body(eta=1e6)})
    assert doc["status"] == "diverged"
    assert doc["episodes"] == []
    assert "episode 1:" in doc["reason"] and "kept the initial gains" in doc["reason"]
    assert doc["best_episode"] is None and doc["best_cost"] is None
    assert doc["gains"] == {"Kp": [[0.0, 0.0]] * 2, "Ki": [[0.0, 0.0]] * 2, "Kd": [[0.0, 0.0]] * 2}
    encoding.dumps(doc)


def test_noisy_sessions_are_reproducible_per_seed():
    def costs(seed):
        body = paper_session_body(max_episodes=5)
        body["scenario"] = {**body["scenario"], "noise_std": [1e-3, 1e-2], "seed": seed}
        return [r.cost for r in jobs.prepare_session(body)]

    first = costs(11)
    assert first == costs(11)
    assert first != costs(12)


def test_an_internal_error_ends_the_session_as_failed(monkeypatch):
    from pidlab.core import learning

    def broken(*args, **kwargs):
        raise RuntimeError("engine exploded")

    run = jobs.prepare_session(paper_session_body())
    monkeypatch.setattr(learning.Episode, "run", broken)
    assert list(run) == []  # the exception does not escape the iteration
    assert run.status == "failed"
    assert "engine exploded" in run.reason
