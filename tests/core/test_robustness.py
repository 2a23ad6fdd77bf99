"""Robustness Monte Carlo: σ = 0 is the nominal plant; ρ and the disk margins match
python-control's closed loop; delay and parameter uncertainty; bad uncertainty is located."""

from __future__ import annotations

import control
import numpy as np
import pytest

from pidlab.core import jobs, robustness
from pidlab.core.errors import PidlabError
from pidlab.core.plants.catamaran import DT, KD_EQ40, KP_EQ40, LQR_K_EQ36, A, B, C

PD = {"name": "eq40 PD", "type": "pid", "Kp": KP_EQ40.tolist(), "Kd": KD_EQ40.tolist()}
LQR = {"name": "eq36 LQR", "type": "lqr", "K": LQR_K_EQ36.tolist()}
WAVE = {"disturbance": {"type": "wave", "amplitude": [5, 5], "frequency": 0.8, "phase": [0, 1.0]}}
STEP = {"duration": 8.0, "control_start": 1.0, "disturbance": {"type": "step", "time": 2.0,
                                                                "amplitude": [1.0, -1.0]}}


def spec(sigma: float, samples: int = 3) -> dict:
    return {"plant": "catamaran", "controllers": [LQR, PD], "uncertainty": {"A": sigma, "B": sigma},
            "scenarios": [WAVE, STEP], "samples": samples, "seed": 7}


def test_sigma_zero_equals_the_nominal_simulations() -> None:
    doc = robustness.run_robustness(spec(0.0))
    assert len(doc["rows"]) == 3 * 2 * 2
    for row in doc["rows"]:
        ctrl = {k: v for k, v in (LQR if row["controller"] == "eq36 LQR" else PD).items() if k != "name"}
        nominal = jobs.run_simulation({"plant": "catamaran", "controller": ctrl,
                                       "scenario": [WAVE, STEP][row["scenario"]]})
        assert row["iae"] == nominal["metrics"]["iae"]
        assert row["max_abs_u"] == nominal["metrics"]["max_abs_u"]
        assert row["status"] == nominal["status"]
    for entry in doc["summary"]:
        assert entry["fraction_stable"] == 1.0
        assert entry["spectral_radius"]["std"] == 0.0


def _python_control_radius(a: np.ndarray, b: np.ndarray, ctrl: dict) -> float:
    """Closed loop built independently: python-control's c2d and feedback interconnection."""
    sysd = control.c2d(control.ss(a, b, C, np.zeros((2, 2))), DT, method="zoh")
    if ctrl["type"] == "lqr":
        k = np.array(ctrl["K"])
        return float(np.max(np.abs(np.linalg.eigvals(sysd.A - sysd.B @ k))))
    kp, kd = np.array(ctrl["Kp"]), np.array(ctrl["Kd"])
    # y -> controller output of  u = Kp e + Kd (e - e_prev)/dt with e = -y (negative feedback)
    pd = control.ss(np.zeros((2, 2)), np.eye(2), -kd / DT, kp + kd / DT, DT)
    loop = control.feedback(sysd, pd, sign=-1)
    return float(np.max(np.abs(control.poles(loop))))


def test_spectral_radius_matches_python_control() -> None:
    study = robustness.plan(spec(0.3, samples=4))
    rows = [r for s in range(4) for r in study.run_sample(s)]
    for s in range(4):
        plant = study.perturbed(s)
        a, b = plant.linearization().A, plant.linearization().B
        assert not np.allclose(a, A)  # really perturbed
        for ctrl in (LQR, PD):
            row = next(r for r in rows if r["sample"] == s and r["controller"] == ctrl["name"])
            assert row["spectral_radius"] == pytest.approx(_python_control_radius(a, b, ctrl),
                                                           rel=1e-8)
            assert row["stable"] == (row["spectral_radius"] < 1)


def test_samples_do_not_depend_on_batching() -> None:
    whole = robustness.run_robustness(spec(0.2, samples=5))["rows"]
    part = robustness.run_samples(spec(0.2, samples=5), [3, 1])
    assert part == [r for s in (3, 1) for r in whole if r["sample"] == s]


def test_perturbation_is_relative_and_gaussian() -> None:
    study = robustness.plan({**spec(0.1, samples=1), "controllers": [LQR]})
    ratios = np.concatenate([(study.perturbed(s).linearization().B[B != 0] / B[B != 0] - 1)
                             for s in range(100)])
    assert abs(ratios.std() - 0.1) < 0.015 and abs(ratios.mean()) < 0.015
    assert np.all(study.perturbed(0).linearization().A[A == 0] == 0)  # zeros stay zero


@pytest.mark.parametrize(("body", "loc"), [
    ({"plant": "quadruple-tank"}, ("uncertainty", "A")),  # A and B are for linear models
    ({"plant": "quadruple-tank", "uncertainty": {"delay": 1}}, ("uncertainty", "delay")),
    ({"uncertainty": {"A": -0.1}}, ("uncertainty", "A")),
    ({"uncertainty": {"A": 11}}, ("uncertainty", "A")),
    ({"uncertainty": {"delay": -1}}, ("uncertainty", "delay")),
    ({"uncertainty": {"delay": 1.5}}, ("uncertainty", "delay")),
    ({"uncertainty": {"delay": 21}}, ("uncertainty", "delay")),
    ({"uncertainty": {"C": 0.1}}, ("uncertainty", "C")),
    ({"uncertainty": {"params": {"k1": 0.1}}}, ("uncertainty", "params", "k1")),
    ({"plant": "quadruple-tank", "uncertainty": {"params": {"k1": -0.1}}},
     ("uncertainty", "params", "k1")),
    ({"plant": "quadruple-tank", "uncertainty": {"params": {"area": 0.1}}},
     ("uncertainty", "params", "area")),
    ({"plant": {"type": "state-space", "A": [[-1.0] * 30] * 30, "B": [[1.0, 0.0]] * 30,
                "C": [[1.0] * 30, [0.5] * 30], "dt": 0.1}, "controllers": [{"type": "none"}],
      "scenarios": None, "uncertainty": {"delay": 11}}, ("uncertainty", "delay")),  # 52 states
    ({"controllers": [{"type": "pid", "Kp": [[1.0]]}]}, ("controllers", 0, "Kp")),
    ({"samples": 0}, ("samples",)),
])
def test_bad_input_is_located(body: dict, loc: tuple) -> None:
    with pytest.raises(PidlabError) as info:
        robustness.plan({**spec(0.1), **body})
    assert info.value.loc == loc


# -- disk margins ----------------------------------------------------------------------
OMEGA = np.logspace(np.log10(np.pi / DT) - 4, np.log10(np.pi / DT), 60)  # /api/analysis's grid


def _python_control_disk(a: np.ndarray, b: np.ndarray, ctrl: dict) -> tuple[float, float | None]:
    """Balanced disk margins at the plant input and output, from python-control's loops."""
    sysd = control.c2d(control.ss(a, b, C, np.zeros((2, 2))), DT, method="zoh")
    if ctrl["type"] == "lqr":  # u = -K x: the loop broken at the input is K (zI - Φ)⁻¹ Γ
        loop = control.ss(sysd.A, sysd.B, np.array(ctrl["K"]), np.zeros((2, 2)), DT)
        dm, _, _ = control.disk_margins(loop, OMEGA, skew=0.0)
        return float(dm), None
    kp, kd = np.array(ctrl["Kp"]), np.array(ctrl["Kd"])
    pd = control.ss(np.zeros((2, 2)), np.eye(2), -kd / DT, kp + kd / DT, DT)
    dm_in, _, _ = control.disk_margins(pd * sysd, OMEGA, skew=0.0)
    dm_out, _, _ = control.disk_margins(sysd * pd, OMEGA, skew=0.0)
    return float(dm_in), float(dm_out)


def test_disk_margins_match_python_control() -> None:
    study = robustness.plan({**spec(0.05, samples=4), "scenarios": [STEP]})
    rows = [r for s in range(4) for r in study.run_sample(s)]
    checked = 0
    for s in range(4):
        lin = study.perturbed(s).linearization()
        for ctrl in (LQR, PD):
            row = next(r for r in rows if r["sample"] == s and r["controller"] == ctrl["name"])
            if not row["stable"]:
                assert row["disk_margin_input"] is None and row["disk_margin_output"] is None
                continue
            checked += 1
            dm_in, dm_out = _python_control_disk(lin.A, lin.B, ctrl)
            assert row["disk_margin_input"] == pytest.approx(dm_in, rel=1e-6)
            if dm_out is None:
                assert row["disk_margin_output"] is None  # state feedback: no output loop
            else:
                assert row["disk_margin_output"] == pytest.approx(dm_out, rel=1e-6)
    assert checked >= 4
    doc = robustness.document(study, rows)
    for entry in doc["summary"]:
        mine = [r["disk_margin_input"] for r in rows if r["controller"] == entry["controller"]
                and r["disk_margin_input"] is not None]
        assert entry["disk_margin_input"]["min"] == pytest.approx(min(mine))
        assert entry["disk_margin_input"]["max"] == pytest.approx(max(mine))


def test_sigma_zero_disk_margins_are_the_analysis_of_the_nominal_loop() -> None:
    doc = robustness.run_robustness({**spec(0.0, samples=2), "scenarios": [STEP]})
    for entry in doc["summary"]:
        ctrl = LQR if entry["controller"] == "eq36 LQR" else PD
        lin = robustness.plan(spec(0.0)).plant.linearization()
        dm_in, _ = _python_control_disk(lin.A, lin.B, ctrl)
        assert entry["disk_margin_input"]["std"] == 0.0
        assert entry["disk_margin_input"]["mean"] == pytest.approx(dm_in, rel=1e-6)


# -- delay uncertainty -----------------------------------------------------------------
def _delayed(sysd: control.StateSpace, k: int) -> control.StateSpace:
    """sysd with k samples of delay on each of its two inputs, from python-control's blocks."""
    if k == 0:
        return sysd
    z_k = control.tf([1.0], [1.0] + [0.0] * k, DT)
    return sysd * control.append(control.ss(z_k), control.ss(z_k))


def test_delay_is_an_input_register_python_control_agrees() -> None:
    body = {**spec(0.0, samples=30), "controllers": [PD, LQR], "scenarios": [STEP],
            "uncertainty": {"delay": 2}}
    study = robustness.plan(body)
    rows = [r for s in range(30) for r in study.run_sample(s)]
    drawn = {r["sample"]: r["delay"] for r in rows}
    assert set(drawn.values()) == {0, 1, 2}  # a plant without dead time: 0..d extra samples
    sysd = control.c2d(control.ss(A, B, C, np.zeros((2, 2))), DT, method="zoh")
    kp, kd = np.array(PD["Kp"]), np.array(PD["Kd"])
    pd = control.ss(np.zeros((2, 2)), np.eye(2), -kd / DT, kp + kd / DT, DT)
    for k in (0, 1, 2):
        s = next(s for s, d in drawn.items() if d == k)
        row = next(r for r in rows if r["sample"] == s and r["controller"] == PD["name"])
        loop = control.feedback(_delayed(sysd, k), pd, sign=-1)
        assert row["spectral_radius"] == pytest.approx(
            float(np.max(np.abs(control.poles(loop)))), rel=1e-8)
        if row["stable"]:
            dm, _, _ = control.disk_margins(pd * _delayed(sysd, k), OMEGA, skew=0.0)
            assert row["disk_margin_input"] == pytest.approx(float(dm), rel=1e-6)
        # LQR: the register is not measured: u = -K x on the boat's own state
        lqr = next(r for r in rows if r["sample"] == s and r["controller"] == LQR["name"])
        states = control.ss(sysd.A, sysd.B, np.eye(4), np.zeros((4, 2)), DT)
        loop = control.feedback(_delayed(states, k), control.ss([], [], [], np.array(LQR["K"]), DT),
                                sign=-1)
        assert lqr["spectral_radius"] == pytest.approx(
            float(np.max(np.abs(control.poles(loop)))), rel=1e-8)
    zero = next(s for s, d in drawn.items() if d == 0)
    nominal = jobs.run_simulation({"plant": "catamaran", "scenario": STEP, "controller": {
        k: v for k, v in PD.items() if k != "name"}})
    row = next(r for r in rows if r["sample"] == zero and r["controller"] == PD["name"])
    assert row["iae"] == nominal["metrics"]["iae"]


def test_delay_changes_a_transfer_function_plants_dead_time() -> None:
    dt = 0.5
    tf_plant = {"type": "transfer-function", "num": [[[1.0]]], "den": [[[2.0, 1.0]]],
                "delay": [[1.0]], "dt": dt}  # 2 samples of dead time
    p_only = {"name": "P", "type": "pid", "Kp": [[0.4]], "Ki": [[0.05]]}
    study = robustness.plan({"plant": tf_plant, "controllers": [p_only], "samples": 40,
                             "uncertainty": {"delay": 3}, "seed": 3})
    rows = [r for s in range(40) for r in study.run_sample(s)]
    assert {r["delay"] for r in rows} == {-2, -1, 0, 1, 2, 3}  # never below zero dead time
    g = control.c2d(control.tf([1.0], [2.0, 1.0]), dt, method="zoh")
    z = control.tf([1.0, 0.0], [1.0], dt)
    # u = Kp e + Ki e_I with e_I(t) = e_I(t-1) + e(t) dt: C(z) = Kp + Ki dt z / (z - 1)
    pid = 0.4 + 0.05 * dt * z / (z - 1)
    for k in range(-2, 4):
        row = next(r for r in rows if r["delay"] == k)
        plant = g * control.tf([1.0], [1.0] + [0.0] * (2 + k), dt) if 2 + k else g
        loop = control.feedback(pid * plant, 1, sign=-1)
        assert row["spectral_radius"] == pytest.approx(
            float(np.max(np.abs(control.poles(loop)))), rel=1e-6), k


def test_delay_on_a_dead_time_plant_refuses_state_feedback() -> None:
    tf_plant = {"type": "transfer-function", "num": [[[1.0]]], "den": [[[2.0, 1.0]]],
                "delay": [[1.0]], "dt": 0.5}
    with pytest.raises(PidlabError) as info:
        robustness.plan({"plant": tf_plant, "controllers": [{"type": "lqr"}],
                         "uncertainty": {"delay": 1}})
    assert info.value.loc == ("uncertainty", "delay")


# -- parameter uncertainty -------------------------------------------------------------
TANK_PI = {"name": "PI", "type": "pid", "Kp": [[3.0, 0.0], [0.0, 2.7]],
           "Ki": [[0.1, 0.0], [0.0, 0.09]]}


def test_tank_parameters_sigma_zero_is_nominal() -> None:
    body = {"plant": "quadruple-tank", "controllers": [TANK_PI], "samples": 2,
            "uncertainty": {"params": {"k1": 0.0, "gamma2": 0.0}}}
    doc = robustness.run_robustness(body)
    nominal = jobs.run_simulation({"plant": "quadruple-tank", "controller": {
        k: v for k, v in TANK_PI.items() if k != "name"}})
    for row in doc["rows"]:
        assert row["iae"] == nominal["metrics"]["iae"]
        assert row["max_abs_u"] == nominal["metrics"]["max_abs_u"]
        assert row["params"] == {"gamma2": 0.6, "k1": 3.33}


def test_tank_parameters_are_relative_gaussian_and_change_the_loop() -> None:
    study = robustness.plan({"plant": "quadruple-tank", "controllers": [TANK_PI], "samples": 200,
                             "uncertainty": {"params": {"k1": 0.05}}, "seed": 1})
    draws = [study.draw(s) for s in range(200)]
    ratios = np.array([d.params["k1"] / 3.33 - 1 for d in draws])
    assert abs(ratios.std() - 0.05) < 0.008 and abs(ratios.mean()) < 0.008
    # the sample's loop is the linearisation of the tank with that k1 (Johansson's eq.)
    row = study.run_sample(0)[0]
    tank = draws[0].plant
    assert tank.uncertain_parameters()["k1"] == draws[0].params["k1"]
    sysd = control.c2d(control.ss(*[np.asarray(m) for m in tank.linearization().to_dict().values()]),
                       1.0, method="zoh")
    kp, ki = np.array(TANK_PI["Kp"]), np.array(TANK_PI["Ki"])
    z = control.tf([1.0, 0.0], [1.0], 1.0)
    pi = [[kp[i][j] + ki[i][j] * z / (z - 1) for j in range(2)] for i in range(2)]
    k_ss = control.ss(control.combine_tf(pi))
    loop = control.feedback(sysd * k_ss, np.eye(2), sign=-1)
    assert row["spectral_radius"] == pytest.approx(float(np.max(np.abs(control.poles(loop)))),
                                                   rel=1e-6)
    nominal_rho = robustness.loop_figures(study.plant, study.controllers[0])[0]
    assert row["spectral_radius"] != nominal_rho
