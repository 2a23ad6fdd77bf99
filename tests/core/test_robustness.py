"""Robustness Monte Carlo: σ = 0 is the nominal plant; ρ matches python-control's closed loop."""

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
    ({"plant": "quadruple-tank"}, ("plant",)),
    ({"uncertainty": {"A": -0.1}}, ("uncertainty", "A")),
    ({"uncertainty": {"delay": 1}}, ("uncertainty", "delay")),
    ({"controllers": [{"type": "pid", "Kp": [[1.0]]}]}, ("controllers", 0, "Kp")),
    ({"samples": 0}, ("samples",)),
])
def test_bad_input_is_located(body: dict, loc: tuple) -> None:
    with pytest.raises(PidlabError) as info:
        robustness.plan({**spec(0.1), **body})
    assert info.value.loc == loc
