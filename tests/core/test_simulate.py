"""The closed-loop engine against python-control and hand-written numpy recursions."""

from __future__ import annotations

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import jobs
from pidlab.core.controllers import make_controller
from pidlab.core.errors import PidlabError
from pidlab.core.learning import Learner, StopRule
from pidlab.core.plants import catalog
from pidlab.core.scenario import make_scenario
from pidlab.core.simulate import LearningLaw, Trajectory, decimation, kept_samples, simulate

from .reference import (
    CAT_A,
    CAT_B,
    CAT_C,
    CAT_DT,
    J_EQ33,
    KD_EQ40,
    KP_EQ40,
    Q_EQ35,
    R_EQ35,
    discrete_pd_matrix,
    zoh_expm,
)

PHI, GAMMA = zoh_expm(CAT_A, CAT_B, CAT_DT)


def _wave(t, amplitude=5.0, frequency=0.8, phase=(0.0, 1.0)):
    return amplitude * np.sin(2 * np.pi * frequency * t[:, None] + np.asarray(phase))


@pytest.mark.parametrize("x0", [[0.0, 0.0, 0.0, 0.0], [0.1, -0.2, 1.0, 0.5]])
def test_lqr_loop_equals_python_control_forced_response(x0):
    body = {"plant": "catamaran",
            "scenario": {"control_start": 0.0, "x0": x0},
            "controller": {"type": "lqr", "Q": Q_EQ35.tolist(), "R": R_EQ35.tolist()}}
    result = jobs.run_simulation(body)
    K = np.asarray(result["controller"]["K"])
    t, y, u = (np.asarray(result[k]) for k in ("t", "y", "u"))
    assert t.shape == (1501,)
    assert_allclose(t, np.arange(1501) * CAT_DT, rtol=0, atol=1e-12)
    w = _wave(t)
    loop = control.ss(PHI - GAMMA @ K, GAMMA, CAT_C, np.zeros((2, 2)), CAT_DT)
    ref = control.forced_response(loop, T=t, U=w.T, X0=x0)
    assert_allclose(y, ref.outputs.T, rtol=1e-9, atol=1e-12)
    # u[k] is what acted over [t_k, t_k+1): the feedback plus the disturbance.
    assert_allclose(u, -ref.states.T @ K.T + w, rtol=1e-9, atol=1e-11)
    assert result["status"] == "ok" and result["reason"] is None


def test_open_loop_before_control_start_is_the_zoh_recursion():
    body = {"plant": "catamaran", "scenario": {"x0": [0.05, 0.0, -0.5, 0.0], "u0": [1.0, -2.0]},
            "controller": {"type": "pid", "Kp": KP_EQ40.tolist(), "Kd": KD_EQ40.tolist()}}
    result = jobs.run_simulation(body)
    t, y, u = (np.asarray(result[k]) for k in ("t", "y", "u"))
    k_on = 500  # control_start 5 s at dt 0.01 s
    w = _wave(t)
    assert_allclose(u[:k_on], np.array([1.0, -2.0]) + w[:k_on], rtol=0, atol=1e-12)
    x = np.array([0.05, 0.0, -0.5, 0.0])
    for k in range(k_on + 1):  # y[k_on] still only depends on inputs before control
        assert_allclose(y[k], CAT_C @ x, rtol=1e-10, atol=1e-13)
        x = PHI @ x + GAMMA @ (np.array([1.0, -2.0]) + w[k])


def test_pd_loop_equals_the_augmented_state_recursion_and_decays():
    x0 = np.array([0.1, -0.2, 1.0, 0.5])
    body = {"plant": "catamaran",
            "scenario": {"duration": 60.0, "control_start": 0.0, "x0": x0.tolist(),
                         "disturbance": {"type": "none"}},
            "controller": {"type": "pid", "Kp": KP_EQ40.tolist(), "Kd": KD_EQ40.tolist()}}
    result = jobs.run_simulation(body)
    y = np.asarray(result["y"])
    # At the first control sample the backward difference has no earlier error: e_d = 0,
    # i.e. the memory state y_{-1} starts at y_0.
    z = np.concatenate([x0, CAT_C @ x0])
    a_aug = discrete_pd_matrix(PHI, GAMMA, CAT_C, KP_EQ40, KD_EQ40, CAT_DT)
    ref = np.empty_like(y)
    for k in range(y.shape[0]):
        ref[k] = z[:4] @ CAT_C.T
        z = a_aug @ z
    assert_allclose(y, ref, rtol=1e-8, atol=1e-12)
    assert result["status"] == "ok"
    # All eigenvalues are inside the unit circle (slowest |λ| ≈ 0.998 per sample): after
    # 60 s the 1 deg initial pitch has decayed below 1e-5.
    assert np.abs(y[-100:]).max() < 1e-5 * np.abs(y[0]).max()


def test_lqr_tracks_a_reference():
    # x_target/u_base solve the steady-state equations, so y → d with no steady error.
    body = {"plant": "catamaran",
            "scenario": {"duration": 30.0, "control_start": 0.0, "reference": [0.1, 0.5],
                         "disturbance": {"type": "none"}}}
    y = np.asarray(jobs.run_simulation(body)["y"])
    assert_allclose(y[-1], [0.1, 0.5], rtol=1e-8, atol=1e-10)


def test_unstable_loop_is_cut_and_reported():
    body = {"plant": "catamaran",
            "scenario": {"control_start": 0.0, "x0": [0.01, 0.0, 0.0, 0.0]},
            "controller": {"type": "pid", "Kp": [[-1e4, 0.0], [0.0, -1e4]]}}
    result = jobs.run_simulation(body)
    assert result["status"] == "diverged"
    assert "exceeded" in result["reason"] and "t = " in result["reason"]
    n = len(result["t"])
    assert 0 < n < 1501
    assert np.asarray(result["y"]).shape == (n, 2)
    assert np.asarray(result["u"]).shape == (n, 2)
    for key in ("t", "y", "u"):
        assert np.isfinite(np.asarray(result[key])).all()
    limit = catalog.get_plant("catamaran").divergence_limit
    assert np.abs(np.asarray(result["u"])).max() <= limit
    for values in result["metrics"].values():
        assert all(v is None or np.isfinite(v) for v in values)


def test_noise_is_seeded_and_additive():
    plant = catalog.get_plant("catamaran")
    none = make_controller(plant, {"type": "none"})
    clean = simulate(plant, make_scenario(plant, {}), none)
    a = simulate(plant, make_scenario(plant, {"noise_std": [0.01, 0.1], "seed": 0}), none)
    b = simulate(plant, make_scenario(plant, {"noise_std": [0.01, 0.1], "seed": 0}), none)
    c = simulate(plant, make_scenario(plant, {"noise_std": [0.01, 0.1], "seed": 1}), none)
    assert np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u)
    assert not np.allclose(a.y, c.y)
    # Open loop, the noise only touches the measurement: y − y_clean is the noise itself,
    # with the asked standard deviation and zero mean, within 4 standard errors
    # (1501 samples: the std's relative standard error is 1/√(2·1501) ≈ 1.8 %).
    noise = a.y - clean.y
    assert_allclose(a.u, clean.u, rtol=0, atol=0)
    assert_allclose(noise.std(axis=0), [0.01, 0.1], rtol=4 / np.sqrt(2 * 1501))
    assert np.all(np.abs(noise.mean(axis=0)) < 4 * np.array([0.01, 0.1]) / np.sqrt(1501))


def test_noisy_closed_loop_runs_are_identical_for_one_seed():
    body = {"plant": "catamaran", "scenario": {"noise_std": [0.001, 0.01], "seed": 3},
            "controller": {"type": "pid", "Kp": KP_EQ40.tolist(), "Kd": KD_EQ40.tolist()}}
    first, second = jobs.run_simulation(body), jobs.run_simulation(body)
    other = jobs.run_simulation({**body, "scenario": {"noise_std": [0.001, 0.01], "seed": 4}})
    for key in ("y", "u"):
        assert np.array_equal(first[key], second[key])
        assert not np.array_equal(first[key], other[key])


@pytest.mark.parametrize(("n", "max_points", "expected"),
                         [(10, 10, None), (10, 20, None), (11, 3, [0, 5, 10]),
                          (1501, 300, "300-endpoints")])
def test_decimation_keeps_first_and_last(n, max_points, expected):
    idx = decimation(n, max_points)
    kept = np.arange(n)[idx]
    if expected is None:
        assert_allclose(kept, np.arange(n), rtol=0, atol=0)
    elif expected == "300-endpoints":
        assert kept.shape[0] <= 300 and kept[0] == 0 and kept[-1] == n - 1
        assert np.all(np.diff(kept) > 0)
    else:
        assert kept.tolist() == expected


def test_frames_are_decimated_single_precision_and_full_runs_are_not():
    result = jobs.run_simulation({"plant": "catamaran"})
    body = {"plant": "catamaran", "jacobian": "probe", "max_episodes": 1}
    record = next(iter(jobs.prepare_session(body)))
    frame = record.to_frame()
    full = record.trajectory.to_dict()
    assert len(frame["t"]) == 300 and len(full["t"]) == 1501
    assert frame["y"].dtype == np.float32 and full["y"].dtype == np.float64
    idx = decimation(1501, 300)
    assert_allclose(frame["y"], full["y"][idx], rtol=1e-6, atol=1e-9)
    assert np.asarray(result["y"]).dtype == np.float64



@pytest.mark.parametrize(("n", "max_points"), [(1501, 300), (7, 300), (1, 300), (0, 300)])
@pytest.mark.parametrize("t_dtype", [np.float64, np.float32, "read-only"])
def test_display_samples_are_numpys_indexing_and_cast_exactly(n, max_points, t_dtype):
    """The compiled copy (float64 signals, as the engine makes them; others take numpy's
    path) against numpy's ``t[idx]`` and ``astype(np.float32)``: equal bit for bit,
    including a value past single precision's range (an infinity in both), a value that
    rounds, and inputs that are views with a stride."""
    rng = np.random.default_rng(3)
    t = (np.arange(n) * 0.1).astype(np.float64 if t_dtype == "read-only" else t_dtype)
    if t_dtype == "read-only":
        t.flags.writeable = False
    wide = rng.normal(size=(n, 4)) * 1e3
    if n:
        wide[-1, 0] = 4e38  # past float32's largest, 3.4e38
        wide[0, 1] = 1.0 + 2.0 ** -30  # rounds to 1.0 in single precision
    y, u = wide[:, ::2], wide[:, 1::2]  # views with a stride
    idx = decimation(n, max_points)
    traj = Trajectory(t=t, y=y, u=u, w=u, ref=y, cost=0.0, diverged=False, reason="", k_on=0,
                      u0=np.zeros(2))
    with np.errstate(over="ignore"):
        got = traj.to_dict(max_points)
        want = {"t": t[idx], "y": y[idx].astype(np.float32), "u": u[idx].astype(np.float32)}
    for key in want:
        assert got[key].dtype == want[key].dtype and got[key].shape == want[key].shape
        assert got[key].tobytes() == want[key].tobytes(), key
    if n:
        assert np.isinf(got["y"][-1, 0]) and got["u"][0, 0] == np.float32(1.0)
    # the shared index arrays the engine is given stay writable: a read-only ``keep`` is
    # another argument type to numba (a second compiled loop, and the dispatcher each call)
    assert kept_samples(n, max_points).flags.writeable
    if not isinstance(idx, slice):
        assert idx.flags.writeable

# -- conventions (docs/paper.md §10): simulate's options ------------------------------------

def _pid_setup(control_start=5.0):
    plant = catalog.get_plant("catamaran")
    scenario = make_scenario(plant, {"control_start": control_start, "reference": [0.05, -0.02]})
    pid = make_controller(plant, {"type": "pid", "Kp": (KP_EQ40 / 4).tolist(),
                                  "Ki": [[2.0, -1.0], [1.0, 3.0]], "Kd": (KD_EQ40 / 4).tolist()})
    law = LearningLaw(J_EQ33, np.array([100.0, 5000.0]), np.array([50.0, 500.0]),
                      np.array([100.0, 1.0]), 1.0)
    return plant, scenario, pid, law


def test_default_conventions_are_the_historical_ones_bit_for_bit():
    plant, scenario, pid, law = _pid_setup()
    implicit = simulate(plant, scenario, pid, law, learn=True)
    explicit = simulate(plant, scenario, pid, law, learn=True, integral_start="control_start",
                        derivative="error")
    assert np.array_equal(implicit.y, explicit.y) and np.array_equal(implicit.u, explicit.u)
    assert implicit.cost == explicit.cost
    assert np.array_equal(implicit.gains.Ki, explicit.gains.Ki)


def test_integral_from_t0_equals_control_start_when_control_starts_at_t0():
    # docs/paper.md §10: "With control_start = 0 both agree."
    plant, scenario, pid, law = _pid_setup(control_start=0.0)
    a = simulate(plant, scenario, pid, law, learn=True)
    b = simulate(plant, scenario, pid, law, learn=True, integral_start="t0")
    assert np.array_equal(a.y, b.y) and a.cost == b.cost
    c = simulate(plant, _pid_setup()[1], pid, law, learn=True, integral_start="t0")
    assert abs(c.cost - simulate(plant, _pid_setup()[1], pid, law, learn=True).cost) > 1e-6


def test_derivative_on_the_measurement_equals_the_error_one_for_a_constant_reference():
    # e = d − y with d constant: Δe = −Δy, so the two derivatives agree to rounding.
    plant, scenario, pid, law = _pid_setup()
    a = simulate(plant, scenario, pid, law, learn=True)
    b = simulate(plant, scenario, pid, law, learn=True, derivative="measurement")
    assert_allclose(b.y, a.y, rtol=1e-11, atol=1e-14)
    assert_allclose(b.cost, a.cost, rtol=1e-11)


def test_simulate_leaves_the_callers_gains_alone_and_returns_the_learned_ones():
    plant, scenario, pid, law = _pid_setup()
    before = pid.gains.copy()
    traj = simulate(plant, scenario, pid, law, gains=pid.gains, learn=True)
    for name in ("Kp", "Ki", "Kd"):
        assert np.array_equal(getattr(pid.gains, name), getattr(before, name))
    assert np.abs(traj.gains.Kp - before.Kp).max() > 1e-6


@pytest.mark.parametrize(("option", "value"), [("integral_start", "t1"), ("derivative", "output")])
def test_an_unknown_convention_is_refused_naming_the_option(option, value):
    plant, scenario, pid, law = _pid_setup()
    with pytest.raises(PidlabError) as err:
        simulate(plant, scenario, pid, law, **{option: value})
    assert err.value.loc == (option,)


def test_the_learner_runs_its_episodes_with_its_conventions():
    plant, scenario, pid, law = _pid_setup()
    learner = Learner(plant, scenario, pid, law, StopRule(max_episodes=2), integral_start="t0")
    records = list(learner)
    first = simulate(plant, scenario, pid, law, learn=True, integral_start="t0")
    second = simulate(plant, scenario, pid, law, gains=first.gains, learn=True,
                      integral_start="t0")
    assert [r.cost for r in records] == [first.cost, second.cost]
    assert np.array_equal(records[-1].gains.Kd, second.gains.Kd)
